// Direct estimate of the lumped disturbance from eq. 13 (baseline, section 2.2):
//   tau_d = M(q) qdd_f + C(q, qd) qd + F(qd) + g(q) - tau
// with qdd_f a causally filtered numerical acceleration: the backward difference
// (qd_k - qd_{k-1}) / dt passed through the first-order low-pass w/(s + w) discretised
// by the bilinear transform (prewarped, as the filtered dynamics observer). The
// acceleration filter starts at 0 and the estimate at 0 on the first call (section 3.1).
// This is the estimate the paper warns against (noise amplification); it serves as
// a reference. Cost per step: one RNEA-based inverse dynamics (with friction).
#pragma once

#include "mbcd/observers/observer.hpp"

namespace mbcd {

class DirectObserver final : public Observer {
 public:
  struct Config {
    Vector cutoff;        ///< rad/s, > 0, one per joint: acceleration filter cut-off
    bool prewarp = true;
  };
  DirectObserver(const Model& model, Config config);
  const Config& config() const noexcept { return cfg_; }
  /// Filtered acceleration, rad/s^2.
  const Vector& acceleration() const noexcept { return qdd_f_; }

 protected:
  void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept override;
  void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
              double dt) noexcept override;

 private:
  Config cfg_;
  double coef_dt_ = -1.0;
  Vector k1_, k2_, qd_prev_, raw_prev_, qdd_f_;
};

}  // namespace mbcd
