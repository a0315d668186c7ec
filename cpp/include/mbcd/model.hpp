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

/// The sign function s(qd) of the friction model (see Model).
enum class FrictionSign {
  exact = 0,      ///< sign(qd), sign(0) = 0
  smooth = 1,     ///< tanh(qd / v_s); v_s = 0 falls back to the exact sign
  dead_band = 2,  ///< 0 for |qd| < v_db, sign(qd) otherwise; v_db = 0 is the exact sign
};

/// A serial chain of revolute joints with rigid-body, rotor-inertia and friction
/// parameters (paper eqs. 1 and 3).
///
/// Friction per joint j is (N*m, qd in rad/s)
///
///   F_j(qd) = fv qd + fc s(qd) + fo                                   (eq. 1, linear)
///           + (fs - fc) exp(-(qd / vst)^2) s(qd)     (optional Stribeck term, section 2.1 remark)
///           + mu |tau| s(qd)                          (optional load-dependent Coulomb term)
///
/// with s the sign kind of friction_sign() and its per-joint velocity v_j
/// (friction_sign_velocities()): exact, smooth tanh(qd / v_s) or a dead-band that is 0
/// for |qd| < v_db. Smooth and dead-band signs keep a resting joint whose quantised
/// velocity flickers around zero from injecting +-fc. fs (static friction, N*m) and vst
/// (Stribeck velocity, rad/s > 0) are per joint; a joint without them has the linear F.
/// This is mbcd.identification.friction.stribeck with vs = v_j.
///
/// The regressor uses the same s(qd) in its Coulomb column, so Y*pi equals the inverse
/// dynamics exactly when no joint has a Stribeck term. The Stribeck term is nonlinear in
/// (fs, vst) and is not in the regressor: it is fitted after the linear fit, on the
/// residual torque (mbcd.identification.friction.fit_stribeck).
///
/// The load-dependent term: gear friction grows with the torque the joint transmits, tau
/// (N*m, the joint torque K i). A payload raises it on the shoulder and elbow by far more
/// than a constant fc can follow (issue 14: fitted mu 0.04-0.15 on the UR10e). mu (>= 0, < 1,
/// dimensionless) is fitted after the linear fit (mbcd.identification.friction.fit_load_friction).
/// Where tau is measured (the observers: their tau input) the term uses it; inverse dynamics
/// solves tau = x + mu |tau| s for the rest x of eq. 1, tau = x / (1 - mu s sign(x)), which is
/// the one solution because mu |s| < 1.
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

  /// Index of the frame called `name` for the kinematics functions (mbcd/kinematics.hpp):
  /// a URDF link or joint (fixed links such as tool0 included), an MJCF body or site. A
  /// link wins over a joint frame of the same name. Throws std::invalid_argument naming
  /// `name` and listing the model's frames when there is none.
  int frame_id(const std::string& name) const;

  /// Standard parameters, 14*n (eq. 3), inertia about each joint frame origin.
  Vector standard_parameters() const;
  /// Replace all 14*n parameters (setup time: may allocate). Throws
  /// std::invalid_argument if the size is wrong or a link has zero mass but a
  /// non-zero first moment (no rigid body represents that).
  void set_standard_parameters(const ConstVectorRef& pi);

  /// Sign kind of the friction model.
  FrictionSign friction_sign() const noexcept;
  /// Per-joint velocity of the sign, rad/s (n): v_s for smooth, v_db for dead-band,
  /// 0 for exact.
  Vector friction_sign_velocities() const;
  /// Set the sign kind and its velocity for every joint (v in rad/s, finite, >= 0;
  /// ignored and stored as 0 for `exact`). Throws std::invalid_argument otherwise.
  void set_friction_sign(FrictionSign kind, double v);
  /// Same with one velocity per joint (size n).
  void set_friction_sign(FrictionSign kind, const ConstVectorRef& v);

  /// Smooth-sign velocity v_s in rad/s shared by all joints: 0 for the exact sign or a
  /// dead-band (whose s is not tanh), and the largest v_j if joints differ.
  double friction_sign_velocity() const noexcept;
  /// set_friction_sign(v_s > 0 ? smooth : exact, v_s).
  void set_friction_sign_velocity(double v_s);

  /// True if at least one joint has a Stribeck term.
  bool has_friction_stribeck() const noexcept;
  /// Static friction fs (N*m) per joint, NaN for a joint without Stribeck term.
  Vector friction_stribeck_static() const;
  /// Stribeck velocity vst (rad/s) per joint, NaN for a joint without Stribeck term.
  Vector friction_stribeck_velocity() const;
  /// Set the Stribeck terms (size n each). A joint whose fs is NaN gets none; every
  /// other joint needs a finite fs and a finite vst > 0. Throws std::invalid_argument
  /// naming the joint otherwise (the model is then unchanged).
  void set_friction_stribeck(const ConstVectorRef& fs, const ConstVectorRef& vst);
  /// Remove all Stribeck terms (linear friction of eq. 1).
  void clear_friction_stribeck() noexcept;

  /// True if some joint has a load-dependent friction coefficient mu != 0.
  bool has_load_friction() const noexcept;
  /// Load-dependent Coulomb coefficients mu per joint (dimensionless, 0 when off).
  Vector load_friction() const;
  /// Set mu (size n, each finite with 0 <= mu < 1). Throws std::invalid_argument naming the
  /// joint otherwise (the model is then unchanged).
  void set_load_friction(const ConstVectorRef& mu);
  /// Remove the load-dependent term (mu = 0).
  void clear_load_friction() noexcept;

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
