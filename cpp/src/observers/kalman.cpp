// Kalman disturbance observer, eqs. 26-28 (see the header).
#include "mbcd/observers/kalman.hpp"

#include <stdexcept>
#include <string>

namespace mbcd {

namespace detail {
void expm_taylor(const Matrix& A, Matrix& out, Matrix& w1, Matrix& w2, int order) noexcept {
  const double norm = A.cwiseAbs().rowwise().sum().maxCoeff();
  int s = 0;
  if (norm > 0.25) s = static_cast<int>(std::ceil(std::log2(norm / 0.25)));
  const double scale = std::ldexp(1.0, -s);
  out.setIdentity();
  for (int k = order; k >= 1; --k) {  // Horner: I + X/k (I + X/(k+1) (...))
    w1.noalias() = A * out;
    out = w1 * (scale / k);
    out.diagonal().array() += 1.0;
  }
  for (int i = 0; i < s; ++i) {
    w2.noalias() = out * out;
    out.swap(w2);
  }
}
}  // namespace detail

namespace {
void check_vec(Vector& v, int n, const char* name, bool may_be_empty, bool strictly_positive) {
  if (v.size() == 0 && may_be_empty) {
    v = Vector::Zero(n);
    return;
  }
  if (v.size() != n) {
    throw std::invalid_argument(std::string("KalmanDisturbanceObserver: ") + name + " has " +
                                std::to_string(v.size()) + " entries; expected " + std::to_string(n) +
                                " (one per joint)");
  }
  for (int i = 0; i < n; ++i) {
    const bool ok = std::isfinite(v[i]) && (strictly_positive ? v[i] > 0.0 : v[i] >= 0.0);
    if (!ok) {
      throw std::invalid_argument(std::string("KalmanDisturbanceObserver: ") + name + "[" + std::to_string(i) +
                                  "] = " + std::to_string(v[i]) + (strictly_positive ? "; expected > 0" : "; expected >= 0"));
    }
  }
}
}  // namespace

KalmanDisturbanceObserver::KalmanDisturbanceObserver(const Model& model, Config config)
    : Observer(model), cfg_(std::move(config)), llt_(model.nv()) {
  const int n = n_, N = 2 * n_;
  fixed_ = cfg_.fixed_gain.size() > 0;
  check_vec(cfg_.q_p, n, "q_p", true, false);
  check_vec(cfg_.q_omega, n, "q_omega", fixed_, false);
  check_vec(cfg_.r_qd, n, "r_qd", fixed_, !fixed_);
  check_vec(cfg_.p0_omega, n, "p0_omega", true, false);
  if (fixed_ && (cfg_.fixed_gain.rows() != N || cfg_.fixed_gain.cols() != n)) {
    throw std::invalid_argument("KalmanDisturbanceObserver: fixed_gain is " + std::to_string(cfg_.fixed_gain.rows()) +
                                " x " + std::to_string(cfg_.fixed_gain.cols()) + "; expected " + std::to_string(N) +
                                " x " + std::to_string(n));
  }
  if (cfg_.g_matrix.size() == 0) cfg_.g_matrix = Matrix::Zero(n, n);
  if (cfg_.g_matrix.rows() != n || cfg_.g_matrix.cols() != n || !cfg_.g_matrix.allFinite()) {
    throw std::invalid_argument("KalmanDisturbanceObserver: g_matrix must be a finite " + std::to_string(n) + " x " +
                                std::to_string(n) + " matrix (1/s)");
  }
  if (!(cfg_.dt > 0.0) || !std::isfinite(cfg_.dt)) {
    throw std::invalid_argument("KalmanDisturbanceObserver: dt = " + std::to_string(cfg_.dt) + "; expected > 0 s");
  }
  set_coriolis(cfg_.coriolis, cfg_.fd_step);
  random_walk_ = cfg_.g_matrix.isZero(0.0);

  A_ = Matrix::Zero(N, N);
  A_.topRightCorner(n, n).setIdentity();
  A_.bottomRightCorner(n, n) = cfg_.g_matrix;
  Qc_ = Matrix::Zero(N, N);
  Qc_.diagonal().head(n) = cfg_.q_p;
  Qc_.diagonal().tail(n) = cfg_.q_omega;

  // Exact discretisation for the nominal dt (setup: allocation is fine here).
  {
    const double dt = cfg_.dt;
    Matrix Z = Matrix::Zero(2 * N, 2 * N), E(2 * N, 2 * N), a(2 * N, 2 * N), b(2 * N, 2 * N);
    Z.topLeftCorner(N, N) = -A_ * dt;  // Van Loan (1978)
    Z.topRightCorner(N, N) = Qc_ * dt;
    Z.bottomRightCorner(N, N) = A_.transpose() * dt;
    detail::expm_taylor(Z, E, a, b, 16);
    phi0_ = E.bottomRightCorner(N, N).transpose();
    qd0_ = phi0_ * E.topRightCorner(N, N);
    qd0_ = 0.5 * (qd0_ + qd0_.transpose()).eval();
    Matrix Zb = Matrix::Zero(N + n, N + n), Eb(N + n, N + n), c(N + n, N + n), d(N + n, N + n);
    Zb.topLeftCorner(N, N) = A_ * dt;
    Zb.block(0, N, n, n).setIdentity();
    Zb.block(0, N, n, n) *= dt;  // B = [I; 0]
    detail::expm_taylor(Zb, Eb, c, d, 16);
    bd0_ = Eb.topRightCorner(N, n);
  }
  phi_ = phi0_;
  bd_ = bd0_;
  qdv_ = qd0_;
  phih_ = Matrix::Zero(N, N);
  w1_ = Matrix::Zero(N, N);
  w2_ = Matrix::Zero(N, N);
  w3_ = Matrix::Zero(N, N);
  P_ = Matrix::Zero(N, N);
  Pt_ = Matrix::Zero(n, N);
  Kt_ = Matrix::Zero(n, N);
  M_ = Matrix::Zero(n, n);
  R_ = Matrix::Zero(n, n);
  S_ = Matrix::Zero(n, n);
  tmp_nn_ = Matrix::Zero(n, n);
  x_ = Vector::Zero(N);
  xw_ = Vector::Zero(N);
  for (Vector* v : {&nu_, &ubar_, &u_prev_}) *v = Vector::Zero(n);
}

void KalmanDisturbanceObserver::drive(const ConstVectorRef& q, const ConstVectorRef& qd,
                                      const ConstVectorRef& tau) noexcept {
  // M only enters R_p = M R_qd M^T of the Kalman gain; a fixed (pole-placed) gain needs no CRBA
  if (!fixed_) mass_matrix(model_, data_, q, M_);
  momentum_input(q, qd, tau, in_);
}

void KalmanDisturbanceObserver::measurement_covariance() noexcept {
  // R_p = M diag(r_qd) M^T (section 3.3.2)
  tmp_nn_ = M_ * cfg_.r_qd.asDiagonal();
  R_.noalias() = tmp_nn_ * M_.transpose();
}

void KalmanDisturbanceObserver::initialize(const ConstVectorRef& q, const ConstVectorRef& qd,
                                           const ConstVectorRef& tau) noexcept {
  drive(q, qd, tau);
  x_.setZero();
  x_.head(n_) = in_.p;
  P_.setZero();
  if (!fixed_) {
    measurement_covariance();
    P_.topLeftCorner(n_, n_) = R_;
    P_.diagonal().tail(n_) = cfg_.p0_omega;
  }
  u_prev_ = in_.u;
}

void KalmanDisturbanceObserver::discretise_varying(double dt) noexcept {
  const int n = n_;
  w3_ = A_ * (0.5 * dt);
  detail::expm_taylor(w3_, phih_, w1_, w2_, 6);
  phi_.noalias() = phih_ * phih_;
  // Simpson on int_0^dt Phi(s) Qc Phi(s)^T ds and int_0^dt Phi(s) B ds.
  w1_.noalias() = phih_ * Qc_;
  w2_.noalias() = w1_ * phih_.transpose();
  qdv_ = Qc_ + 4.0 * w2_;
  w1_.noalias() = phi_ * Qc_;
  w2_.noalias() = w1_ * phi_.transpose();
  qdv_ += w2_;
  qdv_ *= dt / 6.0;
  bd_ = 4.0 * phih_.leftCols(n) + phi_.leftCols(n);
  bd_.topRows(n).diagonal().array() += 1.0;
  bd_ *= dt / 6.0;
}

void KalmanDisturbanceObserver::update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                                       double dt) noexcept {
  const int n = n_;
  drive(q, qd, tau);
  ubar_ = 0.5 * (u_prev_ + in_.u);
  u_prev_ = in_.u;

  // ---- prediction
  if (random_walk_) {
    // Closed form for G = 0, exact for any dt: Phi = [[I, dt I], [0, I]], Bd = [dt I; 0],
    // Q_d = [[q_p dt + q_w dt^3/3, q_w dt^2/2], [q_w dt^2/2, q_w dt]].
    x_.head(n) += dt * (ubar_ + x_.tail(n));
    if (!fixed_) {
      auto P11 = P_.topLeftCorner(n, n);
      auto P12 = P_.topRightCorner(n, n);
      auto P21 = P_.bottomLeftCorner(n, n);
      auto P22 = P_.bottomRightCorner(n, n);
      P11 += dt * (P12 + P21) + (dt * dt) * P22;
      P12 += dt * P22;
      P21 += dt * P22;
      P11.diagonal() += cfg_.q_p * dt + cfg_.q_omega * (dt * dt * dt / 3.0);
      P12.diagonal() += cfg_.q_omega * (0.5 * dt * dt);
      P21.diagonal() += cfg_.q_omega * (0.5 * dt * dt);
      P22.diagonal() += cfg_.q_omega * dt;
    }
  } else {
    const bool nominal = std::abs(dt - cfg_.dt) <= cfg_.dt_tolerance * cfg_.dt;
    const Matrix* phi = &phi0_;
    const Matrix* bd = &bd0_;
    const Matrix* qdm = &qd0_;
    if (!nominal) {
      discretise_varying(dt);
      phi = &phi_;
      bd = &bd_;
      qdm = &qdv_;
    }
    xw_.noalias() = (*phi) * x_;
    xw_.noalias() += (*bd) * ubar_;
    x_.swap(xw_);
    if (!fixed_) {
      w1_.noalias() = (*phi) * P_;
      P_.noalias() = w1_ * phi->transpose();
      P_ += *qdm;
    }
  }

  // ---- measurement update with y = p
  nu_ = in_.p - x_.head(n);
  if (fixed_) {
    x_.noalias() += cfg_.fixed_gain * nu_;
  } else {
    measurement_covariance();
    S_ = P_.topLeftCorner(n, n) + R_;
    llt_.compute(S_);
    Pt_ = P_.topRows(n);
    Kt_ = Pt_;
    llt_.solveInPlace(Kt_);  // K^T = S^-1 C P
    x_.noalias() += Kt_.transpose() * nu_;
    P_.noalias() -= Kt_.transpose() * Pt_;
    const int N = 2 * n;
    for (int i = 0; i < N; ++i) {
      for (int j = i + 1; j < N; ++j) {
        const double a = 0.5 * (P_(i, j) + P_(j, i));
        P_(i, j) = a;
        P_(j, i) = a;
      }
    }
  }
  tau_d_ = x_.tail(n);
}

}  // namespace mbcd
