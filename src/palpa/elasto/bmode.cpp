#include "palpa/elasto/bmode.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include <fftw3.h>

namespace palpa::elasto {
namespace {
std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}
fftwf_complex* as_fftw(std::complex<float>* p) {
  return reinterpret_cast<fftwf_complex*>(p);
}

// 20 log10(2) = 6.0206 dB per octave.
constexpr float kDbPerOctave = 6.02059991f;
// Envelope floor relative to the frame peak (-240 dB), only to keep log() finite.
constexpr float kEnvelopeFloor = 1e-12f;
} // namespace

float fast_db20(float x) noexcept {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof(bits));
  const auto exponent = static_cast<float>(static_cast<int>((bits >> 23) & 0xffu) - 127);
  bits = (bits & 0x007fffffu) | 0x3f800000u; // mantissa in [1, 2)
  float m;
  std::memcpy(&m, &bits, sizeof(m));
  // log2(m) on [1, 2): cubic fit through log2 at m = 1, 4/3, 5/3, 2 (|error| < 1.5e-3).
  const float t = m - 1.0f;
  const float log2m = t * (1.42286530f + t * (-0.58680809f + t * 0.16394279f));
  return kDbPerOctave * (exponent + log2m);
}

BmodeWorkspace::BmodeWorkspace(const BmodeParams& p, const io::ProbeGeometry& g, int lines, int samples)
    : lines_(lines), samples_(samples) {
  if (lines <= 0 || samples <= 0) {
    throw std::invalid_argument("elasto::BmodeWorkspace: frame " + std::to_string(lines) + " x " +
                                std::to_string(samples) + ", expected positive sizes");
  }
  if (p.envelope_decimation < 1) {
    throw std::invalid_argument("elasto::BmodeParams: envelope_decimation = " +
                                std::to_string(p.envelope_decimation) + ", expected >= 1");
  }
  if (!(p.dynamic_range_db > 0.0)) {
    throw std::invalid_argument(
        "elasto::BmodeParams: dynamic_range_db = " + std::to_string(p.dynamic_range_db) + ", expected > 0");
  }
  // M = max(ceil(N / D), ceil(N f0 / fs)) bins and envelope values per line (at most
  // N/2 + 1, the analytic spectrum), on a grid of step N / M.
  int m = samples / p.envelope_decimation + (samples % p.envelope_decimation != 0 ? 1 : 0);
  if (g.sampling_frequency_hz > 0.0 && g.transmit_frequency_hz > 0.0) {
    const double f0_bins = std::ceil(g.transmit_frequency_hz * samples / g.sampling_frequency_hz);
    const int spectrum_bins = samples / 2 + 1; // analytic spectrum, bins 0 .. N/2
    m = std::max(m, static_cast<int>(std::min(f0_bins, static_cast<double>(spectrum_bins))));
  }
  image = io::FloatMap(g, lines, m);
  image.spacing[1] = static_cast<double>(samples) / static_cast<double>(m);
  // Window of M bins centred on f0, inside the analytic spectrum's bins 0 .. N/2.
  if (g.sampling_frequency_hz > 0.0 && g.transmit_frequency_hz > 0.0) {
    const double centre = std::round(g.transmit_frequency_hz * samples / g.sampling_frequency_hz);
    const double last_start = std::max(0, samples / 2 + 1 - m);
    const int half_window = m / 2;
    first_bin_ = static_cast<int>(std::clamp(centre - half_window, 0.0, last_start));
  }
  envelope = image;
  line_in.assign(idx(samples), 0.0f);
  spectrum.assign(idx(samples / 2 + 1), {});
  baseband.assign(idx(m), {});
  plan_forward = fftwf_plan_dft_r2c_1d(samples, line_in.data(), as_fftw(spectrum.data()), FFTW_MEASURE);
  plan_inverse =
      fftwf_plan_dft_1d(m, as_fftw(baseband.data()), as_fftw(baseband.data()), FFTW_BACKWARD, FFTW_MEASURE);
  if (plan_forward == nullptr || plan_inverse == nullptr) {
    throw std::runtime_error("elasto::BmodeWorkspace: FFTW planning failed");
  }
}

BmodeWorkspace::~BmodeWorkspace() {
  fftwf_destroy_plan(static_cast<fftwf_plan>(plan_forward));
  fftwf_destroy_plan(static_cast<fftwf_plan>(plan_inverse));
}

bool compute_bmode(const BmodeParams& p, BmodeWorkspace& ws, const io::RfFrame& rf) noexcept {
  if (rf.lines != ws.lines() || rf.samples != ws.samples() || rf.data.size() != rf.size()) {
    return false;
  }
  const int n = ws.samples();
  const int m = ws.envelope.samples;
  const int half = n / 2;
  float peak = 0.0f;
  for (int u = 0; u < rf.lines; ++u) {
    const auto line = rf.line(u);
    for (int v = 0; v < n; ++v) {
      ws.line_in[idx(v)] = static_cast<float>(line[idx(v)]);
    }
    fftwf_execute_dft_r2c(static_cast<fftwf_plan>(ws.plan_forward), ws.line_in.data(),
                          as_fftw(ws.spectrum.data()));
    // Analytic spectrum X[0], 2 X[k] (0 < k < N/2), X[N/2] (N even), bins s .. s + M - 1
    // moved to 0 .. M - 1 (the envelope is blind to the shift).
    const int s0 = ws.first_bin();
    const int keep = std::min(m, half + 1 - s0);
    for (int i = 0; i < keep; ++i) {
      const int k = s0 + i;
      const float w = (k == 0 || (k == half && n % 2 == 0)) ? 1.0f : 2.0f; // odd N: no Nyquist bin
      ws.baseband[idx(i)] = w * ws.spectrum[idx(k)];
    }
    std::fill(ws.baseband.begin() + keep, ws.baseband.end(), std::complex<float>{});
    fftwf_execute_dft(static_cast<fftwf_plan>(ws.plan_inverse), as_fftw(ws.baseband.data()),
                      as_fftw(ws.baseband.data()));
    float* env = ws.envelope.data.data() + static_cast<std::size_t>(u) * idx(m);
    const float scale = 1.0f / static_cast<float>(n); // unnormalised inverse DFT
    for (int j = 0; j < m; ++j) {
      const float e = std::abs(ws.baseband[idx(j)]) * scale; // |z|
      env[j] = e;
      peak = std::max(peak, e);
    }
  }
  // Log compression: b = clamp((20 log10(|z| / max) + DR) / DR, 0, 1).
  const auto dr = static_cast<float>(p.dynamic_range_db);
  const float ref_db = peak > 0.0f ? fast_db20(peak) : 0.0f;
  const float tiny = peak > 0.0f ? peak * kEnvelopeFloor : 1.0f;
  for (std::size_t i = 0; i < ws.envelope.data.size(); ++i) {
    const float db = fast_db20(std::max(ws.envelope.data[i], tiny)) - ref_db;
    ws.image.data[i] = std::clamp((db + dr) / dr, 0.0f, 1.0f);
  }
  return true;
}

} // namespace palpa::elasto
