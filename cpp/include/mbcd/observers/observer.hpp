// Common base of the disturbance observers (paper section 2.2 and 3.1).
//
// Every observer estimates the lumped disturbance tau_d of eq. 13 (N*m) from
// joint positions q (rad), velocities qd (rad/s) and joint torques tau (N*m).
// It is built from a shared, immutable mbcd::Model (held by reference: the
// caller keeps the Model alive for the observer's lifetime; it is never copied)
// and owns its own mbcd::Data workspace plus vectors sized at construction, so
// step() is noexcept and never allocates.
//
// Policies common to all observers (section 3.1):
//  * The first valid call initialises the state assuming no collision: the
//    returned estimate is 0 and `dt` of that call is not used.
//  * Non-finite input (NaN/inf in q, qd, tau or dt): the state is held, the last
//    estimate is returned and status() is kHeldNonFinite. The dt of a held
//    sample (when finite and > 0) is added to the next valid step, so a gap in
//    the data is integrated over its true length.
//  * dt <= 0: the state is held, the last estimate returned, status() is
//    kHeldBadDt (that dt is discarded).
//  No exception is thrown by step().
//
// This header does not include Pinocchio (only mbcd/dynamics.hpp).
#pragma once

#include <cmath>

#include "mbcd/dynamics.hpp"
#include "mbcd/model.hpp"

namespace mbcd {

/// How C(q, qd)^T qd (eq. 23) is evaluated.
enum class CoriolisMethod : int {
  kAnalytic = 0,          ///< analytic O(n) kinetic-energy gradient (mbcd::momentum_terms)
  kFiniteDifference = 1,  ///< mbcd::coriolis_transpose_qd_fd (paper eq. 37)
};

/// Outcome of the last step().
enum class StepStatus : int {
  kOk = 0,             ///< state advanced by dt
  kInitialized = 1,    ///< first valid sample: state initialised, estimate 0
  kHeldNonFinite = 2,  ///< NaN/inf in the input: last estimate held
  kHeldBadDt = 3,      ///< dt <= 0 (or non-finite): last estimate held
  kNotStarted = 4,     ///< no step() since construction/reset()
};

/// Abstract disturbance observer (the paper's library's "observer" class, section 3.1).
class Observer {
 public:
  explicit Observer(const Model& model);
  virtual ~Observer() = default;
  Observer(const Observer&) = delete;
  Observer& operator=(const Observer&) = delete;

  /// Advance by one sample and return tau_d (N*m, n entries). q rad, qd rad/s,
  /// tau N*m, dt s = time since the previous call. See the policies above.
  const Vector& step(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                     double dt) noexcept;

  /// Forget the state: the next valid step() initialises again.
  void reset() noexcept;

  /// Last estimate tau_d, N*m.
  const Vector& estimate() const noexcept { return tau_d_; }
  StepStatus status() const noexcept { return status_; }
  bool initialized() const noexcept { return initialized_; }
  int nv() const noexcept { return n_; }
  const Model& model() const noexcept { return model_; }

 protected:
  /// First valid sample: set the state so that the estimate is 0 (tau_d_ is zeroed before).
  virtual void initialize(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau) noexcept = 0;
  /// Advance the state by dt > 0 and write tau_d_.
  virtual void update(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                      double dt) noexcept = 0;
  /// Observer-specific part of reset() (tau_d_ and flags are handled by the base).
  virtual void reset_state() noexcept {}

  /// Per-step terms of the momentum dynamics, eq. 26: p = M qd (N*m*s) and the input
  /// u = tau + C^T qd - g - F(qd, tau) (N*m; F with the load-dependent term at the measured tau), shared by the momentum, sliding-mode, Kalman and
  /// filtered-dynamics observers. p, C^T qd and g come from one fused pass when C^T qd is
  /// analytic (mbcd::momentum_terms), from three calls with the eq. 37 variant.
  struct MomentumInput {
    explicit MomentumInput(int n) : p(Vector::Zero(n)), ctqd(Vector::Zero(n)), g(Vector::Zero(n)),
                                    f(Vector::Zero(n)), u(Vector::Zero(n)) {}
    Vector p, ctqd, g, f, u;
  };
  void momentum_input(const ConstVectorRef& q, const ConstVectorRef& qd, const ConstVectorRef& tau,
                      MomentumInput& in) noexcept {
    if (coriolis_method_ == CoriolisMethod::kFiniteDifference) {
      momentum(model_, data_, q, qd, in.p);
      coriolis_transpose_qd_fd(model_, data_, q, qd, in.ctqd, fd_step_);
      gravity(model_, data_, q, in.g);
    } else {
      momentum_terms(model_, data_, q, qd, in.p, in.ctqd, in.g);
    }
    friction(model_, qd, tau, in.f);
    in.u = tau + in.ctqd - in.g - in.f;
  }
  void set_coriolis(CoriolisMethod m, double fd_step) noexcept {
    coriolis_method_ = m;
    fd_step_ = fd_step;
  }

  const Model& model_;
  Data data_;
  int n_;
  Vector tau_d_;

 private:
  CoriolisMethod coriolis_method_ = CoriolisMethod::kAnalytic;
  double fd_step_ = 1e-6;
  StepStatus status_ = StepStatus::kNotStarted;
  bool initialized_ = false;
  double pending_dt_ = 0.0;
};

namespace detail {

/// Coefficients of the first-order low-pass Omega/(s + Omega) discretised by the
/// bilinear transform s = (2/dt)(z-1)/(z+1): y_k = k1 y_{k-1} + k2 (x_k + x_{k-1})
/// (section 3.1.5). With `prewarp`, Omega = (2/dt) tan(w dt/2) so that the
/// discrete filter has its -3 dB point exactly at w (rad/s); prewarping is
/// skipped when w dt/2 >= pi/4 (a very long dt), where tan would explode.
/// Returns Omega (rad/s), the continuous cut-off the discrete filter realises.
inline double bilinear_lowpass(double w, double dt, bool prewarp, double& k1, double& k2) noexcept {
  const double a = 2.0 / dt;
  const double half = 0.5 * w * dt;
  const double omega = (prewarp && half < 0.7853981633974483) ? a * std::tan(half) : w;
  k1 = (a - omega) / (a + omega);
  k2 = omega / (a + omega);
  return omega;
}

}  // namespace detail

}  // namespace mbcd
