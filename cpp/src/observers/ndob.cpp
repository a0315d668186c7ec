// Nonlinear disturbance observer, eqs. 17-21 (see the header).
#include "mbcd/observers/ndob.hpp"

#include <stdexcept>
#include <string>

namespace mbcd {

NonlinearDisturbanceObserver::NonlinearDisturbanceObserver(const Model& model, Config config)
    : Observer(model), cfg_(std::move(config)), llt_(model.nv()) {
  const Matrix& Y = cfg_.y;
  if (Y.rows() != n_ || Y.cols() != n_) {
    throw std::invalid_argument("NonlinearDisturbanceObserver: Y is " + std::to_string(Y.rows()) + " x " +
                                std::to_string(Y.cols()) + "; expected " + std::to_string(n_) + " x " +
                                std::to_string(n_));
  }
  if (!Y.allFinite() || (Y - Y.transpose()).cwiseAbs().maxCoeff() > 1e-9 * (1.0 + Y.cwiseAbs().maxCoeff())) {
    throw std::invalid_argument("NonlinearDisturbanceObserver: Y must be finite and symmetric");
  }
  Eigen::LLT<Matrix> check(Y);
  if (check.info() != Eigen::Success) {
    throw std::invalid_argument("NonlinearDisturbanceObserver: Y must be positive definite (N*m*s)");
  }
  for (Vector* v : {&z_, &psi_, &h_, &w_, &v_, &zeros_}) *v = Vector::Zero(n_);
  M_ = Matrix::Zero(n_, n_);
  A_ = Matrix::Zero(n_, n_);
}

void NonlinearDisturbanceObserver::initialize(const ConstVectorRef& q, const ConstVectorRef& qd,
                                              const ConstVectorRef& tau) noexcept {
  psi_.noalias() = cfg_.y * qd;
  z_ = -psi_;
}

void NonlinearDisturbanceObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd,
                                          const ConstVectorRef& tau, double dt) noexcept {
  mass_matrix(model_, data_, q, M_);
  inverse_dynamics(model_, data_, q, qd, zeros_, h_);  // C qd + F + g
  psi_.noalias() = cfg_.y * qd;
  w_ = h_ - tau - psi_;
  A_ = M_ + dt * cfg_.y;
  llt_.compute(A_);
  v_ = z_ - w_;
  llt_.solveInPlace(v_);
  z_ = w_;
  z_.noalias() += M_ * v_;
  tau_d_ = z_ + psi_;
}

}  // namespace mbcd
