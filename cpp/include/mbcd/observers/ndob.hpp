// Nonlinear disturbance observer, NDOB (paper eqs. 17-21, section 3.1.1).
//
//   psi = Y qd,  L = Y M(q)^-1   (eq. 19 with Y = X^-1)
//   dz/dt = -L z + L (C qd + F + g - tau - psi)   (eq. 18),  tau_d = z + psi
// Error dynamics de/dt = -Y M^-1 e: with Y = y I (eq. 21, y = (xi + 2 beta sigma2)/2)
// every mode converges at a rate >= beta (1/s). z(0) = -psi(q(0), qd(0)) so the
// estimate starts at 0 (section 3.1.1). Integrated by implicit Euler (the
// dynamics is stiff for fast rates), solved without inverting M: with
// w = C qd + F + g - tau - psi at the new sample,
//   (M + dt Y) v = z_{k-1} - w,   z_k = w + M v,
// one Cholesky (Eigen::LLT preallocated for n x n) of the SPD matrix M + dt Y.
// Implicit Euler is A-stable, so a jump in dt cannot make it diverge.
// Y must be symmetric positive definite (units N*m*s = kg*m^2/s); the analytic
// rule and the LMI of eq. 20 (Python: mbcd.observers.ndob) both give one.
// C^T qd is not needed; cost per step: one fused pass for M and C qd + g (world-frame
// CRBA and RNEA sharing the joint kinematics, cpp/src/mass_nle.cpp), F, one LLT.
#pragma once

#include <Eigen/Cholesky>

#include "mbcd/observers/observer.hpp"

namespace mbcd {

class NonlinearDisturbanceObserver final : public Observer {
 public:
  struct Config {
    Matrix y;  ///< Y = X^-1, n x n symmetric positive definite, N*m*s (eq. 19)
  };
  /// Throws std::invalid_argument if Y is not n x n, symmetric and positive definite.
  NonlinearDisturbanceObserver(const Model& model, Config config);
  const Config& config() const noexcept { return cfg_; }

 protected:
  void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept override;
  void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
              double dt) noexcept override;

 private:
  Config cfg_;
  Vector z_, psi_, h_, w_, v_, zeros_;
  Matrix M_, A_;
  Eigen::LLT<Matrix> llt_;
};

}  // namespace mbcd
