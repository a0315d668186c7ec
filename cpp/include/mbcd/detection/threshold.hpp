// Threshold collision detectors (paper sections 2.3 and 3.4).
//
// A disturbance observer estimates tau_d (N*m, eq. 13). Without a collision tau_d
// stays inside per-joint bounds [lower_i, upper_i] fitted on collision-free runs
// (section 3.4: max/min of tau_d widened by 5-10 %). A collision is declared when
// some joint stays outside its bounds for `min_duration` consecutive samples.
//
//  * StaticThresholdDetector: constant bounds (section 3.4, Figures 7 and 8).
//  * TimeVaryingThresholdDetector: bounds that grow with the motion, in the spirit
//    of Sotoudehnejad et al. (2012), section 2.3:
//        upper_i(t) = upper0_i + a_i |qd_i| + c_i |qdd_i| + d_i exp(-|qd_i| / v0)
//        lower_i(t) = lower0_i - (a'_i |qd_i| + c'_i |qdd_i| + d'_i exp(-|qd_i| / v0))
//    (qd rad/s, qdd rad/s^2, a N*m*s/rad, c N*m*s^2/rad, d N*m, v0 rad/s). The last
//    term widens the band near a velocity reversal, where friction jumps.
//
// Policies:
//  * Configuration (bounds, min_duration) is separate from state; reset() clears the state.
//  * step() is noexcept and allocation-free (all vectors sized at construction).
//  * A crossing is strict: tau_d_i > upper_i or tau_d_i < lower_i.
//  * The event fires at the sample where the first joint completes min_duration
//    consecutive samples beyond a bound; `time` is the t of that sample. The event
//    latches until reset(): later samples still record, per joint, the first time it
//    completed a crossing (joint_time), but never change the event's time.
//  * A sample with a non-finite tau_d (or qd/qdd, or t) is held: it neither counts
//    nor resets the consecutive counters, and status() is kHeldNonFinite.
//
// No Pinocchio include here.
#pragma once

#include <limits>
#include <vector>

#include "mbcd/types.hpp"

namespace mbcd {

/// Outcome of the last detector step().
enum class DetectionStatus : int {
  kClear = 0,          ///< no joint beyond its bounds, no event yet
  kPending = 1,        ///< some joint beyond its bounds for fewer than min_duration samples
  kDetected = 2,       ///< the event fired at this sample
  kLatched = 3,        ///< an event fired earlier (latched until reset())
  kHeldNonFinite = 4,  ///< non-finite input: sample ignored, state held
  kNotStarted = 5,     ///< no step() since construction/reset()
};

/// A detected collision. Per-joint vectors have n entries; NaN / 0 for joints that
/// have not (yet) completed a crossing.
struct DetectionEvent {
  bool detected = false;
  double time = std::numeric_limits<double>::quiet_NaN();   ///< s, sample at which the event fired
  long sample = -1;            ///< index of that sample since reset() (0-based count of step() calls)
  int first_joint = -1;        ///< 0-based joint that fired first (lowest index on a tie)
  int channel = -1;            ///< channel that fired first (MultiDetector; 0 for a single detector)
  Vector joint_time;           ///< s, first time each joint completed a crossing (NaN: never)
  Eigen::VectorXi sign;        ///< +1 above the upper bound, -1 below the lower bound, 0 none
  Vector value;                ///< N*m, tau_d_i at the joint's crossing
  Vector bound;                ///< N*m, the bound it crossed (upper or lower, at that sample)

  void resize(int n);
  void clear() noexcept;
  /// Joints that crossed at the event's sample (joint_time == time), as a 0/1 mask.
  bool joint_crossed_at_event(int i) const noexcept { return detected && joint_time[i] == time; }
};

/// Constant per-joint bounds (section 3.4).
struct StaticThresholdConfig {
  Vector lower;          ///< N*m, n entries
  Vector upper;          ///< N*m, n entries, upper > lower
  int min_duration = 1;  ///< consecutive samples beyond a bound before an event (>= 1)

  /// Throws std::invalid_argument naming the first problem (sizes, ordering, non-finite, min_duration).
  void validate() const;
  int nv() const noexcept { return static_cast<int>(upper.size()); }
};

/// Motion-dependent bounds (Sotoudehnejad et al. 2012, see the header comment).
/// Coefficient vectors may be empty (= all zero) or have n non-negative entries.
struct TimeVaryingThresholdConfig {
  Vector lower0, upper0;             ///< N*m, the bounds at rest far from a reversal
  Vector upper_qd, upper_qdd, upper_reversal;  ///< a (N*m*s/rad), c (N*m*s^2/rad), d (N*m)
  Vector lower_qd, lower_qdd, lower_reversal;  ///< the same for the lower bound (widen downwards)
  double reversal_velocity = 0.05;   ///< v0, rad/s (> 0)
  int min_duration = 1;
  /// rad/s per joint, or empty: off. The largest |qd_i| of the fit data: beyond it the bounds
  /// are extrapolated, so the band (its half-width about its centre) grows by |qd_i| /
  /// fitted_speed_i (the model's error in motion grows with speed: viscous friction, Coriolis
  /// terms). 0: off for joint i.
  Vector fitted_speed;

  static TimeVaryingThresholdConfig from_static(const StaticThresholdConfig& s);
  void validate() const;
  int nv() const noexcept { return static_cast<int>(upper0.size()); }
  /// Bounds at one sample (no allocation). qd rad/s, qdd rad/s^2, lower/upper N*m.
  void bounds(const ConstVectorRef& qd, const ConstVectorRef& qdd, VectorRef lower, VectorRef upper) const noexcept;
};

namespace detail {
/// Consecutive-crossing counters and the latched event, shared by the detectors.
class CrossingLatch {
 public:
  explicit CrossingLatch(int n, int min_duration);
  void reset() noexcept;
  DetectionStatus step(const ConstVectorRef& tau_d, const ConstVectorRef& lower, const ConstVectorRef& upper,
                       double t) noexcept;
  const DetectionEvent& event() const noexcept { return event_; }
  DetectionEvent& event() noexcept { return event_; }
  bool any_beyond() const noexcept { return any_beyond_; }
  long samples() const noexcept { return samples_; }

 private:
  int n_;
  int min_duration_;
  Eigen::VectorXi count_;
  DetectionEvent event_;
  bool any_beyond_ = false;
  long samples_ = 0;
};
}  // namespace detail

/// Static-threshold detector (section 3.4).
class StaticThresholdDetector {
 public:
  explicit StaticThresholdDetector(StaticThresholdConfig config);
  /// One sample: tau_d N*m (n), t s. Never allocates, never throws.
  DetectionStatus step(const ConstVectorRef& tau_d, double t) noexcept;
  void reset() noexcept;
  const DetectionEvent& event() const noexcept { return latch_.event(); }
  DetectionStatus status() const noexcept { return status_; }
  const StaticThresholdConfig& config() const noexcept { return config_; }
  int nv() const noexcept { return config_.nv(); }
  /// True if the last valid sample had some joint beyond its bounds.
  bool any_beyond() const noexcept { return latch_.any_beyond(); }

 private:
  StaticThresholdConfig config_;
  detail::CrossingLatch latch_;
  DetectionStatus status_ = DetectionStatus::kNotStarted;
};

/// Time-varying-threshold detector (Sotoudehnejad et al. 2012).
class TimeVaryingThresholdDetector {
 public:
  explicit TimeVaryingThresholdDetector(TimeVaryingThresholdConfig config);
  /// One sample: tau_d N*m, qd rad/s, qdd rad/s^2 (n each), t s. Never allocates, never throws.
  DetectionStatus step(const ConstVectorRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       double t) noexcept;
  void reset() noexcept;
  const DetectionEvent& event() const noexcept { return latch_.event(); }
  DetectionStatus status() const noexcept { return status_; }
  const TimeVaryingThresholdConfig& config() const noexcept { return config_; }
  int nv() const noexcept { return config_.nv(); }
  bool any_beyond() const noexcept { return latch_.any_beyond(); }
  /// Bounds used at the last valid sample, N*m.
  const Vector& lower() const noexcept { return lower_; }
  const Vector& upper() const noexcept { return upper_; }

 private:
  TimeVaryingThresholdConfig config_;
  detail::CrossingLatch latch_;
  Vector lower_, upper_;
  DetectionStatus status_ = DetectionStatus::kNotStarted;
};

/// Batch runs over (N, n) row-major streams (row k = sample k). With rearm = false
/// at most one event is returned (latching). With rearm = true, after an event the
/// detector is reset at the first later sample where no joint is beyond its bounds,
/// so every separate excursion gives its own event (false-alarm counting). The
/// detector is reset before the run. qd/qdd may be empty for the static detector.
std::vector<DetectionEvent> run_detector(StaticThresholdDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstVectorRef& t, bool rearm);

/// Same as above for time-varying bounds (tau_d, qd, qdd all N x n).
std::vector<DetectionEvent> run_detector(TimeVaryingThresholdDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstVectorRef& t, bool rearm);

/// Bounds of a time-varying config over a run (N x n each): lower, upper N*m.
void evaluate_bounds(const TimeVaryingThresholdConfig& config, const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                     MatrixRef lower, MatrixRef upper);

}  // namespace mbcd
