// Private: the Pinocchio objects behind mbcd::Model and mbcd::Data. Only the
// translation units in cpp/src include this (it pulls in Pinocchio's headers).
#pragma once

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "mbcd/model.hpp"

namespace mbcd::detail {

struct ModelImpl {
  pinocchio::Model pin;                 // kinematics + rigid bodies + armature (= J)
  pinocchio::Model pin_no_gravity;      // the same with zero gravity: rnea_0 of eq. 37
  Vector fv, fc, fo;                    // friction, eq. 3
  FrictionSign sign_kind = FrictionSign::exact;
  Vector sign_velocity;                 // per joint: v_s (smooth) or v_db (dead-band), rad/s
  Vector fs, vst;                       // Stribeck static friction N*m, velocity rad/s
  std::vector<char> stribeck;           // per joint: 1 if the Stribeck term is on
  Vector mu;                            // load-dependent Coulomb coefficient per joint, 0 <= mu < 1 (-)
  bool load_friction = false;           // some mu != 0
  std::vector<std::string> joint_names;
  std::vector<std::string> link_names;
  std::vector<Eigen::Vector3d> axes;    // joint axis in the joint frame (revolute)
};

struct DataImpl {
  explicit DataImpl(const ModelImpl& m);
  pinocchio::Data pin;
  Vector zeros;       // n zeros
  Vector tmp_a, tmp_b;  // eq. 37 differences
  Vector tau_friction;  // F(qd) inside inverse_dynamics
  Vector q_shift;
  pinocchio::container::aligned_vector<pinocchio::Force> momentum_sum;   // subtree sum of I v, per body
  pinocchio::container::aligned_vector<pinocchio::Force> gravity_sum;    // subtree sum of gravity wrenches
  pinocchio::container::aligned_vector<pinocchio::Motion> axes_world;    // S_i in the world frame
  Eigen::Matrix<double, 6, Eigen::Dynamic> frame_jacobian;              // 6 x n, frame_position_jacobian
};

/// Pinocchio orders a body's dynamic parameters [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
/// (inertia about the joint frame origin); entry k of eq. 3's rigid-body block
/// [Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m] is Pinocchio's entry kFromPinocchio[k].
inline constexpr int kFromPinocchio[10] = {4, 5, 7, 6, 8, 9, 1, 2, 3, 0};

/// Validates a parsed model (serial chain of revolute joints) and wraps it;
/// `source` names the file in error messages.
std::unique_ptr<ModelImpl> make_impl(pinocchio::Model&& pin, const std::string& source);

/// s(x) of the friction model for sign kind `kind` with velocity v (rad/s): tanh(x / v)
/// (smooth, v > 0), 0 for |x| < v (dead-band), else the exact sign (sign(0) = 0).
/// mbcd.identification.friction.smooth_sign / dead_band_sign document the same function.
inline double friction_sign(double x, FrictionSign kind, double v) noexcept {
  if (kind == FrictionSign::smooth && v > 0.0) return std::tanh(x / v);
  if (kind == FrictionSign::dead_band && std::abs(x) < v) return 0.0;
  return (x > 0.0) - (x < 0.0);
}

}  // namespace mbcd::detail
