// RF synthesis (issue 3): speckle statistics, pulse width vs bandwidth, rigid
// shift vs samples, anechoic/hypoechoic contrast, elevation decorrelation,
// zero allocation, scanner timing. Small frames (48 lines x 2400 samples,
// 46 mm) where the property does not need the full 128 x 7680.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include <fftw3.h>

#include "alloc_counter.hpp"
#include "palpa/mechanics/fem.hpp"
#include "palpa/sim/rf.hpp"
#include "palpa/sim/scanner.hpp"

namespace palpa::sim {
namespace {

Scenario small_scenario() {
  Scenario sc{};
  sc.phantom.inclusions.clear();
  sc.probe.lines = 48;
  sc.probe.samples = 2400;
  sc.rf.noise_enabled = false;
  return sc;
}

Eigen::Isometry3d probe_at(double lateral_m, double indentation_m, double elevation_m = 0.0) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.translation() = Eigen::Vector3d(lateral_m, indentation_m, elevation_m);
  return ph_M_cp;
}

/// Envelope |RF + i H{RF}| of one line (analytic signal by FFT, FFTW3).
std::vector<double> envelope(std::span<const std::int16_t> line) {
  const int n = static_cast<int>(line.size());
  std::vector<std::complex<double>> a(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    a[static_cast<std::size_t>(i)] = line[static_cast<std::size_t>(i)];
  }
  auto* p = reinterpret_cast<fftw_complex*>(a.data());
  fftw_plan fwd = fftw_plan_dft_1d(n, p, p, FFTW_FORWARD, FFTW_ESTIMATE);
  fftw_plan inv = fftw_plan_dft_1d(n, p, p, FFTW_BACKWARD, FFTW_ESTIMATE);
  fftw_execute(fwd);
  // Analytic signal: keep DC and Nyquist, double positive, zero negative
  // frequencies.
  for (int k = 1; k < n; ++k) {
    a[static_cast<std::size_t>(k)] *= (k < (n + 1) / 2) ? 2.0 : (2 * k == n ? 1.0 : 0.0);
  }
  fftw_execute(inv);
  fftw_destroy_plan(fwd);
  fftw_destroy_plan(inv);
  std::vector<double> e(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    e[static_cast<std::size_t>(i)] = std::abs(a[static_cast<std::size_t>(i)]) / n;
  }
  return e;
}

/// The envelope's peak within `half_width` samples of `sample` (an echo's
/// peak, within a pulse).
double peak_near(const std::vector<double>& e, int sample, int half_width) {
  const auto lo = static_cast<std::ptrdiff_t>(std::max(0, sample - half_width));
  const auto hi = static_cast<std::ptrdiff_t>(std::min(static_cast<int>(e.size()) - 1, sample + half_width));
  return *std::max_element(e.begin() + lo, e.begin() + hi + 1);
}

io::RfFrame synth(RfSimulator& sim, const Eigen::Isometry3d& ph_M_cp,
                  const ContactSolution& s = ContactSolution{}) {
  io::RfFrame f = sim.make_frame();
  EXPECT_TRUE(sim.synthesize(s, ph_M_cp, 0.0, 1, f));
  return f;
}

TEST(Rf, PulseShapeFollowsTheBandwidth) {
  const RfParams rf{};
  const PulseShape p = pulse_shape(rf, 1540.0);
  // -6 dB spectral width B f0 = 2 sqrt(2 ln 2) σ_f; σ_t = 1 / (2π σ_f).
  EXPECT_NEAR(2.0 * std::sqrt(2.0 * std::log(2.0)) * p.sigma_f_hz, 0.6 * 4.5e6, 1.0);
  EXPECT_NEAR(p.sigma_t_s * 2.0 * M_PI * p.sigma_f_hz, 1.0, 1e-12);
}

TEST(Rf, FullyDevelopedSpeckleHasRayleighEnvelopeSnr) {
  const Scenario sc = small_scenario(); // 10 scatterers per resolution cell
  RfSimulator sim(sc);
  const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
  double sum = 0.0;
  double sum2 = 0.0;
  double n = 0;
  for (int u = 6; u < sc.probe.lines - 6; ++u) {
    const auto e = envelope(f.line(u));
    for (int v = 400; v < 2200; ++v) {
      sum += e[static_cast<std::size_t>(v)];
      sum2 += e[static_cast<std::size_t>(v)] * e[static_cast<std::size_t>(v)];
      ++n;
    }
  }
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  const double snr = mean / sd;
  std::printf("envelope SNR %.3f (Rayleigh sqrt(pi/(4-pi)) = 1.913), %zu scatterers\n", snr,
              sim.last_frame_scatterers());
  EXPECT_NEAR(snr, std::sqrt(M_PI / (4.0 - M_PI)), 0.10);
  // The int16 scale hits the requested speckle RMS (RF RMS =
  // signal_rms_counts).
  double rf2 = 0.0;
  double m = 0;
  for (int u = 6; u < sc.probe.lines - 6; ++u) {
    for (int v = 400; v < 2200; ++v) {
      rf2 += static_cast<double>(f.at(u, v)) * f.at(u, v);
      ++m;
    }
  }
  EXPECT_NEAR(std::sqrt(rf2 / m), sc.rf.signal_rms_counts, 0.1 * sc.rf.signal_rms_counts);
}

/// One scatterer at (fractional) line position `u` at range depth `depth_m`
/// below the arc.
Scatterers one_scatterer(const ProbeParams& p, double u, double depth_m) {
  const double th = (u - 0.5 * (p.lines - 1)) * p.line_pitch_rad;
  const double r = p.radius_m + depth_m;
  Scatterers s;
  s.push_back(Eigen::Vector3d(r * std::sin(th), r * std::cos(th) - p.radius_m, 0.0), 1.0);
  return s;
}

/// Full width at half maximum of samples `e` around its peak, linear
/// interpolation.
double fwhm(const std::vector<double>& e, int& peak) {
  peak = static_cast<int>(std::max_element(e.begin(), e.end()) - e.begin());
  const double half = 0.5 * e[static_cast<std::size_t>(peak)];
  int l = peak;
  while (l > 0 && e[static_cast<std::size_t>(l)] > half) {
    --l;
  }
  int r = peak;
  while (r + 1 < static_cast<int>(e.size()) && e[static_cast<std::size_t>(r)] > half) {
    ++r;
  }
  if (r < 1 || l + 1 >= static_cast<int>(e.size()) || !(half > 0.0)) {
    return std::nan(""); // no echo on this line: no half-maximum crossings
  }
  const auto at = [&](int i) { return e[static_cast<std::size_t>(i)]; };
  const double xl = l + (half - at(l)) / (at(l + 1) - at(l));
  const double xr = (r - 1) + (half - at(r - 1)) / (at(r) - at(r - 1));
  return xr - xl;
}

TEST(Rf, AxialAndLateralPsfWidthsMatchTheParameters) {
  Scenario sc = small_scenario();
  sc.rf.signal_rms_counts = 50.0; // one scatterer: keep its peak inside int16
  RfSimulator sim(sc);
  const int u0 = 24;
  const double depth = 0.025;
  sim.set_scatterers(one_scatterer(sc.probe, u0, depth));
  const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
  int peak = 0;
  const auto e = envelope(f.line(u0));
  const double w_samples = fwhm(e, peak);
  const PulseShape p = pulse_shape(sc.rf, sc.probe.sound_speed_m_per_s);
  const double expected = 2.0 * std::sqrt(2.0 * std::log(2.0)) * p.sigma_t_s *
                          sc.probe.sampling_frequency_hz; // -6 dB width, samples
  std::printf("axial PSF FWHM %.2f samples, expected %.2f (60 %% bandwidth at "
              "4.5 MHz)\n",
              w_samples, expected);
  EXPECT_NEAR(w_samples, expected, 0.03 * expected);
  // Echo time: 2 depth / c.
  EXPECT_NEAR(peak, depth * 2.0 * sc.probe.sampling_frequency_hz / sc.probe.sound_speed_m_per_s, 1.0);
  // Lateral profile across lines at the echo's sample, in mm.
  std::vector<double> lat(static_cast<std::size_t>(sc.probe.lines));
  for (int u = 0; u < sc.probe.lines; ++u) {
    lat[static_cast<std::size_t>(u)] = envelope(f.line(u))[static_cast<std::size_t>(peak)];
  }
  int peak_u = 0;
  const double w_lines = fwhm(lat, peak_u);
  const double mm_per_line = (sc.probe.radius_m + depth) * sc.probe.line_pitch_rad;
  EXPECT_EQ(peak_u, u0);
  EXPECT_NEAR(w_lines * mm_per_line, sc.rf.lateral_fwhm_m, 0.1 * sc.rf.lateral_fwhm_m);
}

/// Lag (samples, parabolic sub-sample peak) maximising the cross-correlation of
/// b against a.
double xcorr_lag(std::span<const std::int16_t> a, std::span<const std::int16_t> b, int v0, int v1,
                 int max_lag) {
  std::vector<double> c(static_cast<std::size_t>(2 * max_lag + 1));
  for (int lag = -max_lag; lag <= max_lag; ++lag) {
    double s = 0.0;
    for (int v = v0; v < v1; ++v) {
      s += static_cast<double>(a[static_cast<std::size_t>(v)]) * b[static_cast<std::size_t>(v + lag)];
    }
    c[static_cast<std::size_t>(lag + max_lag)] = s;
  }
  const int k = static_cast<int>(std::max_element(c.begin(), c.end()) - c.begin());
  const double ym = c[static_cast<std::size_t>(k - 1)];
  const double y0 = c[static_cast<std::size_t>(k)];
  const double yp = c[static_cast<std::size_t>(k + 1)];
  return (k - max_lag) + 0.5 * (ym - yp) / (ym - 2.0 * y0 + yp);
}

TEST(Rf, RigidAxialShiftMovesTheLinesByTheExpectedSamples) {
  const Scenario sc = small_scenario();
  RfSimulator sim(sc);
  const double shift_m = 0.0002; // probe 0.2 mm up = every scatterer 0.2 mm deeper
  const io::RfFrame a = synth(sim, probe_at(0.0, 0.0));
  const io::RfFrame b = synth(sim, probe_at(0.0, -shift_m));
  for (const int u : {20, 24, 28}) {
    const double th = (u - 0.5 * (sc.probe.lines - 1)) * sc.probe.line_pitch_rad;
    // Radial component of the shift along line u, in samples: 2 Δ cos θ fs / c.
    const double expected =
        2.0 * shift_m * std::cos(th) * sc.probe.sampling_frequency_hz / sc.probe.sound_speed_m_per_s;
    const double lag = xcorr_lag(a.line(u), b.line(u), 600, 2000, 30);
    std::printf("line %d: RF shift %.3f samples, expected %.3f\n", u, lag, expected);
    EXPECT_NEAR(lag, expected, 0.1) << "line " << u;
  }
}

double region_mean_envelope(const io::RfFrame& f, const ProbeParams& p, const Eigen::Vector2d& c, double r_lo,
                            double r_hi) {
  double sum = 0.0;
  double n = 0;
  const double dr = p.sound_speed_m_per_s / (2.0 * p.sampling_frequency_hz);
  for (int u = 0; u < f.lines; ++u) {
    const auto e = envelope(f.line(u));
    const double th = (u - 0.5 * (p.lines - 1)) * p.line_pitch_rad;
    for (int v = 0; v < f.samples; ++v) {
      const double r = p.radius_m + v * dr;
      const Eigen::Vector2d x(r * std::sin(th), r * std::cos(th) - p.radius_m);
      const double d = (x - c).norm();
      if (d >= r_lo && d < r_hi) {
        sum += e[static_cast<std::size_t>(v)];
        ++n;
      }
    }
  }
  return sum / n;
}

TEST(Rf, AnechoicInclusionIsDarkAndHypoechoicHalfAsBright) {
  Scenario sc = small_scenario();
  sc.rf.noise_enabled = true; // 30 dB at 50 mm
  Inclusion cyst;
  cyst.center_ph_m = {-0.006, 0.025, 0.0};
  cyst.semi_axes_m = Eigen::Vector3d::Constant(0.005);
  cyst.scatterer_density_ratio = 0.0; // anechoic
  Inclusion hypo = cyst;
  hypo.center_ph_m = {0.007, 0.025, 0.0};
  hypo.scatterer_density_ratio = 1.0;
  hypo.scatterer_amplitude_ratio = 0.5;
  sc.phantom.inclusions = {cyst, hypo};
  RfSimulator sim(sc);
  const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
  const Eigen::Vector2d c1(cyst.center_ph_m.x(), cyst.center_ph_m.y());
  const Eigen::Vector2d c2(hypo.center_ph_m.x(), hypo.center_ph_m.y());
  const double inside = region_mean_envelope(f, sc.probe, c1, 0.0, 0.003);
  const double around = region_mean_envelope(f, sc.probe, c1, 0.0075, 0.011);
  const double hypo_in = region_mean_envelope(f, sc.probe, c2, 0.0, 0.003);
  std::printf("envelope: anechoic %.1f, hypoechoic %.1f, background %.1f\n", inside, hypo_in, around);
  EXPECT_LT(inside, 0.1 * around);
  EXPECT_NEAR(hypo_in / around, 0.5, 0.12);
}

TEST(Rf, ElevationMotionDecorrelatesSpeckleAsTheBeamPredicts) {
  const Scenario sc = small_scenario();
  RfSimulator sim(sc);
  const io::RfFrame a = synth(sim, probe_at(0.0, 0.0, 0.0));
  const double sigma_e = sc.rf.elevation_fwhm_m / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  for (const double dz : {0.0005, 0.002, 0.004}) {
    const io::RfFrame b = synth(sim, probe_at(0.0, 0.0, dz));
    double ab = 0.0;
    double aa = 0.0;
    double bb = 0.0;
    for (int u = 6; u < sc.probe.lines - 6; ++u) {
      for (int v = 400; v < 2200; ++v) {
        ab += static_cast<double>(a.at(u, v)) * b.at(u, v);
        aa += static_cast<double>(a.at(u, v)) * a.at(u, v);
        bb += static_cast<double>(b.at(u, v)) * b.at(u, v);
      }
    }
    const double rho = ab / std::sqrt(aa * bb);
    // Correlation of speckle under a Gaussian beam w(z) = exp(-z²/(2σ²)):
    // ∫ w(z) w(z - δ) dz / ∫ w² dz = exp(-δ² / (4σ²)).
    const double expected = std::exp(-dz * dz / (4.0 * sigma_e * sigma_e));
    std::printf("elevation shift %.1f mm: correlation %.3f, expected %.3f\n", dz * 1e3, rho, expected);
    EXPECT_NEAR(rho, expected, 0.06);
  }
}

TEST(Rf, DeformationMovesDeepScatterersLessThanTheProbe) {
  // Under the probe the tissue is compressed: in the probe frame, echoes from
  // deep tissue arrive earlier by (indentation - u_y) — less than the
  // indentation itself, more than zero.
  const Scenario sc = small_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  RfSimulator sim(sc);
  const double d = 0.001;
  const io::RfFrame a = synth(sim, probe_at(0.0, 0.0), s);
  const io::RfFrame b = synth(sim, probe_at(0.0, d), s);
  const double lag = xcorr_lag(a.line(24), b.line(24), 1800, 2200, 60); // 35-43 mm
  const double full = 2.0 * d * sc.probe.sampling_frequency_hz / sc.probe.sound_speed_m_per_s;
  std::printf("1 mm indentation: deep echoes move %.2f samples (rigid: %.2f)\n", lag, -full);
  EXPECT_LT(lag, -0.2 * full); // earlier echoes
  EXPECT_GT(lag, -0.8 * full);
}

/// Peak of the log-parabola through (-1, a), (0, b), (1, c): exact for a
/// Gaussian sampled at unit spacing.
double log_parabola_peak(double a, double b, double c) {
  const double la = std::log(a);
  const double lb = std::log(b);
  const double lc = std::log(c);
  return 0.5 * (la - lc) / (la - 2.0 * lb + lc);
}

// Point scatterers in a deformed phantom echo where the FEM's own bilinear
// interpolation (mechanics::displacement_at, not the synthesis's float
// kernel) puts them: range within 0.1 sample, angle within 0.01 line. Each
// sits off the centre of its element (local coordinates (0.2, 0.8) ...), so
// a mix-up of the element's nodes moves it.
TEST(Rf, DeformedPointScatterersEchoWhereTheFemDisplacementPutsThem) {
  const Scenario sc = small_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  const double d = 0.004;
  const Eigen::Isometry3d ph_M_cp = probe_at(0.0, d);
  Eigen::VectorXd u(s.mesh.dofs());
  s.displacement(d, u);
  const mechanics::Mesh& mesh = s.mesh;
  const Eigen::Isometry3d& ph_M_pl = s.section.ph_M_pl;
  const Eigen::Isometry3d cp_M_pl = ph_M_cp.inverse() * ph_M_pl;
  const ProbeParams& pr = sc.probe;
  const double samples_per_m = 2.0 * pr.sampling_frequency_hz / pr.sound_speed_m_per_s;
  struct Point {
    double x_m, y_m, ax, ay; // near (x, y) in the section, at local (ax, ay) of its element
  };
  const Point pts[] = {{-0.008, 0.010, 0.2, 0.8},
                       {-0.003, 0.018, 0.8, 0.2},
                       {0.003, 0.026, 0.3, 0.7},
                       {0.008, 0.034, 0.7, 0.3}};
  Scatterers list;
  struct Expected {
    double sample, line, moved_samples;
  };
  std::vector<Expected> want;
  for (const Point& p : pts) {
    const int ex = static_cast<int>(std::floor((p.x_m - mesh.x0_m) / mesh.hx()));
    const int ey = static_cast<int>(std::floor(p.y_m / mesh.hy()));
    const Eigen::Vector3d q(mesh.node_x(ex) + p.ax * mesh.hx(), mesh.node_y(ey) + p.ay * mesh.hy(), 0.0);
    list.push_back(ph_M_pl * q, 1.0);
    const Eigen::Vector2d uq = mechanics::displacement_at(mesh, u, q.x(), q.y());
    const auto echo = [&](const Eigen::Vector3d& at_pl) {
      const Eigen::Vector3d c = cp_M_pl * at_pl;
      const double yc = c.y() + pr.radius_m;
      return Expected{(std::hypot(c.x(), yc) - pr.radius_m) * samples_per_m,
                      std::atan2(c.x(), yc) / pr.line_pitch_rad + 0.5 * (pr.lines - 1), 0.0};
    };
    Expected e = echo(q + Eigen::Vector3d(uq.x(), uq.y(), 0.0));
    e.moved_samples = echo(q).sample - e.sample; // what the deformation moved it
    want.push_back(e);
  }
  RfSimulator sim(sc);
  sim.set_scatterers(list);
  const io::RfFrame f = synth(sim, ph_M_cp, s);
  for (std::size_t i = 0; i < want.size(); ++i) {
    const Expected& e = want[i];
    const int k = static_cast<int>(std::lround(e.line));
    const int v = static_cast<int>(std::lround(e.sample));
    ASSERT_GT(k, 0);
    ASSERT_LT(k + 1, f.lines);
    std::vector<double> peak(3);
    double sample = 0.0;
    for (int dk = -1; dk <= 1; ++dk) {
      const auto env = envelope(f.line(k + dk));
      const auto at = std::max_element(env.begin() + (v - 20), env.begin() + (v + 21)) - env.begin();
      const double off =
          log_parabola_peak(env[static_cast<std::size_t>(at - 1)], env[static_cast<std::size_t>(at)],
                            env[static_cast<std::size_t>(at + 1)]);
      peak[static_cast<std::size_t>(dk + 1)] = peak_near(env, v, 20);
      if (dk == 0) {
        sample = static_cast<double>(at) + off;
      }
    }
    const double line = k + log_parabola_peak(peak[0], peak[1], peak[2]);
    std::printf(
        "scatterer %zu: sample %.3f (FEM %.3f, moved %.2f by the deformation), line %.4f (FEM %.4f)\n", i,
        sample, e.sample, e.moved_samples, line, e.line);
    EXPECT_NEAR(sample, e.sample, 0.1) << "scatterer " << i;
    EXPECT_NEAR(line, e.line, 0.01) << "scatterer " << i;
  }
}

/// How closely the samples a(i) of one frame follow b(i), i < n: their
/// correlation, the RMS of a - b relative to b's RMS, the largest |a - b|.
struct Agreement {
  double correlation = 0.0;
  double rel_rms = 0.0;
  double worst = 0.0;
};
template <class A, class B>
Agreement agreement(std::size_t n, A a, B b) {
  double ab = 0.0, aa = 0.0, bb = 0.0, e2 = 0.0, worst = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = a(i);
    const double y = b(i);
    ab += x * y;
    aa += x * x;
    bb += y * y;
    e2 += (x - y) * (x - y);
    worst = std::max(worst, std::abs(x - y));
  }
  return {ab / std::sqrt(aa * bb), std::sqrt(e2 / bb), worst};
}

/// The model of the file comment of rf.hpp summed directly: every scatterer,
/// every line, every sample at the full rate, in double, no cutoff:
///   RF_k(n) = S Σ_i a_i w_lat(r_i (θ_i - θ_k)) w_el(z_i) env(n/fs - τ_i) cos(2π f0 (n/fs - τ_i)).
/// The probe at the identity pose, no deformation, no noise.
std::vector<double> naive_rf(const Scenario& sc, const Scatterers& s, double scale) {
  const ProbeParams& p = sc.probe;
  const double k_fwhm = 2.0 * std::sqrt(2.0 * std::log(2.0));
  const double sig_l = sc.rf.lateral_fwhm_m / k_fwhm;
  const double sig_e = sc.rf.elevation_fwhm_m / k_fwhm;
  const double sig_f = sc.rf.fractional_bandwidth * sc.rf.center_frequency_hz / k_fwhm;
  const double sig_t = 1.0 / (2.0 * M_PI * sig_f);
  const double fs = p.sampling_frequency_hz;
  std::vector<double> rf(static_cast<std::size_t>(p.lines) * static_cast<std::size_t>(p.samples), 0.0);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double x = s.x_m[i];
    const double yc = s.y_m[i] + p.radius_m;
    const double z = s.z_m[i];
    const double r = std::hypot(x, yc);
    const double th = std::atan2(x, yc);
    const double tau = 2.0 * (r - p.radius_m) / p.sound_speed_m_per_s;
    const double w_el = std::exp(-z * z / (2.0 * sig_e * sig_e));
    for (int k = 0; k < p.lines; ++k) {
      const double lat = r * (th - (k - 0.5 * (p.lines - 1)) * p.line_pitch_rad);
      const double w = s.amplitude[i] * w_el * std::exp(-lat * lat / (2.0 * sig_l * sig_l));
      // Samples within ±10 σ_t of the echo (the Gaussian is below e^-50 beyond).
      const int n_lo = std::max(0, static_cast<int>((tau - 10.0 * sig_t) * fs));
      const int n_hi = std::min(p.samples, static_cast<int>((tau + 10.0 * sig_t) * fs) + 1);
      for (int n = n_lo; n < n_hi; ++n) {
        const double t = n / fs - tau;
        rf[static_cast<std::size_t>(k) * static_cast<std::size_t>(p.samples) + static_cast<std::size_t>(n)] +=
            scale * w * std::exp(-t * t / (2.0 * sig_t * sig_t)) *
            std::cos(2.0 * M_PI * sc.rf.center_frequency_hz * t);
      }
    }
  }
  return rf;
}

TEST(Rf, BasebandSynthesisMatchesTheDirectSumAtTheFullRate) {
  Scenario sc = small_scenario();
  sc.probe.lines = 16;
  sc.probe.samples = 800; // 15 mm
  sc.rf.signal_rms_counts = 3000.0;
  RfSimulator sim(sc);
  EXPECT_EQ(sim.baseband().decimation, 4); // 4.5 MHz, 60 %, 40 MHz: 10 MHz complex baseband
  // Scatterers of the default density's order, seeded, in the sector and
  // within the elevation beam.
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Scatterers s;
  const double half = 0.5 * (sc.probe.lines - 1) * sc.probe.line_pitch_rad;
  for (int i = 0; i < 6000; ++i) {
    const double r = sc.probe.radius_m + 0.0005 + 0.014 * u(gen);
    const double th = (2.0 * u(gen) - 1.0) * half;
    const double z = (2.0 * u(gen) - 1.0) * 0.003;
    s.push_back(Eigen::Vector3d(r * std::sin(th), r * std::cos(th) - sc.probe.radius_m, z),
                u(gen) < 0.5 ? -1.0 : 1.0);
  }
  sim.set_scatterers(s);
  const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
  const std::vector<double> ref = naive_rf(sc, s, sim.amplitude_scale());
  ASSERT_EQ(ref.size(), f.size()); // both line by line
  const Agreement ag = agreement(
      f.size(), [&](std::size_t i) { return static_cast<double>(f.data[i]); },
      [&](std::size_t i) { return ref[i]; });
  const double rho = ag.correlation;
  const double rel_rms = ag.rel_rms;
  std::printf("baseband vs direct sum: correlation %.5f, RMS error %.2f %% of the RMS\n", rho,
              100.0 * rel_rms);
  // The lateral and elevation cutoffs at 2.5 σ drop erfc(2.5) = 4e-4 of each
  // beam's energy (about 2 % RMS each); the cascade's own error is < 0.1 %.
  EXPECT_GT(rho, 0.999);
  EXPECT_LT(rel_rms, 0.04);
}

// The lateral beam of the fine-angle grid (rf.hpp: two rows per echo,
// the lateral Gaussian per bin): one scatterer's envelope across the lines
// at its echo against w_lat(s_k) = exp(-s_k² / (2 σ_l²)), s_k = r (θ - θ_k)
// the arc length to line k, for scatterers on a line, between grid rows
// (the linear split's worst case, half a row) and between lines, near the
// probe and at the paper's depth. Error bound: h² / (8 σ_θ²) of the peak
// from the split (3.7 % at 90 mm, σ_θ = 0.46 pitch, h = pitch / 4), the
// 2.5 σ cut's 4.4 % beyond it; 5 % of the peak allows the int16 rounding.
TEST(Rf, LateralProfileAcrossLinesIsTheBeamsGaussian) {
  Scenario sc = small_scenario();
  sc.probe.samples = 5120;        // 98 mm
  sc.rf.signal_rms_counts = 50.0; // one scatterer: keep its peak inside int16
  const double sig_l = sc.rf.lateral_fwhm_m / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  const int u0 = 24;
  RfSimulator sim(sc);
  for (const double depth : {0.008, 0.045, 0.090}) {
    sim.set_scatterers(one_scatterer(sc.probe, u0, depth));
    const io::RfFrame on_line = synth(sim, probe_at(0.0, 0.0));
    const auto e0 = envelope(on_line.line(u0));
    const int peak = static_cast<int>(std::max_element(e0.begin(), e0.end()) - e0.begin());
    const double ref = e0[static_cast<std::size_t>(peak)]; // w_lat(0) = 1
    const double r = sc.probe.radius_m + depth;
    double worst = 0.0;
    for (const double frac : {0.0, 0.125, 0.3, 0.5}) { // 0.125: half a grid row off
      sim.set_scatterers(one_scatterer(sc.probe, u0 + frac, depth));
      const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
      for (int k = u0 - 8; k <= u0 + 8; ++k) {
        const double got = peak_near(envelope(f.line(k)), peak, 8);
        const double s_k = r * (frac - (k - u0)) * sc.probe.line_pitch_rad;
        const double expected = std::exp(-s_k * s_k / (2.0 * sig_l * sig_l));
        worst = std::max(worst, std::abs(got / ref - expected));
        EXPECT_NEAR(got / ref, expected, 0.05)
            << "depth " << depth << " m, line " << k << ", offset " << frac;
      }
    }
    std::printf("lateral profile at %.0f mm (sigma %.2f line pitches): largest error %.2f %% of the peak\n",
                depth * 1e3, sig_l / (r * sc.probe.line_pitch_rad), 100.0 * worst);
  }
}

// A linear array (probe.geometry: linear): Ultrasonix L14-5/38-like, 0.3048 mm
// pitch, 7.5 MHz, 65 % band; 64 lines (19.5 mm) x 2400 samples (46 mm).
Scenario linear_scenario() {
  Scenario sc = small_scenario();
  sc.probe.convex = false;
  sc.probe.line_pitch_m = 0.0003048;
  sc.probe.lines = 64;
  sc.rf.center_frequency_hz = 7.5e6;
  sc.rf.fractional_bandwidth = 0.65;
  sc.rf.lateral_fwhm_m = 0.0009;
  return sc;
}

/// One scatterer at (fractional) line position `u` of a linear array, `depth_m` below the face.
Scatterers one_linear_scatterer(const ProbeParams& p, double u, double depth_m) {
  Scatterers s;
  s.push_back(Eigen::Vector3d((u - 0.5 * (p.lines - 1)) * p.line_pitch_m, depth_m, 0.0), 1.0);
  return s;
}

TEST(Rf, LinearArrayFrameSaysLinearInItsGeometry) {
  const Scenario sc = linear_scenario();
  const RfSimulator sim(sc);
  const io::RfFrame f = sim.make_frame();
  EXPECT_FALSE(f.geometry.convex);
  EXPECT_DOUBLE_EQ(f.geometry.scan_line_pitch, 0.0003048);
  EXPECT_DOUBLE_EQ(f.geometry.transducer_radius_m, 0.0);
  EXPECT_EQ(f.lines, 64);
  EXPECT_DOUBLE_EQ(f.geometry.transmit_frequency_hz, 7.5e6);
}

// The closed forms of parallel beams: a point at (x, z) echoes at sample
// 2 z fs / c on every line (no range curvature: the same sample on all lines),
// peaks on the line nearest x, and its axial FWHM is the pulse's.
TEST(Rf, LinearArrayPointScattererPeaksOnTheNearestLineAtTwoDepthsOverC) {
  Scenario sc = linear_scenario();
  sc.rf.signal_rms_counts = 50.0; // one scatterer: keep its peak inside int16
  RfSimulator sim(sc);
  const PulseShape p = pulse_shape(sc.rf, sc.probe.sound_speed_m_per_s);
  const double fwhm_expected =
      2.0 * std::sqrt(2.0 * std::log(2.0)) * p.sigma_t_s * sc.probe.sampling_frequency_hz;
  for (const auto& [u, depth] : {std::pair{20.3, 0.012}, std::pair{41.6, 0.031}, std::pair{3.2, 0.040}}) {
    sim.set_scatterers(one_linear_scatterer(sc.probe, u, depth));
    const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
    const double expected = 2.0 * depth * sc.probe.sampling_frequency_hz / sc.probe.sound_speed_m_per_s;
    std::vector<double> lat(static_cast<std::size_t>(sc.probe.lines));
    const int nearest = static_cast<int>(std::lround(u));
    for (int k = 0; k < sc.probe.lines; ++k) {
      const auto e = envelope(f.line(k));
      lat[static_cast<std::size_t>(k)] = *std::max_element(e.begin(), e.end());
      if (std::abs(k - u) <= 1.5) { // lines within 1.5 pitch (weight >= 0.2): the same echo time on each
        // (fwhm() only where the echo is: a line with no echo has no half-maximum crossing)
        int peak = 0;
        const double w = fwhm(e, peak);
        EXPECT_NEAR(peak, expected, 1.0) << "line " << k << " depth " << depth;
        EXPECT_NEAR(w, fwhm_expected, 0.03 * fwhm_expected) << "line " << k;
      }
    }
    const int peak_line = static_cast<int>(std::max_element(lat.begin(), lat.end()) - lat.begin());
    EXPECT_EQ(peak_line, nearest) << "u " << u << " depth " << depth;
  }
}

// Across lines the echo follows the beam's Gaussian in metres,
// exp(-(x_k - x)^2 / (2 sigma_l^2)), x_k = (k - (L-1)/2) pitch, the same at every
// depth (a linear array's lines do not fan out). Error bound as for the convex
// probe: the linear split of a quarter pitch, h^2 / (8 sigma^2) = 1.1 % here,
// and the int16 rounding of a 50-count speckle scale; zero beyond the 2.5 sigma cut.
TEST(Rf, LinearArrayLateralProfileIsTheBeamsGaussianInMetres) {
  Scenario sc = linear_scenario();
  sc.rf.signal_rms_counts = 50.0;
  const double sig_l = sc.rf.lateral_fwhm_m / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  const double pitch = sc.probe.line_pitch_m;
  const int u0 = 30;
  RfSimulator sim(sc);
  for (const double depth : {0.006, 0.040}) {
    sim.set_scatterers(one_linear_scatterer(sc.probe, u0, depth));
    const auto e0 = envelope(synth(sim, probe_at(0.0, 0.0)).line(u0));
    const int peak = static_cast<int>(std::max_element(e0.begin(), e0.end()) - e0.begin());
    const double ref = e0[static_cast<std::size_t>(peak)];
    double worst = 0.0;
    for (const double frac : {0.0, 0.125, 0.3, 0.5}) {
      sim.set_scatterers(one_linear_scatterer(sc.probe, u0 + frac, depth));
      const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
      for (int k = u0 - 6; k <= u0 + 6; ++k) {
        const double got = peak_near(envelope(f.line(k)), peak, 8);
        const double s_k = (frac - (k - u0)) * pitch; // metres from the line to the point
        const double expected = std::exp(-s_k * s_k / (2.0 * sig_l * sig_l));
        worst = std::max(worst, std::abs(got / ref - expected));
        // Inside the beam's 2.5 sigma cut the Gaussian to 3 % of the peak (the split's 1.1 %, the
        // envelope's sampling and int16 rounding); beyond it
        // nothing above the cut's own exp(-2.5^2 / 2) = 4.4 %.
        if (std::abs(s_k) < 2.5 * sig_l) {
          EXPECT_NEAR(got / ref, expected, 0.03)
              << "depth " << depth << " m, line " << k << ", offset " << frac;
        } else {
          EXPECT_LE(got / ref, 0.045) << "depth " << depth << " m, line " << k << ", offset " << frac;
        }
      }
    }
    std::printf("linear lateral profile at %.0f mm: largest error %.2f %% of the peak\n", depth * 1e3,
                100.0 * worst);
  }
}

// The scatterer field covers a linear array's whole rectangular image: the
// speckle RMS is the target scale on the edge lines as in the middle, near
// the face and deep (a field cut to a sector would leave edges dark).
TEST(Rf, LinearArraySpeckleFillsTheRectangularImage) {
  Scenario sc = linear_scenario();
  RfSimulator sim(sc);
  const io::RfFrame f = synth(sim, probe_at(0.0, 0.0));
  const auto rms = [&](int k0, int k1, int v0, int v1) {
    double s2 = 0.0;
    for (int k = k0; k < k1; ++k) {
      for (int v = v0; v < v1; ++v) {
        s2 += static_cast<double>(f.at(k, v)) * f.at(k, v);
      }
    }
    return std::sqrt(s2 / ((k1 - k0) * (v1 - v0)));
  };
  const double target = sc.rf.signal_rms_counts;
  for (const auto& [k0, k1] : {std::pair{0, 8}, std::pair{28, 36}, std::pair{56, 64}}) {
    for (const auto& [v0, v1] : {std::pair{100, 1100}, std::pair{1300, 2300}}) {
      EXPECT_NEAR(rms(k0, k1, v0, v1), target, 0.2 * target)
          << "lines " << k0 << "-" << k1 << " samples " << v0;
    }
  }
}

TEST(Rf, FramesAreDeterministicForASeed) {
  Scenario sc = small_scenario();
  sc.rf.noise_enabled = true;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  RfSimulator a(sc);
  RfSimulator b(sc);
  sc.rf.seed += 1;
  RfSimulator c(sc);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d pose = probe_at(0.0, 0.001 * i);
    const io::RfFrame fa = synth(a, pose, s);
    const io::RfFrame fb = synth(b, pose, s);
    const io::RfFrame fc = synth(c, pose, s);
    EXPECT_EQ(fa.data, fb.data) << "frame " << i;
    EXPECT_NE(fa.data, fc.data) << "frame " << i;
  }
}

/// Envelope SNR and RF RMS over the central lines, samples 400-2200.
std::pair<double, double> speckle_stats(const io::RfFrame& f) {
  double sum = 0.0, sum2 = 0.0, rf2 = 0.0, n = 0.0;
  for (int u = 6; u < f.lines - 6; ++u) {
    const auto e = envelope(f.line(u));
    for (int v = 400; v < 2200; ++v) {
      sum += e[static_cast<std::size_t>(v)];
      sum2 += e[static_cast<std::size_t>(v)] * e[static_cast<std::size_t>(v)];
      rf2 += static_cast<double>(f.at(u, v)) * f.at(u, v);
      n += 1.0;
    }
  }
  const double mean = sum / n;
  return {mean / std::sqrt(sum2 / n - mean * mean), std::sqrt(rf2 / n)};
}

double correlation(const io::RfFrame& a, const io::RfFrame& b) {
  double ab = 0.0, aa = 0.0, bb = 0.0;
  for (int u = 6; u < a.lines - 6; ++u) {
    for (int v = 400; v < 2200; ++v) {
      ab += static_cast<double>(a.at(u, v)) * b.at(u, v);
      aa += static_cast<double>(a.at(u, v)) * a.at(u, v);
      bb += static_cast<double>(b.at(u, v)) * b.at(u, v);
    }
  }
  return ab / std::sqrt(aa * bb);
}

TEST(Rf, ScatterersFollowTheProbeInElevationAndStayTheSameTissue) {
  const Scenario sc = small_scenario();
  RfSimulator sim(sc);
  const io::RfFrame at0 = synth(sim, probe_at(0.0, 0.0, 0.0));
  // 8 mm out of the initial plane (beyond any fixed slab): fully developed
  // speckle at the requested RMS.
  const io::RfFrame at8 = synth(sim, probe_at(0.0, 0.0, 0.008));
  const auto [snr8, rms8] = speckle_stats(at8);
  std::printf("8 mm in elevation: envelope SNR %.3f, RF RMS %.0f counts, %zu scatterers\n", snr8, rms8,
              sim.last_frame_scatterers());
  EXPECT_NEAR(snr8, std::sqrt(M_PI / (4.0 - M_PI)), 0.10);
  EXPECT_NEAR(rms8, sc.rf.signal_rms_counts, 0.1 * sc.rf.signal_rms_counts);
  EXPECT_LT(std::abs(correlation(at0, at8)), 0.05); // other tissue
  // 1 mm: partial decorrelation as the elevation beam predicts, exp(-δ²/(4σ²)).
  const double sigma_e = sc.rf.elevation_fwhm_m / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  for (const double z0 : {0.0, 0.008}) {
    const io::RfFrame a = synth(sim, probe_at(0.0, 0.0, z0));
    const io::RfFrame b = synth(sim, probe_at(0.0, 0.0, z0 + 0.001));
    const double rho = correlation(a, b);
    const double expected = std::exp(-0.001 * 0.001 / (4.0 * sigma_e * sigma_e));
    std::printf("1 mm step at %.0f mm: correlation %.3f, expected %.3f\n", z0 * 1e3, rho, expected);
    EXPECT_NEAR(rho, expected, 0.05);
  }
  // Far away (the pool evicts the cells of the initial plane), then back:
  // the same tissue, the same RF.
  const long realised = sim.cells_realised();
  for (int i = 1; i <= 4; ++i) {
    (void)synth(sim, probe_at(0.0, 0.0, 0.008 * i + 0.03));
  }
  const io::RfFrame back = synth(sim, probe_at(0.0, 0.0, 0.0));
  EXPECT_GT(sim.cells_realised() - realised,
            static_cast<long>(sim.cell_slots())); // so the initial cells were evicted
  EXPECT_EQ(back.data, at0.data);
  EXPECT_EQ(sim.cells_dropped(), 0);
  // A cell's content depends only on (seed, cell), not on history.
  RfSimulator fresh(sc);
  const Scatterers c1 = sim.cell_scatterers(3);
  const Scatterers c2 = fresh.cell_scatterers(3);
  EXPECT_GT(c1.size(), 1000u);
  EXPECT_EQ(c1.x_m, c2.x_m);
  EXPECT_EQ(c1.amplitude, c2.amplitude);
}

// The field path skips the elevation sub-slabs of a cell that its beam
// cannot reach. Against the explicit list of the same cells' scatterers,
// which has no such culling (every scatterer of the reached cells goes
// through the kernel): the same frame but for the float summation order,
// with the probe off the cell grid in elevation (partial edge cells),
// indented into the deformed phantom, and tilted out of the plane.
TEST(Rf, SubSlabCullingDropsOnlyScatterersOutsideTheBeam) {
  const Scenario sc = small_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  RfSimulator field(sc);
  RfSimulator listed(sc);
  Scatterers all;
  for (int c = -12; c < 12; ++c) {
    const Scatterers cell = field.cell_scatterers(c);
    for (std::size_t i = 0; i < cell.size(); ++i) {
      all.push_back(Eigen::Vector3d(cell.x_m[i], cell.y_m[i], cell.z_m[i]), cell.amplitude[i]);
    }
  }
  listed.set_scatterers(all);
  Eigen::Isometry3d tilted = probe_at(0.0, 0.003, -0.0013);
  tilted.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (const Eigen::Isometry3d& pose : {probe_at(0.0, 0.002, 0.00037), tilted}) {
    const io::RfFrame a = synth(field, pose, s);
    const std::size_t culled = field.last_frame_scatterers();
    const io::RfFrame b = synth(listed, pose, s);
    EXPECT_LT(culled, listed.last_frame_scatterers()); // the culling did skip scatterers
    const Agreement ag = agreement(
        a.size(), [&](std::size_t i) { return static_cast<double>(a.data[i]); },
        [&](std::size_t i) { return static_cast<double>(b.data[i]); });
    std::printf("sub-slab culling: %zu of %zu scatterers, correlation %.7f, largest difference %.0f counts\n",
                culled, listed.last_frame_scatterers(), ag.correlation, ag.worst);
    EXPECT_GT(ag.correlation, 0.999999);
    EXPECT_LE(ag.worst, 2.0); // int16 rounding of sums taken in another order
  }
}

// A frame in its parts (RfSimulator::prepare_frame, splat_part, finish_part)
// is the frame synthesize() makes, bit for bit, whether the parts run in
// turn, in the other order or on two threads at once (rf.threads): deformed,
// noisy, the probe off the cell grid and tilted out of the plane.
TEST(Rf, FrameInPartsIsTheSameOnOneThreadOrTwo) {
  Scenario sc = small_scenario();
  sc.rf.noise_enabled = true;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  RfSimulator whole(sc);
  RfSimulator reversed(sc);
  RfSimulator threaded(sc);
  Eigen::Isometry3d tilted = probe_at(0.001, 0.003, -0.0013);
  tilted.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()).toRotationMatrix();
  std::uint64_t id = 1;
  for (const Eigen::Isometry3d& pose : {probe_at(0.0, 0.002, 0.00037), tilted, probe_at(-0.002, 0.004)}) {
    io::RfFrame a = whole.make_frame();
    io::RfFrame b = reversed.make_frame();
    io::RfFrame c = threaded.make_frame();
    ASSERT_TRUE(whole.synthesize(s, pose, 0.1, id, a));
    ASSERT_TRUE(reversed.prepare_frame(s, pose, 0.1, id, b));
    for (int p = kRfParts - 1; p >= 0; --p) {
      reversed.splat_part(p);
    }
    for (int p = kRfParts - 1; p >= 0; --p) {
      reversed.finish_part(p, b);
    }
    ASSERT_TRUE(threaded.prepare_frame(s, pose, 0.1, id, c));
    std::thread helper([&] { threaded.splat_part(1); });
    threaded.splat_part(0);
    helper.join();
    std::thread finisher([&] { threaded.finish_part(1, c); });
    threaded.finish_part(0, c);
    finisher.join();
    EXPECT_EQ(a.data, b.data) << "frame " << id;
    EXPECT_EQ(a.data, c.data) << "frame " << id;
    EXPECT_EQ(c.frame_id, id);
    EXPECT_EQ(whole.last_frame_scatterers(), threaded.last_frame_scatterers());
    // Both parts wrote their lines: the frame is not silent anywhere.
    for (int k : {0, sc.probe.lines / 2 - 1, sc.probe.lines / 2, sc.probe.lines - 1}) {
      int peak = 0;
      for (int n = 0; n < sc.probe.samples; ++n) {
        peak = std::max(peak, std::abs(static_cast<int>(c.at(k, n))));
      }
      EXPECT_GT(peak, 100) << "line " << k;
    }
    ++id;
  }
  // The parts partition the lines.
  EXPECT_EQ(whole.part_lines(0).first, 0);
  EXPECT_EQ(whole.part_lines(0).last, whole.part_lines(1).first);
  EXPECT_EQ(whole.part_lines(kRfParts - 1).last, sc.probe.lines);
}

// Each part's grid is cleared where its echoes went (touched bins), so a
// frame after others, whose echoes reached other bins and rows, is the frame a
// fresh simulator synthesises (noise off: the same values bit for bit).
TEST(Rf, AFrameCarriesNothingOfTheFramesBefore) {
  Scenario sc = small_scenario();
  sc.rf.noise_enabled = false;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  Eigen::Isometry3d turned = probe_at(0.004, 0.006);
  turned.linear() = Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Isometry3d plain = probe_at(0.0, 0.002);
  for (const auto& [before, after] : {std::pair{turned, plain}, std::pair{plain, turned}}) {
    RfSimulator used(sc);
    RfSimulator fresh(sc);
    const io::RfFrame first = synth(used, before, s);
    const io::RfFrame second = synth(used, after, s);
    const io::RfFrame expected = synth(fresh, after, s);
    EXPECT_NE(first.data, second.data);
    EXPECT_EQ(second.data, expected.data);
    int peak = 0;
    for (const std::int16_t v : expected.data) {
      peak = std::max(peak, std::abs(static_cast<int>(v)));
    }
    EXPECT_GT(peak, 100);
  }
}

TEST(Rf, SynthesisDoesNotAllocate) {
  const Scenario sc = small_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  RfSimulator sim(sc);
  io::RfFrame f = sim.make_frame();
  test::AllocationCounter c;
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(sim.synthesize(s, probe_at(0.0, 0.001 * i), 0.025 * i, static_cast<std::uint64_t>(i + 1), f));
  }
  // Moving in elevation realises new cells of the field: into the pool.
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(sim.synthesize(s, probe_at(0.0, 0.001, 0.004 * (i + 1)), 0.1 + 0.025 * i,
                               static_cast<std::uint64_t>(i + 4), f));
  }
  EXPECT_EQ(c.count(), 0u);
  io::RfFrame wrong(f.geometry, 8, 8);
  EXPECT_FALSE(sim.synthesize(s, probe_at(0.0, 0.0), 0.0, 9, wrong));
}

/// The small scenario's scanner at 40 frames/s, configured and active.
struct ActiveScanner {
  static Scenario at_40_hz() {
    Scenario sc = small_scenario();
    sc.rf.frame_rate_hz = 40.0;
    return sc;
  }
  SimulatedScanner scanner{at_40_hz()};
  ActiveScanner() {
    scanner.configure();
    scanner.activate();
  }
};

TEST(Scanner, FramesAtTheFrameRateWithTimestampsAndIds) {
  ActiveScanner a;
  SimulatedScanner& scanner = a.scanner;
  const ContactSolution none;
  io::RfFrame out = scanner.frame_template();
  EXPECT_EQ(scanner.latest(0.0, 0, out), hw::Status::no_data);
  int frames = 0;
  std::uint64_t last = 0;
  double last_t = -1.0;
  for (int tick = 0; tick <= 1000; ++tick) { // 1 s at 1 kHz
    const double t = tick * 1e-3;
    if (scanner.acquire(t, none, probe_at(0.0, 0.0))) {
      ++frames;
    }
    if (scanner.latest(t, last, out) == hw::Status::ok) {
      EXPECT_GT(out.frame_id, last);
      EXPECT_NEAR(out.timestamp_s - last_t, last_t < 0 ? out.timestamp_s + 1.0 : 0.025, 1e-9);
      last = out.frame_id;
      last_t = out.timestamp_s;
    }
  }
  EXPECT_EQ(frames, 41); // t = 0, 0.025, ..., 1.0
  EXPECT_EQ(scanner.latest(1.0, last, out), hw::Status::no_data);
  io::RfFrame wrong(out.geometry, 4, 4);
  EXPECT_TRUE(scanner.acquire(1.1, none, probe_at(0.0, 0.0)));
  EXPECT_EQ(scanner.latest(1.1, last, wrong), hw::Status::invalid);
}

// A late call (the synthesis of the frame before took several periods, as
// in paced runs) images the probe at its own time: its stamp is its slot,
// not the slot after the last frame (which put a frame up to 0.55 s before
// the state it showed, and the modulus stage read its force there).
TEST(Scanner, ALateFrameIsStampedWithItsOwnSlot) {
  ActiveScanner a;
  SimulatedScanner& scanner = a.scanner;
  const ContactSolution none;
  io::RfFrame out = scanner.frame_template();
  ASSERT_TRUE(scanner.acquire(0.0, none, probe_at(0.0, 0.0)));
  ASSERT_EQ(scanner.latest(0.0, 0, out), hw::Status::ok);
  EXPECT_NEAR(out.timestamp_s, 0.0, 1e-12);
  ASSERT_TRUE(scanner.acquire(0.5, none, probe_at(0.0, 0.0))); // 19 slots skipped
  ASSERT_EQ(scanner.latest(0.5, out.frame_id, out), hw::Status::ok);
  EXPECT_NEAR(out.timestamp_s, 0.5, 1e-12);
  EXPECT_NEAR(scanner.next_frame_time_s(), 0.525, 1e-12);
  ASSERT_TRUE(scanner.acquire(0.5375, none, probe_at(0.0, 0.0))); // between slots: the one before
  ASSERT_EQ(scanner.latest(0.5375, out.frame_id, out), hw::Status::ok);
  EXPECT_NEAR(out.timestamp_s, 0.525, 1e-12);
}

TEST(Scanner, SkipUntilMovesTheFrameGridWithoutSynthesising) {
  ActiveScanner a;
  SimulatedScanner& scanner = a.scanner;
  const ContactSolution none;
  io::RfFrame out = scanner.frame_template();
  scanner.skip_until(5.21); // the next slot on the 25 ms grid: 5.225 s
  EXPECT_NEAR(scanner.next_frame_time_s(), 5.225, 1e-12);
  EXPECT_EQ(scanner.latest(5.21, 0, out), hw::Status::no_data); // nothing synthesised
  EXPECT_FALSE(scanner.acquire(5.22, none, probe_at(0.0, 0.0)));
  ASSERT_TRUE(scanner.acquire(5.225, none, probe_at(0.0, 0.0)));
  ASSERT_EQ(scanner.latest(5.225, 0, out), hw::Status::ok);
  EXPECT_NEAR(out.timestamp_s, 5.225, 1e-12);
  EXPECT_EQ(out.frame_id, 1u);
  scanner.skip_until(1.0); // never back
  EXPECT_NEAR(scanner.next_frame_time_s(), 5.25, 1e-12);
}

TEST(Scanner, FrameRateAboveThePhysicalBoundIsRefused) {
  Scenario sc = small_scenario(); // 48 lines x 2400 samples: bound 347 Hz
  sc.rf.frame_rate_hz = 400.0;
  EXPECT_THROW(SimulatedScanner s(sc), ScenarioError);
}

} // namespace
} // namespace palpa::sim
