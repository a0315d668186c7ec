// Forward kinematics of frames (links, joints, tool frames) of an mbcd::Model.
//
// A frame is anything Pinocchio's parser made a frame of: every URDF link (BODY) and
// joint, fixed links such as UR's tool0, MJCF bodies and sites. Model::frame_id(name)
// gives its index. Positions are in the base (world) frame of the description, the
// frame gravity is expressed in. As in mbcd/dynamics.hpp, the functions are noexcept
// and do not allocate (the Data holds the workspace); sizes and frame ids are the
// caller's contract and are checked by the Python bindings. Units: q rad, positions m,
// position Jacobian m/rad.
#pragma once

#include <string>
#include <vector>

#include "mbcd/model.hpp"

namespace mbcd {

/// Number of frames of the model (valid frame ids are 0 .. frame_count - 1).
int frame_count(const Model& model) noexcept;

/// Names of all frames, indexed by frame id (setup time: allocates).
std::vector<std::string> frame_names(const Model& model);

/// The default flange frame: the last link (BODY frame, or an MJCF site) that the
/// description attaches, rigidly, to the last joint, in the parser's order (depth first,
/// children in document order). For a URDF that is the last fixed link hung below the
/// last moving link, else that link: UR10e `tool0`, Panda `panda_hand_tcp`.
int flange_frame_id(const Model& model) noexcept;

/// World position p(q) of the origin of frame `frame_id`, m; p has size 3.
void frame_position(const Model& model, Data& data, const ConstVectorRef& q, int frame_id,
                    VectorRef p) noexcept;

/// Position Jacobian dp/dq of frame `frame_id` (the linear rows of its Jacobian in the
/// world-aligned frame at the frame origin), 3 x n in m/rad; columns of joints after the
/// frame's joint are zero.
void frame_position_jacobian(const Model& model, Data& data, const ConstVectorRef& q, int frame_id,
                             MatrixRef J) noexcept;

/// World placement of joint `joint`'s frame (0-based joint index) at q: the frame its link's
/// eq. 3 parameters are expressed in (Pinocchio's joint frame after parsing). T is 4 x 4
/// homogeneous: rotation in the top-left 3 x 3, origin (m) in the last column.
void joint_placement(const Model& model, Data& data, const ConstVectorRef& q, int joint, MatrixRef T) noexcept;

/// Unit axis of revolute joint `joint` (0-based) in its own frame (the direction of positive q).
Eigen::Vector3d joint_axis(const Model& model, int joint) noexcept;

}  // namespace mbcd
