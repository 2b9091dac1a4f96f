#pragma once
/// @file
/// B-mode from RF: envelope of the analytic signal, log compression.
///
/// Per scan line x[v], v < N: X = FFT(x) (FFTW, real to complex); the
/// analytic signal z = x + i H{x} has the spectrum Z[k] = X[0], 2 X[k]
/// (0 < k < N/2), X[N/2] (N even; for odd N every k > 0 is doubled), 0 for
/// negative frequencies. The envelope is |z|.
/// To serve display rates it is computed directly on a grid decimated by
/// about D (envelope_decimation): keeping M bins k = s .. s+M-1, M =
/// max(ceil(N / D), ceil(N f0 / fs)) (a window at least f0 wide, so that a
/// 100 % fractional bandwidth fits whatever the probe; at most N/2 + 1), and
/// taking an inverse DFT of size M gives the envelope at the samples
/// m N / M exactly, because
///   |z(m N / M)| = |(1/N) sum_k' Z[s + k'] e^{2 pi i k' m / M}|
/// (the factor e^{2 pi i s m / M} of the shift has modulus 1), for a signal
/// whose band lies in those bins (decimation in frequency). The window is
/// centred on the transmit frequency f0, s = round(f0 N / fs) - floor(M / 2),
/// clamped to the bins 0 .. N/2 of the analytic spectrum: for the paper's
/// 4.5 MHz probe at 40 MHz and D = 4, s = 0 and bins 0-10 MHz; for a 15 MHz
/// probe sampled at 40 MHz, 5-20 MHz (a window from 0 Hz would miss its band
/// entirely). Any N works: the grid step N / M is D when D divides N and f0
/// <= fs / D (a real scanner's 2150 or 1999 samples give a step just below D,
/// e.g. 2150 / 538 = 3.996); it is stored as the image's spacing, and the
/// last grid point (M - 1) N / M <= N - 1 stays inside the frame.
///
/// Log compression with dynamic range DR:
///
///   b = clamp((20 log10(|z| / max|z|) + DR) / DR, 0, 1),
///
/// max over the frame (a display image, not a physical quantity). log10 is
/// evaluated with a bit-level log2 and a cubic on the mantissa (|error| <
/// 0.01 dB, far below one grey level of a 60 dB range), because libm's log
/// per pixel costs more than the FFTs.
///
/// Real-time contract: the constructor plans the FFTs (FFTW_MEASURE) and
/// allocates; compute() is noexcept and allocation-free. FFTW planning is not
/// thread-safe: construct workspaces from one thread.

#include <complex>
#include <vector>

#include "palpa/io/image.hpp"

namespace palpa::elasto {

struct BmodeParams {
  double dynamic_range_db = 60.0; ///< DR
  int envelope_decimation = 4;    ///< D >= 1: envelope every N / M <= D RF samples (see above)
};

class BmodeWorkspace {
public:
  /// Plans FFTs for lines of `samples`; throws std::invalid_argument on bad parameters.
  BmodeWorkspace(const BmodeParams& p, const io::ProbeGeometry& g, int lines, int samples);
  ~BmodeWorkspace();
  BmodeWorkspace(const BmodeWorkspace&) = delete;
  BmodeWorkspace& operator=(const BmodeWorkspace&) = delete;
  BmodeWorkspace(BmodeWorkspace&&) = delete;
  BmodeWorkspace& operator=(BmodeWorkspace&&) = delete;

  /// Log-compressed B-mode in [0, 1] on the grid (line u, sample m N / M),
  /// M values per line (see above): offset (0, 0), spacing (1, N / M) in RF
  /// pixels (N / M = D when D divides N and f0 <= fs / D).
  io::FloatMap image;
  /// Envelope |z| on the same grid (linear, arbitrary units).
  io::FloatMap envelope;

  [[nodiscard]] int lines() const noexcept { return lines_; }
  [[nodiscard]] int samples() const noexcept { return samples_; }
  /// s, the first bin kept (the window is bins s .. s + M - 1 of N).
  [[nodiscard]] int first_bin() const noexcept { return first_bin_; }

  // Implementation scratch.
  std::vector<float> line_in;
  std::vector<std::complex<float>> spectrum, baseband;
  void* plan_forward = nullptr;
  void* plan_inverse = nullptr;

private:
  int lines_ = 0;
  int samples_ = 0;
  int first_bin_ = 0; ///< s: first analytic-spectrum bin of the envelope window
};

/// Envelope and log-compressed B-mode of `rf` into ws.envelope / ws.image.
/// Returns false (and leaves the outputs unchanged) if `rf` does not match
/// the workspace size. noexcept, no allocation.
[[nodiscard]] bool compute_bmode(const BmodeParams& p, BmodeWorkspace& ws, const io::RfFrame& rf) noexcept;

/// 20 log10(x) by the fast log2 above (x > 0). Exposed for the tests.
[[nodiscard]] float fast_db20(float x) noexcept;

} // namespace palpa::elasto
