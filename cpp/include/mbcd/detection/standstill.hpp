// Standstill-aware collision detector (issue 11; paper sections 2.3 and 3.4).
//
// Why: a joint at rest holds any friction torque within about +-f_s (stiction). No model of
// q, qd and i can know that value, so a bound on tau_d itself must be as wide as the
// friction band (the friction-aware bounds), and a push on a still arm is found late. But
// while the arm stays at rest and its command does not change, the held value stays put:
// a push changes tau_d relative to its value after the arm settled. So:
//
//  * moving  (some |qd_i| > rest_velocity, or the command left its value at rest entry by
//    more than command_tolerance_i): the motion bounds (a TimeVaryingThresholdConfig, e.g.
//    the friction-aware band) apply.
//  * settling (the first settle_time s at rest after a stop: the controller and the estimate
//    relax; or startup_time s after construction/reset(): the observer's start-up): the
//    motion bounds apply, and the baseline b_i follows tau_d_i through a first-order
//    low-pass of time constant baseline_time (s). Settled means the arm has stopped creeping:
//    while settling, any |qd_i| > creep_velocity_i (rad/s, set above the velocity noise of a
//    settled arm, below rest_velocity) restarts the settle timer, so a baseline is never
//    captured while the arm still relaxes (after a stop, or at a log start when the arm was
//    stopped just before). The wait has no time limit and needs none: while settling the
//    motion bounds apply, so an arm that creeps forever is watched exactly as by the
//    time-varying (e.g. friction-aware) detector. Once at rest the creep velocity plays no
//    part (a push deflects the arm slightly; only rest_velocity or the command end the rest).
//    Settled also means the estimate has stopped changing (settle gate, off by default):
//    while settling, any |tau_d_i - b_i| > settle_gate * rest_bound_i restarts the settle
//    timer too (b follows tau_d with baseline_time, so this fires while tau_d moves faster
//    than about settle_gate * rest_bound_i / baseline_time, e.g. the holding current still
//    relaxing at a log start with qd = 0, which the creep rule cannot see). Only while settling.
//    The gate's threshold per joint is max(settle_gate * rest_bound_i, settle_gate_floor_i):
//    the floor (N*m, e.g. k times the at-rest noise sigma of tau_d_i) keeps white sensor noise
//    from restarting the timer where the rest band itself is set by that noise (half such a
//    band is only ~3 sigma), while a relaxing estimate (a drift much larger than its noise)
//    still gates at half the band.
//  * at rest (settled): the band is the intersection of the motion bounds and
//    [b_i - rest_bound_i, b_i + rest_bound_i]. The baseline tracks a slow drift
//    (temperature, the holding controller) with time constant drift_time (s), but only
//    while |tau_d_i - b_i| < drift_gate * rest_bound_i, so a push, however slow, is never
//    absorbed once it is half-way to the bound.
//  * rest_only (per joint, off by default): joint i fires through its rest band alone. While
//    moving or settling its bounds are -inf..+inf, and at rest the band around the baseline (a
//    joint with rest_bound inf: none); the other joints keep their motion bounds. For the
//    standstill scheme's low-pass channel on the joints where filtering does not narrow the
//    motion band: there the raw channel, fused by OR, already watches the motion.
//  Every stop starts a new settling period and so a new baseline; a command change while at
//  rest (e.g. the program starts a motion: the target current changes before the joint
//  moves) ends the rest at once, before breakaway friction moves tau_d.
//
// The command is optional (pass an empty vector or use the overload without it): a signal
// that is constant while the robot is commanded to hold, e.g. the target joint velocity
// (rad/s), or the controller's target current times the drive gain (N*m, UR's i_target,
// which does not react to a push). Without it, rest is decided from qd alone.
//
// Several channels (observers), any mix of standstill, static and time-varying bounds: the
// MultiDetector of multi.hpp fuses StandstillDetectors by OR (a static / time-varying channel
// is StandstillConfig::from_time_varying, which decides exactly as the time-varying detector).
//
// Units: tau_d N*m, qd rad/s, qdd rad/s^2, t s. step() is noexcept and allocation-free;
// a non-finite sample is held (neither counts nor changes the state). Event rules are those
// of threshold.hpp (strict crossing, min_duration consecutive samples, latch until reset()).
#pragma once

#include <vector>

#include "mbcd/detection/threshold.hpp"

namespace mbcd {

/// Phase of the standstill logic at the last valid sample.
enum class StandstillMode : int { kMoving = 0, kSettling = 1, kRest = 2 };

struct StandstillConfig {
  TimeVaryingThresholdConfig motion;  ///< bounds while moving or settling (min_duration is ignored: see below)
  Vector rest_bound;                  ///< N*m, n entries > 0 (may be +inf: that joint has no rest band)
  double rest_velocity = 0.01;        ///< rad/s: the arm is at rest while every |qd_i| <= this (< 0: never)
  Vector command_tolerance;           ///< command units, n entries > 0, or empty: command not used
  Vector creep_velocity;              ///< rad/s, n entries >= 0, or empty: while settling, any |qd_i| >
                                      ///< creep_velocity_i restarts the settle timer (0 or +inf: off for joint i)
  double settle_time = 1.0;           ///< s at rest after a stop before the baseline is captured (>= 0)
  double startup_time = -1.0;         ///< s, the same for the rest that begins at reset() (the observer's
                                      ///< start-up; the arm may have rested long before); < 0: settle_time
  double baseline_time = 0.05;        ///< s, low-pass time constant of the baseline while settling (> 0)
  double drift_time = 1.0;            ///< s, baseline tracking at rest (+inf: no tracking; > 0)
  double drift_gate = 0.8;            ///< tracking only while |tau_d - b| < drift_gate * rest_bound (0..1)
  double settle_gate = 0.0;           ///< while settling, |tau_d_i - b_i| > max(settle_gate * rest_bound_i,
                                      ///< settle_gate_floor_i) restarts the settle timer (>= 0; 0 or +inf: off;
                                      ///< joints with rest_bound inf: off)
  Vector settle_gate_floor;           ///< N*m, n entries >= 0 (+inf: gate off for joint i), or empty: no floor.
                                      ///< The least gate threshold per joint (only with the gate on)
  int min_duration = 1;               ///< consecutive samples beyond a bound before an event (>= 1)
  std::vector<bool> rest_only;        ///< per joint (n entries, or empty: none): joint i fires through its
                                      ///< rest band alone (+-inf while moving or settling)

  /// A standstill config that is never at rest: the time-varying detector itself.
  static StandstillConfig from_time_varying(const TimeVaryingThresholdConfig& tv);
  void validate() const;  ///< throws std::invalid_argument naming the first problem
  int nv() const noexcept { return motion.nv(); }
  bool uses_command() const noexcept { return command_tolerance.size() > 0; }
  /// True when some joint has a creep velocity (finite and > 0).
  bool uses_creep() const noexcept;
  /// True when the settle gate is on (settle_gate finite and > 0).
  bool uses_settle_gate() const noexcept;
  /// True when joint i fires through its rest band alone (rest_only).
  bool is_rest_only(int i) const noexcept { return !rest_only.empty() && rest_only[static_cast<std::size_t>(i)]; }
  /// N*m, the settle gate's threshold of joint i: max(settle_gate * rest_bound_i, settle_gate_floor_i)
  /// (+inf when the gate is off).
  double settle_gate_threshold(int i) const noexcept;
};

class StandstillDetector {
 public:
  explicit StandstillDetector(StandstillConfig config);

  /// One sample. tau_d N*m, qd rad/s, qdd rad/s^2 (n each); command (n, or size 0 when the
  /// config uses none); t s. Never allocates, never throws.
  DetectionStatus step(const ConstVectorRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       const ConstVectorRef& command, double t) noexcept;
  /// The same without a command signal (rest decided from qd alone).
  DetectionStatus step(const ConstVectorRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       double t) noexcept;
  void reset() noexcept;

  const DetectionEvent& event() const noexcept { return latch_.event(); }
  DetectionStatus status() const noexcept { return status_; }
  const StandstillConfig& config() const noexcept { return config_; }
  int nv() const noexcept { return config_.nv(); }
  bool any_beyond() const noexcept { return latch_.any_beyond(); }
  StandstillMode mode() const noexcept { return mode_; }
  /// s, when the current settle period (re)started: the rest entry or the last creeping sample.
  double settle_start() const noexcept { return rest_start_; }
  /// N*m, the baseline (valid while settling or at rest).
  const Vector& baseline() const noexcept { return baseline_; }
  /// Bounds used at the last valid sample, N*m.
  const Vector& lower() const noexcept { return lower_; }
  const Vector& upper() const noexcept { return upper_; }

 private:
  DetectionStatus step_impl(const ConstVectorRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                            const double* command, Eigen::Index command_stride, double t) noexcept;

  StandstillConfig config_;
  detail::CrossingLatch latch_;
  Vector lower_, upper_, baseline_, command_ref_;
  StandstillMode mode_ = StandstillMode::kSettling;
  double rest_start_ = 0.0, t_prev_ = 0.0, settle_ = 0.0;
  bool started_ = false;
  DetectionStatus status_ = DetectionStatus::kNotStarted;
};

/// Batch run (see run_detector in threshold.hpp): tau_d, qd, qdd N x n; command N x n or
/// 0 x 0 (none); t N.
std::vector<DetectionEvent> run_detector(StandstillDetector& det, const ConstMatrixRef& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstMatrixRef& command, const ConstVectorRef& t, bool rearm);

/// The detector's view of a run from a reset state, without latching an event: per sample
/// the bounds (lower, upper N x n, N*m), the baseline (N x n, N*m; NaN while moving) and the
/// mode (N). Used to fit the rest band on collision-free runs and to plot.
void trace_standstill(StandstillDetector& det, const ConstMatrixRef& tau_d, const ConstMatrixRef& qd,
                      const ConstMatrixRef& qdd, const ConstMatrixRef& command, const ConstVectorRef& t,
                      MatrixRef lower, MatrixRef upper, MatrixRef baseline, Eigen::Ref<Eigen::VectorXi> mode);

}  // namespace mbcd
