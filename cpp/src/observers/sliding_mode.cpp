// Sliding mode momentum observer, eqs. 29-30 (see the header).
#include "mbcd/observers/sliding_mode.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace mbcd {

namespace {
void check_gain(Vector& v, int n, const char* name, bool may_be_empty) {
  if (v.size() == 0 && may_be_empty) {
    v = Vector::Zero(n);
    return;
  }
  if (v.size() != n) {
    throw std::invalid_argument(std::string("SlidingModeObserver: ") + name + " has " + std::to_string(v.size()) +
                                " entries; expected " + std::to_string(n) + " (one per joint)");
  }
  for (int i = 0; i < n; ++i) {
    if (!(v[i] >= 0.0) || !std::isfinite(v[i])) {
      throw std::invalid_argument(std::string("SlidingModeObserver: ") + name + "[" + std::to_string(i) +
                                  "] = " + std::to_string(v[i]) + "; expected a finite value >= 0");
    }
  }
}
}  // namespace

SlidingModeObserver::SlidingModeObserver(const Model& model, Config config)
    : Observer(model), cfg_(std::move(config)) {
  check_gain(cfg_.t1, n_, "t1", false);
  check_gain(cfg_.s1, n_, "s1", false);
  check_gain(cfg_.t2, n_, "t2", true);
  check_gain(cfg_.s2, n_, "s2", true);
  if (!(cfg_.tanh_slope > 0.0) || !std::isfinite(cfg_.tanh_slope)) {
    throw std::invalid_argument("SlidingModeObserver: tanh_slope = " + std::to_string(cfg_.tanh_slope) +
                                "; expected a finite value > 0 (1/(N*m*s))");
  }
  if (!(cfg_.max_substep > 0.0)) {
    throw std::invalid_argument("SlidingModeObserver: max_substep must be > 0 s");
  }
  set_coriolis(cfg_.coriolis, cfg_.fd_step);
  for (Vector* v : {&p_hat_, &sigma_, &p_prev_, &u_prev_}) *v = Vector::Zero(n_);
}

void SlidingModeObserver::initialize(const ConstVectorRef& q, const ConstVectorRef& qd,
                                     const ConstVectorRef& tau) noexcept {
  momentum_input(q, qd, tau, in_);
  p_hat_ = in_.p;
  sigma_.setZero();
}

void SlidingModeObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                                 double dt) noexcept {
  // Explicit Euler from the previous sample (in_.p{k-1}, in_.u{k-1}, state_{k-1}). Over a
  // long dt the step is split into m sub-steps with p interpolated linearly between
  // the two samples and u held (zero-order hold).
  const int m = std::max(1, static_cast<int>(std::ceil(dt / cfg_.max_substep - 1e-9)));
  const double h = dt / m;
  const double k = cfg_.tanh_slope;
  p_prev_.swap(in_.p);  // momentum_input rewrites in_ completely: swap instead of copying
  u_prev_.swap(in_.u);
  momentum_input(q, qd, tau, in_);
  for (int i = 0; i < n_; ++i) {
    double ph = p_hat_[i], sg = sigma_[i];
    const double dpm = (in_.p[i] - p_prev_[i]) / m;
    for (int j = 0; j < m; ++j) {
      const double e = ph - (p_prev_[i] + j * dpm);
      const double sgn = std::tanh(k * e);
      const double dp = u_prev_[i] - cfg_.t1[i] * std::sqrt(std::abs(e)) * sgn - cfg_.t2[i] * e + sg;
      const double ds = -cfg_.s1[i] * sgn - cfg_.s2[i] * e;
      ph += h * dp;
      sg += h * ds;
    }
    p_hat_[i] = ph;
    sigma_[i] = sg;
  }
  tau_d_ = sigma_;
}

}  // namespace mbcd
