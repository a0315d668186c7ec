// Momentum observer (paper eq. 25, section 3.1.2).
//
//   tau_d = L { p - integral_0^t (tau + C^T qd - g - F + tau_d) - p(0) },  p = M(q) qd (eq. 22)
//
// with a diagonal gain L (1/s per joint): each joint's estimate is a first-order
// lag of the true disturbance with time constant 1/L_i (section 3.3.2). The
// integral is kept as I = -integral - p(0), started at -p(0) (section 3.1.2), and
// advanced by the trapezoidal rule; because tau_d appears in the integrand the
// trapezoidal step is solved for tau_d_k in closed form (L diagonal):
//   tau_d_k = L (p_k + I_{k-1} - dt/2 (b_{k-1} + tau_d_{k-1} + b_k)) / (1 + L dt/2),
//   b = tau + C^T qd - g - F.
// This is the bilinear (Tustin) discretisation of L/(s + L), so with equal gains it
// equals FilteredDynamicsObserver with prewarp = false (Van Damme et al. 2011).
// Cost per step: one fused p / C^T qd / g pass (mbcd::momentum_terms) and one F.
#pragma once

#include "mbcd/observers/observer.hpp"

namespace mbcd {

class MomentumObserver final : public Observer {
 public:
  struct Config {
    Vector gain;  ///< L_i, 1/s, one per joint, > 0 (time constant 1/L_i)
    CoriolisMethod coriolis = CoriolisMethod::kAnalytic;
    double fd_step = 1e-6;  ///< rad, step of eq. 37 when coriolis = kFiniteDifference
  };
  /// Throws std::invalid_argument if gain has the wrong size or a gain is not > 0.
  MomentumObserver(const Model& model, Config config);
  const Config& config() const noexcept { return cfg_; }

 protected:
  void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept override;
  void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
              double dt) noexcept override;

 private:
  Config cfg_;
  Vector integral_;  // I = -integral - p(0), N*m*s
  Vector b_prev_;    // u_{k-1} + tau_d_{k-1}, N*m
  MomentumInput in_{n_};
};

}  // namespace mbcd
