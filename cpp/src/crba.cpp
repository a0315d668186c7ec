// M(q) and p = M(q) qd (CRBA translation unit: Pinocchio's crba.hpp is slow to compile).
#include <pinocchio/algorithm/crba.hpp>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void mass_matrix(const Model& model, Data& data, const ConstVectorRef& q, MatrixRef M) noexcept {
  auto& d = data.impl();
  // Pinocchio's crba adds model.armature (= J) to the diagonal and fills the upper triangle.
  pinocchio::crba(model.impl().pin, d.pin, q, pinocchio::Convention::WORLD);
  M.triangularView<Eigen::Upper>() = d.pin.M.triangularView<Eigen::Upper>();
  M.triangularView<Eigen::StrictlyLower>() = d.pin.M.transpose().triangularView<Eigen::StrictlyLower>();
}

void momentum(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
              VectorRef p) noexcept {
  auto& d = data.impl();
  pinocchio::crba(model.impl().pin, d.pin, q, pinocchio::Convention::WORLD);
  p.noalias() = d.pin.M.selfadjointView<Eigen::Upper>() * qd;
}

}  // namespace mbcd
