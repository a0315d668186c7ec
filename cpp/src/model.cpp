// mbcd::Model and mbcd::Data: construction, validation, parameters.
#include "detail/impl.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace mbcd {

namespace detail {

DataImpl::DataImpl(const ModelImpl& m)
    : pin(m.pin),
      zeros(Vector::Zero(m.pin.nv)),
      tmp_a(m.pin.nv), tmp_b(m.pin.nv), tau_friction(m.pin.nv), q_shift(m.pin.nq),
      momentum_sum(static_cast<std::size_t>(m.pin.njoints), pinocchio::Force::Zero()),
      gravity_sum(static_cast<std::size_t>(m.pin.njoints), pinocchio::Force::Zero()),
      axes_world(static_cast<std::size_t>(m.pin.nv), pinocchio::Motion::Zero()),
      frame_jacobian(Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, m.pin.nv)) {}

// Checks the parsed model is a serial chain of 1-DoF revolute joints and fills
// the mbcd-specific fields. `source` names the file in messages.
std::unique_ptr<ModelImpl> make_impl(pinocchio::Model&& pin, const std::string& source) {
  auto impl = std::make_unique<ModelImpl>();
  impl->pin = std::move(pin);
  const auto& m = impl->pin;
  if (m.njoints <= 1) {
    throw std::invalid_argument(source + ": no movable joint found; expected a serial chain of revolute joints");
  }
  pinocchio::Data d(m);
  for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(m.njoints); ++i) {
    const std::string& name = m.names[i];
    const std::string type = m.joints[i].shortname();
    const bool revolute = type == "JointModelRX" || type == "JointModelRY" || type == "JointModelRZ" ||
                          type == "JointModelRevoluteUnaligned";
    if (!revolute) {
      std::string what = "is of type " + type;
      if (type.find("Prismatic") != std::string::npos || type.rfind("JointModelP", 0) == 0) {
        what = "is prismatic";
      } else if (type.find("RUB") != std::string::npos || type.find("Unbounded") != std::string::npos) {
        what = "is continuous (unbounded revolute)";
      } else if (type.find("FreeFlyer") != std::string::npos) {
        what = "is floating";
      }
      throw std::invalid_argument(source + ": joint '" + name + "' " + what +
                                  ", which is not supported; mbcd expects revolute joints with limits "
                                  "(a continuous joint can be declared revolute with its range)");
    }
    if (m.parents[i] != i - 1) {
      throw std::invalid_argument(source + ": joint '" + name + "' does not continue the chain of joint '" +
                                  m.names[i - 1] + "'; mbcd expects a serial chain");
    }
    impl->joint_names.push_back(name);
    // Axis of the revolute joint in its own frame, read once from the motion subspace.
    Eigen::VectorXd qn = pinocchio::neutral(m);
    m.joints[i].calc(d.joints[i].derived(), qn);
    const Eigen::Matrix<double, 6, 1> S = d.joints[i].S().matrix().col(0);
    impl->axes.push_back(S.tail<3>());
  }
  // Body (link) names: the first frame of type BODY attached to each joint.
  impl->link_names.assign(static_cast<std::size_t>(m.nv), std::string());
  for (const auto& f : m.frames) {
    if (f.type == pinocchio::BODY && f.parentJoint >= 1) {
      auto& slot = impl->link_names[f.parentJoint - 1];
      if (slot.empty()) slot = f.name;
    }
  }
  impl->fv = Vector::Zero(m.nv);
  impl->fc = Vector::Zero(m.nv);
  impl->fo = Vector::Zero(m.nv);
  impl->sign_velocity = Vector::Zero(m.nv);
  impl->fs = Vector::Constant(m.nv, std::numeric_limits<double>::quiet_NaN());
  impl->vst = impl->fs;
  impl->stribeck.assign(static_cast<std::size_t>(m.nv), 0);
  impl->mu = Vector::Zero(m.nv);
  impl->pin_no_gravity = impl->pin;
  impl->pin_no_gravity.gravity.setZero();
  return impl;
}

}  // namespace detail

Model::Model(std::unique_ptr<detail::ModelImpl> impl) : impl_(std::move(impl)) {}
Model::Model(const Model& other) : impl_(std::make_unique<detail::ModelImpl>(*other.impl_)) {}
Model& Model::operator=(const Model& other) {
  if (this != &other) impl_ = std::make_unique<detail::ModelImpl>(*other.impl_);
  return *this;
}
Model::Model(Model&&) noexcept = default;
Model& Model::operator=(Model&&) noexcept = default;
Model::~Model() = default;

int Model::nv() const noexcept { return impl_->pin.nv; }
const std::vector<std::string>& Model::joint_names() const noexcept { return impl_->joint_names; }
const std::vector<std::string>& Model::link_names() const noexcept { return impl_->link_names; }

int Model::frame_id(const std::string& name) const {
  const auto& frames = impl_->pin.frames;
  // A link (BODY) wins over a joint or fixed-joint frame of the same name.
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].name == name && frames[i].type == pinocchio::BODY) return static_cast<int>(i);
  }
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].name == name) return static_cast<int>(i);
  }
  std::string list;
  for (const auto& f : frames) list += (list.empty() ? "" : ", ") + f.name;
  throw std::invalid_argument("frame '" + name + "' is not a frame of the model; frames are " + list);
}

Vector Model::standard_parameters() const {
  const auto& m = impl_->pin;
  Vector pi(kParametersPerJoint * m.nv);
  for (int j = 0; j < m.nv; ++j) {
    const auto dyn = m.inertias[j + 1].toDynamicParameters();
    auto b = pi.segment<kParametersPerJoint>(kParametersPerJoint * j);
    for (int k = 0; k < 10; ++k) b[k] = dyn[detail::kFromPinocchio[k]];
    b[kRotorInertia] = m.armature[j];
    b[kViscous] = impl_->fv[j]; b[kCoulomb] = impl_->fc[j]; b[kOffset] = impl_->fo[j];
  }
  return pi;
}

void Model::set_standard_parameters(const ConstVectorRef& pi) {
  auto& m = impl_->pin;
  if (pi.size() != kParametersPerJoint * m.nv) {
    std::ostringstream os;
    os << "standard parameter vector has " << pi.size() << " entries; expected 14 per joint = "
       << kParametersPerJoint * m.nv;
    throw std::invalid_argument(os.str());
  }
  for (int j = 0; j < m.nv; ++j) {
    const auto b = pi.segment<kParametersPerJoint>(kParametersPerJoint * j);
    if (!b.allFinite()) {
      throw std::invalid_argument("standard parameters of joint '" + impl_->joint_names[j] + "' are not finite");
    }
    const double mass = b[kMass];
    const Eigen::Vector3d h(b[kHx], b[kHy], b[kHz]);
    if (std::abs(mass) < 1e-12 && h.norm() > 1e-12) {
      throw std::invalid_argument("link of joint '" + impl_->joint_names[j] +
                                  "' has zero mass but a non-zero first moment h; no rigid body has that");
    }
    Eigen::Matrix<double, 10, 1> dyn;
    for (int k = 0; k < 10; ++k) dyn[detail::kFromPinocchio[k]] = b[k];
    if (std::abs(mass) < 1e-12) {
      // Massless link: Pinocchio stores the lever h/m, so build it directly about the origin.
      pinocchio::Symmetric3 I(b[kIxx], b[kIxy], b[kIyy], b[kIxz], b[kIyz], b[kIzz]);
      m.inertias[j + 1] = pinocchio::Inertia(0.0, Eigen::Vector3d::Zero(), I);
    } else {
      m.inertias[j + 1] = pinocchio::Inertia::FromDynamicParameters(dyn);
    }
    m.armature[j] = b[kRotorInertia];
    impl_->fv[j] = b[kViscous];
    impl_->fc[j] = b[kCoulomb];
    impl_->fo[j] = b[kOffset];
  }
  sync_gravity_free_copy();
}

void Model::sync_gravity_free_copy() {
  impl_->pin_no_gravity = impl_->pin;
  impl_->pin_no_gravity.gravity.setZero();
}

FrictionSign Model::friction_sign() const noexcept { return impl_->sign_kind; }
Vector Model::friction_sign_velocities() const { return impl_->sign_velocity; }

void Model::set_friction_sign(FrictionSign kind, double v) {
  set_friction_sign(kind, Vector::Constant(nv(), v));
}

void Model::set_friction_sign(FrictionSign kind, const ConstVectorRef& v) {
  if (kind != FrictionSign::exact && kind != FrictionSign::smooth && kind != FrictionSign::dead_band) {
    throw std::invalid_argument("friction sign kind must be exact, smooth or dead_band");
  }
  if (v.size() != nv()) {
    std::ostringstream os;
    os << "friction sign velocity has " << v.size() << " entries; expected one per joint = " << nv();
    throw std::invalid_argument(os.str());
  }
  for (int j = 0; j < nv(); ++j) {
    if (!(v[j] >= 0.0) || !std::isfinite(v[j])) {
      std::ostringstream os;
      os << "friction sign velocity of joint '" << impl_->joint_names[j] << "' is " << v[j]
         << "; expected finite and >= 0 rad/s";
      throw std::invalid_argument(os.str());
    }
  }
  impl_->sign_kind = kind;
  if (kind == FrictionSign::exact) {
    impl_->sign_velocity.setZero();
  } else {
    impl_->sign_velocity = v;
  }
}

double Model::friction_sign_velocity() const noexcept {
  if (impl_->sign_kind != FrictionSign::smooth) return 0.0;
  return impl_->sign_velocity.size() ? impl_->sign_velocity.maxCoeff() : 0.0;
}

void Model::set_friction_sign_velocity(double v_s) {
  set_friction_sign(v_s > 0.0 ? FrictionSign::smooth : FrictionSign::exact, v_s);
}

bool Model::has_friction_stribeck() const noexcept {
  for (char on : impl_->stribeck) {
    if (on) return true;
  }
  return false;
}
Vector Model::friction_stribeck_static() const { return impl_->fs; }
Vector Model::friction_stribeck_velocity() const { return impl_->vst; }

void Model::set_friction_stribeck(const ConstVectorRef& fs, const ConstVectorRef& vst) {
  const int n = nv();
  if (fs.size() != n || vst.size() != n) {
    std::ostringstream os;
    os << "Stribeck friction has " << fs.size() << " fs and " << vst.size() << " vst entries; expected "
       << n << " each (one per joint)";
    throw std::invalid_argument(os.str());
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Vector fs_new = Vector::Constant(n, nan), vst_new = Vector::Constant(n, nan);
  std::vector<char> on(static_cast<std::size_t>(n), 0);
  for (int j = 0; j < n; ++j) {
    if (std::isnan(fs[j])) continue;
    if (!std::isfinite(fs[j]) || !std::isfinite(vst[j]) || !(vst[j] > 0.0)) {
      std::ostringstream os;
      os << "Stribeck friction of joint '" << impl_->joint_names[j] << "': fs = " << fs[j] << " N*m, vst = "
         << vst[j] << " rad/s; expected a finite fs and a finite vst > 0 (or fs = NaN for no Stribeck term)";
      throw std::invalid_argument(os.str());
    }
    fs_new[j] = fs[j];
    vst_new[j] = vst[j];
    on[static_cast<std::size_t>(j)] = 1;
  }
  impl_->fs = std::move(fs_new);
  impl_->vst = std::move(vst_new);
  impl_->stribeck = std::move(on);
}

void Model::clear_friction_stribeck() noexcept {
  impl_->fs.setConstant(std::numeric_limits<double>::quiet_NaN());
  impl_->vst.setConstant(std::numeric_limits<double>::quiet_NaN());
  std::fill(impl_->stribeck.begin(), impl_->stribeck.end(), 0);
}

bool Model::has_load_friction() const noexcept { return impl_->load_friction; }
Vector Model::load_friction() const { return impl_->mu; }

void Model::set_load_friction(const ConstVectorRef& mu) {
  const int n = nv();
  if (mu.size() != n) {
    std::ostringstream os;
    os << "load-dependent friction has " << mu.size() << " coefficients; expected " << n << " (one per joint)";
    throw std::invalid_argument(os.str());
  }
  for (int j = 0; j < n; ++j) {
    // mu < 1 keeps tau - mu |tau| s strictly increasing in tau, so inverse dynamics has one solution.
    if (!std::isfinite(mu[j]) || mu[j] < 0.0 || mu[j] >= 1.0) {
      std::ostringstream os;
      os << "load-dependent friction of joint '" << impl_->joint_names[j] << "': mu = " << mu[j]
         << "; expected 0 <= mu < 1 (the Coulomb friction per N*m of transmitted torque)";
      throw std::invalid_argument(os.str());
    }
  }
  impl_->mu = mu;
  impl_->load_friction = (mu.array() != 0.0).any();
}

void Model::clear_load_friction() noexcept {
  impl_->mu.setZero();
  impl_->load_friction = false;
}

Eigen::Vector3d Model::gravity() const noexcept { return impl_->pin.gravity.linear(); }
void Model::set_gravity(const Eigen::Vector3d& g) {
  if (!g.allFinite()) throw std::invalid_argument("gravity must be finite");
  impl_->pin.gravity.linear(g);
}

Vector Model::position_lower() const { return impl_->pin.lowerPositionLimit; }
Vector Model::position_upper() const { return impl_->pin.upperPositionLimit; }
Vector Model::velocity_limit() const { return impl_->pin.velocityLimit; }
Vector Model::effort_limit() const { return impl_->pin.effortLimit; }

Data::Data(const Model& model) : impl_(std::make_unique<detail::DataImpl>(model.impl())) {}
Data::Data(const Data& other) : impl_(std::make_unique<detail::DataImpl>(*other.impl_)) {}
Data& Data::operator=(const Data& other) {
  if (this != &other) impl_ = std::make_unique<detail::DataImpl>(*other.impl_);
  return *this;
}
Data::Data(Data&&) noexcept = default;
Data& Data::operator=(Data&&) noexcept = default;
Data::~Data() = default;
int Data::nv() const noexcept { return static_cast<int>(impl_->zeros.size()); }

}  // namespace mbcd
