// Bindings of the detectors (paper sections 2.3, 3.4): static and time-varying threshold
// detectors, OR-fusion of several channels (any mix of static, time-varying and
// standstill-aware), and the 2nd-order IIR (band-pass) filter.
// Per-sample and batch calls; batch loops run in C++ with the GIL released.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <vector>

#include "batch.hpp"
#include "events.hpp"
#include "mbcd/detection/filter.hpp"
#include "mbcd/detection/multi.hpp"
#include "mbcd/detection/standstill.hpp"
#include "mbcd/detection/threshold.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mbcd::py::event_dict;
using mbcd::py::event_list;
using mbcd::py::RowsIn;

namespace {

using CVec = Eigen::Ref<const Eigen::VectorXd>;
using OptVec = std::optional<Eigen::VectorXd>;
using OptRows = std::optional<RowsIn>;
using mbcd::py::times;
using mbcd::py::TimesIn;

// A channel of the fused detector from a bound detector object: a StandstillDetector's config
// as it is; a time-varying or static detector as a standstill config that is never at rest
// (StandstillConfig::from_time_varying: the same decisions).
mbcd::StandstillConfig channel_config(const nb::handle& c, std::size_t k) {
  if (nb::isinstance<mbcd::StandstillDetector>(c)) return nb::cast<const mbcd::StandstillDetector&>(c).config();
  if (nb::isinstance<mbcd::TimeVaryingThresholdDetector>(c))
    return mbcd::StandstillConfig::from_time_varying(nb::cast<const mbcd::TimeVaryingThresholdDetector&>(c).config());
  if (nb::isinstance<mbcd::StaticThresholdDetector>(c))
    return mbcd::StandstillConfig::from_time_varying(
        mbcd::TimeVaryingThresholdConfig::from_static(nb::cast<const mbcd::StaticThresholdDetector&>(c).config()));
  throw nb::type_error(("channel " + std::to_string(k) + " is a " + nb::type_name(c.type()).c_str() +
                        "; expected a StandstillDetector, TimeVaryingThresholdDetector or StaticThresholdDetector")
                           .c_str());
}

void need_command(const mbcd::MultiDetector& d, bool given) {
  if (d.uses_command() && !given) {
    throw nb::value_error("a standstill channel of this detector uses a command signal (command_tolerance is set); "
                          "pass command");
  }
}

Eigen::VectorXd opt(const OptVec& v) { return v ? *v : Eigen::VectorXd(); }

mbcd::TimeVaryingThresholdConfig tv_config(const Eigen::VectorXd& lower0, const Eigen::VectorXd& upper0,
                                           const OptVec& upper_qd, const OptVec& upper_qdd,
                                           const OptVec& upper_reversal, const OptVec& lower_qd,
                                           const OptVec& lower_qdd, const OptVec& lower_reversal,
                                           double reversal_velocity, int min_duration,
                                           const OptVec& fitted_speed) {
  mbcd::TimeVaryingThresholdConfig c;
  c.lower0 = lower0;
  c.upper0 = upper0;
  c.upper_qd = opt(upper_qd);
  c.upper_qdd = opt(upper_qdd);
  c.upper_reversal = opt(upper_reversal);
  c.lower_qd = opt(lower_qd);
  c.lower_qdd = opt(lower_qdd);
  c.lower_reversal = opt(lower_reversal);
  c.reversal_velocity = reversal_velocity;
  c.min_duration = min_duration;
  c.fitted_speed = opt(fitted_speed);
  return c;
}

}  // namespace

void bind_detection(nb::module_& m) {
  nb::enum_<mbcd::DetectionStatus>(m, "DetectionStatus", "Outcome of a detector step().")
      .value("CLEAR", mbcd::DetectionStatus::kClear)
      .value("PENDING", mbcd::DetectionStatus::kPending)
      .value("DETECTED", mbcd::DetectionStatus::kDetected)
      .value("LATCHED", mbcd::DetectionStatus::kLatched)
      .value("HELD_NON_FINITE", mbcd::DetectionStatus::kHeldNonFinite)
      .value("NOT_STARTED", mbcd::DetectionStatus::kNotStarted);

  nb::class_<mbcd::StaticThresholdDetector>(
      m, "StaticThresholdDetector",
      "Static per-joint bounds (section 3.4): an event when some joint stays strictly outside "
      "[lower, upper] (N*m) for min_duration consecutive samples; latches until reset().")
      .def("__init__",
           [](mbcd::StaticThresholdDetector* self, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
              int min_duration) {
             mbcd::StaticThresholdConfig c;
             c.lower = lower;
             c.upper = upper;
             c.min_duration = min_duration;
             new (self) mbcd::StaticThresholdDetector(std::move(c));
           },
           "lower"_a, "upper"_a, "min_duration"_a = 1)
      .def("step", [](mbcd::StaticThresholdDetector& d, const CVec& tau_d, double t) {
             mbcd::py::check_size(tau_d.size(), d.nv(), "tau_d");
             return d.step(tau_d, t);
           }, "tau_d"_a, "t"_a, "One sample: tau_d N*m (n,), t s. Returns the DetectionStatus.")
      .def("reset", &mbcd::StaticThresholdDetector::reset)
      .def_prop_ro("status", &mbcd::StaticThresholdDetector::status)
      .def_prop_ro("event", [](const mbcd::StaticThresholdDetector& d) { return event_dict(d.event()); })
      .def_prop_ro("nv", &mbcd::StaticThresholdDetector::nv)
      .def_prop_ro("lower", [](const mbcd::StaticThresholdDetector& d) { return d.config().lower; })
      .def_prop_ro("upper", [](const mbcd::StaticThresholdDetector& d) { return d.config().upper; })
      .def_prop_ro("min_duration", [](const mbcd::StaticThresholdDetector& d) { return d.config().min_duration; })
      .def("run",
           [](mbcd::StaticThresholdDetector& d, const RowsIn& tau_d, const TimesIn& t, bool rearm) {
             auto X = mbcd::py::rows(tau_d, static_cast<std::size_t>(d.nv()), "tau_d");
             auto T = times(t, tau_d.shape(0));
             Eigen::MatrixXd Xc = X;
             std::vector<mbcd::DetectionEvent> ev;
             {
               nb::gil_scoped_release release;
               ev = mbcd::run_detector(d, Xc, T, rearm);
             }
             return event_list(ev);
           },
           "tau_d"_a, "t"_a, "rearm"_a = false,
           "Batch run over tau_d (N, n) N*m and t (N,) s from a reset state; list of event dicts. "
           "rearm=True re-arms after each excursion (one event per excursion).");

  nb::class_<mbcd::TimeVaryingThresholdDetector>(
      m, "TimeVaryingThresholdDetector",
      "Bounds growing with the motion (Sotoudehnejad et al. 2012): upper = upper0 + a|qd| + c|qdd| + "
      "d exp(-|qd|/v0), lower = lower0 - (a'|qd| + c'|qdd| + d' exp(-|qd|/v0)); N*m, qd rad/s, qdd rad/s^2. "
      "fitted_speed (n,) rad/s (None: off; 0: off for that joint): beyond it the band widens about its centre "
      "by |qd| / fitted_speed (extrapolated bounds).")
      .def("__init__",
           [](mbcd::TimeVaryingThresholdDetector* self, const Eigen::VectorXd& lower0, const Eigen::VectorXd& upper0,
              const OptVec& upper_qd, const OptVec& upper_qdd, const OptVec& upper_reversal, const OptVec& lower_qd,
              const OptVec& lower_qdd, const OptVec& lower_reversal, double reversal_velocity, int min_duration,
              const OptVec& fitted_speed) {
             new (self) mbcd::TimeVaryingThresholdDetector(tv_config(lower0, upper0, upper_qd, upper_qdd,
                                                                     upper_reversal, lower_qd, lower_qdd,
                                                                     lower_reversal, reversal_velocity, min_duration,
                                                                     fitted_speed));
           },
           "lower0"_a, "upper0"_a, "upper_qd"_a = nb::none(), "upper_qdd"_a = nb::none(),
           "upper_reversal"_a = nb::none(), "lower_qd"_a = nb::none(), "lower_qdd"_a = nb::none(),
           "lower_reversal"_a = nb::none(), "reversal_velocity"_a = 0.05, "min_duration"_a = 1,
           "fitted_speed"_a = nb::none())
      .def("step",
           [](mbcd::TimeVaryingThresholdDetector& d, const CVec& tau_d, const CVec& qd, const CVec& qdd, double t) {
             mbcd::py::check_size(tau_d.size(), d.nv(), "tau_d");
             mbcd::py::check_size(qd.size(), d.nv(), "qd");
             mbcd::py::check_size(qdd.size(), d.nv(), "qdd");
             return d.step(tau_d, qd, qdd, t);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a)
      .def("reset", &mbcd::TimeVaryingThresholdDetector::reset)
      .def_prop_ro("status", &mbcd::TimeVaryingThresholdDetector::status)
      .def_prop_ro("event", [](const mbcd::TimeVaryingThresholdDetector& d) { return event_dict(d.event()); })
      .def_prop_ro("nv", &mbcd::TimeVaryingThresholdDetector::nv)
      .def_prop_ro("lower", &mbcd::TimeVaryingThresholdDetector::lower, "bounds at the last sample, N*m")
      .def_prop_ro("upper", &mbcd::TimeVaryingThresholdDetector::upper)
      .def("bounds",
           [](const mbcd::TimeVaryingThresholdDetector& d, const RowsIn& qd, const RowsIn& qdd) {
             const std::size_t n = static_cast<std::size_t>(d.nv());
             mbcd::py::same_rows(qd, qdd, "qd", "qdd");
             Eigen::MatrixXd V = mbcd::py::rows(qd, n, "qd"), A = mbcd::py::rows(qdd, n, "qdd");
             Eigen::MatrixXd lo(V.rows(), V.cols()), up(V.rows(), V.cols());
             mbcd::evaluate_bounds(d.config(), V, A, lo, up);
             return nb::make_tuple(lo, up);
           },
           "qd"_a, "qdd"_a, "(lower, upper) N*m over a run, (N, n) each.")
      .def("run",
           [](mbcd::TimeVaryingThresholdDetector& d, const RowsIn& tau_d, const RowsIn& qd, const RowsIn& qdd,
              const TimesIn& t, bool rearm) {
             const std::size_t n = static_cast<std::size_t>(d.nv());
             mbcd::py::same_rows(tau_d, qd, "tau_d", "qd");
             mbcd::py::same_rows(tau_d, qdd, "tau_d", "qdd");
             Eigen::MatrixXd X = mbcd::py::rows(tau_d, n, "tau_d"), V = mbcd::py::rows(qd, n, "qd"),
                             A = mbcd::py::rows(qdd, n, "qdd");
             auto T = times(t, tau_d.shape(0));
             std::vector<mbcd::DetectionEvent> ev;
             {
               nb::gil_scoped_release release;
               ev = mbcd::run_detector(d, X, V, A, T, rearm);
             }
             return event_list(ev);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "rearm"_a = false);

  nb::class_<mbcd::MultiDetector>(
      m, "MultiDetector",
      "OR-fusion of several channels (section 3.4). Each channel is given as a detector object: a "
      "StandstillDetector, or a TimeVaryingThresholdDetector / StaticThresholdDetector (run as a standstill "
      "detector that is never at rest: the same decisions). The event's 'channel' is the channel that fired "
      "first; with rearm, one event per excursion of the fused detector.")
      .def("__init__",
           [](mbcd::MultiDetector* self, const std::vector<nb::object>& channels) {
             std::vector<mbcd::StandstillConfig> cfg;
             for (std::size_t k = 0; k < channels.size(); ++k) cfg.push_back(channel_config(channels[k], k));
             new (self) mbcd::MultiDetector(cfg);
           },
           "channels"_a)
      .def("step",
           [](mbcd::MultiDetector& d, const RowsIn& tau_d, const CVec& qd, const CVec& qdd, double t,
              const OptVec& command) {
             if (static_cast<int>(tau_d.shape(0)) != d.channels()) {
               throw nb::value_error(("tau_d has " + std::to_string(tau_d.shape(0)) + " rows; expected one per channel (" +
                                      std::to_string(d.channels()) + ")")
                                         .c_str());
             }
             Eigen::MatrixXd X = mbcd::py::rows(tau_d, static_cast<std::size_t>(d.nv()), "tau_d");
             mbcd::py::check_size(qd.size(), d.nv(), "qd");
             mbcd::py::check_size(qdd.size(), d.nv(), "qdd");
             need_command(d, command.has_value());
             if (command) {
               mbcd::py::check_size(command->size(), d.nv(), "command");
               return d.step(X, qd, qdd, *command, t);
             }
             return d.step(X, qd, qdd, t);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "command"_a = nb::none(),
           "One sample: tau_d (K, n) one row per channel, N*m; qd rad/s, qdd rad/s^2 (n,); t s; command (n,) in "
           "its own unit (the standstill channels' command, e.g. K * target current N*m).")
      .def("reset", &mbcd::MultiDetector::reset)
      .def_prop_ro("status", &mbcd::MultiDetector::status)
      .def_prop_ro("event", [](const mbcd::MultiDetector& d) { return event_dict(d.event()); })
      .def_prop_ro("channels", &mbcd::MultiDetector::channels)
      .def_prop_ro("nv", &mbcd::MultiDetector::nv)
      .def_prop_ro("uses_command", &mbcd::MultiDetector::uses_command)
      .def_prop_ro("any_beyond", &mbcd::MultiDetector::any_beyond,
                   "some channel had a joint beyond its bounds at its last valid sample")
      .def("channel_time", [](const mbcd::MultiDetector& d, int k) {
             if (k < 0 || k >= d.channels()) throw nb::index_error("channel index out of range");
             return d.channel_time(k);
           }, "k"_a, "s, when channel k fired since the last reset (NaN: not yet)")
      .def("channel_bounds", [](const mbcd::MultiDetector& d, int k) {
             if (k < 0 || k >= d.channels()) throw nb::index_error("channel index out of range");
             return nb::make_tuple(Eigen::VectorXd(d.channel(k).lower()), Eigen::VectorXd(d.channel(k).upper()));
           }, "k"_a, "(lower, upper) (n,) N*m of channel k at its last valid sample")
      .def("channel_mode", [](const mbcd::MultiDetector& d, int k) {
             if (k < 0 || k >= d.channels()) throw nb::index_error("channel index out of range");
             return d.channel(k).mode();
           }, "k"_a, "the standstill phase of channel k (a static / time-varying channel is always MOVING)")
      .def("run",
           [](mbcd::MultiDetector& d, const std::vector<RowsIn>& tau_d, const RowsIn& qd, const RowsIn& qdd,
              const TimesIn& t, const OptRows& command, bool rearm) {
             const std::size_t n = static_cast<std::size_t>(d.nv());
             std::vector<Eigen::MatrixXd> X;
             for (const auto& a : tau_d) {
               mbcd::py::same_rows(a, qd, "tau_d", "qd");
               X.emplace_back(mbcd::py::rows(a, n, "tau_d"));
             }
             mbcd::py::same_rows(qd, qdd, "qd", "qdd");
             Eigen::MatrixXd V = mbcd::py::rows(qd, n, "qd"), A = mbcd::py::rows(qdd, n, "qdd"), C;
             need_command(d, command.has_value());
             if (command) {
               mbcd::py::same_rows(qd, *command, "qd", "command");
               C = mbcd::py::rows(*command, n, "command");
             }
             auto T = times(t, qd.shape(0));
             std::vector<mbcd::DetectionEvent> ev;
             {
               nb::gil_scoped_release release;
               ev = mbcd::run_detector(d, X, V, A, C, T, rearm);
             }
             return event_list(ev);
           },
           "tau_d"_a, "qd"_a, "qdd"_a, "t"_a, "command"_a = nb::none(), "rearm"_a = false,
           "Batch run from a reset state: tau_d list of K (N, n) streams N*m; qd, qdd (N, n); t (N,) s; command "
           "(N, n) or None; list of event dicts. rearm=True: one event per excursion of the fused detector.");

  nb::enum_<mbcd::FilterKind>(m, "FilterKind")
      .value("LOW_PASS", mbcd::FilterKind::kLowPass)
      .value("BAND_PASS", mbcd::FilterKind::kBandPass)
      .value("HIGH_PASS", mbcd::FilterKind::kHighPass);

  nb::class_<mbcd::BiquadFilter>(m, "BiquadFilter",
                                 "Causal 2nd-order IIR (bilinear transform, pre-warped) per joint: low-, band- or "
                                 "high-pass of the tau_d stream (Ho and Song 2013). f0 Hz, sample_rate Hz.")
      .def("__init__",
           [](mbcd::BiquadFilter* self, mbcd::FilterKind kind, double f0, double q, double sample_rate, int n) {
             mbcd::BiquadConfig c;
             c.kind = kind;
             c.f0 = f0;
             c.q = q;
             c.sample_rate = sample_rate;
             new (self) mbcd::BiquadFilter(c, n);
           },
           "kind"_a, "f0"_a, "q"_a, "sample_rate"_a, "n"_a)
      .def_static("band_pass",
                  [](double f_low, double f_high, double sample_rate, int n) {
                    return new mbcd::BiquadFilter(mbcd::BiquadConfig::band_pass(f_low, f_high, sample_rate), n);
                  },
                  "f_low"_a, "f_high"_a, "sample_rate"_a, "n"_a, nb::rv_policy::take_ownership)
      .def_static("low_pass",
                  [](double f_cut, double sample_rate, int n, double q) {
                    return new mbcd::BiquadFilter(mbcd::BiquadConfig::low_pass(f_cut, sample_rate, q), n);
                  },
                  "f_cut"_a, "sample_rate"_a, "n"_a, "q"_a = 0.7071067811865476, nb::rv_policy::take_ownership)
      .def("step", [](mbcd::BiquadFilter& f, const CVec& x) {
             mbcd::py::check_size(x.size(), f.nv(), "x");
             return Eigen::VectorXd(f.step(x));
           }, "x"_a)
      .def("reset", &mbcd::BiquadFilter::reset)
      .def_prop_ro("f0", [](const mbcd::BiquadFilter& f) { return f.config().f0; })
      .def_prop_ro("q", [](const mbcd::BiquadFilter& f) { return f.config().q; })
      .def_prop_ro("sample_rate", [](const mbcd::BiquadFilter& f) { return f.config().sample_rate; })
      .def_prop_ro("coefficients", [](const mbcd::BiquadFilter& f) {
             return nb::make_tuple(nb::make_tuple(f.b0(), f.b1(), f.b2()), nb::make_tuple(1.0, f.a1(), f.a2()));
           }, "((b0, b1, b2), (1, a1, a2)) as scipy.signal.lfilter's (b, a)")
      .def("filter",
           [](mbcd::BiquadFilter& f, const RowsIn& x) {
             Eigen::MatrixXd X = mbcd::py::rows(x, static_cast<std::size_t>(f.nv()), "x");
             Eigen::MatrixXd Y(X.rows(), X.cols());
             {
               nb::gil_scoped_release release;
               mbcd::filter_batch(f, X, Y);
             }
             return Y;
           },
           "x"_a, "Filter an (N, n) stream from a reset state; returns (N, n).");
}
