#include "palpa/sim/rf.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>

namespace palpa::sim {
namespace {

constexpr double two_pi = 2.0 * M_PI;
const double fwhm_per_sigma = 2.0 * std::sqrt(2.0 * std::log(2.0)); // FWHM = 2 sqrt(2 ln 2) σ
// Lateral/elevation weights beyond 2.5σ are dropped: the two-way energy
// outside ±2.5σ of a Gaussian beam w² is erfc(2.5) = 4e-4 of the total.
constexpr double beam_cutoff_sigmas = 2.5;

/// splitmix64: a tiny seeded generator for the per-frame noise offset.
std::uint64_t splitmix64(std::uint64_t& s) noexcept {
  std::uint64_t z = (s += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// Hand-written float exp and atan for the per-scatterer loop: glibc's
// expf/atan2f took 40 % of a frame (perf). Measured errors: exp 1e-5
// relative, atan 2e-6 rad; far below the int16 quantisation of the RF.

/// e^x for x in [-87, 87]: 2^(x log2 e) = 2^i 2^f, 2^f by a degree-6 polynomial
/// on [0, 1).
inline float fast_exp(float x) noexcept {
  constexpr float log2e = 1.44269504088896341f;
  const float t = std::min(std::max(x * log2e, -126.0f), 126.0f);
  // floor(t) by truncation of the positive t + 128 (vectorises without SSE4.1).
  const float fi = static_cast<float>(static_cast<int>(t + 128.0f) - 128);
  const float f = t - fi;
  // Taylor coefficients of 2^f (ln2^k / k!); measured |rel err| < 1e-5 on [-30,
  // 5].
  const float p =
      1.0f +
      f * (0.693147181f +
           f * (0.240226507f +
                f * (0.0555041087f + f * (0.00961812911f + f * (0.00133335581f + f * 0.000154035304f)))));
  const auto bits = static_cast<std::uint32_t>(static_cast<int>(fi) + 127) << 23;
  float scale = 0.0f;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

/// atan(t) for |t| <= 1 (callers clamp): odd polynomial, measured |err| < 2e-6
/// rad.
inline float fast_atan_unit(float t) noexcept {
  const float t2 = t * t;
  return t * (0.99997726f +
              t2 * (-0.33262347f +
                    t2 * (0.19354346f + t2 * (-0.11643287f + t2 * (0.05265332f + t2 * (-0.01172120f))))));
}

/// floor(x) as int for x > -1024 by truncation (vectorises without SSE4.1).
inline int floor_int(float x) noexcept {
  return static_cast<int>(x + 1024.0f) - 1024;
}

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define PALPA_SIM_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define PALPA_SIM_SIMD_CLONES
#endif

/// One line's FIR: y[v] = Σ_m (h_re[m] re[v + 2K - m] - h_im[m] im[v + 2K - m]),
/// the real part of the complex reflectivity convolved with the pulse.
PALPA_SIM_SIMD_CLONES
void fir_line(int samples, int taps, const float* __restrict h_re, const float* __restrict h_im,
              const float* __restrict re, const float* __restrict im, float* __restrict y) noexcept {
  for (int v = 0; v < samples; ++v) {
    y[v] = 0.0f;
  }
  for (int m = 0; m < taps; ++m) {
    const float hr = h_re[m];
    const float hi = h_im[m];
    const float* br = re + (taps - 1 - m); // rp[n + 2K - m]
    const float* bi = im + (taps - 1 - m);
    for (int v = 0; v < samples; ++v) {
      y[v] += hr * br[v] - hi * bi[v];
    }
  }
}

/// o[v] = int16(round(saturate(y[v] + sigma[v] n[v]))) (sigma = 0: no noise).
/// Rounding to nearest even by the 1.5 * 2^23 trick (exact for |x| < 2^22),
/// branch-free so that it vectorises (libm's nearbyintf was a call per sample).
PALPA_SIM_SIMD_CLONES
void add_noise_quantize(int samples, const float* __restrict y, const float* __restrict sigma,
                        const float* __restrict n, std::int16_t* __restrict o) noexcept {
  constexpr float round_magic = 12582912.0f; // 1.5 * 2^23
  for (int v = 0; v < samples; ++v) {
    const float val = y[v] + sigma[v] * n[v];
    const float sat = std::min(std::max(val, -32768.0f), 32767.0f);
    const float rounded = (sat + round_magic) - round_magic;
    o[v] = static_cast<std::int16_t>(static_cast<int>(rounded));
  }
}

/// Constants of to_probe_frame: two 3x4 rigid transforms and the FEM grid.
struct ToProbeParams {
  float pl_M_ph[3][4];
  float cp_M_pl[3][4];
  float mx0, inv_hx, inv_hy;
  int nx, ny;
};

/// Scatterer j (phantom frame) -> section q = pl_M_ph p -> displaced
/// q + u(q) (bilinear Q4 interpolation of the nodal FEM displacement `un`,
/// in-plane, float) -> probe frame cp_M_pl (q + u). Branch-free (the rigid
/// case passes a zero field) so that it vectorises with AVX2 gathers.
PALPA_SIM_SIMD_CLONES
void to_probe_frame(int m, const ToProbeParams& params, const float* __restrict sx,
                    const float* __restrict sy, const float* __restrict sz, const float* __restrict un,
                    float* __restrict tx, float* __restrict ty, float* __restrict tz) noexcept {
  const ToProbeParams p = params;
  const auto& a = p.pl_M_ph;
  const auto& b = p.cp_M_pl;
  for (int j = 0; j < m; ++j) {
    const float qx = a[0][0] * sx[j] + a[0][1] * sy[j] + a[0][2] * sz[j] + a[0][3];
    const float qy = a[1][0] * sx[j] + a[1][1] * sy[j] + a[1][2] * sz[j] + a[1][3];
    const float qz = a[2][0] * sx[j] + a[2][1] * sy[j] + a[2][2] * sz[j] + a[2][3];
    const float fx = (qx - p.mx0) * p.inv_hx;
    const float fy = qy * p.inv_hy;
    const int ex = std::min(std::max(floor_int(fx), 0), p.nx - 1);
    const int ey = std::min(std::max(floor_int(fy), 0), p.ny - 1);
    const float ax = std::min(std::max(fx - static_cast<float>(ex), 0.0f), 1.0f);
    const float ay = std::min(std::max(fy - static_cast<float>(ey), 0.0f), 1.0f);
    const int i00 = 2 * (ey * (p.nx + 1) + ex); // dof of ux at node (ex, ey)
    const int i01 = i00 + 2 * (p.nx + 1);
    const float w00 = (1 - ax) * (1 - ay);
    const float w10 = ax * (1 - ay);
    const float w01 = (1 - ax) * ay;
    const float w11 = ax * ay;
    const float ux = w00 * un[i00] + w10 * un[i00 + 2] + w01 * un[i01] + w11 * un[i01 + 2];
    const float uy = w00 * un[i00 + 1] + w10 * un[i00 + 3] + w01 * un[i01 + 1] + w11 * un[i01 + 3];
    const float dx = qx + ux;
    const float dy = qy + uy;
    tx[j] = b[0][0] * dx + b[0][1] * dy + b[0][2] * qz + b[0][3];
    ty[j] = b[1][0] * dx + b[1][1] * dy + b[1][2] * qz + b[1][3];
    tz[j] = b[2][0] * dx + b[2][1] * dy + b[2][2] * qz + b[2][3];
  }
}

/// Constants of echo_geometry (a local copy keeps them in registers).
struct EchoParams {
  float inv_2se2, r0, samples_per_m, cut_e, s_lo, s_hi, phase_per_sample, pitch, mid, cut_l, inv_2sl2, scale;
  int lines, half_taps;
};

/// Per scatterer j of a block (probe-frame position tx, ty, tz): the echo's
/// nearest sample column, its complex amplitude a w_el e^{-i 2π f0 δ/fs},
/// the span of lines [k_lo, k_hi] within the lateral cutoff (k_hi = -1 if
/// the echo is outside the image) and the start of the lateral Gaussian
/// recurrence. Element-wise and branch-free so that it auto-vectorises
/// (restrict pointers, a local copy of the constants). Built for AVX2
/// and for the baseline ISA; the loader picks the one the CPU runs
/// (GCC function multi-versioning).
PALPA_SIM_SIMD_CLONES
void echo_geometry(int m, const EchoParams& params, const float* __restrict tx, const float* __restrict ty,
                   const float* __restrict tz, const float* __restrict amp, float* __restrict b_are,
                   float* __restrict b_aim, float* __restrict b_w0, float* __restrict b_r0,
                   float* __restrict b_rs, int* __restrict b_col, int* __restrict b_klo,
                   int* __restrict b_khi) noexcept {
  const EchoParams p = params;
  for (int j = 0; j < m; ++j) {
    const float z = tz[j];
    const float we = fast_exp(-z * z * p.inv_2se2); // elevation weight w_el(z)
    // Range and angle about the arc's centre (0, -R, 0).
    const float yc = ty[j] + p.r0;
    const float x = tx[j];
    const float r = std::sqrt(x * x + yc * yc);
    const float smp = (r - p.r0) * p.samples_per_m; // τ fs = 2 (r - R) fs / c
    // Non-short-circuit '&' of 0/1 ints keeps the loop branch-free.
    const bool valid = (static_cast<int>(std::abs(z) <= p.cut_e) & static_cast<int>(smp >= p.s_lo) &
                        static_cast<int>(smp <= p.s_hi) & static_cast<int>(std::abs(x) < yc)) != 0;
    const float s_safe = valid ? smp : 0.0f;
    const int n0 = floor_int(s_safe + 0.5f);             // nearest sample
    const float delta = s_safe - static_cast<float>(n0); // fractional delay, samples
    // e^{-i 2π f0 δ / fs}, |φ| <= 0.36 rad: Taylor to φ^6 / φ^7 (error < 1e-6).
    const float phi = p.phase_per_sample * delta;
    const float p2 = phi * phi;
    const float cs = 1.0f - p2 * (0.5f - p2 * (1.0f / 24 - p2 * (1.0f / 720)));
    const float sn = phi * (1.0f - p2 * (1.0f / 6 - p2 * (1.0f / 120 - p2 * (1.0f / 5040))));
    const float yc_safe = valid ? yc : 1.0f;
    const float t = std::min(std::max(x / yc_safe, -1.0f), 1.0f);
    const float uf = fast_atan_unit(t) / p.pitch + p.mid; // fractional scan line
    const float dl = std::max(r, p.r0) * p.pitch;         // line spacing at this range
    const float half = p.cut_l / dl;
    const int k_lo = std::max(0, floor_int(uf - half) + 1);
    const int k_hi = std::min(p.lines - 1, floor_int(uf + half));
    // Lateral weights w_k = exp(-s_k² / (2σ²)), s_k = dl (uf - k), by the
    // Gaussian recurrence w_{k+1} = w_k ρ_k, ρ_{k+1} = ρ_k exp(-dl²/σ²).
    const float sk = dl * (uf - static_cast<float>(k_lo));
    b_w0[j] = fast_exp(-sk * sk * p.inv_2sl2);
    b_r0[j] = fast_exp((2.0f * sk * dl - dl * dl) * p.inv_2sl2);
    b_rs[j] = fast_exp(-2.0f * dl * dl * p.inv_2sl2);
    const float a = amp[j] * p.scale * we * (valid ? 1.0f : 0.0f); // unconditional load
    b_are[j] = a * cs;
    b_aim[j] = a * sn;
    b_col[j] = n0 + p.half_taps;
    b_klo[j] = k_lo;
    b_khi[j] = valid ? k_hi : -1;
  }
}

/// Initial probe pose of the scenario: apex on the top surface.
Eigen::Isometry3d initial_pose(const Scenario& sc) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.linear() = Eigen::AngleAxisd(sc.pose.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  ph_M_cp.translation() = Eigen::Vector3d(sc.pose.lateral_m, 0.0, sc.pose.elevation_m);
  return ph_M_cp;
}

double sigma_of_fwhm(double fwhm) {
  return fwhm / fwhm_per_sigma;
}

/// Two-way amplitude attenuation at f0 over `depth_m`, 10^(-α f0 2 depth / 20).
double attenuation(const RfParams& rf, double depth_m) {
  return std::pow(10.0, -rf.attenuation_db_per_m_per_hz * rf.center_frequency_hz * 2.0 * depth_m / 20.0);
}

} // namespace

PulseShape pulse_shape(const RfParams& rf, double c) noexcept {
  PulseShape p{};
  p.sigma_f_hz = rf.fractional_bandwidth * rf.center_frequency_hz / fwhm_per_sigma;
  p.sigma_t_s = 1.0 / (two_pi * p.sigma_f_hz); // Fourier pair of Gaussians
  p.axial_fwhm_m = 0.5 * c * fwhm_per_sigma * p.sigma_t_s;
  return p;
}

io::ProbeGeometry probe_geometry(const ProbeParams& probe, const RfParams& rf) {
  io::ProbeGeometry g;
  g.convex = true;
  g.transducer_radius_m = probe.radius_m;
  g.scan_line_pitch = probe.line_pitch_rad;
  g.transmit_frequency_hz = rf.center_frequency_hz;
  g.sampling_frequency_hz = probe.sampling_frequency_hz;
  g.axial_resolution_m = probe.sound_speed_m_per_s / (2.0 * probe.sampling_frequency_hz);
  return g;
}

Scatterers make_scatterers(const Scenario& sc) {
  const ProbeParams& pr = sc.probe;
  const RfParams& rf = sc.rf;
  const PulseShape pulse = pulse_shape(rf, pr.sound_speed_m_per_s);
  const Eigen::Isometry3d ph_M_cp0 = initial_pose(sc);
  const CrossSection sec = section_for(sc.phantom, ph_M_cp0);
  // Density: scatterers_per_cell per resolution cell (FWHM box).
  const double cell_m3 = pulse.axial_fwhm_m * rf.lateral_fwhm_m * rf.elevation_fwhm_m;
  double max_ratio = 1.0;
  for (const auto& inc : sc.phantom.inclusions) {
    max_ratio = std::max(max_ratio, inc.scatterer_density_ratio);
  }
  const double rho = rf.scatterers_per_cell / cell_m3 * max_ratio;
  // Generation box in the initial section frame: the image sector plus a
  // margin of one slab half-thickness for later lateral probe motion.
  const double r0 = pr.radius_m;
  const double depth = pr.depth_m();
  const double margin = rf.slab_half_thickness_m + beam_cutoff_sigmas * sigma_of_fwhm(rf.lateral_fwhm_m);
  const double half_angle = std::min(pr.half_aperture_rad(), 0.5 * M_PI);
  const double x_reach = (r0 + depth) * std::sin(half_angle) + margin;
  const double x_lo = std::max(sec.x_min_m, -x_reach);
  const double x_hi = std::min(sec.x_max_m, x_reach);
  const double y_hi = std::min(sc.phantom.size_m.y(), depth + margin);
  const double z_half = rf.slab_half_thickness_m;
  const double volume = (x_hi - x_lo) * y_hi * 2.0 * z_half;
  std::mt19937_64 gen(rf.seed);
  std::poisson_distribution<long long> count(rho * volume);
  const long long n = count(gen);
  std::uniform_real_distribution<double> ux(x_lo, x_hi);
  std::uniform_real_distribution<double> uy(0.0, y_hi);
  std::uniform_real_distribution<double> uz(-z_half, z_half);
  std::uniform_real_distribution<double> keep(0.0, 1.0);
  std::bernoulli_distribution sign(0.5);
  struct Item {
    double key;
    Eigen::Vector3d p_ph;
    double a;
  };
  std::vector<Item> items;
  items.reserve(static_cast<std::size_t>(n));
  for (long long i = 0; i < n; ++i) {
    const Eigen::Vector3d p_pl(ux(gen), uy(gen), uz(gen));
    const double u_keep = keep(gen);
    const double a = sign(gen) ? 1.0 : -1.0; // unit magnitude, random sign
    // Inside the sector (+ margin) of the initial probe pose?
    const double yc = p_pl.y() + r0;
    const double r = std::hypot(p_pl.x(), yc);
    const double th = std::atan2(p_pl.x(), yc);
    if (r > r0 + depth + margin || std::abs(th) > half_angle + margin / r) {
      continue;
    }
    const Eigen::Vector3d p_ph = sec.ph_M_pl * p_pl;
    if (!sc.phantom.inside(p_ph)) {
      continue;
    }
    const int k = sc.phantom.region(p_ph);
    const double dens =
        k < 0 ? 1.0 : sc.phantom.inclusions[static_cast<std::size_t>(k)].scatterer_density_ratio;
    const double ampl =
        k < 0 ? 1.0 : sc.phantom.inclusions[static_cast<std::size_t>(k)].scatterer_amplitude_ratio;
    if (u_keep >= dens / max_ratio) { // thinning to the region's density
      continue;
    }
    // Sort key: scan line, then range, so a frame walks memory in order.
    const double line = std::floor(th / pr.line_pitch_rad);
    items.push_back({line * 10.0 + r, p_ph, a * ampl});
  }
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.key < b.key; });
  Scatterers s;
  s.x_m.reserve(items.size());
  s.y_m.reserve(items.size());
  s.z_m.reserve(items.size());
  s.amplitude.reserve(items.size());
  for (const auto& it : items) {
    s.push_back(it.p_ph, it.a);
  }
  return s;
}

RfSimulator::RfSimulator(const Scenario& sc) : sc_(sc) {
  const ProbeParams& pr = sc_.probe;
  const RfParams& rf = sc_.rf;
  pulse_ = pulse_shape(rf, pr.sound_speed_m_per_s);
  const double fs = pr.sampling_frequency_hz;
  // Complex pulse h[n] = env(n/fs) e^{i 2π f0 n/fs}, n = -K..K.
  half_taps_ = static_cast<int>(std::ceil(rf.pulse_support_sigmas * pulse_.sigma_t_s * fs));
  const int taps = 2 * half_taps_ + 1;
  h_re_.resize(static_cast<std::size_t>(taps));
  h_im_.resize(static_cast<std::size_t>(taps));
  for (int m = 0; m < taps; ++m) {
    const double t = (m - half_taps_) / fs;
    const double env = std::exp(-t * t / (2.0 * pulse_.sigma_t_s * pulse_.sigma_t_s));
    h_re_[static_cast<std::size_t>(m)] =
        static_cast<float>(env * std::cos(two_pi * rf.center_frequency_hz * t));
    h_im_[static_cast<std::size_t>(m)] =
        static_cast<float>(env * std::sin(two_pi * rf.center_frequency_hz * t));
  }
  // int16 scale: expected speckle RMS of unit-variance amplitudes at the
  // background density -> signal_rms_counts (see the file comment).
  const double rho_bg =
      rf.scatterers_per_cell / (pulse_.axial_fwhm_m * rf.lateral_fwhm_m * rf.elevation_fwhm_m);
  const double sqrt_pi = std::sqrt(M_PI);
  const double sigma_ax = 0.5 * pr.sound_speed_m_per_s * pulse_.sigma_t_s;
  const double var = rho_bg * (sigma_of_fwhm(rf.lateral_fwhm_m) * sqrt_pi) *
                     (sigma_of_fwhm(rf.elevation_fwhm_m) * sqrt_pi) * (0.5 * sigma_ax * sqrt_pi);
  amp_scale_ = rf.signal_rms_counts / std::sqrt(var);

  const auto padded = static_cast<std::size_t>(pr.samples) + 2 * static_cast<std::size_t>(half_taps_);
  refl_re_.assign(static_cast<std::size_t>(pr.lines) * padded, 0.0f);
  refl_im_.assign(static_cast<std::size_t>(pr.lines) * padded, 0.0f);
  line_out_.assign(static_cast<std::size_t>(pr.samples), 0.0f);
  // Noise: table of N(0,1) and its RMS per sample after TGC.
  std::mt19937_64 gen(rf.seed ^ 0x6E6F697365ULL); // "noise"
  std::normal_distribution<float> nd(0.0f, 1.0f);
  noise_table_.resize(2 * static_cast<std::size_t>(pr.lines) * static_cast<std::size_t>(pr.samples));
  for (auto& v : noise_table_) {
    v = nd(gen);
  }
  noise_sigma_.assign(static_cast<std::size_t>(pr.samples), 0.0f);
  if (rf.noise_enabled) {
    const double ref = attenuation(rf, rf.snr_reference_depth_m);
    for (int v = 0; v < pr.samples; ++v) {
      const double depth_m = v * pr.sound_speed_m_per_s / (2.0 * fs);
      noise_sigma_[static_cast<std::size_t>(v)] = static_cast<float>(
          rf.signal_rms_counts * std::pow(10.0, -rf.snr_db / 20.0) * ref / attenuation(rf, depth_m));
    }
  }
  rng_state_ = rf.seed;
  for (auto* v : {&b_x_, &b_y_, &b_z_, &b_are_, &b_aim_, &b_w0_, &b_r0_, &b_rs_}) {
    v->assign(block_, 0.0f);
  }
  for (auto* v : {&b_col_, &b_klo_, &b_khi_}) {
    v->assign(block_, 0);
  }
  // FEM workspace for the largest section of the block (its diagonal).
  const double diag = std::hypot(sc_.phantom.size_m.x(), sc_.phantom.size_m.z());
  const Mesh big = make_mesh(0.0, diag, sc_.phantom.size_m.y(), sc_.fem.element_size_m);
  u_nodes_ = Eigen::VectorXd::Zero(Eigen::Index{2} * (big.nx + 2) * (big.ny + 2));
  u_nodes_f_.assign(static_cast<std::size_t>(u_nodes_.size()), 0.0f);
  scat_ = make_scatterers(sc_);
}

void RfSimulator::set_scatterers(Scatterers s) {
  scat_ = std::move(s);
}

io::RfFrame RfSimulator::make_frame() const {
  return io::RfFrame(probe_geometry(sc_.probe, sc_.rf), sc_.probe.lines, sc_.probe.samples);
}

bool RfSimulator::synthesize(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp, double t_s,
                             std::uint64_t frame_id, io::RfFrame& out) noexcept {
  const ProbeParams& pr = sc_.probe;
  const RfParams& rf = sc_.rf;
  if (out.lines != pr.lines || out.samples != pr.samples ||
      out.size() != static_cast<std::size_t>(pr.lines) * static_cast<std::size_t>(pr.samples)) {
    return false;
  }
  const bool deform = !solution.empty();
  Eigen::Isometry3d ph_M_pl = Eigen::Isometry3d::Identity();
  int dofs = 0;
  if (deform) {
    dofs = solution.mesh.dofs();
    if (dofs > u_nodes_.size()) {
      return false;
    }
    solution.displacement(indentation_m(ph_M_cp), u_nodes_.head(dofs)); // u(d)
    for (int i = 0; i < dofs; ++i) {
      u_nodes_f_[static_cast<std::size_t>(i)] = static_cast<float>(u_nodes_[i]);
    }
    ph_M_pl = solution.section.ph_M_pl;
  }
  // Scatterer p_ph -> section q = pl_M_ph p -> displaced q + u(q) -> cp_M_pl (q
  // + u).
  const Eigen::Matrix<float, 3, 4> pl_M_ph = ph_M_pl.inverse().matrix().topRows<3>().cast<float>();
  const Eigen::Matrix<float, 3, 4> cp_M_pl =
      (ph_M_cp.inverse() * ph_M_pl).matrix().topRows<3>().cast<float>();
  const auto padded = static_cast<std::size_t>(pr.samples) + 2 * static_cast<std::size_t>(half_taps_);
  // refl_re_/refl_im_ are zero here: the constructor zeroes them and the
  // FIR pass below clears each line after reading it (while it is in cache;
  // a memset of the whole array streams it out to memory).

  const auto r0 = static_cast<float>(pr.radius_m);
  const auto samples_per_m = static_cast<float>(2.0 * pr.sampling_frequency_hz / pr.sound_speed_m_per_s);
  const auto pitch = static_cast<float>(pr.line_pitch_rad);
  const auto mid = static_cast<float>(0.5 * (pr.lines - 1));
  const auto sig_l = static_cast<float>(sigma_of_fwhm(rf.lateral_fwhm_m));
  const auto sig_e = static_cast<float>(sigma_of_fwhm(rf.elevation_fwhm_m));
  const float inv_2sl2 = 1.0f / (2.0f * sig_l * sig_l);
  const float inv_2se2 = 1.0f / (2.0f * sig_e * sig_e);
  const float cut_l = static_cast<float>(beam_cutoff_sigmas) * sig_l;
  const float cut_e = static_cast<float>(beam_cutoff_sigmas) * sig_e;
  const float s_lo = static_cast<float>(-half_taps_);
  const float s_hi = static_cast<float>(pr.samples + half_taps_ - 1);
  const auto scale = static_cast<float>(amp_scale_);
  // Mesh for the bilinear displacement.
  const auto mx0 = static_cast<float>(solution.mesh.x0_m);
  const float inv_hx = deform ? static_cast<float>(1.0 / solution.mesh.hx()) : 0.0f;
  const float inv_hy = deform ? static_cast<float>(1.0 / solution.mesh.hy()) : 0.0f;
  // Rigid case: a one-element zero field (inv_hx = inv_hy = 0 pins element 0).
  const int nx = deform ? solution.mesh.nx : 1;
  const int ny = deform ? solution.mesh.ny : 1;
  if (!deform) {
    std::fill(u_nodes_f_.begin(), u_nodes_f_.begin() + 8, 0.0f);
  }
  const float* un = u_nodes_f_.data();

  const auto phase_per_sample =
      static_cast<float>(-two_pi * rf.center_frequency_hz / pr.sampling_frequency_hz);
  ToProbeParams ap{};
  for (int r_i = 0; r_i < 3; ++r_i) {
    for (int c_i = 0; c_i < 4; ++c_i) {
      ap.pl_M_ph[r_i][c_i] = pl_M_ph(r_i, c_i);
      ap.cp_M_pl[r_i][c_i] = cp_M_pl(r_i, c_i);
    }
  }
  ap.mx0 = mx0;
  ap.inv_hx = inv_hx;
  ap.inv_hy = inv_hy;
  ap.nx = nx;
  ap.ny = ny;
  const EchoParams bp{inv_2se2, r0,  samples_per_m, cut_e,    s_lo,  s_hi,     phase_per_sample,
                      pitch,    mid, cut_l,         inv_2sl2, scale, pr.lines, half_taps_};
  const std::size_t n = scat_.size();
  for (std::size_t start = 0; start < n; start += block_) {
    const int m = static_cast<int>(std::min<std::size_t>(block_, n - start));
    float* tx = b_x_.data();
    float* ty = b_y_.data();
    float* tz = b_z_.data();
    // Phase A (gathers): deformed scatterer in the probe frame.
    to_probe_frame(m, ap, scat_.x_m.data() + start, scat_.y_m.data() + start, scat_.z_m.data() + start, un,
                   tx, ty, tz);
    // Phase B (element-wise, auto-vectorised): echo sample, phase, lateral span, weights.
    echo_geometry(m, bp, tx, ty, tz, scat_.amplitude.data() + start, b_are_.data(), b_aim_.data(),
                  b_w0_.data(), b_r0_.data(), b_rs_.data(), b_col_.data(), b_klo_.data(), b_khi_.data());
    const float* b_are = b_are_.data();
    const float* b_aim = b_aim_.data();
    const float* b_w0 = b_w0_.data();
    const float* b_r0 = b_r0_.data();
    const float* b_rs = b_rs_.data();
    const int* b_col = b_col_.data();
    const int* b_klo = b_klo_.data();
    const int* b_khi = b_khi_.data();
    // Phase C (scatter): add into the reflectivity of every line reached.
    // The block is sorted by range: neighbours hit the same bins, and a
    // load after a store to the same bin waits for it. Taking the block's
    // quarters in turn keeps four independent chains in flight.
    const int quarter = (m + 3) / 4;
    for (int i = 0; i < 4 * quarter; ++i) {
      const int j = (i % 4) * quarter + i / 4;
      if (j >= m) {
        continue;
      }
      float w = b_w0[j];
      float ratio = b_r0[j];
      const float rs = b_rs[j];
      const float are = b_are[j];
      const float aim = b_aim[j];
      const auto col = static_cast<std::size_t>(b_col[j]);
      for (int k = b_klo[j]; k <= b_khi[j]; ++k) {
        const std::size_t at = static_cast<std::size_t>(k) * padded + col;
        refl_re_[at] += are * w;
        refl_im_[at] += aim * w;
        w *= ratio;
        ratio *= rs;
      }
    }
  }

  // Per line: RF = Re{ reflectivity * h } (direct FIR), + noise, int16.
  // The noise table holds two frames of N(0,1); a random start in the first
  // frame's span makes each frame's noise a fresh, unwrapped window.
  const int taps = 2 * half_taps_ + 1;
  const std::size_t frame_size = out.size();
  const std::size_t noise_start = splitmix64(rng_state_) % frame_size;
  for (int k = 0; k < pr.lines; ++k) {
    const float* rr = refl_re_.data() + static_cast<std::size_t>(k) * padded;
    const float* ri = refl_im_.data() + static_cast<std::size_t>(k) * padded;
    float* y = line_out_.data();
    fir_line(pr.samples, taps, h_re_.data(), h_im_.data(), rr, ri, y);
    std::fill_n(refl_re_.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(k) * padded),
                padded, 0.0f);
    std::fill_n(refl_im_.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(k) * padded),
                padded, 0.0f);
    const std::size_t line_at = static_cast<std::size_t>(k) * static_cast<std::size_t>(pr.samples);
    add_noise_quantize(pr.samples, y, noise_sigma_.data(), noise_table_.data() + noise_start + line_at,
                       out.data.data() + line_at);
  }
  out.timestamp_s = t_s;
  out.frame_id = frame_id;
  out.geometry = probe_geometry(pr, rf);
  return true;
}

} // namespace palpa::sim
