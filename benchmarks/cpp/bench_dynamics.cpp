// Per-call cost of the dynamics terms on the bundled UR10e (C++ side of
// benchmarks/dynamics.py). Prints one JSON object: {"M": us, ...}.
#include <chrono>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "mbcd/dynamics.hpp"

namespace {

template <class F>
double us_per_call(F&& f, int reps) {
  for (int i = 0; i < reps / 10; ++i) f(i);  // warm-up
  double best = 1e300;
  for (int round = 0; round < 5; ++round) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < reps; ++i) f(i);
    const auto t1 = std::chrono::steady_clock::now();
    best = std::min(best, std::chrono::duration<double, std::micro>(t1 - t0).count() / reps);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string urdf = argc > 1 ? argv[1] : MBCD_SOURCE_DIR "/src/mbcd/robots/ur10e.urdf";
  const int reps = argc > 2 ? std::stoi(argv[2]) : 200000;
  mbcd::Model model = mbcd::Model::from_urdf_file(urdf);
  mbcd::Data data(model);
  const int n = model.nv();
  const int K = 1024;  // a pool of random states, cycled, so the branch predictor sees real data
  std::mt19937 gen(1);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  std::vector<Eigen::VectorXd> Q(K, Eigen::VectorXd(n)), QD(K, Eigen::VectorXd(n)), QDD(K, Eigen::VectorXd(n));
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < n; ++i) {
      Q[k][i] = U(gen);
      QD[k][i] = U(gen);
      QDD[k][i] = U(gen);
    }
  Eigen::VectorXd out(n);
  Eigen::MatrixXd M(n, n), Y(n, 14 * n);
  double sink = 0;
  const double t_M = us_per_call([&](int i) { mbcd::mass_matrix(model, data, Q[i % K], M); sink += M(0, 0); }, reps);
  const double t_ctqd = us_per_call([&](int i) { mbcd::coriolis_transpose_qd(model, data, Q[i % K], QD[i % K], out); sink += out[0]; }, reps);
  const double t_ctqd_fd = us_per_call([&](int i) { mbcd::coriolis_transpose_qd_fd(model, data, Q[i % K], QD[i % K], out); sink += out[0]; }, reps / 10);
  const double t_g = us_per_call([&](int i) { mbcd::gravity(model, data, Q[i % K], out); sink += out[0]; }, reps);
  const double t_p = us_per_call([&](int i) { mbcd::momentum(model, data, Q[i % K], QD[i % K], out); sink += out[0]; }, reps);
  const double t_id = us_per_call([&](int i) { mbcd::inverse_dynamics(model, data, Q[i % K], QD[i % K], QDD[i % K], out); sink += out[0]; }, reps);
  const double t_Y = us_per_call([&](int i) { mbcd::regressor(model, data, Q[i % K], QD[i % K], QDD[i % K], Y); sink += Y(0, 0); }, reps);
  Eigen::VectorXd o2(n), o3(n);
  const double t_fused = us_per_call([&](int i) { mbcd::momentum_terms(model, data, Q[i % K], QD[i % K], out, o2, o3); sink += out[0] + o2[0] + o3[0]; }, reps);
  const double t_F = us_per_call([&](int i) { mbcd::friction(model, QD[i % K], out); sink += out[0]; }, reps);
  std::printf(
      "{\"M\": %.4f, \"coriolis_transpose_qd\": %.4f, \"coriolis_transpose_qd_eq37\": %.4f, \"g\": %.4f, "
      "\"momentum\": %.4f, \"inverse_dynamics\": %.4f, \"regressor\": %.4f, \"friction\": %.4f, "
      "\"momentum_terms\": %.4f, \"n\": %d, "
      "\"sink\": %g}\n",
      t_M, t_ctqd, t_ctqd_fd, t_g, t_p, t_id, t_Y, t_F, t_fused, n, sink);
  return 0;
}
