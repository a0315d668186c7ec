// C++ unit test of the detectors (paper sections 2.3, 3.4): synthetic tau_d streams with
// known crossing samples, min_duration, latching, reset, OR-fusion (time-varying and
// standstill channels in one MultiDetector: the earlier channel's sample, one event per
// fused excursion with rearm, a single channel equal to the bare detector, batch = step),
// time-varying bounds, the bilinear band-pass against its analytic gain, and no heap
// allocation in step().
#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "check.hpp"
#include "mbcd/detection/filter.hpp"
#include "mbcd/detection/multi.hpp"
#include "mbcd/detection/threshold.hpp"

using mbcd::DetectionStatus;

namespace {

mbcd::StaticThresholdConfig make_static(int min_duration) {
  mbcd::StaticThresholdConfig c;
  c.lower = Eigen::Vector3d(-1.0, -2.0, -3.0);
  c.upper = Eigen::Vector3d(1.0, 2.0, 3.0);
  c.min_duration = min_duration;
  return c;
}

void test_exact_sample_and_latch() {
  mbcd::StaticThresholdDetector det(make_static(1));
  Eigen::Vector3d x(0.5, 0.0, 0.0);
  const double dt = 0.002;
  // joint 2 (index 1) crosses its lower bound -2 at sample 37; joint 1 crosses at 50.
  int fired_at = -1;
  for (int k = 0; k < 100; ++k) {
    x[1] = k >= 37 ? -2.5 : -2.0;  // exactly -2.0 is not a crossing (strict)
    x[0] = k >= 50 ? 1.2 : 0.5;
    const DetectionStatus s = det.step(x, 10.0 + k * dt);
    if (s == DetectionStatus::kDetected) {
      CHECK(fired_at < 0);
      fired_at = k;
    }
    if (k < 37) CHECK(s == DetectionStatus::kClear);
    if (k > 37) CHECK(s == DetectionStatus::kLatched);
  }
  CHECK(fired_at == 37);
  const auto& e = det.event();
  CHECK(e.detected);
  CHECK_NEAR(e.time, 10.0 + 37 * dt, 1e-12);
  CHECK(e.sample == 37);
  CHECK(e.first_joint == 1);
  CHECK(e.sign[1] == -1 && e.sign[0] == 1 && e.sign[2] == 0);
  CHECK_NEAR(e.value[1], -2.5, 0.0);
  CHECK_NEAR(e.bound[1], -2.0, 0.0);
  CHECK_NEAR(e.joint_time[0], 10.0 + 50 * dt, 1e-12);  // recorded after the latch
  CHECK(std::isnan(e.joint_time[2]));
  CHECK(e.joint_crossed_at_event(1) && !e.joint_crossed_at_event(0));
  // still latched although the signal went back inside
  x.setZero();
  CHECK(det.step(x, 11.0) == DetectionStatus::kLatched);
  det.reset();
  CHECK(det.status() == DetectionStatus::kNotStarted);
  CHECK(!det.event().detected);
  CHECK(det.step(x, 11.002) == DetectionStatus::kClear);
}

void test_min_duration() {
  mbcd::StaticThresholdDetector det(make_static(3));
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  // spikes of 1 and 2 samples are ignored; a run of 3 fires at its 3rd sample (k = 22)
  std::vector<int> above = {5, 10, 11, 20, 21, 22, 23};
  int fired = -1;
  for (int k = 0; k < 40; ++k) {
    bool a = false;
    for (int j : above) a = a || (j == k);
    x[2] = a ? 3.5 : 0.0;
    const DetectionStatus s = det.step(x, k * 0.01);
    if (s == DetectionStatus::kDetected) fired = k;
    if (k == 5 || k == 10 || k == 11 || k == 20 || k == 21) CHECK(s == DetectionStatus::kPending);
  }
  CHECK(fired == 22);
  CHECK_NEAR(det.event().time, 0.22, 1e-12);
  CHECK(det.event().first_joint == 2 && det.event().sign[2] == 1);
}

void test_non_finite_held() {
  mbcd::StaticThresholdDetector det(make_static(2));
  Eigen::Vector3d x(1.5, 0, 0);
  CHECK(det.step(x, 0.0) == DetectionStatus::kPending);
  Eigen::Vector3d bad(std::numeric_limits<double>::quiet_NaN(), 0, 0);
  CHECK(det.step(bad, 0.001) == DetectionStatus::kHeldNonFinite);
  CHECK(det.step(x, 0.002) == DetectionStatus::kDetected);  // the held sample neither counted nor reset
  CHECK_NEAR(det.event().time, 0.002, 0.0);
}

void test_batch_rearm() {
  mbcd::StaticThresholdDetector det(make_static(1));
  const int N = 200;
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(N, 3);
  Eigen::VectorXd t(N);
  for (int k = 0; k < N; ++k) t[k] = 0.01 * k;
  for (int k = 30; k < 40; ++k) X(k, 0) = 2.0;
  for (int k = 35; k < 38; ++k) X(k, 2) = -4.0;
  for (int k = 120; k < 125; ++k) X(k, 1) = 2.5;
  auto once = mbcd::run_detector(det, X, t, false);
  CHECK(once.size() == 1);
  CHECK(once[0].sample == 30 && once[0].first_joint == 0);
  CHECK_NEAR(once[0].joint_time[2], 0.35, 1e-12);
  CHECK_NEAR(once[0].joint_time[1], 1.20, 1e-12);  // same latched event, later joint
  auto all = mbcd::run_detector(det, X, t, true);
  CHECK(all.size() == 2);
  if (all.size() == 2) {
    CHECK(all[0].sample == 30 && all[1].sample == 120);
    CHECK_NEAR(all[1].time, 1.20, 1e-12);
    CHECK(all[1].first_joint == 1 && all[1].sign[1] == 1);
    CHECK(std::isnan(all[1].joint_time[0]));
    CHECK_NEAR(all[0].joint_time[2], 0.35, 1e-12);
  }
}

// A standstill channel for the 3-joint streams: motion bounds +-5 N*m, rest band 0.5 N*m,
// at rest while |qd| <= 0.01 rad/s, baseline captured 0.1 s after a stop (no drift tracking).
mbcd::StandstillConfig standstill_channel(int min_duration) {
  mbcd::StaticThresholdConfig s;
  s.lower = Eigen::Vector3d::Constant(-5.0);
  s.upper = Eigen::Vector3d::Constant(5.0);
  mbcd::StandstillConfig c;
  c.motion = mbcd::TimeVaryingThresholdConfig::from_static(s);
  c.rest_bound = Eigen::Vector3d::Constant(0.5);
  c.rest_velocity = 0.01;
  c.settle_time = 0.1;
  c.startup_time = 0.1;
  c.drift_time = std::numeric_limits<double>::infinity();
  c.min_duration = min_duration;
  return c;
}

// A time-varying channel: +-2 N*m at rest, widening by 4 N*m*s/rad * |qd|.
mbcd::TimeVaryingThresholdConfig tv_channel() {
  mbcd::TimeVaryingThresholdConfig tv = mbcd::TimeVaryingThresholdConfig::from_static(make_static(1));
  tv.lower0 = Eigen::Vector3d::Constant(-2.0);
  tv.upper0 = Eigen::Vector3d::Constant(2.0);
  tv.upper_qd = Eigen::Vector3d::Constant(4.0);
  tv.lower_qd = Eigen::Vector3d::Constant(4.0);
  return tv;
}

bool same_event(const mbcd::DetectionEvent& a, const mbcd::DetectionEvent& b) {
  auto same = [](const Eigen::VectorXd& x, const Eigen::VectorXd& y) {
    for (Eigen::Index i = 0; i < x.size(); ++i)
      if (!(x[i] == y[i] || (std::isnan(x[i]) && std::isnan(y[i])))) return false;
    return x.size() == y.size();
  };
  return a.detected == b.detected && (a.time == b.time || (std::isnan(a.time) && std::isnan(b.time))) &&
         a.sample == b.sample && a.first_joint == b.first_joint && a.channel == b.channel &&
         same(a.joint_time, b.joint_time) && a.sign == b.sign && same(a.value, b.value) && same(a.bound, b.bound);
}

// A standstill channel and a time-varying channel in one fused detector: whichever fires first
// gives the event, at its own sample. On a still arm a 1 N*m push is inside the time-varying
// band (+-2) and beyond the rest band (baseline 0.5 + 0.5): the standstill channel (1) fires at
// the push's first sample. In motion (qd = 0.5: the time-varying band is +-4, the standstill
// channel uses its motion bounds +-5) a ramp crosses 4 first: the time-varying channel (0).
void test_multi_standstill_and_time_varying() {
  mbcd::MultiDetector det({mbcd::StandstillConfig::from_time_varying(tv_channel()), standstill_channel(1)});
  CHECK(det.channels() == 2 && det.nv() == 3 && !det.uses_command());
  Eigen::MatrixXd rows(2, 3);
  Eigen::Vector3d qd = Eigen::Vector3d::Zero(), qdd = Eigen::Vector3d::Zero();
  const double dt = 0.01;
  int fired = -1;
  for (int k = 0; k < 100; ++k) {
    rows.setZero();
    rows(0, 1) = rows(1, 1) = 0.5 + (k >= 40 ? 1.0 : 0.0);  // held friction 0.5, push from k = 40
    const DetectionStatus s = det.step(rows, qd, qdd, k * dt);
    if (s == DetectionStatus::kDetected) fired = k;
    if (k < 40) CHECK(s == DetectionStatus::kClear);
    if (k > 40) CHECK(s == DetectionStatus::kLatched);
  }
  CHECK(fired == 40);
  CHECK(det.event().channel == 1 && det.event().first_joint == 1 && det.event().sample == 40);
  CHECK_NEAR(det.event().time, 0.40, 1e-12);
  CHECK_NEAR(det.event().bound[1], 1.0, 1e-12);  // baseline 0.5 + rest band 0.5
  CHECK(std::isnan(det.channel_time(0)));        // 1.5 N*m stays inside the time-varying band
  CHECK(det.channel(1).mode() == mbcd::StandstillMode::kRest);

  det.reset();
  qd.setConstant(0.5);
  fired = -1;
  for (int k = 0; k < 100; ++k) {
    rows.setZero();
    rows(0, 2) = rows(1, 2) = 0.1 * k + 0.05;  // beyond 4 from k = 40, beyond 5 from k = 50
    if (det.step(rows, qd, qdd, k * dt) == DetectionStatus::kDetected) fired = k;
  }
  CHECK(fired == 40);
  CHECK(det.event().channel == 0 && det.event().first_joint == 2);
  CHECK_NEAR(det.channel_time(0), 0.40, 1e-12);
  CHECK_NEAR(det.channel_time(1), 0.50, 1e-12);  // recorded after the fused latch
  CHECK_NEAR(det.event().time, 0.40, 1e-12);     // the fused event keeps its own time
}

// With rearm, one excursion seen by both channels is one event of the fused detector (two
// separate detectors would count it twice); the next excursion is the next event.
void test_multi_rearm_one_event_per_excursion() {
  const int N = 300;
  const double dt = 0.01;
  Eigen::VectorXd t(N);
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(N, 3), V = X, A = X;
  for (int k = 0; k < N; ++k) t[k] = k * dt;
  for (int k = 50; k < 70; ++k) X(k, 0) = 6.0;    // beyond both channels' bounds
  for (int k = 200; k < 215; ++k) X(k, 2) = -7.0;  // and again, on another joint
  X(60, 1) = std::numeric_limits<double>::quiet_NaN();  // a held sample inside the excursion
  mbcd::MultiDetector det({mbcd::StandstillConfig::from_time_varying(tv_channel()), standstill_channel(2)});
  auto ev = mbcd::run_detector(det, {X, X}, V, A, Eigen::MatrixXd(), t, true);
  CHECK(ev.size() == 2);
  if (ev.size() == 2) {
    CHECK(ev[0].sample == 50 && ev[0].channel == 0 && ev[0].first_joint == 0);
    CHECK(ev[1].sample == 200 && ev[1].channel == 0 && ev[1].first_joint == 2 && ev[1].sign[2] == -1);
    CHECK_NEAR(ev[1].time, 2.0, 1e-12);
  }
  // each channel by itself sees both excursions: four events in all
  std::size_t separate = 0;
  for (const auto& c : {mbcd::StandstillConfig::from_time_varying(tv_channel()), standstill_channel(2)}) {
    mbcd::StandstillDetector d(c);
    separate += mbcd::run_detector(d, X, V, A, Eigen::MatrixXd(), t, true).size();
  }
  CHECK(separate == 4);
  // latching: one event, and both channels' firing times
  auto once = mbcd::run_detector(det, {X, X}, V, A, Eigen::MatrixXd(), t, false);
  CHECK(once.size() == 1 && once[0].sample == 50);
  CHECK_NEAR(det.channel_time(0), 0.50, 1e-12);
  CHECK_NEAR(det.channel_time(1), 0.51, 1e-12);  // min_duration 2
  // the sizes are checked, naming the input
  bool threw = false;
  try {
    mbcd::run_detector(det, {X, Eigen::MatrixXd(X.topRows(N - 1))}, V, A, Eigen::MatrixXd(), t, true);
  } catch (const std::invalid_argument& e) {
    threw = std::string(e.what()).find("tau_d of channel 1") != std::string::npos;
  }
  CHECK(threw);
}

// One channel: the fused detector is the bare StandstillDetector, sample by sample (status,
// event, bounds) and in the batch run, with a command, rests, motion and non-finite samples;
// and the batch run equals stepping the fused detector by hand with the same rearm rule.
void test_multi_single_channel_equals_bare() {
  mbcd::StandstillConfig c = standstill_channel(2);
  c.command_tolerance = Eigen::Vector3d::Constant(0.2);
  c.drift_time = 1.5;
  for (const auto& cfg : {c, mbcd::StandstillConfig::from_time_varying(tv_channel())}) {
    const int N = 1500;
    const double dt = 0.01;
    Eigen::VectorXd t(N);
    Eigen::MatrixXd X(N, 3), V = Eigen::MatrixXd::Zero(N, 3), A = V, C = V;
    for (int k = 0; k < N; ++k) {
      t[k] = k * dt;
      const bool moving = (k / 200) % 2 == 1;
      V(k, 0) = moving ? 0.3 * std::sin(0.05 * k) : 0.0;
      A(k, 0) = moving ? 0.015 * std::cos(0.05 * k) : 0.0;
      C(k, 1) = (k / 330) * 0.5;  // command steps while at rest
      X(k, 0) = 1.0 + 2.5 * std::sin(0.021 * k);
      X(k, 1) = (k % 97 < 3) ? 0.9 : 0.1 * std::cos(0.013 * k);  // short pushes beyond the rest band
      X(k, 2) = (k > 1100 && k < 1130) ? 6.0 : 0.0;
    }
    X(333, 0) = std::numeric_limits<double>::quiet_NaN();
    V(707, 2) = std::numeric_limits<double>::infinity();
    mbcd::StandstillDetector bare(cfg);
    mbcd::MultiDetector multi({cfg});
    Eigen::MatrixXd row(1, 3);
    Eigen::Vector3d x, v, a, cmd;
    bool all_same = true;
    int events = 0;
    for (int k = 0; k < N; ++k) {
      x = X.row(k).transpose();
      row.row(0) = x.transpose();
      v = V.row(k).transpose();
      a = A.row(k).transpose();
      cmd = C.row(k).transpose();
      const DetectionStatus sb = bare.step(x, v, a, cmd, t[k]);
      const DetectionStatus sm = multi.step(row, v, a, cmd, t[k]);
      all_same = all_same && sb == sm && same_event(bare.event(), multi.event()) &&
                 multi.channel(0).upper() == bare.upper() && multi.any_beyond() == bare.any_beyond();
      if (sb == DetectionStatus::kDetected) ++events;
      if (k % 300 == 299) {
        bare.reset();
        multi.reset();
      }
    }
    CHECK(all_same);
    CHECK(events >= 3);
    for (bool rearm : {false, true}) {
      auto eb = mbcd::run_detector(bare, X, V, A, C, t, rearm);
      auto em = mbcd::run_detector(multi, {X}, V, A, C, t, rearm);
      CHECK(eb.size() == em.size() && !eb.empty());
      for (std::size_t i = 0; i < std::min(eb.size(), em.size()); ++i) CHECK(same_event(eb[i], em[i]));
      if (!rearm) continue;
      // batch = step: the rearm rule of run_loop by hand
      std::vector<mbcd::DetectionEvent> by_hand;
      multi.reset();
      long offset = 0;
      bool waiting = false;
      for (int k = 0; k < N; ++k) {
        row.row(0) = X.row(k);
        v = V.row(k).transpose();
        a = A.row(k).transpose();
        cmd = C.row(k).transpose();
        const DetectionStatus s = multi.step(row, v, a, cmd, t[k]);
        if (waiting) {
          by_hand.back() = multi.event();
          by_hand.back().sample += offset;
          if (s != DetectionStatus::kHeldNonFinite && !multi.any_beyond()) {
            multi.reset();
            offset = k + 1;
            waiting = false;
          }
        } else if (s == DetectionStatus::kDetected) {
          by_hand.push_back(multi.event());
          by_hand.back().sample += offset;
          waiting = true;
        }
      }
      CHECK(by_hand.size() == em.size());
      for (std::size_t i = 0; i < std::min(by_hand.size(), em.size()); ++i) CHECK(same_event(by_hand[i], em[i]));
    }
  }
  // a config that watches the command needs one in the batch run
  bool threw = false;
  try {
    mbcd::MultiDetector det({mbcd::StandstillConfig::from_time_varying(tv_channel()), c});
    CHECK(det.uses_command());
    Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(4, 3);
    mbcd::run_detector(det, {Z, Z}, Z, Z, Eigen::MatrixXd(), Eigen::VectorXd::LinSpaced(4, 0, 3), false);
  } catch (const std::invalid_argument& e) {
    threw = std::string(e.what()).find("command") != std::string::npos;
  }
  CHECK(threw);
}

void test_multi_first_channel() {
  // channel 0: wide bounds (slow observer), channel 1: tight bounds (fast observer)
  mbcd::StaticThresholdConfig wide = make_static(1), tight = make_static(2);
  wide.lower *= 3.0;
  wide.upper *= 3.0;
  std::vector<mbcd::StandstillConfig> ch = {
      mbcd::StandstillConfig::from_time_varying(mbcd::TimeVaryingThresholdConfig::from_static(wide)),
      mbcd::StandstillConfig::from_time_varying(mbcd::TimeVaryingThresholdConfig::from_static(tight))};
  mbcd::MultiDetector det(ch);
  Eigen::MatrixXd rows = Eigen::MatrixXd::Zero(2, 3);
  Eigen::Vector3d qd = Eigen::Vector3d::Constant(1.0), qdd = Eigen::Vector3d::Zero();
  // a ramp on joint 1 seen by both channels: 0.1 N*m per sample
  int fired = -1;
  for (int k = 0; k < 60; ++k) {
    rows(0, 0) = rows(1, 0) = 0.1 * k;
    if (det.step(rows, qd, qdd, 0.001 * k) == DetectionStatus::kDetected) fired = k;
  }
  // tight: 0.1k > 1 from k = 11, min_duration 2 -> k = 12; wide: 0.1k > 3 from k = 31
  CHECK(fired == 12);
  CHECK(det.event().channel == 1);
  CHECK_NEAR(det.event().time, 0.012, 1e-12);
  CHECK_NEAR(det.channel_time(1), 0.012, 1e-12);
  CHECK_NEAR(det.channel_time(0), 0.031, 1e-12);
  // wide channel first when the step is large: it needs 1 sample, the tight one 2
  det.reset();
  rows.setZero();
  rows(0, 1) = 10.0;
  rows(1, 1) = 10.0;
  CHECK(det.step(rows, qd, qdd, 0.0) == DetectionStatus::kDetected);
  CHECK(det.step(rows, qd, qdd, 0.001) == DetectionStatus::kLatched);
  CHECK(det.event().channel == 0 && det.event().sample == 0 && det.event().first_joint == 1);
  CHECK_NEAR(det.channel_time(1), 0.001, 1e-12);
  // a true tie (same sample) goes to the lowest channel index
  mbcd::MultiDetector tie({ch[1], ch[1]});
  tie.step(rows, qd, qdd, 0.0);
  CHECK(tie.step(rows, qd, qdd, 0.001) == DetectionStatus::kDetected);
  CHECK(tie.event().channel == 0);
  CHECK_NEAR(tie.channel_time(0), 0.001, 0.0);
  CHECK_NEAR(tie.channel_time(1), 0.001, 0.0);
}

void test_time_varying() {
  mbcd::TimeVaryingThresholdConfig c;
  c.lower0 = Eigen::Vector2d(-1.0, -1.0);
  c.upper0 = Eigen::Vector2d(1.0, 1.0);
  c.upper_qd = Eigen::Vector2d(2.0, 0.0);
  c.upper_qdd = Eigen::Vector2d(0.5, 0.0);
  c.upper_reversal = Eigen::Vector2d(3.0, 0.0);
  c.lower_qd = Eigen::Vector2d(1.0, 0.0);
  c.reversal_velocity = 0.1;
  mbcd::TimeVaryingThresholdDetector det(c);
  Eigen::Vector2d qd(-0.5, 0.3), qdd(2.0, 1.0), tau(2.9, 0.0);
  const double up = 1.0 + 2.0 * 0.5 + 0.5 * 2.0 + 3.0 * std::exp(-0.5 / 0.1);
  CHECK(det.step(tau, qd, qdd, 0.0) == DetectionStatus::kClear);
  CHECK_NEAR(det.upper()[0], up, 1e-12);
  CHECK_NEAR(det.lower()[0], -1.0 - 1.0 * 0.5, 1e-12);
  tau[0] = up + 1e-9;
  CHECK(det.step(tau, qd, qdd, 0.001) == DetectionStatus::kDetected);
  // near reversal (qd = 0) the band is wider by d = 3
  det.reset();
  qd.setZero();
  qdd.setZero();
  tau[0] = 3.9;
  CHECK(det.step(tau, qd, qdd, 0.0) == DetectionStatus::kClear);
  tau[0] = 4.0 + 1e-9;
  CHECK(det.step(tau, qd, qdd, 0.001) == DetectionStatus::kDetected);
  // invalid config is refused at setup
  c.upper_qd[1] = -1.0;
  CHECK_THROWS(mbcd::TimeVaryingThresholdDetector bad(c), std::invalid_argument);
  const auto s0 = make_static(0);  // min_duration 0
  CHECK_THROWS(mbcd::StaticThresholdDetector bad(s0), std::invalid_argument);
}

void test_band_pass_gain() {
  // gain of a steady sinusoid after the transient equals |H(e^{jw})| of the biquad, and
  // the bilinear pre-warping puts the 0 dB peak exactly at f0.
  const double fs = 1000.0;
  auto cfg = mbcd::BiquadConfig::band_pass(2.0, 20.0, fs);
  CHECK_NEAR(cfg.f0, std::sqrt(40.0), 1e-12);
  mbcd::BiquadFilter f(cfg, 1);
  for (double freq : {0.2, cfg.f0, 100.0}) {
    f.reset();
    double sq = 0.0;  // amplitude from the RMS over the second half (15 s)
    const int N = static_cast<int>(fs * 30.0);
    Eigen::VectorXd x(1);
    for (int k = 0; k < N; ++k) {
      x[0] = std::sin(2 * M_PI * freq * k / fs);
      const double y = f.step(x)[0];
      if (k >= N / 2) sq += y * y;
    }
    const double peak = std::sqrt(2.0 * sq / (N - N / 2));
    const std::complex<double> z = std::polar(1.0, 2 * M_PI * freq / fs);
    const std::complex<double> H = (f.b0() + f.b1() / z + f.b2() / (z * z)) / (1.0 + f.a1() / z + f.a2() / (z * z));
    CHECK_NEAR(peak, std::abs(H), 2e-3);
    if (freq == cfg.f0) CHECK_NEAR(std::abs(H), 1.0, 1e-9);
    if (freq == 0.2) CHECK(std::abs(H) < 0.15);
  }
  // start from the steady state of a constant: band-pass output 0, low-pass output = input
  mbcd::BiquadFilter lp(mbcd::BiquadConfig::low_pass(5.0, fs), 2);
  Eigen::Vector2d c(3.0, -1.0);
  for (int k = 0; k < 5; ++k) {
    const auto& y = lp.step(c);
    CHECK_NEAR(y[0], 3.0, 1e-12);
    CHECK_NEAR(y[1], -1.0, 1e-12);
  }
  mbcd::BiquadFilter bp(cfg, 2);
  CHECK_NEAR(bp.step(c).cwiseAbs().maxCoeff(), 0.0, 1e-12);
  CHECK_NEAR(bp.step(c).cwiseAbs().maxCoeff(), 0.0, 1e-12);
}

void test_no_allocation() {
  mbcd::StaticThresholdDetector sdet(make_static(2));
  mbcd::TimeVaryingThresholdConfig tv = mbcd::TimeVaryingThresholdConfig::from_static(make_static(1));
  tv.upper_qd = Eigen::Vector3d(1, 1, 1);
  tv.lower_reversal = Eigen::Vector3d(1, 1, 1);
  mbcd::TimeVaryingThresholdDetector tdet(tv);
  mbcd::StandstillConfig rest = standstill_channel(3);
  rest.command_tolerance = Eigen::Vector3d(0.1, 0.1, 0.1);
  rest.drift_time = 2.0;
  mbcd::MultiDetector mdet({mbcd::StandstillConfig::from_time_varying(tv),
                            mbcd::StandstillConfig::from_time_varying(mbcd::TimeVaryingThresholdConfig::from_static(
                                make_static(3))),
                            rest});
  mbcd::BiquadFilter f(mbcd::BiquadConfig::band_pass(1.0, 30.0, 500.0), 3);
  Eigen::Vector3d x, qd(0.1, -0.2, 0.0), qdd(1, 2, 3), cmd;
  Eigen::MatrixXd rows(3, 3);
  const long long before = mbcd_test::allocations();
  for (int k = 0; k < 500; ++k) {
    x << std::sin(0.05 * k) * 4, std::cos(0.03 * k) * 4, (k % 50 == 0 ? 10.0 : 0.0);
    qd << ((k / 120) % 2 ? 0.1 : 0.0), 0.0, 0.0;  // the standstill channel moves, settles, rests
    cmd << (k / 170) * 1.0, 0.0, 0.0;
    sdet.step(x, k * 0.002);
    tdet.step(x, qd, qdd, k * 0.002);
    rows.row(0) = x.transpose();
    rows.row(1) = f.step(x).transpose();
    rows.row(2) = 0.1 * x.transpose();
    if (k % 2) {
      mdet.step(rows, qd, qdd, cmd, k * 0.002);
    } else {
      mdet.step(rows, qd, qdd, k * 0.002);
    }
    if (k % 100 == 99) {
      sdet.reset();
      tdet.reset();
      mdet.reset();
    }
  }
  CHECK(mbcd_test::allocations() - before == 0);
  CHECK(sdet.nv() == 3);
}

}  // namespace

// fitted_speed: within the fit data's speed the bounds are unchanged; beyond it the band widens
// about its centre by |qd| / fitted_speed (an asymmetric band keeps its centre); 0 or empty: off
void test_time_varying_extrapolated_speed() {
  mbcd::TimeVaryingThresholdConfig c;
  c.lower0 = Eigen::Vector2d(-3.0, -1.0);
  c.upper0 = Eigen::Vector2d(1.0, 1.0);
  c.fitted_speed = Eigen::Vector2d(1.0, 0.0);
  Eigen::Vector2d qd(0.8, 5.0), qdd(0.0, 0.0), lo, up;
  c.validate();
  c.bounds(qd, qdd, lo, up);
  CHECK_NEAR(up[0], 1.0, 1e-12);
  CHECK_NEAR(lo[0], -3.0, 1e-12);
  CHECK_NEAR(up[1], 1.0, 1e-12);  // joint 2: off
  qd[0] = -1.5;  // 1.5x the fitted speed: centre -1, half-width 2 -> 3
  c.bounds(qd, qdd, lo, up);
  CHECK_NEAR(up[0], 2.0, 1e-12);
  CHECK_NEAR(lo[0], -4.0, 1e-12);
  mbcd::TimeVaryingThresholdDetector det(c);
  Eigen::Vector2d tau(1.5, 0.0);  // beyond the fitted band, inside the extrapolated one
  CHECK(det.step(tau, qd, qdd, 0.0) == DetectionStatus::kClear);
  tau[0] = 2.0 + 1e-9;
  CHECK(det.step(tau, qd, qdd, 0.001) == DetectionStatus::kDetected);
  c.fitted_speed[1] = -1.0;
  CHECK_THROWS(c.validate(), std::invalid_argument);
}

int main() {
  test_exact_sample_and_latch();
  test_min_duration();
  test_non_finite_held();
  test_batch_rearm();
  test_multi_first_channel();
  test_multi_standstill_and_time_varying();
  test_multi_rearm_one_event_per_excursion();
  test_multi_single_channel_equals_bare();
  test_time_varying();
  test_time_varying_extrapolated_speed();
  test_band_pass_gain();
  test_no_allocation();
  return mbcd_test::finish("test_detection");
}
