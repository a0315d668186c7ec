// NDOB per-step terms and step (issue 15's fused pass): on random states,
//  * M(q) and h = C(q, qd) qd + g(q) of the one-pass kernel (cpp/src/mass_nle.cpp) equal
//    mbcd::mass_matrix and mbcd::coriolis + mbcd::gravity (Pinocchio's crba and rnea);
//  * the observer's step equals an independent implicit-Euler step of eq. 18 written with the
//    explicit gain L = Y M^-1: z_k = (I + dt L)^-1 (z_{k-1} + dt L (C qd + F + g - tau - psi)).
// On the UR10e (6 joints: the fixed-size path) and on a 5-joint chain with x, y, -y, unaligned
// and z axes (the generic path and the general joint rotation).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include <Eigen/Dense>

#include "../src/detail/mass_nle.hpp"
#include "mbcd/dynamics.hpp"
#include "mbcd/observers/all.hpp"

#include "check.hpp"
#include "test_models.hpp"

using mbcd::Matrix;
using mbcd::Vector;

namespace {

std::string link(int i, double m, double cx, double cy, double cz) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "<link name='l%d'><inertial><origin xyz='%g %g %g' rpy='0.1 -0.2 0.3'/><mass value='%g'/>"
                "<inertia ixx='%g' ixy='0.002' ixz='-0.001' iyy='%g' iyz='0.003' izz='%g'/></inertial></link>",
                i, cx, cy, cz, m, 0.05 * m, 0.04 * m, 0.03 * m);
  return buf;
}

std::string joint(int i, const char* axis, const char* xyz, const char* rpy) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "<joint name='j%d' type='revolute'><parent link='l%d'/><child link='l%d'/>"
                "<origin xyz='%s' rpy='%s'/><axis xyz='%s'/><limit lower='-3' upper='3' effort='100' "
                "velocity='3'/></joint>",
                i + 1, i, i + 1, xyz, rpy, axis);
  return buf;
}

// 5 revolute joints about x, y, -y, an unaligned axis and z, links with offset, rotated inertias.
mbcd::Model odd_chain() {
  std::string x = "<robot name='odd'><link name='l0'/>";
  const char* axes[5] = {"1 0 0", "0 1 0", "0 -1 0", "0.6 0 0.8", "0 0 1"};
  const char* xyz[5] = {"0 0 0.1", "0.05 0.2 0.3", "0.4 0 -0.05", "0 0.3 0.1", "0.1 0.1 0.2"};
  const char* rpy[5] = {"0 0 0", "0.3 0 0.1", "0 0.5 0", "-0.2 0.1 0.4", "0 0 1.2"};
  for (int i = 0; i < 5; ++i) {
    x += link(i + 1, 4.0 - 0.5 * i, 0.02 * i, 0.1, -0.03 * i);
    x += joint(i, axes[i], xyz[i], rpy[i]);
  }
  x += "</robot>";
  return mbcd::Model::from_urdf_string(x, "odd_chain");
}

double rel(const Matrix& a, const Matrix& b) { return (a - b).cwiseAbs().maxCoeff() / std::max(1e-300, b.cwiseAbs().maxCoeff()); }

void check_terms(const mbcd::Model& model, const char* name) {
  const int n = model.nv();
  mbcd::Data data(model), ref(model);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  Matrix M(n, n), Mr(n, n);
  Vector h(n), c(n), g(n);
  double eM = 0, eh = 0;
  for (int t = 0; t < 2000; ++t) {
    Vector q(n), qd(n);
    for (int i = 0; i < n; ++i) {
      q[i] = 3.14159 * U(rng);
      qd[i] = 3.0 * U(rng);
    }
    mbcd::detail::mass_matrix_nle(model, data, q, qd, M, h);
    mbcd::mass_matrix(model, ref, q, Mr);
    mbcd::coriolis(model, ref, q, qd, c);
    mbcd::gravity(model, ref, q, g);
    eM = std::max(eM, rel(M, Mr));
    eh = std::max(eh, rel(h, c + g));
    CHECKF((M - M.transpose()).cwiseAbs().maxCoeff() == 0.0, "%s: M not exactly symmetric", name);
  }
  std::printf("%s: fused M max rel err %.3g, h = C qd + g max rel err %.3g\n", name, eM, eh);
  CHECKF(eM <= 1e-12, "%s: M differs from mass_matrix by %g (relative)", name, eM);
  CHECKF(eh <= 1e-12, "%s: h differs from coriolis + gravity by %g (relative)", name, eh);
}

void check_step(const mbcd::Model& model, const char* name) {
  const int n = model.nv();
  mbcd::Data ref(model);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-1.0, 1.0), D(1e-4, 1e-2);
  Matrix B(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) B(i, j) = U(rng);
  const Matrix Ys[2] = {Matrix::Identity(n, n) * 200.0, 50.0 * B * B.transpose() + 10.0 * Matrix::Identity(n, n)};
  double worst = 0;
  for (const Matrix& Y : Ys) {
    mbcd::NonlinearDisturbanceObserver obs(model, {Y});
    Matrix M(n, n);
    Vector c(n), g(n), f(n), z(n);
    for (int seq = 0; seq < 200; ++seq) {
      obs.reset();
      for (int k = 0; k < 20; ++k) {
        Vector q(n), qd(n), tau(n);
        for (int i = 0; i < n; ++i) {
          q[i] = 3.14159 * U(rng);
          qd[i] = 3.0 * U(rng);
          tau[i] = 150.0 * U(rng);
        }
        const double dt = D(rng);
        const Vector est = obs.step(q, qd, tau, dt);
        const Vector psi = Y * qd;
        if (k == 0) {
          z = -psi;  // section 3.1.1: the estimate starts at 0
        } else {
          mbcd::mass_matrix(model, ref, q, M);
          mbcd::coriolis(model, ref, q, qd, c);
          mbcd::gravity(model, ref, q, g);
          mbcd::friction(model, qd, f);
          const Matrix L = Y * M.inverse();
          const Matrix I = Matrix::Identity(n, n);
          z = (I + dt * L).partialPivLu().solve(z + dt * L * (c + f + g - tau - psi));
        }
        const Vector expect = z + psi;
        const double e = (est - expect).cwiseAbs().maxCoeff() / std::max(1.0, expect.cwiseAbs().maxCoeff());
        worst = std::max(worst, e);
      }
    }
  }
  std::printf("%s: NDOB step vs explicit-gain eq. 18, max rel err %.3g\n", name, worst);
  CHECKF(worst <= 1e-9, "%s: NDOB step differs from eq. 18 by %g (relative)", name, worst);
}

}  // namespace

int main() {
  mbcd::Model ur = mbcd::Model::from_urdf_file(MBCD_SOURCE_DIR "/src/mbcd/robots/ur10e.urdf");
  check_terms(ur, "ur10e");
  mbcd_test::add_rotor_and_friction(ur);
  check_terms(ur, "ur10e+rotor");
  check_step(ur, "ur10e+rotor");
  mbcd::Model odd = odd_chain();
  mbcd_test::add_rotor_and_friction(odd);
  check_terms(odd, "odd_chain");
  check_step(odd, "odd_chain");
  if (::mbcd_test::failures()) std::fprintf(stderr, "%d failure(s)\n", ::mbcd_test::failures());
  return ::mbcd_test::failures() ? 1 : 0;
}
