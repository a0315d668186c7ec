// mbcd::Model (immutable robot description) and mbcd::Data (workspace).
//
// As in Pinocchio, the description is separate from the workspace: one Model can
// be shared by several observers, each owning its own Data, so no observer has to
// copy the model. This header does not include Pinocchio (the implementation is
// behind a pointer) so observer and detector code compiles fast.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "mbcd/types.hpp"

namespace mbcd {

namespace detail {
struct ModelImpl;
struct DataImpl;
}  // namespace detail

/// A serial chain of revolute joints with rigid-body, rotor-inertia and friction
/// parameters (paper eqs. 1 and 3).
///
/// Friction per joint is F(qd) = fv*qd + fc*sgn(qd) + fo (N*m). With
/// `friction_sign_velocity() == 0` sgn is the exact sign (sgn(0) = 0); with a
/// positive value v_s (rad/s) it is tanh(qd / v_s), a smooth sign that keeps a
/// resting joint whose quantised velocity flickers around zero from injecting
/// +-fc. The same sgn is used by the regressor, so Y*pi equals the inverse
/// dynamics exactly.
class Model {
 public:
  /// Parse a URDF file. Throws std::invalid_argument with the file name for a
  /// joint that is not revolute (prismatic, continuous, floating) or a tree that
  /// is not a serial chain.
  static Model from_urdf_file(const std::string& path);
  /// Parse a URDF document held in memory; `source` names it in error messages.
  static Model from_urdf_string(const std::string& xml, const std::string& source = "<string>");
  /// Parse an MJCF (MuJoCo XML) file with Pinocchio's MJCF parser.
  static Model from_mjcf_file(const std::string& path);

  Model(const Model& other);
  Model& operator=(const Model& other);
  Model(Model&&) noexcept;
  Model& operator=(Model&&) noexcept;
  ~Model();

  /// Number of joints n.
  int nv() const noexcept;
  const std::vector<std::string>& joint_names() const noexcept;
  /// Name of the body moved by each joint (URDF child link).
  const std::vector<std::string>& link_names() const noexcept;

  /// Standard parameters, 14*n (eq. 3), inertia about each joint frame origin.
  Vector standard_parameters() const;
  /// Replace all 14*n parameters (setup time: may allocate). Throws
  /// std::invalid_argument if the size is wrong or a link has zero mass but a
  /// non-zero first moment (no rigid body represents that).
  void set_standard_parameters(const ConstVectorRef& pi);

  /// Smooth-sign velocity v_s in rad/s (0 = exact sign).
  double friction_sign_velocity() const noexcept;
  void set_friction_sign_velocity(double v_s);

  /// Gravity acceleration vector in the base frame, m/s^2 (default [0, 0, -9.81]).
  Eigen::Vector3d gravity() const noexcept;
  void set_gravity(const Eigen::Vector3d& g);

  /// Joint limits from the description: rad, rad/s, N*m. Infinite if absent.
  Vector position_lower() const;
  Vector position_upper() const;
  Vector velocity_limit() const;
  Vector effort_limit() const;

  /// Implementation access for the mbcd translation units; not part of the API.
  const detail::ModelImpl& impl() const noexcept { return *impl_; }
  /// Internal: wraps a validated implementation (used by the parsers).
  explicit Model(std::unique_ptr<detail::ModelImpl> impl);

 private:
  void sync_gravity_free_copy();
  std::unique_ptr<detail::ModelImpl> impl_;
};

/// Workspace for the dynamics functions: everything a call writes, allocated once.
class Data {
 public:
  explicit Data(const Model& model);
  Data(const Data& other);
  Data& operator=(const Data& other);
  Data(Data&&) noexcept;
  Data& operator=(Data&&) noexcept;
  ~Data();

  int nv() const noexcept;
  detail::DataImpl& impl() noexcept { return *impl_; }

 private:
  std::unique_ptr<detail::DataImpl> impl_;
};

}  // namespace mbcd
