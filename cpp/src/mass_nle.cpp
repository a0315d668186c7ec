// M(q) and h = C(q, qd) qd + g(q) in one pass (see detail/mass_nle.hpp).
//
// Why: the NDOB needs M for its implicit-Euler solve and h = C qd + g for its input
// (eq. 18); Pinocchio's crba and nonLinearEffects each redo the joint sines/cosines and
// placements and dispatch every joint through a variant visitor. Here both run on the
// same world-frame quantities (RNEA in base coordinates, Featherstone 2008 sec. 5.3):
//   S_i = X_{0<-i} [0; axis_i],  v_i = v_{i-1} + S_i qd_i,
//   a_i = a_{i-1} + v_i x S_i qd_i   (qdd = 0; a_0 = -gravity folds in g),
//   f_i = I_i a_i + v_i x* I_i v_i,  h_i = S_i . sum_{k >= i} f_k,
//   M_{ji} = S_j . (Ic_i S_i) for j <= i,  Ic_i = sum_{k >= i} I_k (world-frame composite inertia).
// Only Pinocchio's spatial types are used (no algorithm header).
#include "detail/mass_nle.hpp"

#include "detail/impl.hpp"  // Pinocchio model/data, spatial types, SINCOS, toRotationMatrix

namespace mbcd::detail {

void mass_matrix_nle(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                     MatrixRef M, VectorRef h) noexcept {
  const auto& mi = model.impl();
  const auto& m = mi.pin;
  auto& d = data.impl().pin;
  const int n = m.nv;
  using Motion = pinocchio::Motion;
  const Motion minus_g = -m.gravity;
  // Forward: placement, S_i (stored in d.J), v_i, a_i, body inertia and wrench, in the world frame.
  for (int i = 1; i <= n; ++i) {
    const int k = i - 1;  // serial chain: parent of joint i is i - 1 (make_impl checks it)
    double s, c;
    pinocchio::SINCOS(q[k], &s, &c);
    const Eigen::Vector3d& axis = mi.axes[static_cast<std::size_t>(k)];
    const pinocchio::SE3& Xp = m.jointPlacements[i];
    Eigen::Matrix3d Rl;  // rotation of joint frame i in its parent's: Xp.R * R(axis, q)
    if (axis.x() == 0.0 && axis.y() == 0.0 && axis.z() == 1.0) {
      Rl.col(0) = c * Xp.rotation().col(0) + s * Xp.rotation().col(1);
      Rl.col(1) = c * Xp.rotation().col(1) - s * Xp.rotation().col(0);
      Rl.col(2) = Xp.rotation().col(2);
    } else {
      Eigen::Matrix3d Rj;
      pinocchio::toRotationMatrix(axis, c, s, Rj);
      Rl.noalias() = Xp.rotation() * Rj;
    }
    pinocchio::SE3& oMi = d.oMi[i];
    if (k > 0) {
      const pinocchio::SE3& oMp = d.oMi[i - 1];
      oMi.rotation().noalias() = oMp.rotation() * Rl;
      oMi.translation().noalias() = oMp.rotation() * Xp.translation();
      oMi.translation() += oMp.translation();
    } else {
      oMi.rotation() = Rl;
      oMi.translation() = Xp.translation();
    }
    const Eigen::Vector3d a = oMi.rotation() * axis;
    auto Sk = d.J.col(k);
    Sk.tail<3>() = a;
    Sk.head<3>() = oMi.translation().cross(a);
    const Motion vJ(Sk.head<3>() * qd[k], a * qd[k]);
    if (k > 0) {
      d.ov[i] = d.ov[i - 1] + vJ;
      d.oa[i] = d.oa[i - 1] + d.ov[i].cross(vJ);
    } else {
      d.ov[i] = vJ;
      d.oa[i] = minus_g;  // v_0 = 0: no velocity-product term
    }
    d.oYcrb[i] = oMi.act(m.inertias[i]);
    d.of[i] = d.oYcrb[i] * d.oa[i] + d.oYcrb[i].vxiv(d.ov[i]);
  }
  // Backward: h_i = S_i . (subtree wrench), M_{ji} = S_j . (Ic_i S_i), then hand both to the parent.
  for (int i = n; i >= 1; --i) {
    const int k = i - 1;
    const auto Sk = d.J.col(k);
    h[k] = Sk.dot(d.of[i].toVector());
    const pinocchio::Force F = d.oYcrb[i] * Motion(Sk);
    const auto Fv = F.toVector();
    for (int j = 0; j <= k; ++j) {
      const double mjk = d.J.col(j).dot(Fv);
      M(j, k) = mjk;
      M(k, j) = mjk;
    }
    if (k > 0) {
      d.oYcrb[i - 1] += d.oYcrb[i];
      d.of[i - 1] += d.of[i];
    }
  }
  // Rotor inertia J on the diagonal (what Pinocchio's crba adds as model.armature).
  M.diagonal() += m.armature;
}

}  // namespace mbcd::detail
