#include "realistic_rf.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace palpa::elasto::test {
namespace {

constexpr double kPi = std::numbers::pi;

struct Beam {
  const io::ProbeGeometry& g;
  int lines;
  [[nodiscard]] double centre() const { return 0.5 * (lines - 1); }
  // Pre-scan (line u, range r) -> plane (x, y), y from the probe face (apex for convex).
  void to_xy(double u, double r, double& x, double& y) const {
    if (!g.convex) {
      x = (u - centre()) * g.scan_line_pitch;
      y = r;
      return;
    }
    const double th = (u - centre()) * g.scan_line_pitch;
    const double rr = g.transducer_radius_m + r;
    x = rr * std::sin(th);
    y = rr * std::cos(th) - g.transducer_radius_m;
  }
  void to_ur(double x, double y, double& u, double& r) const {
    if (!g.convex) {
      u = x / g.scan_line_pitch + centre();
      r = y;
      return;
    }
    const double yy = y + g.transducer_radius_m;
    u = std::atan2(x, yy) / g.scan_line_pitch + centre();
    r = std::hypot(x, yy) - g.transducer_radius_m;
  }
  // Lateral distance (m) between scan line u and a scatterer at (us, rs).
  [[nodiscard]] double lateral_m(double u, double us, double rs) const {
    const double d = (u - us) * g.scan_line_pitch;
    return g.convex ? d * (g.transducer_radius_m + rs) : d;
  }
};

// Exact displacement (post - pre) of the plane point (x, y).
void displacement(const InclusionMotion& m, double x, double y, double& ux, double& uy) {
  const double eps_in = m.background_strain / m.stiffness_ratio;
  // Length of the inclusion chord at x lying above depth y.
  double inside = 0.0;
  const double dx = x - m.centre_x_m;
  if (std::abs(dx) < m.radius_m) {
    const double h = std::sqrt(m.radius_m * m.radius_m - dx * dx);
    inside = std::clamp(y - (m.centre_y_m - h), 0.0, 2.0 * h);
  }
  uy = -(m.background_strain * y - (m.background_strain - eps_in) * inside);
  ux = m.lateral_shift_m + m.poisson * m.background_strain * (x - m.centre_x_m);
}

} // namespace

io::ProbeGeometry linear_probe() {
  io::ProbeGeometry g;
  g.convex = false;
  g.transducer_radius_m = 0.0;
  g.scan_line_pitch = 0.07e-3;
  g.transmit_frequency_hz = 6.3e6;
  g.sampling_frequency_hz = 40e6;
  g.axial_resolution_m = 1540.0 / (2.0 * 40e6);
  return g;
}

RealisticPair make_realistic_pair(const RealisticParams& p, const InclusionMotion& m) {
  const io::ProbeGeometry& g = p.geometry;
  const Beam beam{g, p.lines};
  const double fs = g.sampling_frequency_hz;
  const double f0 = g.transmit_frequency_hz;
  const double dz = g.axial_resolution_m;
  const double sigma_f = p.fractional_bandwidth * f0 / (2.0 * std::sqrt(2.0 * std::numbers::ln2));
  const double s = fs / (2.0 * kPi * sigma_f); // pulse envelope sigma, samples
  const int half = static_cast<int>(std::ceil(4.0 * s));
  const double alpha0 =
      p.attenuation_db_cm_mhz / (20.0 * std::log10(std::numbers::e)) * 100.0 / 1e6; // Np/m/Hz
  const double sigma_x = p.lateral_fwhm_m / (2.0 * std::sqrt(2.0 * std::numbers::ln2));
  const double r_max = p.samples * dz;

  // Scatterers uniform over a box covering the image plane (plus the motion and PSF margins).
  double x_lo = 1e9, x_hi = -1e9, y_lo = 1e9, y_hi = -1e9;
  for (const double u : {0.0, beam.centre(), p.lines - 1.0}) {
    for (const double r : {0.0, r_max}) {
      double x = 0.0, y = 0.0;
      beam.to_xy(u, r, x, y);
      x_lo = std::min(x_lo, x);
      x_hi = std::max(x_hi, x);
      y_lo = std::min(y_lo, y);
      y_hi = std::max(y_hi, y);
    }
  }
  const double margin_x = 4.0 * sigma_x + std::abs(m.lateral_shift_m) + 0.01 * (x_hi - x_lo);
  const double margin_y = (half + 2) * dz + 0.02 * r_max;
  x_lo -= margin_x;
  x_hi += margin_x;
  y_lo -= margin_y;
  y_hi += margin_y;
  const double area_mm2 = (x_hi - x_lo) * (y_hi - y_lo) * 1e6;
  const auto n_scat = static_cast<std::size_t>(p.scatterers_per_mm2 * area_mm2);

  std::mt19937_64 rng(p.seed);
  std::uniform_real_distribution<double> ux_d(x_lo, x_hi), uy_d(y_lo, y_hi);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const double c = p.elevation_correlation;
  const double c_perp = std::sqrt(std::max(0.0, 1.0 - c * c));
  struct Scat {
    double x, y, a_pre, a_post;
  };
  std::vector<Scat> scat;
  scat.reserve(n_scat);
  for (std::size_t i = 0; i < n_scat; ++i) {
    Scat sc{ux_d(rng), uy_d(rng), gauss(rng), 0.0};
    sc.a_post = c * sc.a_pre + c_perp * gauss(rng);
    scat.push_back(sc);
  }

  const auto n_px = static_cast<std::size_t>(p.lines) * static_cast<std::size_t>(p.samples);
  std::vector<double> pre(n_px, 0.0), post(n_px, 0.0);
  std::vector<double> pulse(static_cast<std::size_t>(2 * half + 1));
  auto splat = [&](std::vector<double>& img, double x, double y, double a) {
    double us = 0.0, rs = 0.0;
    beam.to_ur(x, y, us, rs);
    const double vs = rs / dz;
    if (vs < -half - 1 || vs > p.samples + half + 1) {
      return;
    }
    const double line_m =
        g.convex ? g.scan_line_pitch * (g.transducer_radius_m + std::max(rs, 0.0)) : g.scan_line_pitch;
    const double reach = 4.0 * sigma_x / line_m;
    const int u0 = std::max(0, static_cast<int>(std::ceil(us - reach)));
    const int u1 = std::min(p.lines - 1, static_cast<int>(std::floor(us + reach)));
    if (u0 > u1) {
      return;
    }
    // Attenuated pulse at range rs: downshifted centre frequency, amplitude A(r), times TGC(r).
    const double r_pos = std::max(rs, 0.0);
    const double fc = f0 - 2.0 * alpha0 * r_pos * sigma_f * sigma_f;
    const double amp = a * std::exp(2.0 * (alpha0 * r_pos * sigma_f) * (alpha0 * r_pos * sigma_f));
    const double w = 2.0 * kPi * fc / fs;
    const int vc = static_cast<int>(std::floor(vs));
    const int v0 = std::max(0, vc - half);
    const int v1 = std::min(p.samples - 1, vc + half);
    for (int v = v0; v <= v1; ++v) {
      const double t = v - vs;
      pulse[static_cast<std::size_t>(v - v0)] = amp * std::exp(-t * t / (2.0 * s * s)) * std::cos(w * t);
    }
    for (int u = u0; u <= u1; ++u) {
      const double d = beam.lateral_m(u, us, r_pos);
      const double lw = std::exp(-d * d / (2.0 * sigma_x * sigma_x));
      double* line = img.data() + static_cast<std::size_t>(u) * static_cast<std::size_t>(p.samples);
      for (int v = v0; v <= v1; ++v) {
        line[v] += lw * pulse[static_cast<std::size_t>(v - v0)];
      }
    }
  };
  for (const Scat& sc : scat) {
    splat(pre, sc.x, sc.y, sc.a_pre);
    double dx = 0.0, dy = 0.0;
    displacement(m, sc.x, sc.y, dx, dy);
    splat(post, sc.x + dx, sc.y + dy, sc.a_post);
  }
  // (TGC exactly cancels exp(-2 alpha0 f0 r); the residual gain of the downshift is in `amp`.)
  double ss = 0.0;
  for (const double v : pre) {
    ss += v * v;
  }
  const double rms = std::sqrt(ss / static_cast<double>(n_px));
  const double noise = rms * std::pow(10.0, -p.snr_db / 20.0);
  const double scale = p.rms_counts / rms;
  RealisticPair out{io::RfFrame(g, p.lines, p.samples), io::RfFrame(g, p.lines, p.samples), {}};
  for (std::size_t i = 0; i < n_px; ++i) {
    out.pre.data[i] = static_cast<std::int16_t>(
        std::clamp(std::round((pre[i] + noise * gauss(rng)) * scale), -32768.0, 32767.0));
    out.post.data[i] = static_cast<std::int16_t>(
        std::clamp(std::round((post[i] + noise * gauss(rng)) * scale), -32768.0, 32767.0));
  }

  // Truth: strain along the scan line, -d(u . beam direction)/dr, at the pre positions.
  const int t_samples = p.samples / 2;
  out.truth = io::FloatMap(g, p.lines, t_samples);
  out.truth.spacing[1] = 2.0;
  const double h = 0.25 * dz;
  auto beam_disp = [&](double u, double r) {
    double x = 0.0, y = 0.0, dx = 0.0, dy = 0.0;
    beam.to_xy(u, r, x, y);
    displacement(m, x, y, dx, dy);
    if (!g.convex) {
      return dy;
    }
    const double yy = y + g.transducer_radius_m;
    return std::hypot(x + dx, yy + dy) - std::hypot(x, yy);
  };
  for (int u = 0; u < p.lines; ++u) {
    for (int j = 0; j < t_samples; ++j) {
      const double r = 2.0 * j * dz;
      out.truth.at(u, j) = static_cast<float>(-(beam_disp(u, r + h) - beam_disp(u, r - h)) / (2.0 * h));
    }
  }
  return out;
}

} // namespace palpa::elasto::test
