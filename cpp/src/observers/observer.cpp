// Observer base: input validation, first-call initialisation, hold policy (section 3.1).
#include "mbcd/observers/observer.hpp"

namespace mbcd {

Observer::Observer(const Model& model)
    : model_(model), data_(model), n_(model.nv()), tau_d_(Vector::Zero(model.nv())) {}

const Vector& Observer::step(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                             double dt) noexcept {
  const bool finite = q.allFinite() && qd.allFinite() && tau.allFinite() && std::isfinite(dt);
  if (!finite) {
    // Keep the time of a held sample so the next valid step integrates over the gap.
    if (initialized_ && std::isfinite(dt) && dt > 0.0) pending_dt_ += dt;
    status_ = StepStatus::kHeldNonFinite;
    return tau_d_;
  }
  if (!initialized_) {
    tau_d_.setZero();
    initialize(q, qd, tau);
    initialized_ = true;
    pending_dt_ = 0.0;
    status_ = StepStatus::kInitialized;
    return tau_d_;
  }
  if (!(dt > 0.0)) {
    status_ = StepStatus::kHeldBadDt;
    return tau_d_;
  }
  const double h = dt + pending_dt_;
  pending_dt_ = 0.0;
  update(q, qd, tau, h);
  status_ = StepStatus::kOk;
  return tau_d_;
}

void Observer::reset() noexcept {
  tau_d_.setZero();
  initialized_ = false;
  pending_dt_ = 0.0;
  status_ = StepStatus::kNotStarted;
  reset_state();
}

}  // namespace mbcd
