// Threshold detectors (paper sections 2.3, 3.4). See mbcd/detection/threshold.hpp.
#include "mbcd/detection/threshold.hpp"

#include "run_loop.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace mbcd {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void check_vector(const Vector& v, int n, const char* name, bool allow_empty, bool non_negative) {
  if (allow_empty && v.size() == 0) return;
  if (v.size() != n) {
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(v.size()) + " entries; expected " +
                                std::to_string(n) + " (one per joint)");
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(std::string(name) + "[" + std::to_string(i + 1) + "] is not finite");
    }
    if (non_negative && v[i] < 0.0) {
      throw std::invalid_argument(std::string(name) + "[" + std::to_string(i + 1) + "] = " + std::to_string(v[i]) +
                                  " is negative; the widening coefficients must be >= 0");
    }
  }
}

void check_order(const Vector& lower, const Vector& upper, const char* lname, const char* uname) {
  for (int i = 0; i < upper.size(); ++i) {
    if (!(lower[i] < upper[i])) {
      throw std::invalid_argument(std::string(lname) + "[" + std::to_string(i + 1) + "] = " +
                                  std::to_string(lower[i]) + " is not below " + uname + "[" + std::to_string(i + 1) +
                                  "] = " + std::to_string(upper[i]));
    }
  }
}

void check_min_duration(int m) {
  if (m < 1) throw std::invalid_argument("min_duration must be >= 1 sample, got " + std::to_string(m));
}

inline double coef(const Vector& v, int i) noexcept { return v.size() ? v[i] : 0.0; }
}  // namespace

void DetectionEvent::resize(int n) {
  joint_time.resize(n);
  sign.resize(n);
  value.resize(n);
  bound.resize(n);
  clear();
}

void DetectionEvent::clear() noexcept {
  detected = false;
  time = kNaN;
  sample = -1;
  first_joint = -1;
  channel = -1;
  joint_time.setConstant(kNaN);
  sign.setZero();
  value.setConstant(kNaN);
  bound.setConstant(kNaN);
}

void StaticThresholdConfig::validate() const {
  const int n = nv();
  if (n == 0) throw std::invalid_argument("upper has no entries; expected one per joint");
  check_vector(upper, n, "upper", false, false);
  check_vector(lower, n, "lower", false, false);
  check_order(lower, upper, "lower", "upper");
  check_min_duration(min_duration);
}

TimeVaryingThresholdConfig TimeVaryingThresholdConfig::from_static(const StaticThresholdConfig& s) {
  TimeVaryingThresholdConfig c;
  c.lower0 = s.lower;
  c.upper0 = s.upper;
  c.min_duration = s.min_duration;
  return c;
}

void TimeVaryingThresholdConfig::validate() const {
  const int n = nv();
  if (n == 0) throw std::invalid_argument("upper0 has no entries; expected one per joint");
  check_vector(upper0, n, "upper0", false, false);
  check_vector(lower0, n, "lower0", false, false);
  check_order(lower0, upper0, "lower0", "upper0");
  check_vector(upper_qd, n, "upper_qd", true, true);
  check_vector(upper_qdd, n, "upper_qdd", true, true);
  check_vector(upper_reversal, n, "upper_reversal", true, true);
  check_vector(lower_qd, n, "lower_qd", true, true);
  check_vector(lower_qdd, n, "lower_qdd", true, true);
  check_vector(lower_reversal, n, "lower_reversal", true, true);
  if (!(reversal_velocity > 0.0) || !std::isfinite(reversal_velocity)) {
    throw std::invalid_argument("reversal_velocity must be a finite velocity > 0 rad/s, got " +
                                std::to_string(reversal_velocity));
  }
  check_min_duration(min_duration);
  check_vector(fitted_speed, n, "fitted_speed", true, true);
}

void TimeVaryingThresholdConfig::bounds(const ConstVectorRef& qd, const ConstVectorRef& qdd, VectorRef lower,
                                        VectorRef upper) const noexcept {
  for (int i = 0; i < nv(); ++i) {
    const double v = std::abs(qd[i]);
    const double a = std::abs(qdd[i]);
    // the reversal term only where it has a coefficient (static bounds as a channel have none)
    const double r = (upper_reversal.size() || lower_reversal.size()) ? std::exp(-v / reversal_velocity) : 0.0;
    upper[i] = upper0[i] + coef(upper_qd, i) * v + coef(upper_qdd, i) * a + coef(upper_reversal, i) * r;
    lower[i] = lower0[i] - (coef(lower_qd, i) * v + coef(lower_qdd, i) * a + coef(lower_reversal, i) * r);
    // faster than any sample of the fit data: the band is extrapolated, widened about its centre
    const double vf = coef(fitted_speed, i);
    if (vf > 0.0 && v > vf) {
      const double c = 0.5 * (upper[i] + lower[i]), h = 0.5 * (upper[i] - lower[i]) * (v / vf);
      upper[i] = c + h;
      lower[i] = c - h;
    }
  }
}

namespace detail {

CrossingLatch::CrossingLatch(int n, int min_duration) : n_(n), min_duration_(min_duration), count_(n) {
  event_.resize(n);
  reset();
}

void CrossingLatch::reset() noexcept {
  count_.setZero();
  event_.clear();
  any_beyond_ = false;
  samples_ = 0;
}

DetectionStatus CrossingLatch::step(const ConstVectorRef& tau_d, const ConstVectorRef& lower,
                                    const ConstVectorRef& upper, double t) noexcept {
  const long k = samples_++;
  bool finite = std::isfinite(t);
  // an infinite bound is a valid one (no bound on that side: a rest-only standstill channel
  // while moving, a joint without a rest band); a NaN bound or a non-finite estimate is not
  for (int i = 0; i < n_ && finite; ++i) {
    finite = std::isfinite(tau_d[i]) && !std::isnan(lower[i]) && !std::isnan(upper[i]);
  }
  if (!finite) return DetectionStatus::kHeldNonFinite;

  const bool was_detected = event_.detected;
  any_beyond_ = false;
  bool fired = false;
  for (int i = 0; i < n_; ++i) {
    const double x = tau_d[i];
    const int s = x > upper[i] ? 1 : (x < lower[i] ? -1 : 0);
    if (s == 0) {
      count_[i] = 0;
      continue;
    }
    any_beyond_ = true;
    if (count_[i] < min_duration_) ++count_[i];
    if (count_[i] >= min_duration_ && std::isnan(event_.joint_time[i])) {
      event_.joint_time[i] = t;
      event_.sign[i] = s;
      event_.value[i] = x;
      event_.bound[i] = s > 0 ? upper[i] : lower[i];
      if (!event_.detected) {
        event_.detected = true;
        event_.time = t;
        event_.sample = k;
        event_.first_joint = i;
        event_.channel = 0;
        fired = true;
      }
    }
  }
  if (fired) return DetectionStatus::kDetected;
  if (was_detected) return DetectionStatus::kLatched;
  return any_beyond_ ? DetectionStatus::kPending : DetectionStatus::kClear;
}

}  // namespace detail

StaticThresholdDetector::StaticThresholdDetector(StaticThresholdConfig config)
    : config_((config.validate(), std::move(config))), latch_(config_.nv(), config_.min_duration) {}

DetectionStatus StaticThresholdDetector::step(const ConstVectorRef& tau_d, double t) noexcept {
  status_ = latch_.step(tau_d, config_.lower, config_.upper, t);
  return status_;
}

void StaticThresholdDetector::reset() noexcept {
  latch_.reset();
  status_ = DetectionStatus::kNotStarted;
}

TimeVaryingThresholdDetector::TimeVaryingThresholdDetector(TimeVaryingThresholdConfig config)
    : config_((config.validate(), std::move(config))),
      latch_(config_.nv(), config_.min_duration),
      lower_(config_.lower0),
      upper_(config_.upper0) {}

DetectionStatus TimeVaryingThresholdDetector::step(const ConstVectorRef& tau_d, const ConstVectorRef& qd,
                                                   const ConstVectorRef& qdd, double t) noexcept {
  bool finite = true;
  for (int i = 0; i < nv() && finite; ++i) finite = std::isfinite(qd[i]) && std::isfinite(qdd[i]);
  if (!finite) {
    // counts as a sample (the index advances) but is held (NaN time marks it non-finite)
    status_ = latch_.step(tau_d, lower_, upper_, kNaN);
    return status_;
  }
  config_.bounds(qd, qdd, lower_, upper_);
  status_ = latch_.step(tau_d, lower_, upper_, t);
  return status_;
}

void TimeVaryingThresholdDetector::reset() noexcept {
  latch_.reset();
  lower_ = config_.lower0;
  upper_ = config_.upper0;
  status_ = DetectionStatus::kNotStarted;
}


std::vector<DetectionEvent> run_detector(StaticThresholdDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstVectorRef& t, bool rearm) {
  detail::check_streams(det.nv(), t.size(), {{"tau_d", &tau_d}});
  Vector row(det.nv());
  return detail::run_loop(
      tau_d.rows(),
      [&](Eigen::Index k) {
        row = tau_d.row(k).transpose();
        return det.step(row, t[k]);
      },
      [&] { det.reset(); }, [&] { return det.any_beyond(); }, [&] { return det.event(); }, rearm);
}

std::vector<DetectionEvent> run_detector(TimeVaryingThresholdDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstVectorRef& t, bool rearm) {
  const int n = det.nv();
  detail::check_streams(n, t.size(), {{"tau_d", &tau_d}, {"qd", &qd}, {"qdd", &qdd}});
  Vector row(n), v(n), a(n);
  return detail::run_loop(
      tau_d.rows(),
      [&](Eigen::Index k) {
        row = tau_d.row(k).transpose();
        v = qd.row(k).transpose();
        a = qdd.row(k).transpose();
        return det.step(row, v, a, t[k]);
      },
      [&] { det.reset(); }, [&] { return det.any_beyond(); }, [&] { return det.event(); }, rearm);
}

void evaluate_bounds(const TimeVaryingThresholdConfig& config, const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                     MatrixRef lower, MatrixRef upper) {
  config.validate();
  const int n = config.nv();
  if (qd.cols() != n || qdd.cols() != n || qd.rows() != qdd.rows() || lower.rows() != qd.rows() ||
      upper.rows() != qd.rows() || lower.cols() != n || upper.cols() != n) {
    throw std::invalid_argument("evaluate_bounds: qd, qdd, lower and upper must all be N x " + std::to_string(n));
  }
  Vector v(n), a(n), lo(n), up(n);
  for (Eigen::Index k = 0; k < qd.rows(); ++k) {
    v = qd.row(k).transpose();
    a = qdd.row(k).transpose();
    config.bounds(v, a, lo, up);
    lower.row(k) = lo.transpose();
    upper.row(k) = up.transpose();
  }
}

}  // namespace mbcd
