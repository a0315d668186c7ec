// Momentum observer, eq. 25 (see the header for the discretisation).
#include "mbcd/observers/momentum.hpp"

#include <stdexcept>
#include <string>

namespace mbcd {

MomentumObserver::MomentumObserver(const Model& model, Config config)
    : Observer(model), cfg_(std::move(config)) {
  if (cfg_.gain.size() != n_) {
    throw std::invalid_argument("MomentumObserver: gain has " + std::to_string(cfg_.gain.size()) +
                                " entries; expected " + std::to_string(n_) + " (one per joint, 1/s)");
  }
  for (int i = 0; i < n_; ++i) {
    if (!(cfg_.gain[i] > 0.0) || !std::isfinite(cfg_.gain[i])) {
      throw std::invalid_argument("MomentumObserver: gain[" + std::to_string(i) + "] = " +
                                  std::to_string(cfg_.gain[i]) + "; expected a finite value > 0 (1/s)");
    }
  }
  set_coriolis(cfg_.coriolis, cfg_.fd_step);
  integral_ = Vector::Zero(n_);
  b_prev_ = Vector::Zero(n_);
}

void MomentumObserver::initialize(const ConstVectorRef& q, const ConstVectorRef& qd,
                                  const ConstVectorRef& tau) noexcept {
  momentum_input(q, qd, tau, in_);
  integral_ = -in_.p;
  b_prev_ = in_.u;  // tau_d(0) = 0
}

void MomentumObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                              double dt) noexcept {
  momentum_input(q, qd, tau, in_);
  const double h = 0.5 * dt;
  for (int i = 0; i < n_; ++i) {
    const double L = cfg_.gain[i];
    const double partial = integral_[i] - h * (b_prev_[i] + in_.u[i]);
    const double r = L * (in_.p[i] + partial) / (1.0 + L * h);
    integral_[i] = partial - h * r;
    tau_d_[i] = r;
    b_prev_[i] = in_.u[i] + r;
  }
}

}  // namespace mbcd
