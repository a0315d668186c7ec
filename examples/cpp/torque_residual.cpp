// Example: the mbcd core in a C++ program, sample by sample as a control loop would.
//
// Reads a log in mbcd's CSV format (header t,q1..qn,qd1..qn,tau1..taun,...), and
// for every sample prints the model torque M qdd + C qd + g + F (qdd by a backward
// difference of qd) next to the logged torque. Nothing allocates inside the loop.
//
//   torque_residual ROBOT.urdf RUN.csv
#include <mbcd/dynamics.hpp>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: " << argv[0] << " ROBOT.urdf RUN.csv\n";
    return 2;
  }
  try {
    const mbcd::Model model = mbcd::Model::from_urdf_file(argv[1]);
    mbcd::Data data(model);
    const int n = model.nv();
    std::ifstream in(argv[2]);
    if (!in) {
      std::cerr << argv[2] << ": cannot open\n";
      return 2;
    }
    std::string line;
    std::vector<std::string> header;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::stringstream ss(line);
      for (std::string c; std::getline(ss, c, ',');) header.push_back(c);
      break;
    }
    auto col = [&](const std::string& name) {
      for (std::size_t k = 0; k < header.size(); ++k)
        if (header[k] == name) return static_cast<int>(k);
      std::cerr << argv[2] << ": column '" << name << "' missing; expected t,q1..q" << n << ",qd1..,tau1..\n";
      std::exit(2);
    };
    std::vector<int> cq(n), cqd(n), ctau(n);
    for (int i = 0; i < n; ++i) {
      cq[i] = col("q" + std::to_string(i + 1));
      cqd[i] = col("qd" + std::to_string(i + 1));
      ctau[i] = col("tau" + std::to_string(i + 1));
    }
    const int ct = col("t");
    Eigen::VectorXd q(n), qd(n), qd_prev(n), qdd(n), tau_model(n), tau_log(n);
    std::vector<double> row(header.size());
    double t_prev = 0.0;
    long k = 0;
    double worst = 0.0;
    while (std::getline(in, line)) {
      std::stringstream ss(line);
      std::string c;
      for (std::size_t j = 0; j < row.size() && std::getline(ss, c, ','); ++j) row[j] = std::stod(c);
      for (int i = 0; i < n; ++i) {
        q[i] = row[cq[i]];
        qd[i] = row[cqd[i]];
        tau_log[i] = row[ctau[i]];
      }
      const double t = row[ct];
      if (k == 0) {
        qdd.setZero();
      } else {
        qdd = (qd - qd_prev) / (t - t_prev);
      }
      mbcd::inverse_dynamics(model, data, q, qd, qdd, tau_model);
      const double r = (tau_log - tau_model).cwiseAbs().maxCoeff();
      worst = std::max(worst, r);
      std::printf("%.6f", t);
      for (int i = 0; i < n; ++i) std::printf(",%.6f", tau_log[i] - tau_model[i]);
      std::printf("\n");
      qd_prev = qd;
      t_prev = t;
      ++k;
    }
    std::fprintf(stderr, "%ld samples, max |tau_log - tau_model| = %.6f N*m\n", k, worst);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
