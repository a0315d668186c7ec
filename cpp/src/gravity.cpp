// g(q) (generalized gravity translation unit).
#include <pinocchio/algorithm/rnea.hpp>

#include "detail/impl.hpp"
#include "mbcd/dynamics.hpp"

namespace mbcd {

void gravity(const Model& model, Data& data, const ConstVectorRef& q, VectorRef g) noexcept {
  auto& d = data.impl();
  g = pinocchio::computeGeneralizedGravity(model.impl().pin, d.pin, q);
}

}  // namespace mbcd
