// Private: M(q) and C(q, qd) qd + g(q) from one kinematics pass (cpp/src/mass_nle.cpp), the
// per-step terms of the NDOB (eq. 18). Pinocchio-free, so the observer units stay light.
#pragma once

#include "mbcd/model.hpp"

namespace mbcd::detail {

/// Writes the full symmetric n x n inertia matrix M(q) (rigid bodies + rotor inertia J on the
/// diagonal, kg*m^2) and h = C(q, qd) qd + g(q) (N*m), for the serial revolute chains mbcd
/// accepts. One forward pass in the world frame (joint rotation, placement, motion subspace,
/// body inertia, velocity, bias acceleration, body wrench), one backward pass (composite
/// inertias for M as in Pinocchio's CRBA with Convention::WORLD, subtree wrenches for h as
/// in the RNEA with qdd = 0): the joint sines/cosines and placements are computed once
/// instead of once for crba and again for nonLinearEffects.
void mass_matrix_nle(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                     MatrixRef M, VectorRef h) noexcept;

}  // namespace mbcd::detail
