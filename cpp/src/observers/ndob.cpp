// Nonlinear disturbance observer, eqs. 17-21 (see the header).
#include "mbcd/observers/ndob.hpp"

#include <stdexcept>
#include <string>

#include "../detail/mass_nle.hpp"
#include "mbcd/dynamics.hpp"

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

namespace {

// One implicit-Euler step (header) on fixed-size N x N blocks (no heap, fixed-size LLT): the
// same arithmetic as the generic path below, in Eigen's fixed-size kernels. M and
// h = C qd + g come from the one fused pass (detail::mass_matrix_nle).
template <int N>
void step_fixed(const Model& model, Data& data, const Matrix& Yd, const ConstVectorRef& q, const ConstVectorRef& qd,
                const ConstVectorRef& tau, double dt, Vector& z, Vector& psi, Vector& tau_d) noexcept {
  using MatN = Eigen::Matrix<double, N, N>;
  using VecN = Eigen::Matrix<double, N, 1>;
  const Eigen::Map<const MatN> Y(Yd.data());
  MatN M;
  VecN h, f;
  detail::mass_matrix_nle(model, data, q, qd, M, h);
  friction(model, qd, tau, f);
  const VecN p = Y * qd;
  const VecN w = h + f - tau - p;
  const MatN A = M + dt * Y;
  Eigen::LLT<MatN> llt(A);
  VecN v = z - w;
  llt.solveInPlace(v);
  VecN zn = w;
  zn.noalias() += M * v;
  z = zn;
  psi = p;
  tau_d = zn + p;
}

}  // namespace

void NonlinearDisturbanceObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd,
                                          const ConstVectorRef& tau, double dt) noexcept {
  if (n_ == 6) {
    step_fixed<6>(model_, data_, cfg_.y, q, qd, tau, dt, z_, psi_, tau_d_);
    return;
  }
  // M (full) and h = C qd + g from one pass, plus F: h = C qd + F + g.
  detail::mass_matrix_nle(model_, data_, q, qd, M_, h_);
  friction(model_, qd, tau, w_);
  h_ += w_;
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
