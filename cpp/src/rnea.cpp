// Inverse dynamics, C qd, friction, and the finite-difference C^T qd of eq. 37:
// everything built on Pinocchio's RNEA.
#include <pinocchio/algorithm/rnea.hpp>

#include <cmath>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void friction(const Model& model, const ConstVectorRef& qd, VectorRef f) noexcept {
  const auto& m = model.impl();
  // The one friction model (Model docs): inverse dynamics, the observers' momentum input
  // and the direct estimate all come here.
  for (Eigen::Index i = 0; i < qd.size(); ++i) {
    const double s = detail::friction_sign(qd[i], m.sign_kind, m.sign_velocity[i]);
    double fi = m.fv[i] * qd[i] + m.fc[i] * s + m.fo[i];
    if (m.stribeck[static_cast<std::size_t>(i)]) {
      const double r = qd[i] / m.vst[i];
      fi += (m.fs[i] - m.fc[i]) * std::exp(-r * r) * s;
    }
    f[i] = fi;
  }
}

void friction(const Model& model, const ConstVectorRef& qd, const ConstVectorRef& tau, VectorRef f) noexcept {
  friction(model, qd, f);
  const auto& m = model.impl();
  if (!m.load_friction) return;
  for (Eigen::Index i = 0; i < qd.size(); ++i) {
    f[i] += m.mu[i] * std::abs(tau[i]) * detail::friction_sign(qd[i], m.sign_kind, m.sign_velocity[i]);
  }
}

void inverse_dynamics(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                      const ConstVectorRef& qdd, VectorRef tau) noexcept {
  auto& d = data.impl();
  // Pinocchio's rnea includes armature * qdd, i.e. the reflected rotor inertia J.
  tau = pinocchio::rnea(model.impl().pin, d.pin, q, qd, qdd);
  friction(model, qd, d.tau_friction);
  tau += d.tau_friction;
  const auto& m = model.impl();
  if (!m.load_friction) return;
  // tau = x + mu |tau| s: with mu |s| < 1, tau has the sign of x and tau = x / (1 - mu s sign(x)).
  for (Eigen::Index i = 0; i < tau.size(); ++i) {
    const double s = detail::friction_sign(qd[i], m.sign_kind, m.sign_velocity[i]);
    const double x = tau[i];
    tau[i] = x / (1.0 - m.mu[i] * s * (x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0)));
  }
}

void coriolis(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
              VectorRef c) noexcept {
  auto& d = data.impl();
  c = pinocchio::rnea(model.impl().pin_no_gravity, d.pin, q, qd, d.zeros);
}

void coriolis_transpose_qd_fd(const Model& model, Data& data, const ConstVectorRef& q,
                              const ConstVectorRef& qd, VectorRef out, double step) noexcept {
  auto& d = data.impl();
  const auto& m0 = model.impl().pin_no_gravity;
  // M_dot qd = sum_i qd_i * dM/dq_i qd, with dM/dq_i qd = d/dq_i rnea_0(q, 0, qd) (eqs. 36-37).
  out.setZero();
  d.q_shift = q;
  const double inv = 1.0 / (2.0 * step);
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    if (qd[i] == 0.0) continue;
    d.q_shift[i] = q[i] + step;
    d.tmp_a = pinocchio::rnea(m0, d.pin, d.q_shift, d.zeros, qd);
    d.q_shift[i] = q[i] - step;
    d.tmp_b = pinocchio::rnea(m0, d.pin, d.q_shift, d.zeros, qd);
    d.q_shift[i] = q[i];
    out.noalias() += (qd[i] * inv) * (d.tmp_a - d.tmp_b);
  }
  // C^T qd = M_dot qd - C qd.
  out.noalias() -= pinocchio::rnea(m0, d.pin, q, qd, d.zeros);
}

}  // namespace mbcd
