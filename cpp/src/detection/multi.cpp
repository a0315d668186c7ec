// OR-fusion of several detection channels (paper section 3.4). See mbcd/detection/multi.hpp.
#include "mbcd/detection/multi.hpp"

#include <limits>
#include <stdexcept>
#include <string>

namespace mbcd {

MultiDetector::MultiDetector(const std::vector<TimeVaryingThresholdConfig>& channels) {
  if (channels.empty()) throw std::invalid_argument("MultiDetector needs at least one channel");
  n_ = channels.front().nv();
  detectors_.reserve(channels.size());
  for (std::size_t k = 0; k < channels.size(); ++k) {
    if (channels[k].nv() != n_) {
      throw std::invalid_argument("channel " + std::to_string(k) + " has " + std::to_string(channels[k].nv()) +
                                  " joints; channel 0 has " + std::to_string(n_));
    }
    try {
      detectors_.emplace_back(channels[k]);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("channel " + std::to_string(k) + ": " + e.what());
    }
  }
  channel_time_.resize(static_cast<Eigen::Index>(channels.size()));
  row_.resize(n_);
  event_.resize(n_);
  reset();
}

void MultiDetector::reset() noexcept {
  for (auto& d : detectors_) d.reset();
  channel_time_.setConstant(std::numeric_limits<double>::quiet_NaN());
  event_.clear();
  status_ = DetectionStatus::kNotStarted;
}

DetectionStatus MultiDetector::step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd, const ConstVectorRef& qdd,
                                    double t) noexcept {
  const bool was_detected = event_.detected;
  bool all_held = true, any_beyond = false;
  int fired = -1;
  for (int k = 0; k < channels(); ++k) {
    row_ = tau_d.row(k).transpose();
    auto& d = detectors_[static_cast<std::size_t>(k)];
    const DetectionStatus s = d.step(row_, qd, qdd, t);
    if (s != DetectionStatus::kHeldNonFinite) all_held = false;
    any_beyond = any_beyond || d.any_beyond();
    if (s == DetectionStatus::kDetected) {
      channel_time_[k] = t;
      if (!event_.detected && fired < 0) fired = k;
    }
  }
  if (fired >= 0) {
    event_ = detectors_[static_cast<std::size_t>(fired)].event();  // same sizes: no allocation
    event_.channel = fired;
    status_ = DetectionStatus::kDetected;
  } else if (was_detected) {
    // keep the fired channel's per-joint record up to date
    const int c = event_.channel;
    const double time = event_.time;
    const long sample = event_.sample;
    event_ = detectors_[static_cast<std::size_t>(c)].event();
    event_.channel = c;
    event_.time = time;
    event_.sample = sample;
    status_ = DetectionStatus::kLatched;
  } else if (all_held) {
    status_ = DetectionStatus::kHeldNonFinite;
  } else {
    status_ = any_beyond ? DetectionStatus::kPending : DetectionStatus::kClear;
  }
  return status_;
}

std::vector<DetectionEvent> run_detector(MultiDetector& det, const std::vector<Matrix>& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstVectorRef& t, bool rearm) {
  const int K = det.channels(), n = det.nv();
  if (static_cast<int>(tau_d.size()) != K) {
    throw std::invalid_argument("got " + std::to_string(tau_d.size()) + " tau_d streams; the detector has " +
                                std::to_string(K) + " channels");
  }
  const Eigen::Index N = t.size();
  for (int k = 0; k < K; ++k) {
    if (tau_d[static_cast<std::size_t>(k)].rows() != N || tau_d[static_cast<std::size_t>(k)].cols() != n) {
      throw std::invalid_argument("tau_d of channel " + std::to_string(k) + " is " +
                                  std::to_string(tau_d[static_cast<std::size_t>(k)].rows()) + " x " +
                                  std::to_string(tau_d[static_cast<std::size_t>(k)].cols()) + "; expected " +
                                  std::to_string(N) + " x " + std::to_string(n));
    }
  }
  if (qd.rows() != N || qd.cols() != n || qdd.rows() != N || qdd.cols() != n) {
    throw std::invalid_argument("qd and qdd must be " + std::to_string(N) + " x " + std::to_string(n));
  }
  Matrix rows(K, n);
  Vector v(n), a(n);
  std::vector<DetectionEvent> events;
  det.reset();
  long offset = 0;
  bool waiting = false;
  auto any_beyond = [&] {
    for (int k = 0; k < K; ++k)
      if (det.channel(k).any_beyond()) return true;
    return false;
  };
  for (Eigen::Index i = 0; i < N; ++i) {
    for (int k = 0; k < K; ++k) rows.row(k) = tau_d[static_cast<std::size_t>(k)].row(i);
    v = qd.row(i).transpose();
    a = qdd.row(i).transpose();
    const DetectionStatus s = det.step(rows, v, a, t[i]);
    if (waiting) {
      events.back() = det.event();
      events.back().sample += offset;
      if (rearm && s != DetectionStatus::kHeldNonFinite && !any_beyond()) {
        det.reset();
        offset = static_cast<long>(i) + 1;
        waiting = false;
      }
      continue;
    }
    if (s == DetectionStatus::kDetected) {
      events.push_back(det.event());
      events.back().sample += offset;
      waiting = true;
    }
  }
  return events;
}

}  // namespace mbcd
