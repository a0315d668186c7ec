// 2nd-order IIR filters by the bilinear transform (band-pass detection, paper section 2.3).
// See mbcd/detection/filter.hpp.
#include "mbcd/detection/filter.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace mbcd {

BiquadConfig BiquadConfig::band_pass(double f_low, double f_high, double sample_rate) {
  if (!(f_low > 0.0) || !(f_high > f_low)) {
    throw std::invalid_argument("band-pass needs 0 < f_low < f_high, got f_low = " + std::to_string(f_low) +
                                " Hz, f_high = " + std::to_string(f_high) + " Hz");
  }
  BiquadConfig c;
  c.kind = FilterKind::kBandPass;
  c.f0 = std::sqrt(f_low * f_high);
  c.q = c.f0 / (f_high - f_low);
  c.sample_rate = sample_rate;
  c.validate();
  return c;
}

BiquadConfig BiquadConfig::low_pass(double f_cut, double sample_rate, double q) {
  BiquadConfig c;
  c.kind = FilterKind::kLowPass;
  c.f0 = f_cut;
  c.q = q;
  c.sample_rate = sample_rate;
  c.validate();
  return c;
}

void BiquadConfig::validate() const {
  if (!(sample_rate > 0.0) || !std::isfinite(sample_rate)) {
    throw std::invalid_argument("sample_rate must be > 0 Hz, got " + std::to_string(sample_rate));
  }
  if (!(f0 > 0.0) || !(f0 < 0.5 * sample_rate)) {
    throw std::invalid_argument("filter frequency f0 = " + std::to_string(f0) +
                                " Hz must lie in (0, sample_rate/2 = " + std::to_string(0.5 * sample_rate) + ") Hz");
  }
  if (!(q > 0.0) || !std::isfinite(q)) throw std::invalid_argument("filter Q must be > 0, got " + std::to_string(q));
  if (kind != FilterKind::kLowPass && kind != FilterKind::kBandPass && kind != FilterKind::kHighPass) {
    throw std::invalid_argument("unknown filter kind");
  }
}

BiquadFilter::BiquadFilter(BiquadConfig config, int n)
    : config_((config.validate(), config)), n_(n), s1_(n), s2_(n), y_(n) {
  if (n < 1) throw std::invalid_argument("BiquadFilter needs n >= 1 channels");
  constexpr double kPi = 3.14159265358979323846;
  const double w0 = 2.0 * kPi * config_.f0 / config_.sample_rate;
  const double cw = std::cos(w0), alpha = std::sin(w0) / (2.0 * config_.q);
  const double a0 = 1.0 + alpha;
  double b0 = 0, b1 = 0, b2 = 0;
  switch (config_.kind) {
    case FilterKind::kLowPass:
      b0 = 0.5 * (1.0 - cw);
      b1 = 1.0 - cw;
      b2 = b0;
      break;
    case FilterKind::kBandPass:
      b0 = alpha;
      b1 = 0.0;
      b2 = -alpha;
      break;
    case FilterKind::kHighPass:
      b0 = 0.5 * (1.0 + cw);
      b1 = -(1.0 + cw);
      b2 = b0;
      break;
  }
  b0_ = b0 / a0;
  b1_ = b1 / a0;
  b2_ = b2 / a0;
  a1_ = -2.0 * cw / a0;
  a2_ = (1.0 - alpha) / a0;
  reset();
}

void BiquadFilter::reset() noexcept {
  s1_.setZero();
  s2_.setZero();
  y_.setZero();
  started_ = false;
}

const Vector& BiquadFilter::step(const ConstVectorRef& x) noexcept {
  for (int i = 0; i < n_; ++i)
    if (!std::isfinite(x[i])) return y_;  // held
  if (!started_) {
    // steady state of a constant input x: y = G x, G = H(z = 1)
    const double G = (b0_ + b1_ + b2_) / (1.0 + a1_ + a2_);
    for (int i = 0; i < n_; ++i) {
      y_[i] = G * x[i];
      s1_[i] = y_[i] - b0_ * x[i];
      s2_[i] = b2_ * x[i] - a2_ * y_[i];
    }
    started_ = true;
    return y_;
  }
  for (int i = 0; i < n_; ++i) {
    const double y = b0_ * x[i] + s1_[i];
    s1_[i] = b1_ * x[i] - a1_ * y + s2_[i];
    s2_[i] = b2_ * x[i] - a2_ * y;
    y_[i] = y;
  }
  return y_;
}

void filter_batch(BiquadFilter& f, const ConstMatrixRef& x, MatrixRef out) {
  if (x.cols() != f.nv() || out.rows() != x.rows() || out.cols() != x.cols()) {
    throw std::invalid_argument("filter_batch: x has " + std::to_string(x.cols()) + " columns; expected " +
                                std::to_string(f.nv()));
  }
  f.reset();
  Vector row(f.nv());
  for (Eigen::Index k = 0; k < x.rows(); ++k) {
    row = x.row(k).transpose();
    out.row(k) = f.step(row).transpose();
  }
}

}  // namespace mbcd
