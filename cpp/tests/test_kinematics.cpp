// C++ unit test of the frame kinematics: UR10e tool0 against the manufacturer's DH table
// (independent of the URDF), a 2-link planar arm against its closed form (position and
// Jacobian), the UR10e position Jacobian against central finite differences, frame lookup
// and its error, and no heap allocation per call.
#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "alloc_counter.hpp"
#include "check.hpp"
#include "mbcd/kinematics.hpp"

namespace {

// Flange position of the UR10e from UR's published DH parameters. The URDF's base frame
// (base_link, as in ROS-Industrial) is the DH base rotated by pi about z, so x and y flip.
Eigen::Vector3d ur10e_dh_flange(const Eigen::VectorXd& q) {
  const double d[6] = {0.1807, 0, 0, 0.17415, 0.11985, 0.11655};
  const double a[6] = {0, -0.6127, -0.57155, 0, 0, 0};
  const double alpha[6] = {M_PI / 2, 0, 0, M_PI / 2, -M_PI / 2, 0};
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 6; ++i) {
    const double ct = std::cos(q[i]), st = std::sin(q[i]), ca = std::cos(alpha[i]), sa = std::sin(alpha[i]);
    Eigen::Matrix4d A;
    A << ct, -st * ca, st * sa, a[i] * ct, st, ct * ca, -ct * sa, a[i] * st, 0, sa, ca, d[i], 0, 0, 0, 1;
    T = T * A;
  }
  return Eigen::Vector3d(-T(0, 3), -T(1, 3), T(2, 3));
}

// Planar arm in the x-y plane at height h: joints about z, link lengths L1, L2, a tip frame at
// the end of link 2.
constexpr double L1 = 0.7, L2 = 0.4, H = 0.25;
const char* kPlanar = R"(<robot name="planar">
  <link name="base"/>
  <link name="link1"><inertial><mass value="1"/><origin xyz="0.35 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="link2"><inertial><mass value="0.5"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/><origin xyz="0 0 0.25"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.7 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="tip_fixed" type="fixed"><parent link="link2"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
</robot>)";

void test_planar() {
  mbcd::Model model = mbcd::Model::from_urdf_string(kPlanar, "planar");
  mbcd::Data data(model);
  const int tip = model.frame_id("tip"), link2 = model.frame_id("link2"), link1 = model.frame_id("link1");
  CHECK(mbcd::flange_frame_id(model) == tip);
  Eigen::VectorXd q(2), p(3);
  Eigen::MatrixXd J(3, 2), Jref(3, 2);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 10; ++k) {
    q << u(rng), u(rng);
    const double c1 = std::cos(q[0]), s1 = std::sin(q[0]), c12 = std::cos(q[0] + q[1]), s12 = std::sin(q[0] + q[1]);
    mbcd::frame_position(model, data, q, tip, p);
    CHECK((p - Eigen::Vector3d(L1 * c1 + L2 * c12, L1 * s1 + L2 * s12, H)).cwiseAbs().maxCoeff() < 1e-14);
    mbcd::frame_position_jacobian(model, data, q, tip, J);
    Jref << -L1 * s1 - L2 * s12, -L2 * s12, L1 * c1 + L2 * c12, L2 * c12, 0, 0;
    CHECK((J - Jref).cwiseAbs().maxCoeff() < 1e-14);
    // link2's origin is the elbow: it does not move with j2 (zero column)
    mbcd::frame_position(model, data, q, link2, p);
    CHECK((p - Eigen::Vector3d(L1 * c1, L1 * s1, H)).cwiseAbs().maxCoeff() < 1e-14);
    mbcd::frame_position_jacobian(model, data, q, link2, J);
    Jref << -L1 * s1, 0, L1 * c1, 0, 0, 0;
    CHECK((J - Jref).cwiseAbs().maxCoeff() < 1e-14);
    mbcd::frame_position_jacobian(model, data, q, link1, J);
    CHECK(J.cwiseAbs().maxCoeff() < 1e-14);  // on the j1 axis
  }
}

void test_ur10e() {
  mbcd::Model model = mbcd::Model::from_urdf_file(MBCD_SOURCE_DIR "/src/mbcd/robots/ur10e.urdf");
  const int n = model.nv();
  const int tool0 = model.frame_id("tool0");
  CHECK(mbcd::flange_frame_id(model) == tool0);
  const auto names = mbcd::frame_names(model);
  CHECK(static_cast<int>(names.size()) == mbcd::frame_count(model));
  CHECK(names[static_cast<std::size_t>(tool0)] == "tool0");
  // A link wins over the joint frame; joint names are frames too.
  CHECK(names[static_cast<std::size_t>(model.frame_id("wrist_3_link"))] == "wrist_3_link");
  CHECK(names[static_cast<std::size_t>(model.frame_id("elbow_joint"))] == "elbow_joint");
  bool threw = false;
  try {
    model.frame_id("nope");
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    threw = what.find("'nope'") != std::string::npos && what.find("tool0") != std::string::npos &&
            what.find("wrist_3_link") != std::string::npos;
  }
  CHECK(threw);

  mbcd::Data data(model);
  Eigen::VectorXd q(n), qp(n), qm(n), p(3), pp(3), pm(3);
  Eigen::MatrixXd J(3, n), Jfd(3, n);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  const double h = 1e-6;
  for (int k = 0; k < 20; ++k) {
    for (int j = 0; j < n; ++j) q[j] = u(rng);
    if (k == 0) q.setZero();
    const long long before = mbcd_test::allocations();
    mbcd::frame_position(model, data, q, tool0, p);
    mbcd::frame_position_jacobian(model, data, q, tool0, J);
    CHECK(mbcd_test::allocations() == before);
    CHECK((p - ur10e_dh_flange(q)).cwiseAbs().maxCoeff() < 1e-12);
    for (int j = 0; j < n; ++j) {
      qp = q;
      qm = q;
      qp[j] += h;
      qm[j] -= h;
      mbcd::frame_position(model, data, qp, tool0, pp);
      mbcd::frame_position(model, data, qm, tool0, pm);
      Jfd.col(j) = (pp - pm) / (2 * h);
    }
    CHECK((J - Jfd).cwiseAbs().maxCoeff() < 1e-8);
  }
  // A copied Data gives the same numbers (its Jacobian workspace is its own).
  mbcd::Data copy = data;
  Eigen::MatrixXd J2(3, n);
  mbcd::frame_position_jacobian(model, copy, q, tool0, J2);
  mbcd::frame_position_jacobian(model, data, q, tool0, J);
  CHECK((J - J2).cwiseAbs().maxCoeff() == 0.0);
}

}  // namespace

int main() {
  test_planar();
  test_ur10e();
  return mbcd_test::finish("test_kinematics");
}
