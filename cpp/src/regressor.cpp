// Regressor Y(q, qd, qdd) of eq. 2 for the parameter order of eq. 3.
#include <pinocchio/algorithm/regressor.hpp>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void regressor(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
               const ConstVectorRef& qdd, MatrixRef Y) noexcept {
  const auto& mi = model.impl();
  auto& d = data.impl();
  const auto& R = pinocchio::computeJointTorqueRegressor(mi.pin, d.pin, q, qd, qdd);
  // Pinocchio's block per body: [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] about the joint frame.
  // eq. 3 order: [Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m | J fv fc fo].
  static constexpr int kFromPinocchio[10] = {4, 5, 7, 6, 8, 9, 1, 2, 3, 0};
  const Eigen::Index n = qd.size();
  Y.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    const Eigen::Index c = kParametersPerJoint * j;
    for (int k = 0; k < 10; ++k) Y.col(c + k) = R.col(10 * j + kFromPinocchio[k]);
    Y(j, c + kRotorInertia) = qdd[j];
    Y(j, c + kViscous) = qd[j];
    Y(j, c + kCoulomb) = detail::friction_sign(qd[j], mi.sign_velocity);
    Y(j, c + kOffset) = 1.0;
  }
}

}  // namespace mbcd
