// Example: model-based collision detection as a 1 kHz controller would run it.
//
// For every row of a log in mbcd's CSV format (header t,q1..qn,qd1..qn,tau1..taun,...;
// '#' lines before the header are skipped) the program calls, exactly once per sample and
// with no allocation inside the loop, the step() of one momentum observer (paper eq. 25) per
// detection channel, the step() of that channel's pre-filter if it has one (a low-pass or
// band-pass mbcd::BiquadFilter of the estimate, built before the loop) and the step() of one
// mbcd::MultiDetector that fuses the channels by OR (section 3.4; each channel static,
// time-varying / friction-aware or standstill-aware: all are standstill detectors, a static
// or time-varying one never at rest). One line per event:
//
//   event t=6.052000 sample=6052 channel=0 first_joint=1 joints=1,2 tau_d=61.2,-7.9,...
//
// (channel: 0-based, the channel that fired first; tau_d: that channel's estimate as its
// bounds saw it, i.e. after its pre-filter when it has one.) After an
// event the detector re-arms once no channel has a joint beyond its bounds (so each
// excursion is one event, however many channels see it; a real controller would stop the
// robot instead). The last line is "summary samples=N events=K".
//
//   collision_monitor ROBOT.urdf THRESHOLDS.txt RUN.csv [--params PARAMS.txt] [--gain L] [--rate HZ]
//
// ROBOT.urdf: kinematics and inertial parameters (e.g. the copy `mbcd export-urdf` writes
//   with the identified link inertias). A URDF has no rotor inertia or friction, so the
//   identified model (all of eq. 3) is best given with --params.
// PARAMS.txt (optional): the identified standard parameters of eq. 3, one joint per line,
//   14 numbers "Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo" (kg m^2, kg m, kg,
//   kg m^2, N*m*s/rad, N*m, N*m; inertia about the joint frame origin), plus an optional
//   line "sign_velocity V" (rad/s, smooth friction sign tanh(qd/V); 0 = exact sign) or
//   "dead_band V" (sign 0 for |qd| < V), and an optional "load_friction mu1 .. mun" (friction
//   rising with the transmitted torque, mu |tau| s(qd)), and optional "stribeck_fs fs1 .. fsn" and
//   "stribeck_vst v1 .. vn" (N*m, rad/s: the Stribeck term (fs - fc) exp(-(qd/vst)^2) s(qd); fs nan:
//   none on that joint). It replaces every parameter of the URDF.
// THRESHOLDS.txt: version 1, "lower l1 .. ln", "upper u1 .. un" (N*m) and optionally
//   "min_duration K" (static bounds); or version 2 (`version 2`, a bare scheme keyword
//   static | time_varying | standstill, `momentum_gain L`, and the scheme's keys: see
//   mbcd.io.control_files), one channel; or version 3 (`version 3`, `channels K`, an optional
//   `command_drive_gains`, then K blocks "channel k" + a version-2 body with its own
//   momentum_gain). A file whose standstill channel has command_tolerance also reads the
//   log's i_target1..n columns (A): the command is command_drive_gains_i * i_target_i (N*m).
//   qdd for time-varying bounds is the backward difference of qd (as mbcd's causal_acceleration).
//   A channel (version 2: the file; version 3: a block) may have one pre-filter row,
//   "low_pass F_CUT Q" (Hz, quality factor) or "band_pass F_LOW F_HIGH" (Hz): its bounds
//   apply to its estimate after that causal biquad (first sample: steady state), as
//   mbcd's thresholds with a `filter` do in Python.
// --gain L: momentum observer gain, 1/s, all joints, of a one-channel file (default: the
//   file's momentum_gain, else 30); a version-3 file takes each channel's momentum_gain.
// --rate HZ: the sample rate the pre-filters are designed for (default: 1 / (t1 - t0) of the
//   log's first two samples; the filters assume uniform sampling, as Python's 1 / median dt).
//   Needs > 0, and a low-pass cut-off or a band-pass F_HIGH below HZ / 2 (else exit 2 naming
//   the channel). Not used by a file without pre-filters.
// '#' starts a comment in both text files. Exit code 2 with a message on bad input.
//
// Both files from the JSON that `mbcd identify` and `mbcd thresholds --observer momentum`
// write (momentum-observer channels, e.g. --observer momentum:gain=5 --observer
// momentum:gain=30; the command prints the line to run):
//   mbcd export-cpp --model model.json --thresholds thr.json --out-dir DIR
//     -> DIR/params.txt, DIR/thresholds.txt
#include <mbcd/detection/filter.hpp>
#include <mbcd/detection/multi.hpp>
#include <mbcd/detection/standstill.hpp>
#include <mbcd/detection/threshold.hpp>
#include <mbcd/model.hpp>
#include <mbcd/observers/momentum.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// One "key v1 v2 ..." line of a text file (a line of bare numbers has the key "").
struct Line {
  int no;
  std::string key;
  std::vector<double> v;
};

std::vector<Line> read_lines(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BadInput(path + ": cannot open");
  std::vector<Line> out;
  std::string line;
  for (int no = 1; std::getline(in, line); ++no) {
    line = line.substr(0, line.find('#'));
    std::stringstream ss(line);
    std::string first;
    if (!(ss >> first)) continue;
    std::vector<double> v;
    std::string key;
    try {
      std::size_t used = 0;
      v.push_back(std::stod(first, &used));
      if (used != first.size()) throw std::invalid_argument(first);
    } catch (const std::invalid_argument&) {
      key = first;
      v.clear();
    }
    for (std::string w; ss >> w;) {
      try {
        std::size_t used = 0;
        v.push_back(std::stod(w, &used));
        if (used != w.size()) throw std::invalid_argument(w);
      } catch (const std::exception&) {
        throw BadInput(path + ":" + std::to_string(no) + ": '" + w + "' is not a number");
      }
    }
    out.push_back({no, key, v});
  }
  return out;
}

// key -> numbers of the lines [first, last) of a file.
std::multimap<std::string, std::vector<double>> keyed(std::vector<Line>::const_iterator first,
                                                      std::vector<Line>::const_iterator last) {
  std::multimap<std::string, std::vector<double>> out;
  for (; first != last; ++first) out.emplace(first->key, first->v);
  return out;
}

std::multimap<std::string, std::vector<double>> read_keyed(const std::string& path) {
  const auto lines = read_lines(path);
  return keyed(lines.begin(), lines.end());
}

std::vector<double> one(const std::multimap<std::string, std::vector<double>>& m, const std::string& key,
                        const std::string& path, std::size_t size) {
  auto it = m.find(key);
  if (it == m.end()) throw BadInput(path + ": no '" + key + "' line; expected '" + key + "' and " +
                                    std::to_string(size) + " numbers");
  if (it->second.size() != size)
    throw BadInput(path + ": '" + key + "' has " + std::to_string(it->second.size()) + " numbers; expected " +
                   std::to_string(size));
  return it->second;
}

mbcd::Vector to_vector(const std::vector<double>& v) {
  return Eigen::Map<const mbcd::Vector>(v.data(), static_cast<Eigen::Index>(v.size()));
}

using Keyed = std::multimap<std::string, std::vector<double>>;

double scalar(const Keyed& m, const std::string& key, const std::string& path) {
  return one(m, key, path, 1)[0];
}

// The detector configuration of one channel (a version-1 file, or a version-2 body: `keyword`
// true, exactly one scheme keyword), as one StandstillConfig: static and time-varying bounds
// are a standstill detector that is never at rest. `path`: the file and channel, for messages.
mbcd::StandstillConfig detector_config(const Keyed& f, const std::string& path, int n, bool keyword) {
  const auto N = static_cast<std::size_t>(n);
  const bool tv = f.count("time_varying") > 0, ss = f.count("standstill") > 0;
  if (keyword && (tv + ss + static_cast<int>(f.count("static"))) != 1)
    throw BadInput(path + ": expected exactly one scheme keyword: static, time_varying or standstill");
  mbcd::TimeVaryingThresholdConfig motion;
  if (!tv && !ss) {
    mbcd::StaticThresholdConfig st;
    st.lower = to_vector(one(f, "lower", path, N));
    st.upper = to_vector(one(f, "upper", path, N));
    motion = mbcd::TimeVaryingThresholdConfig::from_static(st);
  } else {
    motion.lower0 = to_vector(one(f, "lower0", path, N));
    motion.upper0 = to_vector(one(f, "upper0", path, N));
    motion.upper_qd = to_vector(one(f, "upper_qd", path, N));
    motion.upper_qdd = to_vector(one(f, "upper_qdd", path, N));
    motion.upper_reversal = to_vector(one(f, "upper_reversal", path, N));
    motion.lower_qd = to_vector(one(f, "lower_qd", path, N));
    motion.lower_qdd = to_vector(one(f, "lower_qdd", path, N));
    motion.lower_reversal = to_vector(one(f, "lower_reversal", path, N));
    motion.reversal_velocity = scalar(f, "reversal_velocity", path);
    // absent (a file written before it): the bounds are not widened beyond the fitted speed
    if (f.count("fitted_speed")) motion.fitted_speed = to_vector(one(f, "fitted_speed", path, N));
  }
  motion.min_duration = f.count("min_duration") ? static_cast<int>(scalar(f, "min_duration", path)) : 1;
  mbcd::StandstillConfig c = mbcd::StandstillConfig::from_time_varying(motion);
  if (ss) {
    c.rest_bound = to_vector(one(f, "rest_bound", path, N));
    c.rest_velocity = scalar(f, "rest_velocity", path);
    c.settle_time = scalar(f, "settle_time", path);
    c.startup_time = scalar(f, "startup_time", path);
    c.baseline_time = scalar(f, "baseline_time", path);
    c.drift_time = scalar(f, "drift_time", path);
    c.drift_gate = scalar(f, "drift_gate", path);
    if (f.count("command_tolerance")) c.command_tolerance = to_vector(one(f, "command_tolerance", path, N));
    // absent (a file written before the creep rule): off, the detector behaves as before
    if (f.count("creep_velocity")) c.creep_velocity = to_vector(one(f, "creep_velocity", path, N));
    // absent (a file written before the settle gate): 0, off
    if (f.count("settle_gate")) c.settle_gate = scalar(f, "settle_gate", path);
    // absent (a file written before the noise floor, or the gate off): no floor
    if (f.count("settle_gate_floor")) c.settle_gate_floor = to_vector(one(f, "settle_gate_floor", path, N));
    // absent (a file written before it): 0, the motion bounds apply as well
    // one number (every joint) or one per joint
    if (f.count("rest_only")) {
      const auto& r = f.find("rest_only")->second;
      if (r.size() == 1) {
        c.rest_only.assign(N, r[0] != 0.0);
      } else {
        for (const double v : one(f, "rest_only", path, N)) c.rest_only.push_back(v != 0.0);
      }
    }
  }
  try {
    c.validate();
  } catch (const std::invalid_argument& e) {
    throw BadInput(path + ": " + e.what());  // names the first bad field
  }
  return c;
}

// A channel's pre-filter row: "low_pass F_CUT Q" or "band_pass F_LOW F_HIGH" (Hz; Q
// dimensionless). The sample rate is only known from the log, so the BiquadConfig is made later.
struct FilterRow {
  mbcd::FilterKind kind;
  double a, b;  // low-pass: f_cut, q; band-pass: f_low, f_high
  std::string where;

  // The config at sample_rate (Hz); BadInput naming the channel if the rate cannot carry it.
  mbcd::BiquadConfig config(double sample_rate) const {
    const bool low = kind == mbcd::FilterKind::kLowPass;
    const double top = low ? a : b;  // the highest frequency of the design, Hz
    if (!(top < 0.5 * sample_rate))
      throw BadInput(where + ": " + (low ? "low_pass cut-off " : "band_pass F_HIGH ") + std::to_string(top) +
                     " Hz is not below rate / 2 = " + std::to_string(0.5 * sample_rate) + " Hz (sample rate " +
                     std::to_string(sample_rate) + " Hz); expected a faster log, or a --rate that is the log's");
    try {
      return low ? mbcd::BiquadConfig::low_pass(a, sample_rate, b) : mbcd::BiquadConfig::band_pass(a, b, sample_rate);
    } catch (const std::invalid_argument& e) {
      throw BadInput(where + ": " + e.what());
    }
  }
};

// The optional pre-filter row of one channel's keys (at most one of the two).
std::optional<FilterRow> filter_row(const Keyed& f, const std::string& where) {
  const std::size_t lp = f.count("low_pass"), bp = f.count("band_pass");
  if (lp + bp == 0) return std::nullopt;
  if (lp + bp > 1)
    throw BadInput(where + ": " + std::to_string(lp + bp) + " filter rows; expected at most one low_pass or band_pass");
  const bool low = lp == 1;
  const auto v = one(f, low ? "low_pass" : "band_pass", where, 2);
  const bool ok = std::isfinite(v[0]) && std::isfinite(v[1]) && v[0] > 0 && v[1] > 0 && (low || v[0] < v[1]);
  if (!ok)
    throw BadInput(where + (low ? ": low_pass F_CUT Q; expected F_CUT > 0 Hz and Q > 0"
                                : ": band_pass F_LOW F_HIGH; expected 0 < F_LOW < F_HIGH Hz"));
  return FilterRow{low ? mbcd::FilterKind::kLowPass : mbcd::FilterKind::kBandPass, v[0], v[1], where};
}

// The channels of a thresholds file of any version: per channel the detector config, the
// momentum gain (1/s; NaN: not in the file) and the pre-filter (none: the raw estimate), and
// the drive gains of the command (N*m/A; empty: no command).
struct Channels {
  std::vector<mbcd::StandstillConfig> configs;
  std::vector<double> gains;
  std::vector<std::optional<FilterRow>> filters;
  mbcd::Vector command_gain;
  int version = 1;
};

Channels read_channels(const std::string& path, int n) {
  const auto lines = read_lines(path);
  const Keyed all = keyed(lines.begin(), lines.end());
  Channels out;
  out.version = all.count("version") ? static_cast<int>(one(all, "version", path, 1)[0]) : 1;
  if (all.count("version") > 1 || (out.version != 2 && out.version != 3 && all.count("version")))
    throw BadInput(path + ": unknown format version; expected 'version 2' or 'version 3'");
  auto add = [&](const Keyed& f, const std::string& where) {
    out.configs.push_back(detector_config(f, where, n, out.version >= 2));
    out.gains.push_back(f.count("momentum_gain") ? scalar(f, "momentum_gain", where)
                                                 : std::numeric_limits<double>::quiet_NaN());
    out.filters.push_back(filter_row(f, where));
  };
  bool uses_command = false;
  if (out.version < 3) {
    add(all, path);
    uses_command = out.configs.back().uses_command();
    if (all.count("command_tolerance") != all.count("command_drive_gains"))
      throw BadInput(path + ": command_tolerance and command_drive_gains go together");
    if (uses_command) out.command_gain = to_vector(one(all, "command_drive_gains", path, static_cast<std::size_t>(n)));
    return out;
  }
  // version 3: the header, then one block per "channel k" line
  auto it = lines.begin();
  while (it != lines.end() && it->key != "channel") ++it;
  const Keyed head = keyed(lines.begin(), it);
  if (head.count("low_pass") || head.count("band_pass"))
    throw BadInput(path + ": a low_pass / band_pass row before the first 'channel' line; expected it in a channel's block");
  const int K = static_cast<int>(scalar(head, "channels", path));
  for (int k = 1; it != lines.end(); ++k) {
    if (it->v.size() != 1 || it->v[0] != k)
      throw BadInput(path + ":" + std::to_string(it->no) + ": expected 'channel " + std::to_string(k) + "'");
    auto end = std::next(it);
    while (end != lines.end() && end->key != "channel") ++end;
    const Keyed block = keyed(std::next(it), end);
    const std::string where = path + " channel " + std::to_string(k);
    if (block.count("command_drive_gains"))
      throw BadInput(where + ": command_drive_gains belongs in the file's header (one command signal)");
    if (!block.count("momentum_gain")) throw BadInput(where + ": no 'momentum_gain' line; expected one per channel");
    add(block, where);
    uses_command = uses_command || out.configs.back().uses_command();
    it = end;
  }
  if (static_cast<int>(out.configs.size()) != K)
    throw BadInput(path + ": " + std::to_string(out.configs.size()) + " channel blocks; 'channels' says " +
                   std::to_string(K));
  if (uses_command != (head.count("command_drive_gains") > 0))
    throw BadInput(path + ": command_drive_gains goes with a channel's command_tolerance");
  if (uses_command) out.command_gain = to_vector(one(head, "command_drive_gains", path, static_cast<std::size_t>(n)));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> pos;
  std::string params_path;
  double gain = 30.0;
  bool gain_given = false;
  double rate = 0.0;  // Hz; 0: from the log's first two samples
  bool rate_given = false;
  const char* usage = " ROBOT.urdf THRESHOLDS.txt RUN.csv [--params PARAMS.txt] [--gain L] [--rate HZ]\n";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--rate" && i + 1 < argc) {
      rate_given = true;
      const std::string v = argv[++i];
      try {
        std::size_t used = 0;
        rate = std::stod(v, &used);
        if (used != v.size()) throw std::invalid_argument(v);
      } catch (const std::exception&) {
        std::cerr << "--rate '" << v << "' is not a number (Hz)\n";
        return 2;
      }
      if (!(rate > 0) || !std::isfinite(rate)) {
        std::cerr << "--rate " << v << ": expected a sample rate > 0 Hz\n";
        return 2;
      }
    } else if ((a == "--params" || a == "--gain") && i + 1 < argc) {
      (a == "--params" ? params_path : pos.emplace_back()) = argv[++i];
      if (a == "--gain") {
        gain_given = true;
        try {
          gain = std::stod(pos.back());
        } catch (const std::exception&) {
          std::cerr << "--gain '" << pos.back() << "' is not a number (1/s)\n";
          return 2;
        }
        pos.pop_back();
      }
    } else {
      pos.push_back(a);
    }
  }
  if (pos.size() != 3) {
    std::cerr << "usage: " << argv[0] << usage;
    return 2;
  }
  const std::string& urdf = pos[0];
  const std::string& thr_path = pos[1];
  const std::string& csv = pos[2];
  try {
    // ---- setup (may allocate): model, observer, detector
    mbcd::Model model = mbcd::Model::from_urdf_file(urdf);
    const int n = model.nv();
    if (!params_path.empty()) {
      auto p = read_keyed(params_path);
      std::vector<double> pi;
      auto rows = p.equal_range("");
      for (auto it = rows.first; it != rows.second; ++it) pi.insert(pi.end(), it->second.begin(), it->second.end());
      if (pi.size() != static_cast<std::size_t>(14 * n))
        throw BadInput(params_path + ": " + std::to_string(pi.size()) + " parameters; expected 14 per joint x " +
                       std::to_string(n) + " joints = " + std::to_string(14 * n) + " (eq. 3)");
      model.set_standard_parameters(to_vector(pi));
      if (p.count("sign_velocity")) model.set_friction_sign_velocity(one(p, "sign_velocity", params_path, 1)[0]);
      if (p.count("dead_band"))
        model.set_friction_sign(mbcd::FrictionSign::dead_band, one(p, "dead_band", params_path, 1)[0]);
      // friction rising with the transmitted torque, mu |tau| s(qd) (the observers use the measured tau)
      if (p.count("load_friction")) model.set_load_friction(to_vector(one(p, "load_friction", params_path, n)));
      // the Stribeck term (fs - fc) exp(-(qd/vst)^2) s(qd); fs nan: none on that joint
      if (p.count("stribeck_fs") || p.count("stribeck_vst")) {
        try {
          model.set_friction_stribeck(to_vector(one(p, "stribeck_fs", params_path, n)),
                                      to_vector(one(p, "stribeck_vst", params_path, n)));
        } catch (const std::invalid_argument& e) {
          throw BadInput(params_path + ": " + e.what());
        }
      }
    }
    const Channels ch = read_channels(thr_path, n);
    const int K = static_cast<int>(ch.configs.size());
    if (ch.version >= 3 && gain_given)
      throw BadInput("--gain: " + thr_path + " is a version-3 file, which gives each channel's momentum_gain");
    mbcd::MultiDetector detector(ch.configs);
    const bool use_command = detector.uses_command();
    const mbcd::Vector& command_gain = ch.command_gain;
    std::vector<std::unique_ptr<mbcd::MomentumObserver>> observers;  // one per channel (not copyable)
    for (int c = 0; c < K; ++c) {
      const double g = ch.version >= 3 || (!gain_given && !std::isnan(ch.gains[c])) ? ch.gains[c] : gain;
      observers.push_back(std::make_unique<mbcd::MomentumObserver>(
          model, mbcd::MomentumObserver::Config{mbcd::Vector::Constant(n, g)}));
    }

    // ---- the log's header
    std::ifstream in(csv);
    if (!in) throw BadInput(csv + ": cannot open");
    std::string line;
    std::vector<std::string> header;
    long line_no = 0;
    while (std::getline(in, line)) {
      ++line_no;
      if (line.empty() || line[0] == '#') continue;
      std::stringstream ss(line);
      for (std::string c; std::getline(ss, c, ',');) header.push_back(c);
      break;
    }
    auto col = [&](const std::string& name) {
      for (std::size_t k = 0; k < header.size(); ++k)
        if (header[k] == name) return static_cast<int>(k);
      throw BadInput(csv + ": column '" + name + "' missing; expected t,q1..q" + std::to_string(n) + ",qd1..,tau1..");
    };
    std::vector<int> cq(n), cqd(n), ctau(n), cit(use_command ? n : 0);
    for (int i = 0; i < n; ++i) {
      cq[i] = col("q" + std::to_string(i + 1));
      cqd[i] = col("qd" + std::to_string(i + 1));
      ctau[i] = col("tau" + std::to_string(i + 1));
      if (use_command) cit[i] = col("i_target" + std::to_string(i + 1));
    }
    const int ct = col("t");

    // ---- the pre-filters (allocated here, before the loop): they need the sample rate, by
    // default 1 / (t1 - t0) of the first two data rows (read, then the stream is rewound)
    std::vector<std::unique_ptr<mbcd::BiquadFilter>> filters(static_cast<std::size_t>(K));  // null: raw estimate
    bool any_filter = false;
    for (const auto& f : ch.filters) any_filter = any_filter || f.has_value();
    if (any_filter && !rate_given) {
      const std::streampos data = in.tellg();
      double t01[2];
      int got = 0;
      for (long no = line_no; got < 2 && std::getline(in, line);) {
        ++no;
        std::stringstream ss(line);
        std::string c;
        int j = 0;
        for (; j <= ct && std::getline(ss, c, ','); ++j) {}
        char* end = nullptr;
        t01[got] = j > ct ? std::strtod(c.c_str(), &end) : 0.0;
        if (j <= ct || end == c.c_str() || !std::isfinite(t01[got]))
          throw BadInput(csv + ":" + std::to_string(no) + ": column 't' is '" + c + "'; expected a finite number");
        ++got;
      }
      if (got < 2) throw BadInput(csv + ": fewer than 2 samples; a pre-filter needs the sample rate (give --rate)");
      rate = 1.0 / (t01[1] - t01[0]);
      if (!(rate > 0) || !std::isfinite(rate))
        throw BadInput(csv + ": the first two samples give t1 - t0 = " + std::to_string(t01[1] - t01[0]) +
                       " s; expected increasing time (or give --rate)");
      in.clear();
      in.seekg(data);
    }
    for (int c = 0; c < K; ++c)
      if (const auto& f = ch.filters[static_cast<std::size_t>(c)])
        filters[static_cast<std::size_t>(c)] = std::make_unique<mbcd::BiquadFilter>(f->config(rate), n);

    // ---- the control loop: one observer step and one detector step per sample
    mbcd::Vector q(n), qd(n), tau(n), qdd = mbcd::Vector::Zero(n), qd_prev(n), command(use_command ? n : 0);
    mbcd::Matrix tau_d(K, n);  // row c: channel c's estimate, N*m
    std::vector<double> row(header.size());
    double t_prev = 0.0;
    long k = 0, events = 0;
    bool latched = false;
    while (std::getline(in, line)) {
      ++line_no;
      std::stringstream ss(line);
      std::string c;
      std::size_t j = 0;
      for (; j < row.size() && std::getline(ss, c, ','); ++j) {
        char* end = nullptr;
        row[j] = std::strtod(c.c_str(), &end);
        // a field that is not a number, or NaN/inf, must not reach the observer as a silent 0
        if (end == c.c_str() || !std::isfinite(row[j]))
          throw BadInput(csv + ":" + std::to_string(line_no) + ": column '" + header[j] + "' is '" + c +
                         "'; expected a finite number");
      }
      if (j != row.size())
        throw BadInput(csv + ":" + std::to_string(line_no) + ": " + std::to_string(j) + " fields; expected " +
                       std::to_string(row.size()));
      for (int i = 0; i < n; ++i) {
        q[i] = row[cq[i]];
        qd[i] = row[cqd[i]];
        tau[i] = row[ctau[i]];
        if (use_command) command[i] = command_gain[i] * row[cit[i]];
      }
      const double t = row[ct];
      const double dt = k == 0 ? 0.0 : t - t_prev;  // first call initialises (estimate 0)
      if (k > 0) qdd = (qd - qd_prev) / dt;          // causal backward difference, rad/s^2
      qd_prev = qd;
      for (int c = 0; c < K; ++c) {
        const auto u = static_cast<std::size_t>(c);
        const mbcd::Vector& est = observers[u]->step(q, qd, tau, dt);
        // a filtered channel's bounds were fitted on the filtered estimate (first sample: steady state)
        tau_d.row(c) = (filters[u] ? filters[u]->step(est) : est).transpose();
      }
      const mbcd::DetectionStatus s = use_command ? detector.step(tau_d, qd, qdd, command, t)
                                                  : detector.step(tau_d, qd, qdd, t);
      if (s == mbcd::DetectionStatus::kDetected) {
        const mbcd::DetectionEvent& e = detector.event();
        ++events;
        latched = true;
        std::printf("event t=%.6f sample=%ld channel=%d first_joint=%d joints=", e.time, k, e.channel,
                    e.first_joint + 1);
        bool first = true;
        for (int i = 0; i < n; ++i)
          if (e.joint_crossed_at_event(i)) {
            std::printf(first ? "%d" : ",%d", i + 1);
            first = false;
          }
        std::printf(" tau_d=");
        for (int i = 0; i < n; ++i) std::printf(i ? ",%.3f" : "%.3f", tau_d(e.channel, i));
        std::printf("\n");
      } else if (latched && s != mbcd::DetectionStatus::kHeldNonFinite && !detector.any_beyond()) {
        detector.reset();  // back inside every bound: re-arm for the next excursion
        latched = false;
      }
      t_prev = t;
      ++k;
    }
    std::printf("summary samples=%ld events=%ld\n", k, events);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
