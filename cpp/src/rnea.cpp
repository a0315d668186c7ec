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

void inverse_dynamics(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                      const ConstVectorRef& qdd, VectorRef tau) noexcept {
  auto& d = data.impl();
  // Pinocchio's rnea includes armature * qdd, i.e. the reflected rotor inertia J.
  tau = pinocchio::rnea(model.impl().pin, d.pin, q, qd, qdd);
  friction(model, qd, d.tau_friction);
  tau += d.tau_friction;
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
