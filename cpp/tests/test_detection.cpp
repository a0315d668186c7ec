// C++ unit test of the detectors (paper sections 2.3, 3.4): synthetic tau_d streams with
// known crossing samples, min_duration, latching, reset, OR-fusion, time-varying bounds,
// the bilinear band-pass against its analytic gain, and no heap allocation in step().
#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <limits>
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

void test_multi_first_channel() {
  // channel 0: wide bounds (slow observer), channel 1: tight bounds (fast observer)
  mbcd::StaticThresholdConfig wide = make_static(1), tight = make_static(2);
  wide.lower *= 3.0;
  wide.upper *= 3.0;
  std::vector<mbcd::TimeVaryingThresholdConfig> ch = {mbcd::TimeVaryingThresholdConfig::from_static(wide),
                                                      mbcd::TimeVaryingThresholdConfig::from_static(tight)};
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
  bool threw = false;
  try {
    c.upper_qd[1] = -1.0;
    mbcd::TimeVaryingThresholdDetector bad(c);
  } catch (const std::invalid_argument&) {
    threw = true;
  }
  CHECK(threw);
  threw = false;
  try {
    auto s = make_static(0);
    mbcd::StaticThresholdDetector bad(s);
  } catch (const std::invalid_argument&) {
    threw = true;
  }
  CHECK(threw);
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
  mbcd::MultiDetector mdet({tv, mbcd::TimeVaryingThresholdConfig::from_static(make_static(3))});
  mbcd::BiquadFilter f(mbcd::BiquadConfig::band_pass(1.0, 30.0, 500.0), 3);
  Eigen::Vector3d x, qd(0.1, -0.2, 0.0), qdd(1, 2, 3);
  Eigen::MatrixXd rows(2, 3);
  const long long before = mbcd_test::allocations();
  for (int k = 0; k < 500; ++k) {
    x << std::sin(0.05 * k) * 4, std::cos(0.03 * k) * 4, (k % 50 == 0 ? 10.0 : 0.0);
    sdet.step(x, k * 0.002);
    tdet.step(x, qd, qdd, k * 0.002);
    rows.row(0) = x.transpose();
    rows.row(1) = f.step(x).transpose();
    mdet.step(rows, qd, qdd, k * 0.002);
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

int main() {
  test_exact_sample_and_latch();
  test_min_duration();
  test_non_finite_held();
  test_batch_rearm();
  test_multi_first_channel();
  test_time_varying();
  test_band_pass_gain();
  test_no_allocation();
  return mbcd_test::finish("test_detection");
}
