// C++ tests of the disturbance observers: zero heap allocations per step (counting
// global operator new), status policies, Van Loan discretisation, and exact-model
// tracking on an analytic trajectory (tau = inverse dynamics - tau_ext, so the true
// lumped disturbance is tau_ext exactly).
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "mbcd/observers/all.hpp"

// ---- counting allocator (operator new and, on glibc, malloc: Eigen's heap)
#include "alloc_counter.hpp"

// ---- minimal assertions
#include <algorithm>
#include <cmath>

#include "check.hpp"
#include "test_models.hpp"

using mbcd::Matrix;
using mbcd::Vector;

namespace {

mbcd::Model load_model() {
  mbcd::Model model = mbcd::Model::from_urdf_file(MBCD_SOURCE_DIR "/src/mbcd/robots/ur10e.urdf");
  mbcd_test::add_rotor_and_friction(model);
  return model;
}

// Analytic trajectory q_i(t) = a_i sin(w_i t + phi_i) with its derivatives.
struct Sample {
  Vector q, qd, qdd;
};
Sample trajectory(int n, double t) {
  Sample s{Vector(n), Vector(n), Vector(n)};
  for (int i = 0; i < n; ++i) {
    const double a = 0.5 + 0.1 * i, w = 1.0 + 0.3 * i, ph = 0.2 * i;
    s.q[i] = a * std::sin(w * t + ph);
    s.qd[i] = a * w * std::cos(w * t + ph);
    s.qdd[i] = -a * w * w * std::sin(w * t + ph);
  }
  return s;
}

struct Log {
  std::vector<Vector> q, qd, tau, ext;
  double dt;
};
// tau = ID(q, qd, qdd) - tau_ext, so the lumped disturbance of eq. 13 is tau_ext.
// With load-dependent friction (Model docs) the drive's torque tau solves
// tau + tau_ext = x + mu |tau| s(qd), x the rest of eq. 1: tau = (x - e) / (1 - mu s sign(x - e)),
// written out here from the model without mu.
double sign_of(const mbcd::Model& model, int i, double qd) {
  const double v = model.friction_sign_velocities()[i];
  if (model.friction_sign() == mbcd::FrictionSign::smooth && v > 0) return std::tanh(qd / v);
  if (model.friction_sign() == mbcd::FrictionSign::dead_band && std::fabs(qd) < v) return 0.0;
  return qd > 0 ? 1.0 : (qd < 0 ? -1.0 : 0.0);
}

Log make_log(const mbcd::Model& model, int N, double dt, const std::function<double(int, double)>& ext) {
  mbcd::Model plain = model;
  plain.clear_load_friction();
  const Vector mu = model.load_friction();
  mbcd::Data data(plain);
  const int n = model.nv();
  Log log;
  log.dt = dt;
  Vector x(n);
  for (int k = 0; k < N; ++k) {
    const double t = k * dt;
    Sample s = trajectory(n, t);
    mbcd::inverse_dynamics(plain, data, s.q, s.qd, s.qdd, x);
    Vector e(n), tau(n);
    for (int i = 0; i < n; ++i) {
      e[i] = ext(i, t);
      const double r = x[i] - e[i];
      tau[i] = r / (1.0 - mu[i] * sign_of(model, i, s.qd[i]) * (r > 0 ? 1.0 : (r < 0 ? -1.0 : 0.0)));
    }
    log.q.push_back(s.q);
    log.qd.push_back(s.qd);
    log.tau.push_back(tau);
    log.ext.push_back(e);
  }
  return log;
}

struct Named {
  std::string name;
  std::unique_ptr<mbcd::Observer> obs;
};

std::vector<Named> all_observers(const mbcd::Model& model, mbcd::CoriolisMethod cm) {
  const int n = model.nv();
  std::vector<Named> v;
  v.push_back({"momentum", std::make_unique<mbcd::MomentumObserver>(
                               model, mbcd::MomentumObserver::Config{Vector::Constant(n, 50.0), cm, 1e-6})});
  mbcd::FilteredDynamicsObserver::Config fc;
  fc.cutoff = Vector::Constant(n, 50.0);
  fc.coriolis = cm;
  v.push_back({"fdyn", std::make_unique<mbcd::FilteredDynamicsObserver>(model, fc)});
  mbcd::SlidingModeObserver::Config sc;
  sc.s1 = Vector::Constant(n, 400.0);
  sc.t1 = Vector::Constant(n, 30.0);
  sc.t2 = Vector::Constant(n, 100.0);
  sc.s2 = Vector::Constant(n, 2500.0);
  sc.tanh_slope = 100.0;
  sc.coriolis = cm;
  v.push_back({"smo", std::make_unique<mbcd::SlidingModeObserver>(model, sc)});
  v.push_back({"ndob", std::make_unique<mbcd::NonlinearDisturbanceObserver>(
                           model, mbcd::NonlinearDisturbanceObserver::Config{Matrix::Identity(n, n) * 200.0})});
  mbcd::KalmanDisturbanceObserver::Config kc;
  kc.q_p = Vector::Constant(n, 1e-4);
  kc.q_omega = Vector::Constant(n, 1e4);
  kc.r_qd = Vector::Constant(n, 1e-6);
  kc.coriolis = cm;
  v.push_back({"kalman", std::make_unique<mbcd::KalmanDisturbanceObserver>(model, kc)});
  kc.g_matrix = -1.0 * Matrix::Identity(n, n);  // Gauss-Markov disturbance: dense path
  v.push_back({"kalman_gm", std::make_unique<mbcd::KalmanDisturbanceObserver>(model, kc)});
  v.push_back({"direct", std::make_unique<mbcd::DirectObserver>(
                             model, mbcd::DirectObserver::Config{Vector::Constant(n, 100.0), true})});
  return v;
}

void test_no_allocation(const mbcd::Model& model) {
  const Log log = make_log(model, 400, 1e-3, [](int i, double t) { return t > 0.1 ? 5.0 + i : 0.0; });
  for (auto cm : {mbcd::CoriolisMethod::kAnalytic, mbcd::CoriolisMethod::kFiniteDifference}) {
    auto obs = all_observers(model, cm);
    Vector nan_q = log.q[5];
    nan_q[2] = std::nan("");
    for (auto& o : obs) {
      o.obs->step(log.q[0], log.qd[0], log.tau[0], 0.0);  // initialise
      const long long before = mbcd_test::allocations();
      for (std::size_t k = 1; k < log.q.size(); ++k) {
        // mix in varying dt, a NaN sample and a bad dt
        double dt = log.dt;
        if (k % 50 == 0) dt = 1.7e-3;
        if (k == 100) {
          o.obs->step(nan_q, log.qd[k], log.tau[k], dt);
          o.obs->step(log.q[k], log.qd[k], log.tau[k], -1.0);
        }
        o.obs->step(log.q[k], log.qd[k], log.tau[k], dt);
      }
      o.obs->reset();
      o.obs->step(log.q[0], log.qd[0], log.tau[0], 0.0);
      const long long after = mbcd_test::allocations();
      CHECKF(after == before, "%s (coriolis %d): %lld heap allocations in %zu steps", o.name.c_str(),
            static_cast<int>(cm), after - before, log.q.size());
    }
  }
}

void test_tracking(const mbcd::Model& model) {
  // Step of 10 N*m on every joint at t = 0.2 s; constant dt 1 ms; after 0.3 s more
  // (>= 5 time constants of every observer configured above) the error is < 1 %.
  const double A = 10.0;
  const Log log = make_log(model, 700, 1e-3, [A](int, double t) { return t >= 0.2 ? A : 0.0; });
  for (auto& o : all_observers(model, mbcd::CoriolisMethod::kAnalytic)) {
    if (o.name == "direct" || o.name == "kalman_gm") continue;
    for (std::size_t k = 0; k < log.q.size(); ++k) o.obs->step(log.q[k], log.qd[k], log.tau[k], log.dt);
    const double err = (o.obs->estimate() - log.ext.back()).cwiseAbs().maxCoeff();
    CHECKF(err < 0.01 * A, "%s: error %.4g N*m after the step", o.name.c_str(), err);
  }
}

void test_policies(const mbcd::Model& model) {
  const int n = model.nv();
  const Log log = make_log(model, 10, 1e-3, [](int, double) { return 0.0; });
  mbcd::MomentumObserver m(model, {Vector::Constant(n, 20.0)});
  CHECKF(m.status() == mbcd::StepStatus::kNotStarted, "status before the first call");
  Vector q = log.q[0];
  q[0] = std::nan("");
  m.step(q, log.qd[0], log.tau[0], 1e-3);
  CHECKF(m.status() == mbcd::StepStatus::kHeldNonFinite && !m.initialized(), "NaN before init");
  const Vector& r0 = m.step(log.q[0], log.qd[0], log.tau[0], 1e-3);
  CHECKF(m.status() == mbcd::StepStatus::kInitialized && r0.isZero(0.0), "first call gives 0");
  m.step(log.q[1], log.qd[1], log.tau[1], 1e-3);
  const Vector held = m.estimate();
  m.step(q, log.qd[2], log.tau[2], 1e-3);
  CHECKF(m.status() == mbcd::StepStatus::kHeldNonFinite && m.estimate() == held, "NaN holds the estimate");
  m.step(log.q[2], log.qd[2], log.tau[2], 0.0);
  CHECKF(m.status() == mbcd::StepStatus::kHeldBadDt && m.estimate() == held, "dt = 0 holds");
  m.step(log.q[2], log.qd[2], log.tau[2], 1e-3);
  CHECKF(m.status() == mbcd::StepStatus::kOk, "valid sample after a held one");
  bool threw = false;
  try {
    mbcd::MomentumObserver bad(model, {Vector::Constant(n, -1.0)});
  } catch (const std::invalid_argument&) {
    threw = true;
  }
  CHECKF(threw, "negative gain is rejected");
}

void test_van_loan(const mbcd::Model& model) {
  const int n = model.nv();
  mbcd::KalmanDisturbanceObserver::Config kc;
  kc.q_p = Vector::LinSpaced(n, 0.1, 0.6);
  kc.q_omega = Vector::LinSpaced(n, 10.0, 60.0);
  kc.r_qd = Vector::Constant(n, 1e-6);
  kc.dt = 2e-3;
  mbcd::KalmanDisturbanceObserver k(model, kc);
  const double dt = kc.dt;
  Matrix phi = Matrix::Identity(2 * n, 2 * n);
  phi.topRightCorner(n, n) = dt * Matrix::Identity(n, n);
  Matrix Q = Matrix::Zero(2 * n, 2 * n);
  for (int i = 0; i < n; ++i) {
    Q(i, i) = kc.q_p[i] * dt + kc.q_omega[i] * dt * dt * dt / 3.0;
    Q(i, n + i) = Q(n + i, i) = kc.q_omega[i] * dt * dt / 2.0;
    Q(n + i, n + i) = kc.q_omega[i] * dt;
  }
  CHECKF((k.phi() - phi).cwiseAbs().maxCoeff() < 1e-14, "Phi of the random walk");
  CHECKF((k.q_discrete() - Q).cwiseAbs().maxCoeff() < 1e-12 * Q.cwiseAbs().maxCoeff(), "Van Loan Q_d: err %g",
        (k.q_discrete() - Q).cwiseAbs().maxCoeff());
  // expm of a scalar-like matrix against exp()
  Matrix a = Matrix::Identity(3, 3) * -3.7, out(3, 3), w1(3, 3), w2(3, 3);
  mbcd::detail::expm_taylor(a, out, w1, w2, 16);
  CHECKF(std::abs(out(0, 0) - std::exp(-3.7)) < 1e-14, "expm: %g vs %g", out(0, 0), std::exp(-3.7));
}

void test_coriolis_options(const mbcd::Model& model) {
  const int n = model.nv();
  const Log log = make_log(model, 300, 1e-3, [](int i, double t) { return std::sin(3 * t + i); });
  mbcd::MomentumObserver a(model, {Vector::Constant(n, 30.0), mbcd::CoriolisMethod::kAnalytic});
  mbcd::MomentumObserver b(model, {Vector::Constant(n, 30.0), mbcd::CoriolisMethod::kFiniteDifference});
  double err = 0;
  for (std::size_t k = 0; k < log.q.size(); ++k) {
    const Vector ra = a.step(log.q[k], log.qd[k], log.tau[k], log.dt);
    const Vector& rb = b.step(log.q[k], log.qd[k], log.tau[k], log.dt);
    err = std::max(err, (ra - rb).cwiseAbs().maxCoeff());
  }
  CHECKF(err < 1e-6, "C^T qd analytic vs eq. 37 in the momentum observer: %g N*m", err);
}

}  // namespace

int main() {
  const mbcd::Model model = load_model();
  test_no_allocation(model);
  test_tracking(model);
  test_policies(model);
  test_van_loan(model);
  test_coriolis_options(model);
  // Load-dependent friction (mu |tau| s on joints 2-3): every observer subtracts it at its measured
  // tau, allocation-free, and still tracks the step; without the term the estimate is off by it.
  mbcd::Model with_mu = model;
  Vector mu = Vector::Zero(model.nv());
  mu[1] = 0.08;
  mu[2] = 0.06;
  with_mu.set_load_friction(mu);
  test_no_allocation(with_mu);
  test_tracking(with_mu);
  {
    const Log log = make_log(with_mu, 700, 1e-3, [](int, double) { return 0.0; });
    mbcd::MomentumObserver own(with_mu, {Vector::Constant(model.nv(), 50.0)}), plain(model, {Vector::Constant(model.nv(), 50.0)});
    double e_own = 0.0, e_plain = 0.0;
    for (std::size_t k = 0; k < log.q.size(); ++k) {
      own.step(log.q[k], log.qd[k], log.tau[k], log.dt);
      plain.step(log.q[k], log.qd[k], log.tau[k], log.dt);
      if (k > 200) {
        e_own = std::max(e_own, own.estimate().cwiseAbs().maxCoeff());
        e_plain = std::max(e_plain, plain.estimate().cwiseAbs().maxCoeff());
      }
    }
    CHECKF(e_own < 0.01 && e_plain > 0.5, "load friction: |tau_d| %.4g (own model), %.4g (model without mu)", e_own,
           e_plain);
  }
  if (::mbcd_test::failures()) {
    std::fprintf(stderr, "%d check(s) failed\n", ::mbcd_test::failures());
    return 1;
  }
  std::printf("test_observers: all checks passed\n");
  return 0;
}
