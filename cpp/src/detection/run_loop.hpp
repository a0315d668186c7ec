// The batch loop shared by the detectors' run_detector(): the size checks of its inputs and
// latching or re-arming after each excursion (threshold.hpp). Internal to the core.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "mbcd/detection/threshold.hpp"

namespace mbcd::detail {

/// A batch input named as the error message names it ("tau_d", "qd", "tau_d of channel 2").
using NamedStream = std::pair<std::string, const ConstMatrixRef*>;

/// The size checks of every batch run: each stream N x n (one row per sample of t, one column
/// per joint); `command` (may be null) N x n, or empty, which only a detector that does not
/// use a command accepts. Throws std::invalid_argument naming the first bad input.
inline void check_streams(int n, Eigen::Index N, const std::vector<NamedStream>& streams,
                          const ConstMatrixRef* command = nullptr, bool uses_command = false) {
  auto check = [&](const ConstMatrixRef& m, const std::string& name) {
    if (m.cols() != n || m.rows() != N) {
      throw std::invalid_argument(name + " is " + std::to_string(m.rows()) + " x " + std::to_string(m.cols()) +
                                  "; expected " + std::to_string(N) + " x " + std::to_string(n) +
                                  " (one row per sample of t, one column per joint)");
    }
  };
  for (const auto& s : streams) check(*s.second, s.first);
  if (command != nullptr && command->size() != 0) {
    check(*command, "command");
  } else if (uses_command) {
    throw std::invalid_argument("the detector uses a command signal (command_tolerance is set) but the run has none");
  }
}

template <class StepFn, class ResetFn, class BeyondFn, class EventFn>
inline std::vector<DetectionEvent> run_loop(Eigen::Index N, StepFn step, ResetFn reset, BeyondFn beyond, EventFn event,
                                     bool rearm) {
  std::vector<DetectionEvent> events;
  reset();
  long offset = 0;  // samples before the last rearm
  bool armed_wait = false;
  for (Eigen::Index k = 0; k < N; ++k) {
    if (armed_wait) {
      // after an event: rearm at the first valid sample with no joint beyond its bounds
      DetectionStatus s = step(k);
      events.back() = event();  // later joints' crossings of the same excursion
      events.back().sample += offset;
      if (s != DetectionStatus::kHeldNonFinite && !beyond()) {
        reset();
        offset = static_cast<long>(k) + 1;
        armed_wait = false;
      }
      continue;
    }
    DetectionStatus s = step(k);
    if (s == DetectionStatus::kDetected) {
      events.push_back(event());
      events.back().sample += offset;
      if (!rearm) {
        // keep stepping so that joint_time records the other joints' crossings
        for (Eigen::Index j = k + 1; j < N; ++j) step(j);
        events.back() = event();
        events.back().sample += offset;
        return events;
      }
      armed_wait = true;
    }
  }
  return events;
}

}  // namespace mbcd::detail
