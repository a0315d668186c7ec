// Analytic C(q, qd)^T qd in O(n).
//
// Why: every momentum-type observer needs C^T qd (eq. 23), and forming C with
// Pinocchio's computeCoriolisMatrix costs more than the whole observer budget.
// Because M_dot = C + C^T, Lagrange's equations give C^T qd = dT/dq, the gradient
// of the kinetic energy T = 1/2 sum_k v_k . (I_k v_k) (spatial twists v_k and
// inertias I_k, all in one frame). Joint i moves every body k of its subtree:
// dv_k/dq_i = S_i x (v_k - v_i) and dI_k/dq_i = S_i x* I_k - I_k S_i x. The two
// contributions cancel except for
//   dT/dq_i = -S_i . (v_i x* H_i),   H_i = sum_{k in subtree(i)} I_k v_k,
// (x* is the dual cross product of a motion and a force), so one forward pass of
// velocities and one backward pass summing momenta suffice. Rotor inertia does
// not depend on q and adds nothing.
#include <pinocchio/algorithm/kinematics.hpp>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void coriolis_transpose_qd(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                           VectorRef out) noexcept {
  const auto& mi = model.impl();
  const auto& m = mi.pin;
  auto& d = data.impl();
  pinocchio::forwardKinematics(m, d.pin, q, qd);
  const int nj = m.njoints;
  for (int i = 1; i < nj; ++i) {
    const pinocchio::Force h = m.inertias[i] * d.pin.v[i];
    d.momentum_sum[i] = h;
  }
  for (int i = nj - 1; i >= 1; --i) {
    // S_i is [0; axis] (Pinocchio orders [linear; angular]), so S_i . f = axis . f.angular().
    out[i - 1] = -mi.axes[i - 1].dot(d.pin.v[i].cross(d.momentum_sum[i]).angular());
    const auto parent = m.parents[i];
    if (parent > 0) d.momentum_sum[parent] += d.pin.liMi[i].act(d.momentum_sum[i]);
  }
}

void momentum_terms(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                    VectorRef p, VectorRef ctqd, VectorRef g) noexcept {
  const auto& mi = model.impl();
  const auto& m = mi.pin;
  auto& d = data.impl();
  pinocchio::forwardKinematics(m, d.pin, q, qd);
  const int nj = m.njoints;
  // Gravity as RNEA sees it: every body accelerates by -g, so its wrench is I_k (-X_{k<-0} g).
  const pinocchio::Motion minus_g = -m.gravity;
  for (int i = 1; i < nj; ++i) {
    d.momentum_sum[i] = m.inertias[i] * d.pin.v[i];
    d.gravity_sum[i] = m.inertias[i] * d.pin.oMi[i].actInv(minus_g);
  }
  for (int i = nj - 1; i >= 1; --i) {
    const auto& axis = mi.axes[i - 1];
    p[i - 1] = axis.dot(d.momentum_sum[i].angular()) + m.armature[i - 1] * qd[i - 1];
    ctqd[i - 1] = -axis.dot(d.pin.v[i].cross(d.momentum_sum[i]).angular());
    g[i - 1] = axis.dot(d.gravity_sum[i].angular());
    const auto parent = m.parents[i];
    if (parent > 0) {
      d.momentum_sum[parent] += d.pin.liMi[i].act(d.momentum_sum[i]);
      d.gravity_sum[parent] += d.pin.liMi[i].act(d.gravity_sum[i]);
    }
  }
}

}  // namespace mbcd
