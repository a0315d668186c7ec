// Example: model-based collision detection as a 1 kHz controller would run it.
//
// For every row of a log in mbcd's CSV format (header t,q1..qn,qd1..qn,tau1..taun,...;
// '#' lines before the header are skipped) the program calls the momentum observer's
// step() (paper eq. 25) and a static-threshold detector's step() (section 3.4), exactly
// once per sample, with no allocation inside the loop, and prints one line per event:
//
//   event t=6.052000 sample=6052 first_joint=1 joints=1,2 tau_d=61.2,-7.9,...
//
// After an event the detector re-arms once every joint is back inside its bounds (so
// each excursion is one event; a real controller would stop the robot instead). The
// last line is "summary samples=N events=K".
//
//   collision_monitor ROBOT.urdf THRESHOLDS.txt RUN.csv [--params PARAMS.txt] [--gain L]
//
// ROBOT.urdf: kinematics and inertial parameters (e.g. the copy `mbcd export-urdf` writes
//   with the identified link inertias). A URDF has no rotor inertia or friction, so the
//   identified model (all of eq. 3) is best given with --params.
// PARAMS.txt (optional): the identified standard parameters of eq. 3, one joint per line,
//   14 numbers "Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo" (kg m^2, kg m, kg,
//   kg m^2, N*m*s/rad, N*m, N*m; inertia about the joint frame origin), plus an optional
//   line "sign_velocity V" (rad/s, smooth friction sign tanh(qd/V); 0 = exact sign) or
//   "dead_band V" (sign 0 for |qd| < V). It replaces every parameter of the URDF. (An optional
//   Stribeck term of the identified model is not read: `mbcd export-cpp` refuses such a model.)
// THRESHOLDS.txt: "lower l1 .. ln", "upper u1 .. un" (N*m) and optionally
//   "min_duration K" (consecutive samples beyond a bound, default 1) — the static bounds
//   fitted with `mbcd thresholds` / mbcd.detection.StaticThresholds for this observer.
// --gain L: momentum observer gain, 1/s, all joints (default 30).
// '#' starts a comment in both text files. Exit code 2 with a message on bad input.
//
// Both files from the JSON that `mbcd identify` and `mbcd thresholds --observer momentum`
// write (the thresholds must be static and fitted on the momentum observer; the command
// prints the --gain to use):
//   mbcd export-cpp --model model.json --thresholds thr.json --out-dir DIR
//     -> DIR/params.txt, DIR/thresholds.txt
#include <mbcd/detection/threshold.hpp>
#include <mbcd/model.hpp>
#include <mbcd/observers/momentum.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// key -> numbers of a "key v1 v2 ..." text file; lines of bare numbers go under "".
std::multimap<std::string, std::vector<double>> read_keyed(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BadInput(path + ": cannot open");
  std::multimap<std::string, std::vector<double>> out;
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
    out.emplace(key, v);
  }
  return out;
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

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> pos;
  std::string params_path;
  double gain = 30.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--params" || a == "--gain") && i + 1 < argc) {
      (a == "--params" ? params_path : pos.emplace_back()) = argv[++i];
      if (a == "--gain") {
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
    std::cerr << "usage: " << argv[0] << " ROBOT.urdf THRESHOLDS.txt RUN.csv [--params PARAMS.txt] [--gain L]\n";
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
    }
    auto t_cfg = read_keyed(thr_path);
    mbcd::StaticThresholdConfig thr;
    thr.lower = to_vector(one(t_cfg, "lower", thr_path, static_cast<std::size_t>(n)));
    thr.upper = to_vector(one(t_cfg, "upper", thr_path, static_cast<std::size_t>(n)));
    if (t_cfg.count("min_duration")) thr.min_duration = static_cast<int>(one(t_cfg, "min_duration", thr_path, 1)[0]);
    mbcd::StaticThresholdDetector detector(thr);  // validates (throws std::invalid_argument)
    mbcd::MomentumObserver observer(model, {mbcd::Vector::Constant(n, gain)});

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
    std::vector<int> cq(n), cqd(n), ctau(n);
    for (int i = 0; i < n; ++i) {
      cq[i] = col("q" + std::to_string(i + 1));
      cqd[i] = col("qd" + std::to_string(i + 1));
      ctau[i] = col("tau" + std::to_string(i + 1));
    }
    const int ct = col("t");

    // ---- the control loop: one observer step and one detector step per sample
    mbcd::Vector q(n), qd(n), tau(n);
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
      }
      const double t = row[ct];
      const double dt = k == 0 ? 0.0 : t - t_prev;  // first call initialises (estimate 0)
      const mbcd::Vector& tau_d = observer.step(q, qd, tau, dt);
      const mbcd::DetectionStatus s = detector.step(tau_d, t);
      if (s == mbcd::DetectionStatus::kDetected) {
        const mbcd::DetectionEvent& e = detector.event();
        ++events;
        latched = true;
        std::printf("event t=%.6f sample=%ld first_joint=%d joints=", e.time, k, e.first_joint + 1);
        bool first = true;
        for (int i = 0; i < n; ++i)
          if (e.joint_crossed_at_event(i)) {
            std::printf(first ? "%d" : ",%d", i + 1);
            first = false;
          }
        std::printf(" tau_d=");
        for (int i = 0; i < n; ++i) std::printf(i ? ",%.3f" : "%.3f", tau_d[i]);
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
