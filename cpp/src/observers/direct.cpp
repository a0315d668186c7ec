// Direct estimate of eq. 13 with filtered numerical acceleration (see the header).
#include "mbcd/observers/direct.hpp"

#include <stdexcept>
#include <string>

namespace mbcd {

DirectObserver::DirectObserver(const Model& model, Config config) : Observer(model), cfg_(std::move(config)) {
  if (cfg_.cutoff.size() != n_) {
    throw std::invalid_argument("DirectObserver: cutoff has " + std::to_string(cfg_.cutoff.size()) +
                                " entries; expected " + std::to_string(n_) + " (one per joint, rad/s)");
  }
  for (int i = 0; i < n_; ++i) {
    if (!(cfg_.cutoff[i] > 0.0) || !std::isfinite(cfg_.cutoff[i])) {
      throw std::invalid_argument("DirectObserver: cutoff[" + std::to_string(i) + "] must be a finite value > 0 (rad/s)");
    }
  }
  for (Vector* v : {&k1_, &k2_, &qd_prev_, &raw_prev_, &qdd_f_}) *v = Vector::Zero(n_);
}

void DirectObserver::initialize(const ConstVectorRef& q, const ConstVectorRef& qd,
                                const ConstVectorRef& tau) noexcept {
  qd_prev_ = qd;
  raw_prev_.setZero();
  qdd_f_.setZero();
  coef_dt_ = -1.0;
}

void DirectObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                            double dt) noexcept {
  if (dt != coef_dt_) {
    coef_dt_ = dt;
    for (int i = 0; i < n_; ++i) detail::bilinear_lowpass(cfg_.cutoff[i], dt, cfg_.prewarp, k1_[i], k2_[i]);
  }
  for (int i = 0; i < n_; ++i) {
    const double raw = (qd[i] - qd_prev_[i]) / dt;
    qdd_f_[i] = k1_[i] * qdd_f_[i] + k2_[i] * (raw + raw_prev_[i]);
    raw_prev_[i] = raw;
  }
  qd_prev_ = qd;
  inverse_dynamics(model_, data_, q, qd, qdd_f_, tau_d_);
  tau_d_ -= tau;
}

}  // namespace mbcd
