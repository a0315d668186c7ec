// Bindings of the standstill-aware detector (mbcd/detection/standstill.hpp): per-sample
// step(), a batch run() and trace() over a whole log in C++ with the GIL released.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/variant.h>
#include <nanobind/stl/vector.h>

#include <limits>
#include <optional>
#include <variant>
#include <vector>

#include "batch.hpp"
#include "events.hpp"
#include "mbcd/detection/standstill.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mbcd::py::event_dict;
using mbcd::py::event_list;
using mbcd::py::RowsIn;

namespace {
using CVec = Eigen::Ref<const Eigen::VectorXd>;
using OptVec = std::optional<Eigen::VectorXd>;
using OptRows = std::optional<RowsIn>;
using mbcd::py::TimesIn;

struct RunArrays {
  Eigen::MatrixXd X, V, A, C;
  Eigen::Map<const Eigen::VectorXd> T{nullptr, 0};
};

RunArrays run_arrays(const mbcd::StandstillDetector& d, const RowsIn& tau_d, const RowsIn& qd, const RowsIn& qdd,
                     const TimesIn& t, const OptRows& command) {
  const std::size_t n = static_cast<std::size_t>(d.nv());
  mbcd::py::same_rows(tau_d, qd, "tau_d", "qd");
  mbcd::py::same_rows(tau_d, qdd, "tau_d", "qdd");
  RunArrays r;
  r.X = mbcd::py::rows(tau_d, n, "tau_d");
  r.V = mbcd::py::rows(qd, n, "qd");
  r.A = mbcd::py::rows(qdd, n, "qdd");
  if (command) {
    mbcd::py::same_rows(tau_d, *command, "tau_d", "command");
    r.C = mbcd::py::rows(*command, n, "command");
  } else if (d.config().uses_command()) {
    throw nb::value_error("this standstill detector uses a command signal (command_tolerance is set); pass command");
  }
  new (&r.T) Eigen::Map<const Eigen::VectorXd>(mbcd::py::times(t, tau_d.shape(0)));
  return r;
}
}  // namespace

void bind_standstill(nb::module_& m) {
  nb::enum_<mbcd::StandstillMode>(m, "StandstillMode", "Phase of the standstill logic.")
      .value("MOVING", mbcd::StandstillMode::kMoving)
      .value("SETTLING", mbcd::StandstillMode::kSettling)
      .value("REST", mbcd::StandstillMode::kRest);

  nb::class_<mbcd::StandstillDetector>(
      m, "StandstillDetector",
      "Standstill-aware detector: the motion bounds of a TimeVaryingThresholdDetector while the arm moves "
      "or settles, and at rest the band baseline +- rest_bound (N*m) around the estimate captured after "
      "settle_time s at rest (a push changes tau_d from its held value). Rest: every |qd| <= rest_velocity "
      "rad/s and the command within command_tolerance of its value at rest entry. While settling, any "
      "|qd_i| > creep_velocity_i (rad/s; None, 0 or inf: off) restarts the settle timer, and so does any "
      "|tau_d_i - baseline_i| > max(settle_gate * rest_bound_i, settle_gate_floor_i) (settle_gate 0 or inf: "
      "off; settle_gate_floor N*m, None: no floor). rest_only: True, or per joint (n bools): fire through the "
      "rest band alone (no bounds while moving or settling).")
      .def("__init__",
           [](mbcd::StandstillDetector* self, const mbcd::TimeVaryingThresholdDetector& motion,
              const Eigen::VectorXd& rest_bound, double rest_velocity, const OptVec& command_tolerance,
              double settle_time, double startup_time, double baseline_time, double drift_time, double drift_gate, int min_duration,
              const OptVec& creep_velocity, double settle_gate, const OptVec& settle_gate_floor,
              const std::variant<bool, std::vector<bool>>& rest_only) {
             mbcd::StandstillConfig c;
             c.motion = motion.config();
             c.rest_bound = rest_bound;
             c.rest_velocity = rest_velocity;
             if (command_tolerance) c.command_tolerance = *command_tolerance;
             c.settle_time = settle_time;
             c.startup_time = startup_time;
             c.baseline_time = baseline_time;
             c.drift_time = drift_time;
             c.drift_gate = drift_gate;
             c.min_duration = min_duration;
             if (creep_velocity) c.creep_velocity = *creep_velocity;
             c.settle_gate = settle_gate;
             if (settle_gate_floor) c.settle_gate_floor = *settle_gate_floor;
             if (const bool* all = std::get_if<bool>(&rest_only)) {
               if (*all) c.rest_only.assign(static_cast<std::size_t>(c.motion.nv()), true);
             } else {
               c.rest_only = std::get<std::vector<bool>>(rest_only);
             }
             new (self) mbcd::StandstillDetector(std::move(c));
           },
           "motion"_a, "rest_bound"_a, "rest_velocity"_a = 0.01, "command_tolerance"_a = nb::none(),
           "settle_time"_a = 1.0, "startup_time"_a = -1.0, "baseline_time"_a = 0.05, "drift_time"_a = 1.0, "drift_gate"_a = 0.8,
           "min_duration"_a = 1, "creep_velocity"_a = nb::none(),
           "settle_gate"_a = 0.0, "settle_gate_floor"_a = nb::none(), "rest_only"_a = false)
      .def("step",
           [](mbcd::StandstillDetector& d, const CVec& tau_d, const CVec& qd, const CVec& qdd, double t,
              const OptVec& command) {
             mbcd::py::check_size(tau_d.size(), d.nv(), "tau_d");
             mbcd::py::check_size(qd.size(), d.nv(), "qd");
             mbcd::py::check_size(qdd.size(), d.nv(), "qdd");
             if (command) {
               mbcd::py::check_size(command->size(), d.nv(), "command");
               return d.step(tau_d, qd, qdd, *command, t);
             }
             if (d.config().uses_command()) throw nb::value_error("this detector uses a command signal; pass command");
             return d.step(tau_d, qd, qdd, t);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "command"_a = nb::none(),
           "One sample: tau_d N*m, qd rad/s, qdd rad/s^2 (n,), t s, command (n,) in its own unit.")
      .def("reset", &mbcd::StandstillDetector::reset)
      .def_prop_ro("status", &mbcd::StandstillDetector::status)
      .def_prop_ro("mode", &mbcd::StandstillDetector::mode)
      .def_prop_ro("event", [](const mbcd::StandstillDetector& d) { return event_dict(d.event()); })
      .def_prop_ro("nv", &mbcd::StandstillDetector::nv)
      .def_prop_ro("baseline", &mbcd::StandstillDetector::baseline, "N*m (NaN while moving)")
      .def_prop_ro("lower", &mbcd::StandstillDetector::lower, "bounds at the last sample, N*m")
      .def_prop_ro("upper", &mbcd::StandstillDetector::upper)
      .def_prop_ro("settle_start", &mbcd::StandstillDetector::settle_start,
                   "s, when the current settle period (re)started (rest entry or last creeping sample)")
      .def_prop_ro("uses_creep", [](const mbcd::StandstillDetector& d) { return d.config().uses_creep(); })
      .def_prop_ro("uses_settle_gate",
                   [](const mbcd::StandstillDetector& d) { return d.config().uses_settle_gate(); })
      .def_prop_ro("settle_gate_floor",
                   [](const mbcd::StandstillDetector& d) -> OptVec {
                     if (!d.config().settle_gate_floor.size()) return std::nullopt;
                     return Eigen::VectorXd(d.config().settle_gate_floor);
                   },
                   "N*m, the settle gate's least threshold per joint (None: no floor)")
      .def_prop_ro("uses_command", [](const mbcd::StandstillDetector& d) { return d.config().uses_command(); })
      .def_prop_ro(
          "rest_only",
          [](const mbcd::StandstillDetector& d) {
            std::vector<bool> out(static_cast<std::size_t>(d.nv()));
            for (int i = 0; i < d.nv(); ++i) out[static_cast<std::size_t>(i)] = d.config().is_rest_only(i);
            return out;
          },
          "per joint: fires through its rest band alone")
      .def("run",
           [](mbcd::StandstillDetector& d, const RowsIn& tau_d, const RowsIn& qd, const RowsIn& qdd,
              const TimesIn& t, const OptRows& command, bool rearm) {
             RunArrays r = run_arrays(d, tau_d, qd, qdd, t, command);
             std::vector<mbcd::DetectionEvent> ev;
             {
               nb::gil_scoped_release release;
               ev = mbcd::run_detector(d, r.X, r.V, r.A, r.C, r.T, rearm);
             }
             return event_list(ev);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "command"_a = nb::none(), "rearm"_a = false,
           "Batch run from a reset state over (N, n) streams; list of event dicts.")
      .def("trace",
           [](mbcd::StandstillDetector& d, const RowsIn& tau_d, const RowsIn& qd, const RowsIn& qdd,
              const TimesIn& t, const OptRows& command) {
             RunArrays r = run_arrays(d, tau_d, qd, qdd, t, command);
             const Eigen::Index N = r.X.rows(), n = r.X.cols();
             Eigen::MatrixXd lo(N, n), up(N, n), b(N, n);
             Eigen::VectorXi mode(N);
             {
               nb::gil_scoped_release release;
               mbcd::trace_standstill(d, r.X, r.V, r.A, r.C, r.T, lo, up, b, mode);
             }
             return nb::make_tuple(lo, up, b, mode);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "command"_a = nb::none(),
           "(lower, upper, baseline) (N, n) N*m and mode (N,) (0 moving, 1 settling, 2 rest) from a reset state.");
}
