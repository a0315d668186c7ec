// C++ unit test of the dynamics core on the bundled UR10e: Y*pi equals the inverse
// dynamics, analytic and finite-difference C^T qd agree, p = M qd, and no call
// allocates on the heap after setup. Friction: the three sign kinds and the Stribeck
// term against the analytic formula, setter validation.
#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "alloc_counter.hpp"
#include "check.hpp"
#include "mbcd/dynamics.hpp"

namespace {

// The analytic friction of the Model docs, written out independently of rnea.cpp.
double sign_ref(double x, mbcd::FrictionSign kind, double v) {
  if (kind == mbcd::FrictionSign::smooth && v > 0) return std::tanh(x / v);
  if (kind == mbcd::FrictionSign::dead_band && std::fabs(x) < v) return 0.0;
  return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0);
}

template <class F>
bool throws(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument&) {
    return true;
  }
  return false;
}

void test_friction(mbcd::Model model) {
  using mbcd::FrictionSign;
  const int n = model.nv();
  const Eigen::VectorXd pi = model.standard_parameters();
  mbcd::Data data(model);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Stribeck on joints 0, 2, 5; joints 1, 3, 4 keep the linear F.
  Eigen::VectorXd fs(n), vst(n), v(n);
  fs << 3.0, nan, 0.5, nan, nan, 2.5;  // joint 2: fs < fc (a dip instead of a peak)
  vst << 0.05, 1.0, 0.2, nan, -1.0, 0.01;  // vst of joints without fs is ignored
  v << 0.01, 0.02, 0.005, 0.03, 0.001, 0.002;
  CHECK(!model.has_friction_stribeck());
  model.set_friction_stribeck(fs, vst);
  CHECK(model.has_friction_stribeck());
  CHECK(std::isnan(model.friction_stribeck_static()[1]) && std::isnan(model.friction_stribeck_velocity()[1]));
  CHECK(model.friction_stribeck_static()[5] == 2.5 && model.friction_stribeck_velocity()[5] == 0.01);

  // Velocities that hit each branch: rest, inside/outside the dead-band, the Stribeck region, fast.
  const double speeds[] = {0.0, 1e-4, -4e-3, 0.006, -0.02, 0.05, -0.3, 1.7};
  Eigen::VectorXd qd(n), f(n), q = Eigen::VectorXd::Constant(n, 0.3), qdd = Eigen::VectorXd::Constant(n, -0.7);
  Eigen::VectorXd tau(n), tau_lin(n), Yf(n);
  Eigen::MatrixXd Y(n, 14 * n);
  for (FrictionSign kind : {FrictionSign::exact, FrictionSign::smooth, FrictionSign::dead_band}) {
    model.set_friction_sign(kind, v);
    const Eigen::VectorXd vj = model.friction_sign_velocities();
    CHECK(model.friction_sign() == kind);
    for (int j = 0; j < n; ++j) CHECK(vj[j] == (kind == FrictionSign::exact ? 0.0 : v[j]));
    for (double s0 : speeds) {
      for (int j = 0; j < n; ++j) qd[j] = s0 * (j % 2 ? -1.0 : 1.0) * (1.0 + 0.1 * j);
      const long long before = mbcd_test::allocations();
      mbcd::friction(model, qd, f);
      mbcd::inverse_dynamics(model, data, q, qd, qdd, tau);
      mbcd::regressor(model, data, q, qd, qdd, Y);
      CHECK(mbcd_test::allocations() == before);
      Eigen::VectorXd stribeck_part = Eigen::VectorXd::Zero(n);
      for (int j = 0; j < n; ++j) {
        const double fv = pi[14 * j + mbcd::kViscous], fc = pi[14 * j + mbcd::kCoulomb];
        const double fo = pi[14 * j + mbcd::kOffset];
        const double s = sign_ref(qd[j], kind, vj[j]);
        double ref = fv * qd[j] + fc * s + fo;
        if (!std::isnan(fs[j])) {
          stribeck_part[j] = (fs[j] - fc) * std::exp(-(qd[j] / vst[j]) * (qd[j] / vst[j])) * s;
          ref += stribeck_part[j];
        }
        ::mbcd_test::check(std::fabs(f[j] - ref) < 1e-12, "friction == analytic", __FILE__, __LINE__,
                           "kind " + std::to_string(int(kind)) + " joint " + std::to_string(j) + " qd " +
                               std::to_string(qd[j]));
      }
      // Inverse dynamics uses the same friction(); the regressor has the linear part only.
      Yf.noalias() = Y * pi;
      CHECK((tau - Yf - stribeck_part).cwiseAbs().maxCoeff() < 1e-9);
      mbcd::Model lin = model;
      lin.clear_friction_stribeck();
      mbcd::Data dl(lin);
      mbcd::inverse_dynamics(lin, dl, q, qd, qdd, tau_lin);
      CHECK((tau - tau_lin - stribeck_part).cwiseAbs().maxCoeff() < 1e-12);
      CHECK((tau_lin - Yf).cwiseAbs().maxCoeff() < 1e-9);
    }
  }
  // Dead-band: a resting joint whose velocity flickers by less than v_db gets no +-fc.
  model.set_friction_sign(FrictionSign::dead_band, 0.01);
  qd.setConstant(-0.009);
  mbcd::friction(model, qd, f);
  for (int j = 0; j < n; ++j) {
    CHECK(std::fabs(f[j] - (pi[14 * j + mbcd::kViscous] * qd[j] + pi[14 * j + mbcd::kOffset])) < 1e-12);
  }
  // Setters validate and leave the model unchanged on error.
  const Eigen::VectorXd fs_before = model.friction_stribeck_static();
  CHECK(throws([&] { model.set_friction_sign(FrictionSign::smooth, -0.1); }));
  CHECK(throws([&] { model.set_friction_sign(FrictionSign::dead_band, nan); }));
  CHECK(throws([&] { model.set_friction_sign(FrictionSign::smooth, Eigen::VectorXd::Constant(n - 1, 0.1)); }));
  CHECK(throws([&] { model.set_friction_sign(static_cast<FrictionSign>(7), 0.1); }));
  CHECK(throws([&] { model.set_friction_sign_velocity(-1.0); }));
  CHECK(model.friction_sign() == FrictionSign::dead_band && model.friction_sign_velocities()[3] == 0.01);
  Eigen::VectorXd bad = vst;
  bad[0] = 0.0;
  CHECK(throws([&] { model.set_friction_stribeck(fs, bad); }));
  bad[0] = std::numeric_limits<double>::infinity();
  CHECK(throws([&] { model.set_friction_stribeck(fs, bad); }));
  Eigen::VectorXd bad_fs = fs;
  bad_fs[1] = std::numeric_limits<double>::infinity();
  CHECK(throws([&] { model.set_friction_stribeck(bad_fs, vst); }));
  CHECK(throws([&] { model.set_friction_stribeck(fs.head(n - 1), vst.head(n - 1)); }));
  CHECK(model.friction_stribeck_static()[0] == fs_before[0] && std::isnan(model.friction_stribeck_static()[1]));
  // The legacy scalar: smooth sign with one v_s, 0 for the other kinds.
  CHECK(model.friction_sign_velocity() == 0.0);
  model.set_friction_sign_velocity(0.02);
  CHECK(model.friction_sign() == FrictionSign::smooth && model.friction_sign_velocity() == 0.02);
  model.set_friction_sign_velocity(0.0);
  CHECK(model.friction_sign() == FrictionSign::exact);
  model.clear_friction_stribeck();
  CHECK(!model.has_friction_stribeck());
}

// Load-dependent friction: inverse dynamics solves tau = x + mu |tau| s(qd) (x: the model without
// mu), friction(qd, tau) adds mu |tau| s, no allocation, and bad mu is refused (model unchanged).
void test_load_friction(mbcd::Model model) {
  const int n = model.nv();
  mbcd::Model plain = model;
  model.set_friction_sign(mbcd::FrictionSign::smooth, 0.01);
  plain.set_friction_sign(mbcd::FrictionSign::smooth, 0.01);
  Eigen::VectorXd mu = Eigen::VectorXd::Zero(n);
  mu << 0.02, 0.08, 0.06, 0.1, 0.0, 0.3;
  CHECK(!model.has_load_friction());
  model.set_load_friction(mu);
  CHECK(model.has_load_friction() && model.load_friction() == mu);
  mbcd::Data d(model), dp(plain);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::VectorXd q(n), qd(n), qdd(n), tau(n), x(n), f(n), f0(n);
  for (int trial = 0; trial < 20; ++trial) {
    for (int j = 0; j < n; ++j) {
      q[j] = 3 * u(rng);
      qd[j] = (trial % 4 == 0) ? 0.003 * u(rng) : u(rng);
      qdd[j] = 2 * u(rng);
    }
    const long long before = mbcd_test::allocations();
    mbcd::inverse_dynamics(model, d, q, qd, qdd, tau);
    mbcd::friction(model, qd, tau, f);
    CHECK(mbcd_test::allocations() == before);
    mbcd::inverse_dynamics(plain, dp, q, qd, qdd, x);
    mbcd::friction(model, qd, f0);
    for (int j = 0; j < n; ++j) {
      const double s = sign_ref(qd[j], mbcd::FrictionSign::smooth, 0.01);
      CHECK(std::fabs(tau[j] - mu[j] * std::fabs(tau[j]) * s - x[j]) < 1e-9);
      CHECK(std::fabs(f[j] - f0[j] - mu[j] * std::fabs(tau[j]) * s) < 1e-12);
    }
  }
  Eigen::VectorXd bad = mu;
  bad[2] = 1.0;
  CHECK(throws([&] { model.set_load_friction(bad); }));
  bad[2] = std::numeric_limits<double>::quiet_NaN();
  CHECK(throws([&] { model.set_load_friction(bad); }));
  CHECK(throws([&] { model.set_load_friction(mu.head(n - 1)); }));
  CHECK(model.load_friction() == mu);
  model.clear_load_friction();
  CHECK(!model.has_load_friction() && model.load_friction().isZero(0.0));
}

}  // namespace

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
  test_friction(model);
  test_load_friction(model);
  return mbcd_test::finish("test_dynamics");
}
