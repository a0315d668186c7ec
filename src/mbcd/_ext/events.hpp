// Shared by the detector bindings: detection events as Python dicts, and the time vector of a
// batch run checked against its streams.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>

#include <string>
#include <vector>

#include "mbcd/detection/threshold.hpp"

namespace mbcd::py {

inline nanobind::dict event_dict(const DetectionEvent& e) {
  nanobind::dict d;
  d["detected"] = e.detected;
  d["time"] = e.time;
  d["sample"] = e.sample;
  d["first_joint"] = e.first_joint;
  d["channel"] = e.channel;
  d["joint_time"] = Eigen::VectorXd(e.joint_time);
  d["sign"] = Eigen::VectorXi(e.sign);
  d["value"] = Eigen::VectorXd(e.value);
  d["bound"] = Eigen::VectorXd(e.bound);
  return d;
}

inline nanobind::list event_list(const std::vector<DetectionEvent>& ev) {
  nanobind::list out;
  for (const auto& e : ev) out.append(event_dict(e));
  return out;
}

using TimesIn = nanobind::ndarray<const double, nanobind::ndim<1>, nanobind::c_contig, nanobind::device::cpu>;

/// t (N,) s of a batch run whose streams have `rows` rows, as an Eigen view (no copy).
inline Eigen::Map<const Eigen::VectorXd> times(const TimesIn& t, std::size_t rows) {
  if (t.shape(0) != rows) {
    throw nanobind::value_error(("t has " + std::to_string(t.shape(0)) + " samples but tau_d has " +
                                 std::to_string(rows) + " rows")
                                    .c_str());
  }
  return Eigen::Map<const Eigen::VectorXd>(t.data(), static_cast<Eigen::Index>(t.shape(0)));
}

}  // namespace mbcd::py
