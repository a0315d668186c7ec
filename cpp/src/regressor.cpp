// Regressor Y(q, qd, qdd) of eq. 2 for the parameter order of eq. 3.
//
// Why not pinocchio::computeJointTorqueRegressor: it carries each body's full
// 6x10 wrench regressor back to the root through every ancestor. Here the
// (few) joint axes are moved instead: with A_j the 6x10 body regressor of link j
// (its wrench is A_j pi_j, in frame j) and S_i the motion subspace of joint i,
//   Y(i, block j) = (X_{j<-i} S_i)^T A_j   for every j >= i,
// one 6-vector transform and one 1x6 * 6x10 product per pair (i, j).
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void regressor(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
               const ConstVectorRef& qdd, MatrixRef Y) noexcept {
  const auto& mi = model.impl();
  const auto& m = mi.pin;
  auto& d = data.impl();
  pinocchio::forwardKinematics(m, d.pin, q, qd, qdd);
  // Body regressor columns are in Pinocchio's parameter order (detail::kFromPinocchio maps them).
  const int n = m.nv;
  Y.setZero();
  // Joint axes in the world frame: S_i^w = oMi[i] S_i.
  for (int i = 0; i < n; ++i) {
    d.axes_world[i] = d.pin.oMi[i + 1].act(pinocchio::Motion(Eigen::Vector3d::Zero(), mi.axes[i]));
  }
  const pinocchio::Motion gravity_world = m.gravity;
  for (int j = 0; j < n; ++j) {
    // Body acceleration with gravity folded in, as RNEA does (a_0 = -g).
    const pinocchio::Motion a_g = d.pin.a[j + 1] - d.pin.oMi[j + 1].actInv(gravity_world);
    const Eigen::Matrix<double, 6, 10> A = pinocchio::bodyRegressor(d.pin.v[j + 1], a_g);
    const Eigen::Index c = kParametersPerJoint * j;
    for (int i = 0; i <= j; ++i) {
      const Eigen::Matrix<double, 6, 1> s = d.pin.oMi[j + 1].actInv(d.axes_world[i]).toVector();
      const Eigen::Matrix<double, 1, 10> row = s.transpose() * A;
      for (int k = 0; k < 10; ++k) Y(i, c + k) = row[detail::kFromPinocchio[k]];
    }
    Y(j, c + kRotorInertia) = qdd[j];
    Y(j, c + kViscous) = qd[j];
    Y(j, c + kCoulomb) = detail::friction_sign(qd[j], mi.sign_kind, mi.sign_velocity[j]);
    Y(j, c + kOffset) = 1.0;
    // The Stribeck term (Model docs) is nonlinear in (fs, vst): not a regressor column.
  }
}

}  // namespace mbcd
