// Sliding mode momentum observer (super-twisting, paper eqs. 29-30, section 3.1.3).
//
//   e = p_hat - p,  p = M(q) qd,  u = tau + C^T qd - g - F
//   d/dt p_hat = u - T1 |e|^(1/2) sgn(e) - T2 e + sigma
//   d/dt sigma = -S1 sgn(e) - S2 e,            tau_d = sigma
// T2 = S2 = 0 gives eq. 29. sgn(e) is replaced by tanh(k e) to remove chattering
// (section 3.1.3), with slope k = `tanh_slope` in 1/(N*m*s) (tanh(k e) ~ k e near 0
// and ~ sgn(e) for |e| >> 1/k). Explicit Euler integration; p_hat(0) = p(0) and
// sigma(0) = 0 (section 3.1.3). All gains diagonal, one entry per joint:
// T1 in (N*m)^(1/2)/s^(1/2), T2 in 1/s, S1 in N*m/s, S2 in 1/s^2.
// Tuning (section 3.3.3): choose S1, start from T1 = 1.5 sqrt(S1) (Python helper).
// Explicit Euler needs dt well below the fastest linearised time scale: keep
// dt*T2 and dt*T1*sqrt(k) below ~0.5. For a long dt (a gap) the step is split into
// sub-steps of at most `max_substep` s so that a jump in dt cannot blow up the state.
// Cost per step: one fused p / C^T qd / g pass (mbcd::momentum_terms) and one F.
#pragma once

#include "mbcd/observers/observer.hpp"

namespace mbcd {

class SlidingModeObserver final : public Observer {
 public:
  struct Config {
    Vector t1;                 ///< T1 of eq. 30 (>= 0)
    Vector s1;                 ///< S1 of eq. 30 (>= 0)
    Vector t2;                 ///< T2 (>= 0); empty = 0 (eq. 29)
    Vector s2;                 ///< S2 (>= 0); empty = 0 (eq. 29)
    double tanh_slope = 1e3;   ///< k in tanh(k e), 1/(N*m*s), > 0
    double max_substep = 2e-3; ///< s, longest explicit-Euler sub-step
    CoriolisMethod coriolis = CoriolisMethod::kAnalytic;
    double fd_step = 1e-6;
  };
  /// Throws std::invalid_argument on wrong sizes or negative gains.
  SlidingModeObserver(const Model& model, Config config);
  const Config& config() const noexcept { return cfg_; }
  /// Momentum estimate p_hat, N*m*s.
  const Vector& momentum_estimate() const noexcept { return p_hat_; }

 protected:
  void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept override;
  void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
              double dt) noexcept override;

 private:
  Config cfg_;
  Vector p_hat_, sigma_;
  MomentumInput in_{n_};
  Vector p_prev_, u_prev_;
};

}  // namespace mbcd
