// C++ unit test of the dynamics core on the bundled UR10e: Y*pi equals the inverse
// dynamics, analytic and finite-difference C^T qd agree, p = M qd, and no call
// allocates on the heap after setup.
#include <Eigen/Dense>
#include <random>

#include "alloc_counter.hpp"
#include "check.hpp"
#include "mbcd/dynamics.hpp"

int main() {
  mbcd::Model model = mbcd::Model::from_urdf_file(MBCD_SOURCE_DIR "/src/mbcd/robots/ur10e.urdf");
  const int n = model.nv();
  CHECK(n == 6);
  Eigen::VectorXd pi = model.standard_parameters();
  for (int j = 0; j < n; ++j) {
    pi[14 * j + mbcd::kRotorInertia] = 0.1 * (j + 1);
    pi[14 * j + mbcd::kViscous] = 2.0 + j;
    pi[14 * j + mbcd::kCoulomb] = 1.0 + 0.5 * j;
    pi[14 * j + mbcd::kOffset] = 0.1 * j - 0.2;
  }
  model.set_standard_parameters(pi);
  mbcd::Data data(model);

  std::mt19937 gen(42);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  Eigen::VectorXd q(n), qd(n), qdd(n), tau(n), tau_y(n), a(n), b(n), p(n), g(n), f(n);
  Eigen::VectorXd p2(n), c2(n), g2(n);
  Eigen::MatrixXd M(n, n), Y(n, 14 * n);
  for (int trial = 0; trial < 50; ++trial) {
    for (int i = 0; i < n; ++i) {
      q[i] = U(gen);
      qd[i] = U(gen);
      qdd[i] = U(gen);
    }
    const long long before = mbcd_test::allocations();
    mbcd::inverse_dynamics(model, data, q, qd, qdd, tau);
    mbcd::regressor(model, data, q, qd, qdd, Y);
    mbcd::coriolis_transpose_qd(model, data, q, qd, a);
    mbcd::coriolis_transpose_qd_fd(model, data, q, qd, b);
    mbcd::mass_matrix(model, data, q, M);
    mbcd::momentum(model, data, q, qd, p);
    mbcd::gravity(model, data, q, g);
    mbcd::friction(model, qd, f);
    const long long before_fused = mbcd_test::allocations();
    mbcd::momentum_terms(model, data, q, qd, p2, c2, g2);
    CHECK(mbcd_test::allocations() == before_fused);
    CHECK((p2 - p).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((c2 - a).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((g2 - g).cwiseAbs().maxCoeff() < 1e-12);
    const long long used = mbcd_test::allocations() - before;
    CHECK(used == 0);

    tau_y.noalias() = Y * pi;
    CHECK((tau_y - tau).cwiseAbs().maxCoeff() < 1e-9);
    CHECK((a - b).cwiseAbs().maxCoeff() < 1e-5);
    CHECK((p - M * qd).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((M - M.transpose()).cwiseAbs().maxCoeff() == 0.0);
    // M qdd + C qd + g + F = tau, with C qd from a second rnea (no gravity)
    mbcd::coriolis(model, data, q, qd, b);
    CHECK((M * qdd + b + g + f - tau).cwiseAbs().maxCoeff() < 1e-9);
  }
  return mbcd_test::finish("test_dynamics");
}
