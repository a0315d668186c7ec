// Several detection channels fused by OR (paper section 3.4's conclusion: a slow and a
// fast observer, e.g. NDOB beta = 5 and beta = 30, each with its own thresholds; Haddadin
// et al. 2008: a low-pass channel for slow contacts and a band-pass channel for fast ones).
//
// Each channel is a TimeVaryingThresholdDetector (a static channel is one with zero
// coefficients, TimeVaryingThresholdConfig::from_static). step() takes one tau_d row per
// channel (K x n, N*m) plus qd (rad/s) and qdd (rad/s^2). The fused event fires at the
// first sample where any channel fires; its `channel` is that channel (lowest index on a
// tie), its per-joint fields are that channel's. channel_time(k) records, for every
// channel, when it fired (NaN: not yet). Latches until reset(); step() is noexcept and
// allocation-free.
#pragma once

#include <vector>

#include "mbcd/detection/threshold.hpp"

namespace mbcd {

class MultiDetector {
 public:
  explicit MultiDetector(const std::vector<TimeVaryingThresholdConfig>& channels);

  /// tau_d: K x n (row k = channel k's estimate), N*m; qd, qdd: n; t: s.
  DetectionStatus step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                       double t) noexcept;
  void reset() noexcept;

  const DetectionEvent& event() const noexcept { return event_; }
  DetectionStatus status() const noexcept { return status_; }
  int channels() const noexcept { return static_cast<int>(detectors_.size()); }
  int nv() const noexcept { return n_; }
  const TimeVaryingThresholdDetector& channel(int k) const { return detectors_.at(static_cast<std::size_t>(k)); }
  /// s, time channel k fired (NaN if it has not).
  double channel_time(int k) const noexcept { return channel_time_[k]; }

 private:
  int n_ = 0;
  std::vector<TimeVaryingThresholdDetector> detectors_;
  Vector channel_time_;
  Vector row_;
  DetectionEvent event_;
  DetectionStatus status_ = DetectionStatus::kNotStarted;
};

/// Batch run: tau_d is a list of K matrices N x n (one per channel, N*m), qd/qdd N x n,
/// t N. rearm as in run_detector (threshold.hpp).
std::vector<DetectionEvent> run_detector(MultiDetector& det, const std::vector<Matrix>& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstVectorRef& t, bool rearm);

}  // namespace mbcd
