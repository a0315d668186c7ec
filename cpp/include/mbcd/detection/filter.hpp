// Causal 2nd-order IIR filters of the disturbance estimate stream, per joint
// (band-pass detection of Ho and Song 2013 and the two-channel scheme of Haddadin et
// al. 2008, paper section 2.3).
//
// Designed by the bilinear transform with frequency pre-warping (the RBJ "audio EQ
// cookbook" biquads), so the analog prototype's characteristic frequency maps exactly
// to f0:
//   low-pass:   H(s) = w0^2 / (s^2 + (w0/Q) s + w0^2)
//   band-pass:  H(s) = (w0/Q) s / (s^2 + (w0/Q) s + w0^2)   (0 dB at f0)
//   high-pass:  H(s) = s^2 / (s^2 + (w0/Q) s + w0^2)
// For a band-pass between f_low and f_high (Hz): f0 = sqrt(f_low f_high),
// Q = f0 / (f_high - f_low). Direct form II transposed; state per joint.
//
// The first sample after construction/reset() initialises the state to the steady
// state of a constant input equal to that sample (so a low-pass starts at the input
// and a band-pass/high-pass at 0: no start-up transient). Non-finite input: state held,
// the last output returned. step() is noexcept and allocation-free.
#pragma once

#include "mbcd/types.hpp"

namespace mbcd {

enum class FilterKind : int { kLowPass = 0, kBandPass = 1, kHighPass = 2 };

struct BiquadConfig {
  FilterKind kind = FilterKind::kBandPass;
  double f0 = 1.0;           ///< Hz, characteristic (cut-off or centre) frequency, 0 < f0 < fs/2
  double q = 0.7071067811865476;  ///< quality factor (> 0)
  double sample_rate = 1000.0;    ///< Hz (the log's rate; the filter assumes uniform sampling)

  /// Band-pass between f_low and f_high (Hz).
  static BiquadConfig band_pass(double f_low, double f_high, double sample_rate);
  static BiquadConfig low_pass(double f_cut, double sample_rate, double q = 0.7071067811865476);
  void validate() const;  ///< throws std::invalid_argument
};

class BiquadFilter {
 public:
  BiquadFilter(BiquadConfig config, int n);
  /// Filter one sample of n channels (N*m in, N*m out).
  const Vector& step(const ConstVectorRef& x) noexcept;
  void reset() noexcept;
  const Vector& output() const noexcept { return y_; }
  const BiquadConfig& config() const noexcept { return config_; }
  int nv() const noexcept { return n_; }
  /// Normalised coefficients: y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2.
  double b0() const noexcept { return b0_; }
  double b1() const noexcept { return b1_; }
  double b2() const noexcept { return b2_; }
  double a1() const noexcept { return a1_; }
  double a2() const noexcept { return a2_; }

 private:
  BiquadConfig config_;
  int n_;
  double b0_, b1_, b2_, a1_, a2_;
  Vector s1_, s2_, y_;
  bool started_ = false;
};

/// Filter a whole (N x n) stream from a reset state; out is N x n.
void filter_batch(BiquadFilter& f, const ConstMatrixRef& x, MatrixRef out);

}  // namespace mbcd
