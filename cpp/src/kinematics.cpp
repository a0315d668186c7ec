// Frame forward kinematics and position Jacobian (kinematics translation unit).
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "detail/impl.hpp"
#include "mbcd/kinematics.hpp"

namespace mbcd {

int frame_count(const Model& model) noexcept { return static_cast<int>(model.impl().pin.nframes); }

std::vector<std::string> frame_names(const Model& model) {
  std::vector<std::string> out;
  for (const auto& f : model.impl().pin.frames) out.push_back(f.name);
  return out;
}

int flange_frame_id(const Model& model) noexcept {
  const auto& m = model.impl().pin;
  const auto last_joint = static_cast<pinocchio::JointIndex>(m.njoints - 1);
  int id = -1;
  for (std::size_t i = 0; i < m.frames.size(); ++i) {
    const auto& f = m.frames[i];
    if (f.parentJoint == last_joint && (f.type == pinocchio::BODY || f.type == pinocchio::OP_FRAME)) {
      id = static_cast<int>(i);
    }
  }
  if (id >= 0) return id;
  // No body on the last joint (cannot happen for a parsed URDF/MJCF): the joint's own frame.
  for (std::size_t i = 0; i < m.frames.size(); ++i) {
    if (m.frames[i].parentJoint == last_joint) return static_cast<int>(i);
  }
  return 0;
}

void frame_position(const Model& model, Data& data, const ConstVectorRef& q, int frame_id,
                    VectorRef p) noexcept {
  const auto& m = model.impl().pin;
  auto& d = data.impl().pin;
  pinocchio::forwardKinematics(m, d, q);
  p = pinocchio::updateFramePlacement(m, d, static_cast<pinocchio::FrameIndex>(frame_id)).translation();
}

void frame_position_jacobian(const Model& model, Data& data, const ConstVectorRef& q, int frame_id,
                             MatrixRef J) noexcept {
  const auto& m = model.impl().pin;
  auto& di = data.impl();
  // Pinocchio writes only the columns of the frame's supporting joints.
  di.frame_jacobian.setZero();
  pinocchio::computeFrameJacobian(m, di.pin, q, static_cast<pinocchio::FrameIndex>(frame_id),
                                  pinocchio::LOCAL_WORLD_ALIGNED, di.frame_jacobian);
  J = di.frame_jacobian.topRows<3>();
}

void joint_placement(const Model& model, Data& data, const ConstVectorRef& q, int joint, MatrixRef T) noexcept {
  const auto& m = model.impl().pin;
  auto& d = data.impl().pin;
  pinocchio::forwardKinematics(m, d, q);
  T = d.oMi[static_cast<std::size_t>(joint) + 1].toHomogeneousMatrix();  // oMi[0] is the universe
}

Eigen::Vector3d joint_axis(const Model& model, int joint) noexcept {
  return model.impl().axes[static_cast<std::size_t>(joint)];
}

}  // namespace mbcd
