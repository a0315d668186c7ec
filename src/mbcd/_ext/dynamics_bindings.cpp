// Bindings of mbcd::Model, mbcd::Data and the dynamics functions (per sample and batched).
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "batch.hpp"
#include "mbcd/dynamics.hpp"
#include "mbcd/kinematics.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mbcd::py::RowsIn;

namespace {

using CVec = Eigen::Ref<const Eigen::VectorXd>;

void check_q(const mbcd::Model& m, const CVec& v, const char* name) {
  mbcd::py::check_size(v.size(), m.nv(), name);
}

// The kinematics functions take the id unchecked (noexcept): check it here.
void check_frame(const mbcd::Model& m, int frame_id) {
  if (frame_id < 0 || frame_id >= mbcd::frame_count(m)) {
    throw nb::index_error(("frame id " + std::to_string(frame_id) + " is out of range; the model has " +
                           std::to_string(mbcd::frame_count(m)) + " frames (use Model.frame_id(name))")
                              .c_str());
  }
}

// joint_placement / joint_axis take the index unchecked (noexcept): check it here.
void check_joint(const mbcd::Model& m, int joint) {
  if (joint < 0 || joint >= m.nv()) {
    throw nb::index_error(("joint " + std::to_string(joint) + " is out of range; the model has " +
                           std::to_string(m.nv()) + " joints (0-based)")
                              .c_str());
  }
}

template <class F>
nb::object batch_vector(const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, F&& f) {
  const std::size_t n = static_cast<std::size_t>(model.nv());
  auto Q = mbcd::py::rows(q, n, "q");
  auto out = mbcd::py::new_array({q.shape(0), n});
  Eigen::Map<mbcd::py::RowMajor> O(out.data(), Q.rows(), Q.cols());
  Eigen::VectorXd qi(n), res(n);
  {
    nb::gil_scoped_release release;
    for (Eigen::Index k = 0; k < Q.rows(); ++k) {
      qi = Q.row(k).transpose();
      f(qi, k, res);
      O.row(k) = res.transpose();
    }
  }
  return nb::cast(out);
}

}  // namespace

void bind_dynamics(nb::module_& m) {
  nb::enum_<mbcd::FrictionSign>(m, "FrictionSign", "Sign function s(qd) of the friction model.")
      .value("exact", mbcd::FrictionSign::exact, "sign(qd), sign(0) = 0")
      .value("smooth", mbcd::FrictionSign::smooth, "tanh(qd / v_s)")
      .value("dead_band", mbcd::FrictionSign::dead_band, "0 for |qd| < v_db, else sign(qd)");

  nb::class_<mbcd::Model>(m, "Model",
                          "Immutable robot description: serial chain of revolute joints with rigid-body, "
                          "rotor-inertia and friction parameters (paper eqs. 1, 3).")
      .def_static("from_urdf_file", &mbcd::Model::from_urdf_file, "path"_a)
      .def_static("from_urdf_string", &mbcd::Model::from_urdf_string, "xml"_a, "source"_a = "<string>")
      .def_static("from_mjcf_file", &mbcd::Model::from_mjcf_file, "path"_a)
      .def("copy", [](const mbcd::Model& self) { return mbcd::Model(self); })
      .def_prop_ro("nv", &mbcd::Model::nv)
      .def_prop_ro("joint_names", &mbcd::Model::joint_names)
      .def_prop_ro("link_names", &mbcd::Model::link_names)
      .def("standard_parameters", &mbcd::Model::standard_parameters)
      .def("set_standard_parameters", [](mbcd::Model& self, const CVec& pi) { self.set_standard_parameters(pi); },
           "pi"_a)
      .def_prop_rw("friction_sign_velocity", &mbcd::Model::friction_sign_velocity,
                   &mbcd::Model::set_friction_sign_velocity,
                   "Smooth-sign velocity v_s in rad/s shared by all joints (0: exact sign or dead-band).")
      .def_prop_ro("friction_sign", &mbcd::Model::friction_sign, "Sign kind of the friction model.")
      .def_prop_ro("friction_sign_velocities", &mbcd::Model::friction_sign_velocities,
                   "Per-joint sign velocity, rad/s: v_s (smooth), v_db (dead-band), 0 (exact).")
      .def("set_friction_sign",
           [](mbcd::Model& self, mbcd::FrictionSign kind, const CVec& v) { self.set_friction_sign(kind, v); },
           "kind"_a, "v"_a, "Set the sign kind and its per-joint velocity v (rad/s, >= 0).")
      .def_prop_ro("has_friction_stribeck", &mbcd::Model::has_friction_stribeck)
      .def_prop_ro("friction_stribeck_static", &mbcd::Model::friction_stribeck_static,
                   "Stribeck static friction fs per joint, N*m (NaN: no Stribeck term).")
      .def_prop_ro("friction_stribeck_velocity", &mbcd::Model::friction_stribeck_velocity,
                   "Stribeck velocity vst per joint, rad/s (NaN: no Stribeck term).")
      .def("set_friction_stribeck",
           [](mbcd::Model& self, const CVec& fs, const CVec& vst) { self.set_friction_stribeck(fs, vst); },
           "fs"_a, "vst"_a, "Per-joint Stribeck terms; fs = NaN leaves a joint linear.")
      .def("clear_friction_stribeck", &mbcd::Model::clear_friction_stribeck)
      .def_prop_ro("has_load_friction", &mbcd::Model::has_load_friction)
      .def_prop_ro("load_friction", &mbcd::Model::load_friction,
                   "Load-dependent Coulomb coefficient mu per joint (dimensionless; F gains mu |tau| s(qd)).")
      .def("set_load_friction", [](mbcd::Model& self, const CVec& mu) { self.set_load_friction(mu); }, "mu"_a,
           "Per-joint mu, 0 <= mu < 1.")
      .def("clear_load_friction", &mbcd::Model::clear_load_friction)
      .def_prop_rw("gravity", &mbcd::Model::gravity,
                   [](mbcd::Model& self, const Eigen::Vector3d& g) { self.set_gravity(g); }, "m/s^2, base frame")
      .def_prop_ro("position_lower", &mbcd::Model::position_lower)
      .def_prop_ro("position_upper", &mbcd::Model::position_upper)
      .def_prop_ro("velocity_limit", &mbcd::Model::velocity_limit)
      .def_prop_ro("effort_limit", &mbcd::Model::effort_limit)
      .def("frame_id", &mbcd::Model::frame_id, "name"_a,
           "Index of a frame (URDF link or joint, MJCF body or site); ValueError listing the frames if unknown.")
      .def_prop_ro("frame_names", [](const mbcd::Model& self) { return mbcd::frame_names(self); },
                   "Names of all frames, indexed by frame id.")
      .def_prop_ro("flange_frame_id", [](const mbcd::Model& self) { return mbcd::flange_frame_id(self); },
                   "Default flange frame: the last link attached to the last joint (UR10e tool0).");

  nb::class_<mbcd::Data>(m, "Data", "Workspace for the dynamics functions of one Model.")
      .def(nb::init<const mbcd::Model&>(), "model"_a)
      .def_prop_ro("nv", &mbcd::Data::nv);

  m.def("mass_matrix",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q) {
          check_q(model, q, "q");
          Eigen::MatrixXd M(model.nv(), model.nv());
          mbcd::mass_matrix(model, data, q, M);
          return M;
        },
        "model"_a, "data"_a, "q"_a, "M(q) with rotor inertia, kg*m^2 (eq. 1).");
  m.def("momentum",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, const CVec& qd) {
          check_q(model, q, "q");
          check_q(model, qd, "qd");
          Eigen::VectorXd p(model.nv());
          mbcd::momentum(model, data, q, qd, p);
          return p;
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "p = M(q) qd, N*m*s (eq. 22).");
  m.def("gravity",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q) {
          check_q(model, q, "q");
          Eigen::VectorXd g(model.nv());
          mbcd::gravity(model, data, q, g);
          return g;
        },
        "model"_a, "data"_a, "q"_a, "g(q), N*m.");
  m.def("coriolis",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, const CVec& qd) {
          check_q(model, q, "q");
          check_q(model, qd, "qd");
          Eigen::VectorXd c(model.nv());
          mbcd::coriolis(model, data, q, qd, c);
          return c;
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "C(q, qd) qd, N*m.");
  m.def("coriolis_transpose_qd",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, const CVec& qd, bool finite_difference,
           double step) {
          check_q(model, q, "q");
          check_q(model, qd, "qd");
          Eigen::VectorXd c(model.nv());
          if (finite_difference) {
            mbcd::coriolis_transpose_qd_fd(model, data, q, qd, c, step);
          } else {
            mbcd::coriolis_transpose_qd(model, data, q, qd, c);
          }
          return c;
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "finite_difference"_a = false, "step"_a = 1e-6,
        "C(q, qd)^T qd, N*m: analytic, or the finite-difference scheme of eq. 37.");
  m.def("friction",
        [](const mbcd::Model& model, const CVec& qd) {
          check_q(model, qd, "qd");
          Eigen::VectorXd f(model.nv());
          mbcd::friction(model, qd, f);
          return f;
        },
        "model"_a, "qd"_a,
        "F(qd) = fv qd + fc s(qd) + fo [+ (fs - fc) exp(-(qd/vst)^2) s(qd)], N*m (see Model); "
        "without the load-dependent term (friction_at_torque).");
  m.def("friction_at_torque",
        [](const mbcd::Model& model, const CVec& qd, const CVec& tau) {
          check_q(model, qd, "qd");
          check_q(model, tau, "tau");
          Eigen::VectorXd f(model.nv());
          mbcd::friction(model, qd, tau, f);
          return f;
        },
        "model"_a, "qd"_a, "tau"_a, "F(qd) + mu |tau| s(qd), N*m, at the measured joint torque tau (N*m).");
  m.def("inverse_dynamics",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, const CVec& qd, const CVec& qdd) {
          check_q(model, q, "q");
          check_q(model, qd, "qd");
          check_q(model, qdd, "qdd");
          Eigen::VectorXd tau(model.nv());
          mbcd::inverse_dynamics(model, data, q, qd, qdd, tau);
          return tau;
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "qdd"_a, "tau = M qdd + C qd + F(qd) + g, N*m (eq. 1).");
  m.def("regressor",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, const CVec& qd, const CVec& qdd) {
          check_q(model, q, "q");
          check_q(model, qd, "qd");
          check_q(model, qdd, "qdd");
          Eigen::MatrixXd Y(model.nv(), mbcd::kParametersPerJoint * model.nv());
          mbcd::regressor(model, data, q, qd, qdd, Y);
          return Y;
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "qdd"_a, "Y(q, qd, qdd), n x 14n (eq. 2).");

  m.def("frame_position",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, int frame_id) {
          check_q(model, q, "q");
          check_frame(model, frame_id);
          Eigen::VectorXd p(3);
          mbcd::frame_position(model, data, q, frame_id, p);
          return p;
        },
        "model"_a, "data"_a, "q"_a, "frame_id"_a, "World position of a frame's origin, m (3,).");
  m.def("frame_position_jacobian",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, int frame_id) {
          check_q(model, q, "q");
          check_frame(model, frame_id);
          Eigen::MatrixXd J(3, model.nv());
          mbcd::frame_position_jacobian(model, data, q, frame_id, J);
          return J;
        },
        "model"_a, "data"_a, "q"_a, "frame_id"_a, "dp/dq of a frame's origin in the world frame, m/rad (3, n).");

  m.def("joint_placement",
        [](const mbcd::Model& model, mbcd::Data& data, const CVec& q, int joint) {
          check_q(model, q, "q");
          check_joint(model, joint);
          Eigen::MatrixXd T(4, 4);
          mbcd::joint_placement(model, data, q, joint, T);
          return T;
        },
        "model"_a, "data"_a, "q"_a, "joint"_a,
        "World placement of a joint's frame (0-based joint), 4 x 4 homogeneous (origin in m).");
  m.def("joint_axis",
        [](const mbcd::Model& model, int joint) {
          check_joint(model, joint);
          return Eigen::VectorXd(mbcd::joint_axis(model, joint));
        },
        "model"_a, "joint"_a, "Unit axis of a revolute joint (0-based) in its own frame (3,).");

  // ---- batch versions over (N, n) arrays, looping in C++ ----
  m.def("frame_position_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, int frame_id) {
          const std::size_t n = static_cast<std::size_t>(model.nv());
          auto Q = mbcd::py::rows(q, n, "q");
          check_frame(model, frame_id);
          auto out = mbcd::py::new_array({q.shape(0), std::size_t(3)});
          Eigen::VectorXd qi(n), p(3);
          {
            nb::gil_scoped_release release;
            for (Eigen::Index k = 0; k < Q.rows(); ++k) {
              qi = Q.row(k).transpose();
              mbcd::frame_position(model, data, qi, frame_id, p);
              Eigen::Map<Eigen::Vector3d>(out.data() + 3 * k) = p;
            }
          }
          return nb::cast(out);
        },
        "model"_a, "data"_a, "q"_a, "frame_id"_a, "(N, 3) frame positions, m.");
  m.def("frame_position_jacobian_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, int frame_id) {
          const std::size_t n = static_cast<std::size_t>(model.nv());
          auto Q = mbcd::py::rows(q, n, "q");
          check_frame(model, frame_id);
          auto out = mbcd::py::new_array({q.shape(0), std::size_t(3), n});
          Eigen::VectorXd qi(n);
          Eigen::MatrixXd J(3, n);
          {
            nb::gil_scoped_release release;
            for (Eigen::Index k = 0; k < Q.rows(); ++k) {
              qi = Q.row(k).transpose();
              mbcd::frame_position_jacobian(model, data, qi, frame_id, J);
              Eigen::Map<mbcd::py::RowMajor>(out.data() + k * 3 * n, 3, n) = J;
            }
          }
          return nb::cast(out);
        },
        "model"_a, "data"_a, "q"_a, "frame_id"_a, "(N, 3, n) frame position Jacobians, m/rad.");
  m.def("gravity_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q) {
          return batch_vector(model, data, q, [&](const Eigen::VectorXd& qi, Eigen::Index, Eigen::VectorXd& r) {
            mbcd::gravity(model, data, qi, r);
          });
        },
        "model"_a, "data"_a, "q"_a);
  m.def("friction_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& qd) {
          return batch_vector(model, data, qd, [&](const Eigen::VectorXd& v, Eigen::Index, Eigen::VectorXd& r) {
            mbcd::friction(model, v, r);
          });
        },
        "model"_a, "data"_a, "qd"_a);
  // A batch of fn(model, data, a_k, b_k, r) over two N x n row arrays named a and b.
  auto two_arg = [&m](const char* name, auto fn, const char* a = "q", const char* b = "qd") {
    m.def(name,
          [fn, a, b](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, const RowsIn& qd) {
            const std::size_t n = static_cast<std::size_t>(model.nv());
            mbcd::py::same_rows(q, qd, a, b);
            auto QD = mbcd::py::rows(qd, n, b);
            Eigen::VectorXd v(n);
            return batch_vector(model, data, q, [&](const Eigen::VectorXd& qi, Eigen::Index k, Eigen::VectorXd& r) {
              v = QD.row(k).transpose();
              fn(model, data, qi, v, r);
            });
          },
          "model"_a, "data"_a, nb::arg(a), nb::arg(b));
  };
  two_arg("friction_at_torque_batch",
          [](const mbcd::Model& mo, mbcd::Data&, const Eigen::VectorXd& qd, const Eigen::VectorXd& tau,
             Eigen::VectorXd& r) { mbcd::friction(mo, qd, tau, r); },
          "qd", "tau");
  two_arg("momentum_batch", [](const mbcd::Model& mo, mbcd::Data& d, const Eigen::VectorXd& q,
                               const Eigen::VectorXd& qd, Eigen::VectorXd& r) { mbcd::momentum(mo, d, q, qd, r); });
  two_arg("coriolis_batch", [](const mbcd::Model& mo, mbcd::Data& d, const Eigen::VectorXd& q,
                               const Eigen::VectorXd& qd, Eigen::VectorXd& r) { mbcd::coriolis(mo, d, q, qd, r); });
  two_arg("coriolis_transpose_qd_batch",
          [](const mbcd::Model& mo, mbcd::Data& d, const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
             Eigen::VectorXd& r) { mbcd::coriolis_transpose_qd(mo, d, q, qd, r); });

  m.def("inverse_dynamics_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, const RowsIn& qd, const RowsIn& qdd) {
          const std::size_t n = static_cast<std::size_t>(model.nv());
          mbcd::py::same_rows(q, qd, "q", "qd");
          mbcd::py::same_rows(q, qdd, "q", "qdd");
          auto QD = mbcd::py::rows(qd, n, "qd");
          auto QDD = mbcd::py::rows(qdd, n, "qdd");
          Eigen::VectorXd v(n), a(n);
          return batch_vector(model, data, q, [&](const Eigen::VectorXd& qi, Eigen::Index k, Eigen::VectorXd& r) {
            v = QD.row(k).transpose();
            a = QDD.row(k).transpose();
            mbcd::inverse_dynamics(model, data, qi, v, a, r);
          });
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "qdd"_a);

  m.def("mass_matrix_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q) {
          const std::size_t n = static_cast<std::size_t>(model.nv());
          auto Q = mbcd::py::rows(q, n, "q");
          auto out = mbcd::py::new_array({q.shape(0), n, n});
          Eigen::VectorXd qi(n);
          Eigen::MatrixXd M(n, n);
          {
            nb::gil_scoped_release release;
            for (Eigen::Index k = 0; k < Q.rows(); ++k) {
              qi = Q.row(k).transpose();
              mbcd::mass_matrix(model, data, qi, M);
              Eigen::Map<mbcd::py::RowMajor>(out.data() + k * n * n, n, n) = M;
            }
          }
          return nb::cast(out);
        },
        "model"_a, "data"_a, "q"_a);

  m.def("regressor_batch",
        [](const mbcd::Model& model, mbcd::Data& data, const RowsIn& q, const RowsIn& qd, const RowsIn& qdd) {
          const std::size_t n = static_cast<std::size_t>(model.nv());
          const std::size_t p = mbcd::kParametersPerJoint * n;
          mbcd::py::same_rows(q, qd, "q", "qd");
          mbcd::py::same_rows(q, qdd, "q", "qdd");
          auto Q = mbcd::py::rows(q, n, "q");
          auto QD = mbcd::py::rows(qd, n, "qd");
          auto QDD = mbcd::py::rows(qdd, n, "qdd");
          // Stacked regressor W = [Y(0); Y(1); ...], shape (N*n, 14n): eq. 5's observation matrix.
          auto out = mbcd::py::new_array({q.shape(0) * n, p});
          Eigen::VectorXd qi(n), v(n), a(n);
          Eigen::MatrixXd Y(n, p);
          {
            nb::gil_scoped_release release;
            for (Eigen::Index k = 0; k < Q.rows(); ++k) {
              qi = Q.row(k).transpose();
              v = QD.row(k).transpose();
              a = QDD.row(k).transpose();
              mbcd::regressor(model, data, qi, v, a, Y);
              Eigen::Map<mbcd::py::RowMajor>(out.data() + k * n * p, n, p) = Y;
            }
          }
          return nb::cast(out);
        },
        "model"_a, "data"_a, "q"_a, "qd"_a, "qdd"_a,
        "Stacked regressor (N*n, 14n): rows k*n..k*n+n-1 are Y(q_k, qd_k, qdd_k).");
}
