// Common Eigen aliases used by the public mbcd headers.
//
// Arguments are Eigen::Ref so that Python (nanobind) and C++ callers can pass
// views into their own buffers without a copy.
#pragma once

#include <Eigen/Core>

namespace mbcd {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using VectorRef = Eigen::Ref<Vector>;
using ConstVectorRef = Eigen::Ref<const Vector>;
using MatrixRef = Eigen::Ref<Matrix>;
using ConstMatrixRef = Eigen::Ref<const Matrix>;

/// Number of standard parameters per joint, paper eq. 3:
/// [Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo].
inline constexpr int kParametersPerJoint = 14;

/// Offsets inside the 14-parameter block of one joint (paper eq. 3).
enum ParameterIndex : int {
  kIxx = 0, kIxy = 1, kIxz = 2, kIyy = 3, kIyz = 4, kIzz = 5,
  kHx = 6, kHy = 7, kHz = 8, kMass = 9,
  kRotorInertia = 10, kViscous = 11, kCoulomb = 12, kOffset = 13,
};

}  // namespace mbcd
