// Kalman disturbance observer (paper eqs. 26-28, sections 3.1.4 and 3.3.2).
//
// Extended state zeta = [p; omega] (eq. 28) with tau_d = omega (F = I) and the
// disturbance model d/dt omega = G omega + w (eq. 27; G = 0, a random walk, by default):
//   d/dt p = u + omega + v_p,   u = tau + C^T qd - g - F   (eq. 26),   y = p = M(q) qd.
// Noise intensities (continuous white noise, diagonal): q_p of the unmodelled torque
// on d/dt p in (N*m)^2*s, q_omega of the disturbance random walk in (N*m)^2/s.
// Measurement covariance R_p = M diag(r_qd) M^T, r_qd the velocity noise variance in
// (rad/s)^2 (section 3.3.2), recomputed each step from M(q).
//
// Discretisation (u held over the step at the mean of its two end samples):
//  * dt within `dt_tolerance` (relative) of the nominal `dt`: the exact
//    Phi = expm(A dt), Bd and Q_d (Van Loan) precomputed at construction;
//  * otherwise (dt varies): Phi(dt/2) by a truncated Taylor series with scaling and
//    squaring, Phi(dt) = Phi(dt/2)^2, and Q_d, Bd by Simpson's rule on
//    int Phi Q Phi^T, which is always positive semidefinite and exact when G = 0.
//    With G = 0 the discrete model is in closed form for any dt, so a jump in dt only
//    widens the prediction covariance; it cannot blow up.
// Initial state [p(0); 0] (no collision, section 3.1), P(0) = diag(R_p(0), p0_omega).
//
// With `fixed_gain` (2n x n) set, the covariance recursion is skipped and the update
// uses that gain: a linear state observer of eq. 28 designed by pole placement
// (section 3.3.2; Python helper mbcd.observers.momentum.pole_placement_gain).
// Cost per step: one CRBA (M, for R_p), one fused p / C^T qd / g pass, F, one n x n LLT and O(n^2 * 2n) products.
#pragma once

#include <Eigen/Cholesky>

#include "mbcd/observers/observer.hpp"

namespace mbcd {

class KalmanDisturbanceObserver final : public Observer {
 public:
  struct Config {
    Vector q_p;                ///< (N*m)^2*s, intensity of the unmodelled torque (>= 0)
    Vector q_omega;            ///< (N*m)^2/s, intensity of the disturbance random walk (>= 0)
    Vector r_qd;               ///< (rad/s)^2, velocity measurement variance (> 0 unless fixed_gain)
    Matrix g_matrix;           ///< G of eq. 27, n x n, 1/s; empty = 0 (random walk)
    Vector p0_omega;           ///< (N*m)^2, initial disturbance variance; empty = 0
    double dt = 1e-3;          ///< s, nominal sampling time (exact discretisation precomputed)
    double dt_tolerance = 1e-6;  ///< relative tolerance for "dt equals the nominal dt"
    Matrix fixed_gain;         ///< 2n x n measurement-update gain; empty = Kalman gain
    CoriolisMethod coriolis = CoriolisMethod::kAnalytic;
    double fd_step = 1e-6;
  };
  /// Throws std::invalid_argument on wrong sizes or negative covariances.
  KalmanDisturbanceObserver(const Model& model, Config config);
  const Config& config() const noexcept { return cfg_; }
  /// Covariance of [p; omega], 2n x 2n.
  const Matrix& covariance() const noexcept { return P_; }
  /// Precomputed exact discrete model for the nominal dt: Phi (2n x 2n), Q_d.
  const Matrix& phi() const noexcept { return phi0_; }
  const Matrix& q_discrete() const noexcept { return qd0_; }

 protected:
  void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept override;
  void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
              double dt) noexcept override;

 private:
  void drive(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept;
  void measurement_covariance() noexcept;
  void discretise_varying(double dt) noexcept;
  Config cfg_;
  bool random_walk_;
  bool fixed_;
  Matrix A_, Qc_;                  // continuous model
  Matrix phi0_, bd0_, qd0_;        // exact, nominal dt
  Matrix phi_, bd_, qdv_, phih_;   // varying-dt workspace
  Matrix w1_, w2_, w3_;            // 2n x 2n workspaces
  Matrix P_, Pt_, Kt_, M_, R_, S_, tmp_nn_;
  Vector x_, xw_, nu_, ubar_;
  MomentumInput in_{n_};
  Vector u_prev_;
  Eigen::LLT<Matrix> llt_;
};

namespace detail {
/// exp(A) by a truncated Taylor series of `order` terms after scaling A by 2^-s
/// (||A/2^s||_inf <= 0.25), then s squarings. `out`, `w1`, `w2` must be preallocated
/// with A's size; allocation-free. Used offline (order 16, exact to rounding) and per
/// step when dt varies (order 6).
void expm_taylor(const Matrix& A, Matrix& out, Matrix& w1, Matrix& w2, int order) noexcept;
}  // namespace detail

}  // namespace mbcd
