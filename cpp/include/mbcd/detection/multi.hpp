// Several detection channels fused by OR (paper section 3.4's conclusion: a slow and a
// fast observer, e.g. NDOB beta = 5 and beta = 30, each with its own thresholds; Haddadin
// et al. 2008: a low-pass channel for slow contacts and a band-pass channel for fast ones).
//
// Each channel is a StandstillDetector (standstill.hpp). A static or time-varying channel is
// one that is never at rest, StandstillConfig::from_time_varying(tv) (with
// TimeVaryingThresholdConfig::from_static for static bounds): it decides exactly as the bare
// TimeVaryingThresholdDetector. So any mix of static, time-varying and standstill-aware
// channels runs in one fused detector.
//
// step() takes one tau_d row per channel (K x n, N*m), qd (rad/s), qdd (rad/s^2), the
// command (n, the standstill channels' command signal, e.g. K * i_target in N*m; one signal
// of the robot, shared by every channel; channels that use none ignore it) or none, and t (s).
// The fused event fires at the first sample where any channel fires; its `channel` is that
// channel (lowest index on a tie), its per-joint fields are that channel's (kept up to date
// while latched). channel_time(k) records, for every channel, when it fired (NaN: not yet).
// The status of a step: kDetected at the fused event; else kHeldNonFinite when every channel
// held its sample (non-finite input); else kLatched after the event; else kPending when some
// channel has a joint beyond its bounds; else kClear. With one channel this is exactly the
// bare StandstillDetector's status and event. Latches until reset(); step() is noexcept and
// allocation-free after construction.
#pragma once

#include <vector>

#include "mbcd/detection/standstill.hpp"

namespace mbcd {

class MultiDetector {
 public:
  /// Throws std::invalid_argument naming the channel when one is invalid or the joint counts differ.
  explicit MultiDetector(const std::vector<StandstillConfig>& channels);

  /// tau_d: K x n (row k = channel k's estimate), N*m; qd, qdd: n; command: n (its own unit)
  /// or size 0; t: s.
  DetectionStatus step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       const ConstVectorRef& command, double t) noexcept;
  /// The same without a command signal (every channel decides rest from qd alone).
  DetectionStatus step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       double t) noexcept;
  void reset() noexcept;

  const DetectionEvent& event() const noexcept { return event_; }
  DetectionStatus status() const noexcept { return status_; }
  int channels() const noexcept { return static_cast<int>(detectors_.size()); }
  int nv() const noexcept { return n_; }
  /// True if some channel uses a command signal (then the batch run needs one).
  bool uses_command() const noexcept { return uses_command_; }
  /// True if some channel had a joint beyond its bounds at its last valid sample (re-arming).
  bool any_beyond() const noexcept;
  const StandstillDetector& channel(int k) const { return detectors_.at(static_cast<std::size_t>(k)); }
  /// s, time channel k fired (NaN if it has not).
  double channel_time(int k) const noexcept { return channel_time_[k]; }

 private:
  DetectionStatus step_impl(const ConstMatrixRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                            const ConstVectorRef* command, double t) noexcept;

  int n_ = 0;
  bool uses_command_ = false;
  std::vector<StandstillDetector> detectors_;
  Vector channel_time_;
  Vector row_;
  DetectionEvent event_;
  DetectionStatus status_ = DetectionStatus::kNotStarted;
};

/// Batch run: tau_d is a list of K matrices N x n (one per channel, N*m), qd/qdd N x n,
/// command N x n or 0 x 0 (none), t N. rearm as in run_detector (threshold.hpp): after a
/// fused event the detector re-arms at the first valid sample where no channel has a joint
/// beyond its bounds, so one excursion seen by several channels is one event.
std::vector<DetectionEvent> run_detector(MultiDetector& det, const std::vector<Matrix>& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstMatrixRef& command, const ConstVectorRef& t, bool rearm);

}  // namespace mbcd
