// Standstill-aware detector (issue 11). See mbcd/detection/standstill.hpp for the rules.
#include "mbcd/detection/standstill.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "run_loop.hpp"

namespace mbcd {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("StandstillConfig: " + what);
}

// An optional per-joint vector: empty, or n entries >= 0 (NaN refused); `unit_note` follows the value.
void require_optional_nonnegative(const Vector& v, int n, const std::string& name, const std::string& unit_note) {
  require(v.size() == 0 || v.size() == n,
          name + " has " + std::to_string(v.size()) + " entries; expected 0 or " + std::to_string(n));
  for (int i = 0; i < v.size(); ++i) {
    require(v[i] >= 0 && !std::isnan(v[i]),
            name + " of joint " + std::to_string(i + 1) + " is " + std::to_string(v[i]) + " " + unit_note);
  }
}
}  // namespace

StandstillConfig StandstillConfig::from_time_varying(const TimeVaryingThresholdConfig& tv) {
  StandstillConfig c;
  c.motion = tv;
  c.rest_bound = Vector::Constant(tv.nv(), std::numeric_limits<double>::infinity());
  c.rest_velocity = -1.0;  // never at rest
  c.min_duration = tv.min_duration;
  return c;
}

void StandstillConfig::validate() const {
  TimeVaryingThresholdConfig m = motion;
  m.min_duration = std::max(1, m.min_duration);
  m.validate();
  const int n = nv();
  require(rest_bound.size() == n, "rest_bound has " + std::to_string(rest_bound.size()) + " entries; expected " +
                                      std::to_string(n) + " (one per joint)");
  require(rest_only.empty() || static_cast<int>(rest_only.size()) == n,
          "rest_only has " + std::to_string(rest_only.size()) + " entries; expected " + std::to_string(n) +
              " (one per joint) or none");
  for (int i = 0; i < n; ++i) {
    require(rest_bound[i] > 0 && !std::isnan(rest_bound[i]),
            "rest_bound of joint " + std::to_string(i + 1) + " is " + std::to_string(rest_bound[i]) +
                " N*m; expected > 0 (+inf: no rest band)");
  }
  require(std::isfinite(rest_velocity), "rest_velocity must be finite (rad/s; < 0: never at rest)");
  require(command_tolerance.size() == 0 || command_tolerance.size() == n,
          "command_tolerance has " + std::to_string(command_tolerance.size()) + " entries; expected 0 or " +
              std::to_string(n));
  for (int i = 0; i < command_tolerance.size(); ++i) {
    require(command_tolerance[i] > 0 && !std::isnan(command_tolerance[i]),
            "command_tolerance of joint " + std::to_string(i + 1) + " must be > 0");
  }
  require_optional_nonnegative(creep_velocity, n, "creep_velocity", "rad/s; expected >= 0 (0 or +inf: off)");
  require(std::isfinite(settle_time) && settle_time >= 0, "settle_time must be a finite number >= 0 s");
  require(std::isfinite(startup_time), "startup_time must be finite (s; < 0: settle_time)");
  require(std::isfinite(baseline_time) && baseline_time > 0, "baseline_time must be a finite number > 0 s");
  require(drift_time > 0 && !std::isnan(drift_time), "drift_time must be > 0 s (+inf: no drift tracking)");
  require(drift_gate >= 0 && drift_gate <= 1, "drift_gate must be within [0, 1]");
  require(settle_gate >= 0 && !std::isnan(settle_gate), "settle_gate must be >= 0 (0 or +inf: off)");
  require_optional_nonnegative(settle_gate_floor, n, "settle_gate_floor",
                               "N*m; expected >= 0 (+inf: gate off for that joint)");
  require(min_duration >= 1, "min_duration must be >= 1 sample");
}

bool StandstillConfig::uses_creep() const noexcept {
  for (int i = 0; i < creep_velocity.size(); ++i)
    if (creep_velocity[i] > 0 && std::isfinite(creep_velocity[i])) return true;
  return false;
}

bool StandstillConfig::uses_settle_gate() const noexcept { return settle_gate > 0 && std::isfinite(settle_gate); }

double StandstillConfig::settle_gate_threshold(int i) const noexcept {
  if (!uses_settle_gate()) return std::numeric_limits<double>::infinity();
  const double g = settle_gate * rest_bound[i];  // inf for rest_bound inf: off
  return settle_gate_floor.size() ? std::max(g, settle_gate_floor[i]) : g;
}

StandstillDetector::StandstillDetector(StandstillConfig config)
    : config_((config.validate(), std::move(config))),
      latch_(config_.nv(), config_.min_duration),
      lower_(config_.motion.lower0),
      upper_(config_.motion.upper0),
      baseline_(Vector::Constant(config_.nv(), kNaN)),
      command_ref_(Vector::Zero(config_.command_tolerance.size())) {}

void StandstillDetector::reset() noexcept {
  latch_.reset();
  lower_ = config_.motion.lower0;
  upper_ = config_.motion.upper0;
  baseline_.setConstant(kNaN);
  command_ref_.setZero();
  mode_ = StandstillMode::kSettling;
  started_ = false;
  rest_start_ = t_prev_ = 0.0;
  status_ = DetectionStatus::kNotStarted;
}

DetectionStatus StandstillDetector::step(const ConstVectorRef& tau_d, const ConstVectorRef& qd,
                                         const ConstVectorRef& qdd, const ConstVectorRef& command,
                                         double t) noexcept {
  const bool use = config_.uses_command() && command.size() == nv();
  return step_impl(tau_d, qd, qdd, use ? command.data() : nullptr, 1, t);
}

DetectionStatus StandstillDetector::step(const ConstVectorRef& tau_d, const ConstVectorRef& qd,
                                         const ConstVectorRef& qdd, double t) noexcept {
  return step_impl(tau_d, qd, qdd, nullptr, 1, t);
}

DetectionStatus StandstillDetector::step_impl(const ConstVectorRef& tau_d, const ConstVectorRef& qd,
                                              const ConstVectorRef& qdd, const double* command,
                                              Eigen::Index stride, double t) noexcept {
  const int n = nv();
  bool finite = std::isfinite(t);
  for (int i = 0; i < n && finite; ++i) {
    finite = std::isfinite(tau_d[i]) && std::isfinite(qd[i]) && std::isfinite(qdd[i]) &&
             (command == nullptr || std::isfinite(command[i * stride]));
  }
  if (!finite) {
    status_ = latch_.step(tau_d, lower_, upper_, kNaN);  // held: the index advances, nothing else
    return status_;
  }
  const double dt = started_ ? std::max(0.0, t - t_prev_) : 0.0;
  t_prev_ = t;

  // 1. at rest?  Every joint slow, and the command where it was when the rest began.
  bool still = config_.rest_velocity >= 0;
  for (int i = 0; i < n && still; ++i) still = std::abs(qd[i]) <= config_.rest_velocity;
  const bool was_moving = !started_ || mode_ == StandstillMode::kMoving;
  if (still && command != nullptr && !was_moving) {
    for (int i = 0; i < n && still; ++i)
      still = std::abs(command[i * stride] - command_ref_[i]) <= config_.command_tolerance[i];
  }

  // 2. phase transitions
  if (!still) {
    mode_ = StandstillMode::kMoving;
    baseline_.setConstant(kNaN);
  } else if (was_moving) {
    // a new rest begins (also the first sample after reset: the observer's start-up is settling)
    settle_ = (!started_ && config_.startup_time >= 0) ? config_.startup_time : config_.settle_time;
    mode_ = StandstillMode::kSettling;
    rest_start_ = t;
    baseline_ = tau_d;
    if (command != nullptr)
      for (int i = 0; i < n; ++i) command_ref_[i] = command[i * stride];
  } else if (mode_ == StandstillMode::kSettling) {
    const double a = std::min(1.0, dt / config_.baseline_time);
    baseline_ += a * (tau_d - baseline_);
    // still creeping (slower than rest_velocity, faster than a settled arm's noise): the
    // estimate still relaxes with it, so the settle period starts over
    for (int i = 0; i < config_.creep_velocity.size(); ++i) {
      const double vc = config_.creep_velocity[i];
      if (vc > 0 && std::isfinite(vc) && std::abs(qd[i]) > vc) {
        rest_start_ = t;
        break;
      }
    }
    // the estimate still moves away from its low-passed baseline (e.g. the holding current
    // relaxing with qd = 0): not settled yet either. The floor keeps the sensor noise alone
    // from gating where the rest band is a few sigma of that noise.
    if (config_.uses_settle_gate()) {
      for (int i = 0; i < n; ++i) {
        if (std::abs(tau_d[i] - baseline_[i]) > config_.settle_gate_threshold(i)) {
          rest_start_ = t;
          break;
        }
      }
    }
    if (t - rest_start_ >= settle_) mode_ = StandstillMode::kRest;
  } else {  // at rest: follow a slow drift while tau_d stays near the baseline
    if (std::isfinite(config_.drift_time)) {
      const double a = std::min(1.0, dt / config_.drift_time);
      for (int i = 0; i < n; ++i) {
        const double d = tau_d[i] - baseline_[i];
        if (std::abs(d) < config_.drift_gate * config_.rest_bound[i]) baseline_[i] += a * d;
      }
    }
  }
  started_ = true;

  // 3. bounds: the motion bounds, narrowed at rest to the band around the baseline (a
  //    rest-only channel: nothing but that band)
  constexpr double kInf = std::numeric_limits<double>::infinity();
  config_.motion.bounds(qd, qdd, lower_, upper_);
  for (int i = 0; i < n; ++i) {
    if (!config_.is_rest_only(i)) continue;
    lower_[i] = -kInf;
    upper_[i] = kInf;
  }
  if (mode_ == StandstillMode::kRest) {
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(config_.rest_bound[i])) continue;
      lower_[i] = std::max(lower_[i], baseline_[i] - config_.rest_bound[i]);
      upper_[i] = std::min(upper_[i], baseline_[i] + config_.rest_bound[i]);
    }
  }
  status_ = latch_.step(tau_d, lower_, upper_, t);
  return status_;
}

std::vector<DetectionEvent> run_detector(StandstillDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstMatrixRef& command, const ConstVectorRef& t, bool rearm) {
  const int n = det.nv();
  detail::check_streams(n, t.size(), {{"tau_d", &tau_d}, {"qd", &qd}, {"qdd", &qdd}}, &command,
                        det.config().uses_command());
  Vector row(n), v(n), a(n), c(command.size() ? n : 0);
  return detail::run_loop(
      tau_d.rows(),
      [&](Eigen::Index k) {
        row = tau_d.row(k).transpose();
        v = qd.row(k).transpose();
        a = qdd.row(k).transpose();
        if (c.size()) c = command.row(k).transpose();
        return det.step(row, v, a, c, t[k]);
      },
      [&] { det.reset(); }, [&] { return det.any_beyond(); }, [&] { return det.event(); }, rearm);
}

void trace_standstill(StandstillDetector& det, const ConstMatrixRef& tau_d, const ConstMatrixRef& qd,
                      const ConstMatrixRef& qdd, const ConstMatrixRef& command, const ConstVectorRef& t,
                      MatrixRef lower, MatrixRef upper, MatrixRef baseline, Eigen::Ref<Eigen::VectorXi> mode) {
  const int n = det.nv();
  detail::check_streams(n, t.size(), {{"tau_d", &tau_d}, {"qd", &qd}, {"qdd", &qdd}}, &command,
                        det.config().uses_command());
  if (lower.rows() != t.size() || upper.rows() != t.size() || baseline.rows() != t.size() || lower.cols() != n ||
      upper.cols() != n || baseline.cols() != n || mode.size() != t.size()) {
    throw std::invalid_argument("trace_standstill: lower, upper, baseline must be N x n and mode N");
  }
  Vector row(n), v(n), a(n), c(command.size() ? n : 0);
  det.reset();
  for (Eigen::Index k = 0; k < t.size(); ++k) {
    row = tau_d.row(k).transpose();
    v = qd.row(k).transpose();
    a = qdd.row(k).transpose();
    if (c.size()) c = command.row(k).transpose();
    det.step(row, v, a, c, t[k]);
    lower.row(k) = det.lower().transpose();
    upper.row(k) = det.upper().transpose();
    baseline.row(k) = det.baseline().transpose();
    mode[k] = static_cast<int>(det.mode());
  }
}

}  // namespace mbcd
