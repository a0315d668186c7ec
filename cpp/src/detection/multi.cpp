// OR-fusion of several detection channels (paper section 3.4). See mbcd/detection/multi.hpp.
#include "mbcd/detection/multi.hpp"

#include <limits>
#include <stdexcept>
#include <string>

#include "run_loop.hpp"

namespace mbcd {

MultiDetector::MultiDetector(const std::vector<StandstillConfig>& channels) {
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
    uses_command_ = uses_command_ || channels[k].uses_command();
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

bool MultiDetector::any_beyond() const noexcept {
  for (const auto& d : detectors_)
    if (d.any_beyond()) return true;
  return false;
}

DetectionStatus MultiDetector::step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd,
                                    const ConstVectorRef& qdd, const ConstVectorRef& command, double t) noexcept {
  return step_impl(tau_d, qd, qdd, &command, t);
}

DetectionStatus MultiDetector::step(const ConstMatrixRef& tau_d, const ConstVectorRef& qd,
                                    const ConstVectorRef& qdd, double t) noexcept {
  return step_impl(tau_d, qd, qdd, nullptr, t);
}

DetectionStatus MultiDetector::step_impl(const ConstMatrixRef& tau_d, const ConstVectorRef& qd,
                                         const ConstVectorRef& qdd, const ConstVectorRef* command,
                                         double t) noexcept {
  const bool was_detected = event_.detected;
  bool all_held = true;
  int fired = -1;
  for (int k = 0; k < channels(); ++k) {
    row_ = tau_d.row(k).transpose();  // a contiguous copy (a row of a column-major matrix is strided)
    auto& d = detectors_[static_cast<std::size_t>(k)];
    const DetectionStatus s = command ? d.step(row_, qd, qdd, *command, t) : d.step(row_, qd, qdd, t);
    if (s != DetectionStatus::kHeldNonFinite) all_held = false;
    if (s == DetectionStatus::kDetected) {
      channel_time_[k] = t;
      if (!was_detected && fired < 0) fired = k;
    }
  }
  if (fired >= 0) {
    event_ = detectors_[static_cast<std::size_t>(fired)].event();  // same sizes: no allocation
    event_.channel = fired;
    status_ = DetectionStatus::kDetected;
    return status_;
  }
  if (was_detected) {
    // keep the fired channel's per-joint record up to date (later joints of the same excursion)
    const int c = event_.channel;
    const double time = event_.time;
    const long sample = event_.sample;
    event_ = detectors_[static_cast<std::size_t>(c)].event();
    event_.channel = c;
    event_.time = time;
    event_.sample = sample;
  }
  // the precedence of a single detector's status (threshold.cpp, CrossingLatch::step)
  if (all_held) {
    status_ = DetectionStatus::kHeldNonFinite;
  } else if (was_detected) {
    status_ = DetectionStatus::kLatched;
  } else {
    status_ = any_beyond() ? DetectionStatus::kPending : DetectionStatus::kClear;
  }
  return status_;
}

std::vector<DetectionEvent> run_detector(MultiDetector& det, const std::vector<Matrix>& tau_d,
                                         const ConstMatrixRef& qd, const ConstMatrixRef& qdd,
                                         const ConstMatrixRef& command, const ConstVectorRef& t, bool rearm) {
  const int K = det.channels(), n = det.nv();
  if (static_cast<int>(tau_d.size()) != K) {
    throw std::invalid_argument("got " + std::to_string(tau_d.size()) + " tau_d streams; the detector has " +
                                std::to_string(K) + " channels");
  }
  std::vector<ConstMatrixRef> refs;  // the streams as the size check takes them (no copy)
  refs.reserve(tau_d.size());
  for (const auto& x : tau_d) refs.emplace_back(x);
  std::vector<detail::NamedStream> streams;
  for (int k = 0; k < K; ++k) {
    streams.emplace_back(K == 1 ? std::string("tau_d") : "tau_d of channel " + std::to_string(k),
                         &refs[static_cast<std::size_t>(k)]);
  }
  streams.emplace_back("qd", &qd);
  streams.emplace_back("qdd", &qdd);
  detail::check_streams(n, t.size(), streams, &command, det.uses_command());
  Matrix rows(K, n);
  Vector v(n), a(n), c(command.size() ? n : 0);
  return detail::run_loop(
      t.size(),
      [&](Eigen::Index i) {
        for (int k = 0; k < K; ++k) rows.row(k) = tau_d[static_cast<std::size_t>(k)].row(i);
        v = qd.row(i).transpose();
        a = qdd.row(i).transpose();
        if (c.size()) c = command.row(i).transpose();
        return det.step(rows, v, a, c, t[i]);
      },
      [&] { det.reset(); }, [&] { return det.any_beyond(); }, [&] { return det.event(); }, rearm);
}

}  // namespace mbcd
