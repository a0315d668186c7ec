// C++ unit test of the standstill-aware detector (issue 11): synthetic streams with known
// phases. Start-up settling, the rest band around the settled baseline, a new baseline at
// every stop, a command change that ends the rest before tau_d moves, a slow drift tracked
// while a slow push is not absorbed, the equivalence with the time-varying detector when it is
// never at rest, the creep rule (a baseline is not captured while the arm still creeps; a
// creep-free start and a config without creep velocities behave as before), the settle gate
// (a baseline is not captured while the estimate still moves with qd = 0; a stable start and a
// config without the gate behave as before; its noise floor moves the last restart and lets a
// noisy joint settle), a rest-only detector (fires through its rest band alone), and no heap
// allocation in step().
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "alloc_counter.hpp"
#include "check.hpp"
#include "mbcd/detection/standstill.hpp"

using mbcd::DetectionStatus;
using mbcd::StandstillMode;

namespace {

constexpr double kDt = 0.01;  // s (100 Hz, as the UR logs)

mbcd::StandstillConfig make_config() {
  mbcd::StaticThresholdConfig s;
  s.lower = Eigen::Vector2d(-20.0, -20.0);  // wide motion bounds (N*m): stiction at rest
  s.upper = Eigen::Vector2d(20.0, 20.0);
  mbcd::StandstillConfig c;
  c.motion = mbcd::TimeVaryingThresholdConfig::from_static(s);
  c.rest_bound = Eigen::Vector2d(1.0, 0.5);
  c.rest_velocity = 0.01;
  c.settle_time = 0.5;
  c.startup_time = 0.2;
  c.baseline_time = 0.05;
  c.drift_time = std::numeric_limits<double>::infinity();
  return c;
}

// tau_d of joint 1 holds at 7 N*m (stiction); a step of `push` N*m at `t_push`.
void test_startup_and_rest_band() {
  mbcd::StandstillDetector det(make_config());
  Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  int fired = -1;
  for (int k = 0; k < 200; ++k) {
    const double t = k * kDt;
    x << 7.0 + (t >= 1.0 ? 1.5 : 0.0), -3.0;
    const DetectionStatus s = det.step(x, qd, qdd, t);
    if (k < 20) CHECK(det.mode() == StandstillMode::kSettling);  // start-up: 0.2 s
    if (k >= 21 && k < 100) CHECK(det.mode() == StandstillMode::kRest);
    if (k == 50) {
      CHECK_NEAR(det.baseline()[0], 7.0, 1e-9);
      CHECK_NEAR(det.upper()[0], 8.0, 1e-9);   // baseline + rest band (inside the motion bound 20)
      CHECK_NEAR(det.lower()[1], -3.5, 1e-9);
    }
    if (s == DetectionStatus::kDetected) fired = k;
  }
  // 1.5 N*m above a 7 N*m hold: far inside the +-20 motion band, found by the rest band at once
  CHECK(fired == 100);
  CHECK(det.event().first_joint == 0 && det.event().sign[0] == 1);
}

// A motion (|qd| > rest_velocity) uses the motion bounds; each stop settles for settle_time
// and captures a new baseline (the held friction value differs after every stop).
void test_new_baseline_every_stop() {
  mbcd::StandstillDetector det(make_config());
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  bool fired = false;
  double base_after_second_stop = 0;
  for (int k = 0; k < 400; ++k) {
    const double t = k * kDt;
    const bool moving = (t >= 1.0 && t < 1.5);
    qd << (moving ? 0.5 : 0.0), 0.0;
    // held at 7 before the motion, -12 (other side of the stiction band) after it
    x << (t < 1.0 ? 7.0 : (moving ? 0.0 : -12.0)), 0.0;
    fired = fired || det.step(x, qd, qdd, t) == DetectionStatus::kDetected;
    if (moving) CHECK(det.mode() == StandstillMode::kMoving && std::isnan(det.baseline()[0]));
    if (t >= 1.5 && t < 1.99) CHECK(det.mode() == StandstillMode::kSettling);  // settle_time 0.5 s
    if (t >= 2.01) CHECK(det.mode() == StandstillMode::kRest);
    if (k == 300) base_after_second_stop = det.baseline()[0];
  }
  CHECK(!fired);  // the 19 N*m change of the held value across the motion is no collision
  CHECK_NEAR(base_after_second_stop, -12.0, 1e-9);
}

// The command (e.g. K * target current) changes a few samples before a commanded start moves
// the joint; that ends the rest at once, so the breakaway that follows is judged by the motion
// bounds. Without the command the same stream raises an event.
void test_command_change_while_at_rest() {
  for (int with_command = 0; with_command < 2; ++with_command) {
    mbcd::StandstillConfig c = make_config();
    if (with_command) c.command_tolerance = Eigen::Vector2d(0.1, 0.1);
    mbcd::StandstillDetector det(c);
    Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero(), cmd;
    bool fired = false;
    for (int k = 0; k < 200; ++k) {
      const double t = k * kDt;
      cmd << (t >= 1.0 ? 0.0 - 2.0 * (t - 1.0) / kDt : 0.0), 65.0;  // ramps from t = 1.0 s
      x << 7.0 - (t >= 1.02 ? std::min(10.0, 3.0 * (t - 1.01) / kDt) : 0.0), 0.0;  // breakaway from 1.02 s
      qd << (t >= 1.06 ? 0.05 : 0.0), 0.0;                           // joint moves from t = 1.06 s
      const DetectionStatus s = with_command ? det.step(x, qd, qdd, cmd, t) : det.step(x, qd, qdd, t);
      fired = fired || s == DetectionStatus::kDetected;
      if (with_command && k == 101) CHECK(det.mode() == StandstillMode::kMoving);
    }
    CHECK(fired == !with_command);
  }
}

// A slow drift of the held value (temperature) is tracked; a push that rises slowly to 3x the
// band is not absorbed: tracking stops once tau_d is drift_gate * band away from the baseline.
void test_drift_tracked_slow_push_not_absorbed() {
  mbcd::StandstillConfig c = make_config();
  c.drift_time = 2.0;
  c.drift_gate = 0.5;
  mbcd::StandstillDetector det(c);
  Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  int fired = -1;
  double drifted_baseline = 0;
  for (int k = 0; k < 6000; ++k) {
    const double t = k * kDt;
    const double drift = 0.02 * t;                                     // 0.02 N*m/s for 50 s: 1 N*m
    const double push = t >= 50.0 ? std::min(3.0, 3.0 * (t - 50.0) / 5.0) : 0.0;  // 5 s ramp to 3 N*m
    x << 7.0 + drift + push, 0.0;
    if (det.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired < 0) fired = k;
    if (k == 4999) drifted_baseline = det.baseline()[0];
  }
  CHECK(std::abs(drifted_baseline - (7.0 + 0.02 * 49.99)) < 0.1);  // lags the ramp by ~rate * tau
  CHECK(fired > 5000);
  // the push (0.6 N*m/s) crosses baseline + 1 N*m about 1.7 s into its ramp
  CHECK(fired < 5000 + 250);
}

// Never at rest (from_time_varying): exactly the time-varying detector.
void test_equals_time_varying() {
  mbcd::TimeVaryingThresholdConfig tv = make_config().motion;
  tv.upper_qd = Eigen::Vector2d(2.0, 2.0);
  tv.lower_reversal = Eigen::Vector2d(1.0, 1.0);
  mbcd::StandstillDetector a(mbcd::StandstillConfig::from_time_varying(tv));
  mbcd::TimeVaryingThresholdDetector b(tv);
  Eigen::Vector2d x, qd, qdd(0.3, 0.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  int detected = 0, held = 0, reset_at = -1;
  for (int k = 0; k < 500; ++k) {
    x << 25.0 * std::sin(0.03 * k), 21.0 * std::cos(0.02 * k);
    qd << 0.5 * std::sin(0.01 * k), 0.0;
    if (k % 37 == 5) x[1] = nan;   // non-finite samples, also while latched: held alike
    if (k % 53 == 7) qd[0] = nan;
    const auto sa = a.step(x, qd, qdd, k * kDt);
    const auto sb = b.step(x, qd, qdd, k * kDt);
    CHECK(sa == sb);
    CHECK(a.any_beyond() == b.any_beyond());
    CHECK(a.event().sample == b.event().sample && a.event().first_joint == b.event().first_joint);
    CHECK((std::isnan(a.event().time) && std::isnan(b.event().time)) || a.event().time == b.event().time);
    held += sa == DetectionStatus::kHeldNonFinite;
    if (sa != DetectionStatus::kHeldNonFinite) {
      // the bounds agree at every valid sample (a held sample keeps the standstill detector's; the
      // time-varying one may already have evaluated them from a finite qd)
      CHECK_NEAR(a.upper()[0], b.upper()[0], 0.0);
      CHECK_NEAR(a.lower()[1], b.lower()[1], 0.0);
    }
    if (sa == DetectionStatus::kDetected) {
      ++detected;
      reset_at = k + 10;  // latched for 10 samples first
    }
    if (k == reset_at) {
      a.reset();
      b.reset();
    }
  }
  CHECK(detected >= 3 && held >= 20);
}

void test_non_finite_and_batch() {
  mbcd::StandstillDetector det(make_config());
  const int N = 150;
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(N, 2), V = Eigen::MatrixXd::Zero(N, 2), A = V;
  Eigen::VectorXd t(N);
  for (int k = 0; k < N; ++k) t[k] = k * kDt;
  X.col(0).setConstant(4.0);
  X(60, 0) = std::numeric_limits<double>::quiet_NaN();  // held
  X.block(100, 0, 10, 1).setConstant(5.5);               // 1.5 N*m above the hold: event at row 100
  X.block(140, 1, 5, 1).setConstant(-0.8);  // after the rearm and 0.2 s start-up: joint 2 beyond 0.5
  auto ev = mbcd::run_detector(det, X, V, A, Eigen::MatrixXd(), t, true);
  CHECK(ev.size() == 2);
  if (ev.size() == 2) {
    CHECK(ev[0].sample == 100 && ev[0].first_joint == 0);
    CHECK(ev[1].first_joint == 1);
  }
  Eigen::MatrixXd lo(N, 2), up(N, 2), b(N, 2);
  Eigen::VectorXi mode(N);
  mbcd::trace_standstill(det, X, V, A, Eigen::MatrixXd(), t, lo, up, b, mode);
  CHECK(mode[0] == 1 && mode[30] == 2);
  CHECK_NEAR(up(50, 0), 5.0, 1e-9);
  CHECK_NEAR(b(59, 0), 4.0, 1e-12);
}

// The creep rule (settled = stopped creeping). Joint 1 creeps at 5e-4 rad/s (below
// rest_velocity 0.01, above its creep velocity 3e-4) for the first 0.6 s while its estimate
// relaxes by 3 N*m/s (7.0 -> 8.8 N*m), then holds; a 1.5 N*m push at 1.5 s.
constexpr double kCreep = 3e-4, kCreepEnd = 0.6;

double creep_tau(double t) { return 7.0 + 3.0 * std::min(t, kCreepEnd) + (t >= 1.5 ? 1.5 : 0.0); }

void test_startup_creep_delays_capture() {
  mbcd::StandstillConfig c = make_config();
  c.creep_velocity = Eigen::Vector2d(kCreep, kCreep);
  mbcd::StandstillDetector with(c), without(make_config());
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  int fired_with = -1, fired_without = -1;
  for (int k = 0; k < 200; ++k) {
    const double t = k * kDt;
    x << creep_tau(t), -3.0;
    qd << (t < kCreepEnd - 1e-9 ? 5e-4 : (k % 2 ? 2e-4 : -1e-4)), 0.0;  // then noise below kCreep
    if (with.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired_with < 0) fired_with = k;
    if (without.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired_without < 0) fired_without = k;
    // the settle timer restarts at every creeping sample (the last one: k = 59), then 0.2 s
    if (k < 79) CHECK(with.mode() == StandstillMode::kSettling);
    if (k >= 80 && k < 150) CHECK(with.mode() == StandstillMode::kRest);
    if (k == 21) CHECK(without.mode() == StandstillMode::kRest);  // captured at startup_time, mid-creep
    if (k == 100) {
      CHECK_NEAR(with.baseline()[0], 8.8, 0.01);  // the relaxed value (the low-pass lag has decayed)
      CHECK_NEAR(with.settle_start(), 0.59, 1e-9);
    }
  }
  // without the rule the baseline (~7.45 N*m at 0.2 s) is left behind by the creep: a false alarm
  // before the push; with it the push (1.5 N*m above the relaxed hold) is the first event, at once
  CHECK(fired_without >= 0 && fired_without < 150);
  CHECK(fired_with == 150);
}

// No creep (the velocity noise of a settled arm stays below the creep velocity): capture at
// startup_time as before, bounds and status identical to the detector without the rule. Once
// at rest, a deflection slower than rest_velocity (a push) does not end or restart the rest.
void test_creep_free_start_and_rest_unchanged() {
  mbcd::StandstillConfig c = make_config();
  c.creep_velocity = Eigen::Vector2d(kCreep, kCreep);
  mbcd::StandstillDetector with(c), without(make_config());
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  bool same = true;
  for (int k = 0; k < 200; ++k) {
    const double t = k * kDt;
    x << 7.0 + (t >= 1.0 ? 1.5 : 0.0), -3.0;
    // noise below the creep velocity, then from 1.0 s the push deflects joint 1 at 5e-3 rad/s
    qd << (t >= 1.0 ? 5e-3 : (k % 3 ? 2.5e-4 : -2e-4)), (k % 2 ? 1e-4 : 0.0);
    const DetectionStatus a = with.step(x, qd, qdd, t), b = without.step(x, qd, qdd, t);
    same = same && a == b && with.mode() == without.mode() && with.upper() == without.upper() &&
           with.lower() == without.lower();
    if (k < 20) CHECK(with.mode() == StandstillMode::kSettling);
    if (k >= 21) CHECK(with.mode() == StandstillMode::kRest);  // startup_time 0.2 s, as before
  }
  CHECK(same);
  CHECK(with.event().sample == 100);
}

// A config without creep velocities (empty, as every file written before the rule) and one
// with every joint off (0 or +inf) behave exactly as before, creep or not; validation.
void test_creep_off_is_the_old_detector() {
  mbcd::StandstillConfig off = make_config();
  off.creep_velocity = Eigen::Vector2d(0.0, std::numeric_limits<double>::infinity());
  CHECK(!off.uses_creep() && !make_config().uses_creep());
  mbcd::StandstillDetector a(make_config()), b(off);
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  bool same = true;
  for (int k = 0; k < 400; ++k) {
    const double t = k * kDt;
    const bool moving = (t >= 2.0 && t < 2.5);
    x << creep_tau(t) + (moving ? 5.0 : 0.0), -3.0 + 0.5 * std::sin(0.3 * k);
    qd << (moving ? 0.5 : (t < kCreepEnd || (t >= 2.5 && t < 3.0) ? 5e-4 : 0.0)), 0.0;
    const DetectionStatus sa = a.step(x, qd, qdd, t), sb = b.step(x, qd, qdd, t);
    same = same && sa == sb && a.mode() == b.mode() && a.upper() == b.upper() && a.lower() == b.lower();
    if (k % 120 == 119) {
      a.reset();
      b.reset();
    }
  }
  CHECK(same);
  for (const auto& bad : {Eigen::VectorXd::Constant(2, -1e-4), Eigen::VectorXd::Constant(3, 1e-4),
                          Eigen::VectorXd::Constant(2, std::numeric_limits<double>::quiet_NaN())}) {
    mbcd::StandstillConfig c = make_config();
    c.creep_velocity = bad;
    CHECK_THROWS(mbcd::StandstillDetector d(c), std::invalid_argument);
  }
}

// The settle gate (settled = the estimate stopped changing). qd = 0 throughout (the creep rule
// sees nothing); joint 1's estimate ramps 4 -> 10 N*m over the first 0.3 s (20 N*m/s, the
// holding current still relaxing at a log start), then holds; a 1.5 N*m push at 1.5 s. The
// baseline low-pass (0.05 s) lags a 0.2 N*m-per-sample ramp by 0.8 N*m after its update, more
// than settle_gate * rest_bound = 0.5 N*m, and the lag decays by 0.8 per sample after the ramp.
double gate_tau(double t) { return 4.0 + 20.0 * std::min(t, 0.3) + (t >= 1.5 ? 1.5 : 0.0); }

void test_settle_gate_delays_capture() {
  mbcd::StandstillConfig c = make_config();
  c.settle_gate = 0.5;
  CHECK(c.uses_settle_gate() && !make_config().uses_settle_gate());
  mbcd::StandstillDetector with(c), without(make_config());
  Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  int fired_with = -1, fired_without = -1;
  // independent reference of the last gated sample: the low-pass recursion itself
  double b = gate_tau(0.0);
  int last_gated = 0;
  for (int k = 1; k < 200; ++k) {
    b += 0.2 * (gate_tau(k * kDt) - b);
    if (std::abs(gate_tau(k * kDt) - b) > 0.5 && k * kDt < 1.0) last_gated = k;
  }
  CHECK(last_gated >= 32 && last_gated <= 34);  // 0.8^m * 0.8 > 0.5 for m <= 2 after k = 30
  for (int k = 0; k < 200; ++k) {
    const double t = k * kDt;
    x << gate_tau(t), -3.0;
    if (with.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired_with < 0) fired_with = k;
    if (without.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired_without < 0) fired_without = k;
    if (k < last_gated + 20) CHECK(with.mode() == StandstillMode::kSettling);
    if (k >= last_gated + 21 && k < 150) CHECK(with.mode() == StandstillMode::kRest);
    if (k == 21) CHECK(without.mode() == StandstillMode::kRest);  // captured at startup_time, mid-ramp
    if (k == 100) {
      CHECK_NEAR(with.settle_start(), last_gated * kDt, 1e-9);
      CHECK_NEAR(with.baseline()[0], 10.0, 0.01);  // the settled value
    }
  }
  // without the gate the baseline (~8 N*m at 0.2 s) is left behind by the ramp: a false alarm
  // before the push; with it the push is the first event, at once
  CHECK(fired_without >= 0 && fired_without < 150);
  CHECK(fired_with == 150);
}

// A stable start (estimate noise 0.1 N*m, below the gate 0.5 N*m): capture at startup_time as
// before, identical bounds and status; at rest the gate plays no part (the push at 1.0 s).
void test_settle_gate_stable_start_unchanged() {
  mbcd::StandstillConfig c = make_config();
  c.settle_gate = 0.5;
  mbcd::StandstillDetector with(c), without(make_config());
  Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  bool same = true;
  for (int k = 0; k < 200; ++k) {
    const double t = k * kDt;
    x << 7.0 + (k % 2 ? 0.1 : -0.1) + (t >= 1.0 ? 1.5 : 0.0), -3.0 + (k % 3 ? 0.05 : -0.05);
    const DetectionStatus a = with.step(x, qd, qdd, t), b = without.step(x, qd, qdd, t);
    same = same && a == b && with.mode() == without.mode() && with.upper() == without.upper() &&
           with.lower() == without.lower();
    if (k < 20) CHECK(with.mode() == StandstillMode::kSettling);
    if (k >= 21) CHECK(with.mode() == StandstillMode::kRest);
  }
  CHECK(same);
  CHECK(with.event().sample == 100);
}

// settle_gate 0 (the default, every file written before the gate) and +inf are the old
// detector, whatever the estimate does; a joint without a rest band (rest_bound inf) is never
// gated; validation.
void test_settle_gate_off_is_the_old_detector() {
  mbcd::StandstillConfig inf = make_config();
  inf.settle_gate = std::numeric_limits<double>::infinity();
  CHECK(!inf.uses_settle_gate());
  mbcd::StandstillConfig nob = make_config();
  nob.rest_bound = Eigen::Vector2d(std::numeric_limits<double>::infinity(), 0.5);
  mbcd::StandstillConfig nob_gated = nob;
  nob_gated.settle_gate = 0.5;
  mbcd::StandstillDetector a(make_config()), b(inf), d(nob), e(nob_gated);
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  bool same = true, same_nob = true;
  for (int k = 0; k < 400; ++k) {
    const double t = k * kDt;
    const bool moving = (t >= 2.0 && t < 2.5);
    x << gate_tau(t) + (moving ? 5.0 : 0.0) + 3.0 * std::sin(0.3 * k) * (t > 3.0), -3.0;
    qd << (moving ? 0.5 : 0.0), 0.0;
    const DetectionStatus sa = a.step(x, qd, qdd, t), sb = b.step(x, qd, qdd, t);
    same = same && sa == sb && a.mode() == b.mode() && a.upper() == b.upper() && a.lower() == b.lower();
    const DetectionStatus sd = d.step(x, qd, qdd, t), se = e.step(x, qd, qdd, t);
    same_nob = same_nob && sd == se && d.mode() == e.mode() && d.upper() == e.upper();
    if (k % 120 == 119) {
      a.reset();
      b.reset();
    }
  }
  CHECK(same);
  CHECK(same_nob);  // joint 1 (no rest band) moves, joint 2 is still: the gate never fires
  for (double bad : {-0.1, std::numeric_limits<double>::quiet_NaN()}) {
    mbcd::StandstillConfig c = make_config();
    c.settle_gate = bad;
    CHECK_THROWS(mbcd::StandstillDetector det(c), std::invalid_argument);
  }
}

// The settle gate's noise floor: threshold_i = max(settle_gate * rest_bound_i, floor_i).
// (a) Joint 1 ramps as gate_tau (lag after the ramp 0.8 * 0.8^m N*m): the last gated sample, and
// so settle_start, moves with the threshold max(0.5, floor_1), computed independently from the
// low-pass recursion; a floor below 0.5 changes nothing, a floor above the largest lag (1.0)
// never gates (capture at startup_time, mid-ramp, as without the gate).
// (b) Joint 2 holds with alternating +-0.3 N*m noise (rest band 0.5: the gate 0.25 is below
// the noise, so without a floor the timer restarts every sample and the baseline is never
// captured); a floor of 0.6 N*m lets it settle at startup_time.
void test_settle_gate_floor_moves_the_restart() {
  const double inf = std::numeric_limits<double>::infinity();
  for (double floor1 : {-1.0, 0.3, 0.6, 0.7, 1.0}) {  // -1: no floor vector
    mbcd::StandstillConfig c = make_config();
    c.settle_gate = 0.5;
    if (floor1 >= 0) c.settle_gate_floor = Eigen::Vector2d(floor1, 0.0);
    const double thr = std::max(0.5, floor1);
    CHECK_NEAR(c.settle_gate_threshold(0), thr, 1e-12);
    mbcd::StandstillDetector det(c);
    double b = gate_tau(0.0);
    int last_gated = 0;
    for (int k = 1; k < 100; ++k) {
      b += 0.2 * (gate_tau(k * kDt) - b);
      if (std::abs(gate_tau(k * kDt) - b) > thr) last_gated = k;
    }
    Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
    for (int k = 0; k <= 100; ++k) {
      x << gate_tau(k * kDt), -3.0;
      det.step(x, qd, qdd, k * kDt);
    }
    CHECK_NEAR(det.settle_start(), last_gated * kDt, 1e-9);
    CHECK(det.mode() == StandstillMode::kRest);
    if (floor1 == 0.6) CHECK(last_gated == 31);   // 0.8 * 0.8 = 0.64 > 0.6 > 0.512
    if (floor1 == 0.7) CHECK(last_gated == 30);   // the last ramp sample only
    if (floor1 == 1.0) CHECK(last_gated == 0);    // never gated
    if (floor1 == 0.3) CHECK(last_gated == 32);   // as the floor-free gate (0.512 > 0.5)
  }
  mbcd::StandstillConfig noisy = make_config();
  noisy.settle_gate = 0.5;
  mbcd::StandstillConfig floored = noisy;
  floored.settle_gate_floor = Eigen::Vector2d(0.0, 0.6);
  CHECK_NEAR(floored.settle_gate_threshold(1), 0.6, 1e-12);
  CHECK(noisy.settle_gate_threshold(1) == 0.25);
  mbcd::StandstillDetector a(noisy), f(floored);
  Eigen::Vector2d x, qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  for (int k = 0; k < 100; ++k) {
    x << 7.0, -3.0 + (k % 2 ? 0.3 : -0.3);
    a.step(x, qd, qdd, k * kDt);
    f.step(x, qd, qdd, k * kDt);
    if (k >= 21) CHECK(f.mode() == StandstillMode::kRest);
    CHECK(a.mode() == StandstillMode::kSettling);
  }
  CHECK(f.settle_start() == 0.0);
  // the floor is inert with the gate off; +inf turns the gate off for that joint
  mbcd::StandstillConfig off = make_config();
  off.settle_gate_floor = Eigen::Vector2d(0.6, 0.6);
  CHECK(!off.uses_settle_gate() && off.settle_gate_threshold(0) == inf);
  floored.settle_gate_floor = Eigen::Vector2d(inf, 0.0);
  CHECK(floored.settle_gate_threshold(0) == inf);
  // validation: size, sign, NaN
  const std::vector<Eigen::VectorXd> bads = {Eigen::VectorXd(Eigen::Vector3d(0.1, 0.1, 0.1)),
                                             Eigen::VectorXd(Eigen::Vector2d(-0.1, 0.1)),
                                             Eigen::VectorXd::Constant(2, std::numeric_limits<double>::quiet_NaN())};
  for (const Eigen::VectorXd& bad : bads) {
    mbcd::StandstillConfig c = noisy;
    c.settle_gate_floor = bad;
    CHECK_THROWS(mbcd::StandstillDetector det(c), std::invalid_argument);
  }
}

void test_no_allocation() {
  mbcd::StandstillConfig c = make_config();
  c.command_tolerance = Eigen::Vector2d(0.1, 0.1);
  c.drift_time = 3.0;
  c.creep_velocity = Eigen::Vector2d(3e-4, 3e-4);
  c.settle_gate = 0.5;
  c.settle_gate_floor = Eigen::Vector2d(0.3, 0.1);
  for (const bool rest_only : {false, true}) {
    c.rest_only.assign(2, rest_only);
    mbcd::StandstillDetector det(c);
    Eigen::Vector2d x, qd, qdd(0.0, 0.0), cmd;
    const long long before = mbcd_test::allocations();
    for (int k = 0; k < 2000; ++k) {
      x << std::sin(0.05 * k), (k % 300 == 0 ? 10.0 : 0.0);
      qd << ((k / 400) % 2 ? 0.2 : (k % 7 ? 0.0 : 5e-4)), 0.0;
      cmd << (k / 700) * 1.0, 0.0;
      det.step(x, qd, qdd, cmd, k * kDt);
      if (k % 500 == 499) det.reset();
    }
    CHECK(mbcd_test::allocations() - before == 0);
  }
}

// rest_only: an excursion beyond the motion bounds while moving or settling fires the plain
// detector but not the rest-only one; at rest both fire at the same sample, through the band
// around the baseline; a joint without a rest band never fires the rest-only one.
void test_rest_only_fires_through_the_rest_band_alone() {
  mbcd::StandstillConfig plain = make_config();
  mbcd::StandstillConfig only = plain;
  only.rest_only.assign(2, true);
  mbcd::StandstillDetector a(plain), b(only);
  Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
  int fired_a = -1, fired_b = -1, first_a = -1;
  for (int k = 0; k < 300; ++k) {
    const double t = k * kDt;
    const bool moving = (t >= 0.5 && t < 1.0);
    qd << (moving ? 0.5 : 0.0), 0.0;
    // 30 N*m while moving (beyond the +-20 motion band), held at 7 after it; +1.5 at 2.5 s
    x << (moving ? 30.0 : 7.0) + (t >= 2.5 ? 1.5 : 0.0), 0.0;
    const DetectionStatus sa = a.step(x, qd, qdd, t), sb = b.step(x, qd, qdd, t);
    if (sa == DetectionStatus::kDetected && first_a < 0) first_a = k;
    if (moving) {
      CHECK(std::isinf(b.lower()[0]) && b.lower()[0] < 0 && std::isinf(b.upper()[1]) && b.upper()[1] > 0);
      CHECK(sb != DetectionStatus::kDetected);
    }
    if (k == 240) {  // at rest, settled after the stop at 1.0 s: the same band around the baseline
      CHECK(b.mode() == StandstillMode::kRest);
      CHECK_NEAR(b.upper()[0], a.upper()[0], 1e-12);
      CHECK_NEAR(b.lower()[1], -0.5, 1e-12);
    }
    if (t >= 2.0 && sa == DetectionStatus::kDetected && fired_a < 0) fired_a = k;
    if (sb == DetectionStatus::kDetected && fired_b < 0) fired_b = k;
  }
  CHECK(first_a == 50);               // the plain detector fires on the motion excursion
  CHECK(fired_b == 250);              // the rest-only one only on the push at rest
  CHECK(b.event().first_joint == 0);
  // a joint without a rest band: the rest-only channel never fires on it
  only.rest_bound = Eigen::Vector2d(std::numeric_limits<double>::infinity(), 0.5);
  mbcd::StandstillDetector c(only);
  bool fired = false;
  for (int k = 0; k < 300; ++k) {
    const double t = k * kDt;
    x << 7.0 + (t >= 2.5 ? 50.0 : 0.0), 0.0;
    qd.setZero();
    fired = fired || c.step(x, qd, qdd, t) == DetectionStatus::kDetected;
  }
  CHECK(!fired && std::isinf(c.upper()[0]));
  // ... while a push on the joint that has one still fires it (infinite bounds are bounds, not
  // a non-finite sample)
  c.reset();
  int fired_c = -1;
  for (int k = 0; k < 300; ++k) {
    const double t = k * kDt;
    x << 7.0, (t >= 2.5 ? 1.0 : 0.0);
    qd.setZero();
    if (c.step(x, qd, qdd, t) == DetectionStatus::kDetected && fired_c < 0) fired_c = k;
  }
  CHECK(fired_c == 250 && c.event().first_joint == 1);
}

// rest_only per joint: joint 1 rest-only, joint 2 not. While moving, joint 1's bounds are
// infinite and its excursion does not fire; the same excursion on joint 2 fires through its
// motion bounds; at rest both joints have their band around the baseline. A rest_only of the
// wrong length is refused.
void test_rest_only_per_joint() {
  mbcd::StandstillConfig c = make_config();
  c.rest_only = {true, false};
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (const int j : {0, 1}) {
    mbcd::StandstillDetector d(c);
    Eigen::Vector2d x, qd, qdd = Eigen::Vector2d::Zero();
    int fired = -1;
    for (int k = 0; k < 300; ++k) {
      const double t = k * kDt;
      const bool moving = (t >= 0.5 && t < 1.0);
      qd << (moving ? 0.5 : 0.0), 0.0;
      x.setZero();
      if (moving) x[j] = 30.0;  // beyond the +-20 motion band
      const DetectionStatus s = d.step(x, qd, qdd, t);
      if (moving) {
        CHECK(d.upper()[0] == kInf && d.lower()[0] == -kInf);
        CHECK(std::isfinite(d.upper()[1]) && std::isfinite(d.lower()[1]));
      }
      if (k == 240) {  // settled at rest: a finite band on both joints
        CHECK(d.mode() == StandstillMode::kRest);
        CHECK(std::isfinite(d.upper()[0]) && std::isfinite(d.upper()[1]));
      }
      if (s == DetectionStatus::kDetected && fired < 0) fired = k;
    }
    if (j == 0) {
      CHECK(fired == -1);  // the rest-only joint: no alarm in motion
    } else {
      CHECK(fired == 50 && d.event().first_joint == 1);
    }
  }
  c.rest_only = {true, false, true};
  CHECK_THROWS(c.validate(), std::invalid_argument);
}

}  // namespace

int main() {
  test_startup_and_rest_band();
  test_rest_only_per_joint();
  test_new_baseline_every_stop();
  test_command_change_while_at_rest();
  test_drift_tracked_slow_push_not_absorbed();
  test_equals_time_varying();
  test_non_finite_and_batch();
  test_startup_creep_delays_capture();
  test_creep_free_start_and_rest_unchanged();
  test_creep_off_is_the_old_detector();
  test_settle_gate_delays_capture();
  test_settle_gate_stable_start_unchanged();
  test_settle_gate_off_is_the_old_detector();
  test_settle_gate_floor_moves_the_restart();
  test_rest_only_fires_through_the_rest_band_alone();
  test_no_allocation();
  return mbcd_test::finish("test_standstill");
}
