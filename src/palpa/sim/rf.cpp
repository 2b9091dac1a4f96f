#include "palpa/sim/rf.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>

#include <fmt/format.h>

namespace palpa::sim {
namespace {

constexpr double two_pi = 2.0 * M_PI;
const double fwhm_per_sigma = 2.0 * std::sqrt(2.0 * std::log(2.0)); // FWHM = 2 sqrt(2 ln 2) σ
// Lateral/elevation weights beyond 2.5σ are dropped: the two-way energy
// outside ±2.5σ of a Gaussian beam w² is erfc(2.5) = 4e-4 of the total.
constexpr double beam_cutoff_sigmas = 2.5;
/// Alignment of the stage-1 splat windows, baseband bins (4 complex floats,
/// 32 bytes; splat_block).
constexpr int kSplatAlign = 4;
/// Echoes ahead whose grid rows the splat prefetches (splat_block).
constexpr int kSplatPrefetch = 8;
/// Scatterers of the next run splat_part prefetches.
constexpr std::size_t kPrefetchScatterers = 1024;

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
#define PALPA_SIM_SIMD_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define PALPA_SIM_SIMD_CLONES
#endif

/// Splat of one block's echoes into the stage-1 grid (see the file
/// comment): echo j adds w c_j g1_q[t], t < Taps, complex interleaved
/// (re, im), to the bins from j0 of grid rows m0 (w = 1 - f) and m0 + 1
/// (w = f): the echo's c_j g1_q = Re c ka + Im c kb once, ka = (Re g, Im g),
/// kb = (-Im g, Re g) (ka with its pairs swapped and the real lanes negated,
/// in registers), then one multiply-add per row. The bins are written in aligned windows: the echo's first
/// bin j0 = base + o, base a multiple of kSplatAlign bins (32 bytes), and the
/// window of Taps + kSplatAlign bins from base holds the kernel at offset o
/// (table row o (Q + 1) + q, zeros elsewhere: they add exact zeros). Every
/// 32-byte store of the splat then either covers an earlier one exactly or
/// not at all (so a later overlapping load can be forwarded from the store
/// buffer; with one 64-byte window at any bin offset perf put half the
/// splat's time on that load, issue 16 branch rffast).
using Vec8 = float __attribute__((vector_size(32)));
using Vec8i = std::int32_t __attribute__((vector_size(32)));

/// out = (v0, v1, v2, v3, ...) -> (v1, v0, v3, v2, ...) (by reference: a
/// 32-byte vector by value would change the ABI of the baseline clone).
[[gnu::always_inline]] inline void swap_pairs(const Vec8& v, Vec8& out) noexcept {
#if defined(__clang__)
  out = __builtin_shufflevector(v, v, 1, 0, 3, 2, 5, 4, 7, 6);
#else
  out = __builtin_shuffle(v, Vec8i{1, 0, 3, 2, 5, 4, 7, 6});
#endif
}

/// The echoes of one block (echo_geometry's outputs) for splat_block.
struct SplatBlock {
  const float* are;
  const float* aim;
  const float* w0;
  const float* w1;
  const int* col;
  const int* row;
  const int* grow;
};

template <int Taps>
[[gnu::always_inline]] inline void splat_block(int m, std::size_t row_stride, const float* __restrict ka,
                                               const SplatBlock& blk, float* __restrict grid) noexcept {
  constexpr int units = (Taps + kSplatAlign) / 4; // 32-byte units (4 complex bins) of a window
  constexpr int width = 8 * units;                // floats of a window
  const auto neg_re = static_cast<std::int32_t>(0x80000000U);
  const Vec8i sign{neg_re, 0, neg_re, 0, neg_re, 0, neg_re, 0};
  const float* __restrict b_are = blk.are;
  const float* __restrict b_aim = blk.aim;
  const float* __restrict b_w0 = blk.w0;
  const float* __restrict b_w1 = blk.w1;
  const int* __restrict b_col = blk.col;
  const int* __restrict b_row = blk.row;
  const int* __restrict b_grow = blk.grow;
  for (int j = 0; j < m; ++j) {
    // The grid's rows of the echo kSplatPrefetch ahead: its first touch of a
    // band's rows comes from memory (perf: the splat's time was its loads
    // of the grid).
    if (j + kSplatPrefetch < m) {
      const int ga = b_grow[j + kSplatPrefetch];
      if (ga >= 0) {
        const float* pa = grid + static_cast<std::size_t>(ga) * row_stride +
                          2 * static_cast<std::size_t>(b_col[j + kSplatPrefetch]);
        for (int u = 0; u < width; u += 16) { // one prefetch per 64-byte line of the window, both rows
          __builtin_prefetch(pa + u, 1);
          __builtin_prefetch(pa + row_stride + u, 1);
        }
      }
    }
    const int g = b_grow[j];
    if (g < 0) {
      continue; // outside the image
    }
    const float* a = ka + static_cast<std::size_t>(b_row[j]) * width;
    // The echo's window c_j g1_q once: are ka + aim kb; a row adds w times it.
    const float are = b_are[j];
    const float aim = b_aim[j];
    Vec8 vc[units];
    for (int u = 0; u < units; ++u) {
      Vec8 va;
      std::memcpy(&va, a + 8 * static_cast<std::size_t>(u), sizeof va);
      Vec8 swapped;
      swap_pairs(va, swapped);
      const Vec8 vb = reinterpret_cast<Vec8>(reinterpret_cast<Vec8i>(swapped) ^ sign);
      vc[u] = are * va + aim * vb;
    }
    float* dst = grid + static_cast<std::size_t>(g) * row_stride + 2 * static_cast<std::size_t>(b_col[j]);
    const float w0 = b_w0[j];
    const float w1 = b_w1[j];
    for (int u = 0; u < units; ++u) {
      Vec8 v0;
      Vec8 v1;
      std::memcpy(&v0, dst + 8 * static_cast<std::size_t>(u), sizeof v0);
      std::memcpy(&v1, dst + row_stride + 8 * static_cast<std::size_t>(u), sizeof v1);
      v0 += w0 * vc[u];
      v1 += w1 * vc[u];
      std::memcpy(dst + 8 * static_cast<std::size_t>(u), &v0, sizeof v0);
      std::memcpy(dst + row_stride + 8 * static_cast<std::size_t>(u), &v1, sizeof v1);
    }
  }
}

PALPA_SIM_SIMD_CLONES
void splat_block8(int m, std::size_t row_stride, const float* ka, const SplatBlock& blk,
                  float* grid) noexcept {
  splat_block<8>(m, row_stride, ka, blk, grid);
}

PALPA_SIM_SIMD_CLONES
void splat_block16(int m, std::size_t row_stride, const float* ka, const SplatBlock& blk,
                   float* grid) noexcept {
  splat_block<16>(m, row_stride, ka, blk, grid);
}

/// The lateral sum of one line (see the file comment) over the floats
/// [lo, hi) of its complex interleaved bins: out[i] = Σ_{t=-T}^{T} w[|t|][i]
/// g[row + t][i] over the 2 lat_bins[|t|] leading floats of each tap (w = 0
/// beyond); g the sum of the parts' grids that hold echoes there (g0 + g1,
/// or g0 alone where the other part's grid is zero), at the line's centre row.
template <bool Two>
[[gnu::always_inline]] inline void
lateral_sum_range(int lo, int hi, int floats, int half, std::size_t row_stride, const float* __restrict w,
                  const int* __restrict lat_bins, const float* __restrict g0, const float* __restrict g1,
                  float* __restrict out) noexcept {
  for (int i = lo; i < hi; ++i) {
    out[i] = w[i] * (Two ? g0[i] + g1[i] : g0[i]);
  }
  for (int t = 1; t <= half; ++t) {
    const int n = std::min(hi, 2 * lat_bins[t]);
    const float* wt = w + static_cast<std::size_t>(t) * static_cast<std::size_t>(floats);
    const std::size_t off = static_cast<std::size_t>(t) * row_stride;
    const float* a0 = g0 + off;
    const float* b0 = g0 - off;
    if constexpr (Two) {
      const float* a1 = g1 + off;
      const float* b1 = g1 - off;
      for (int i = lo; i < n; ++i) {
        out[i] += wt[i] * ((a0[i] + a1[i]) + (b0[i] + b1[i]));
      }
    } else {
      for (int i = lo; i < n; ++i) {
        out[i] += wt[i] * (a0[i] + b0[i]);
      }
    }
  }
}

PALPA_SIM_SIMD_CLONES
void lateral_sum2(int lo, int hi, int floats, int half, std::size_t row_stride, const float* w,
                  const int* lat_bins, const float* g0, const float* g1, float* out) noexcept {
  lateral_sum_range<true>(lo, hi, floats, half, row_stride, w, lat_bins, g0, g1, out);
}

PALPA_SIM_SIMD_CLONES
void lateral_sum1(int lo, int hi, int floats, int half, std::size_t row_stride, const float* w,
                  const int* lat_bins, const float* g0, float* out) noexcept {
  lateral_sum_range<false>(lo, hi, floats, half, row_stride, w, lat_bins, g0, g0, out);
}

/// Stage 2 of one line, one output phase p (see the file comment):
/// yp[m] = Σ_t Re{β[m + t] h2_p[t]} over the taps of that phase, for m in
/// [0, count); br/bi the deinterleaved bins from the phase's first tap.
PALPA_SIM_SIMD_CLONES
void interpolate_phase(int count, int taps, const float* __restrict h_re, const float* __restrict h_im,
                       const float* __restrict br, const float* __restrict bi,
                       float* __restrict yp) noexcept {
  for (int v = 0; v < count; ++v) {
    yp[v] = 0.0f;
  }
  for (int t = 0; t < taps; ++t) {
    const float hr = h_re[t];
    const float hi = h_im[t];
    const float* r = br + t;
    const float* im = bi + t;
    for (int v = 0; v < count; ++v) {
      yp[v] += hr * r[v] - hi * im[v];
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

using detail::EchoParams;
using detail::ToProbeParams;

/// Shuffle of two 8-float vectors (indices 0-7 from a, 8-15 from b), by
/// reference as swap_pairs.
#if defined(__clang__)
#define PALPA_SIM_SHUFFLE2(a, b, ...) __builtin_shufflevector(a, b, __VA_ARGS__)
#else
#define PALPA_SIM_SHUFFLE2(a, b, ...) __builtin_shuffle(a, b, Vec8i{__VA_ARGS__})
#endif

/// Rows r[0..8) -> columns: r[i][l] becomes r[l][i] (unpack, shuffle, then
/// swap of 128-bit halves: the 8 x 8 float transpose of AVX).
[[gnu::always_inline]] inline void transpose8(Vec8 (&r)[8]) noexcept {
  Vec8 t[8];
  for (int i = 0; i < 8; i += 2) {
    t[i] = PALPA_SIM_SHUFFLE2(r[i], r[i + 1], 0, 8, 1, 9, 4, 12, 5, 13);
    t[i + 1] = PALPA_SIM_SHUFFLE2(r[i], r[i + 1], 2, 10, 3, 11, 6, 14, 7, 15);
  }
  Vec8 s[8];
  for (int i = 0; i < 8; i += 4) {
    s[i] = PALPA_SIM_SHUFFLE2(t[i], t[i + 2], 0, 1, 8, 9, 4, 5, 12, 13);
    s[i + 1] = PALPA_SIM_SHUFFLE2(t[i], t[i + 2], 2, 3, 10, 11, 6, 7, 14, 15);
    s[i + 2] = PALPA_SIM_SHUFFLE2(t[i + 1], t[i + 3], 0, 1, 8, 9, 4, 5, 12, 13);
    s[i + 3] = PALPA_SIM_SHUFFLE2(t[i + 1], t[i + 3], 2, 3, 10, 11, 6, 7, 14, 15);
  }
  for (int c = 0; c < 4; ++c) {
    r[c] = PALPA_SIM_SHUFFLE2(s[c], s[c + 4], 0, 1, 2, 3, 8, 9, 10, 11);
    r[c + 4] = PALPA_SIM_SHUFFLE2(s[c], s[c + 4], 4, 5, 6, 7, 12, 13, 14, 15);
  }
}
#undef PALPA_SIM_SHUFFLE2

/// Floats per element of the element-major displacement (RfSimulator::u_elem_f_):
/// ux at nodes (0,0), (1,0), (0,1), (1,1), then uy at the same.
constexpr int kElementFloats = 8;

/// Scatterer j (phantom frame) -> section q = pl_M_ph p -> displaced
/// q + u(q) (bilinear Q4 interpolation of the FEM displacement, in-plane,
/// float) -> probe frame cp_M_pl (q + u). Pass 1 (branch-free, auto-vectorised):
/// q, the element e and the local coordinates (ax, ay), q kept in t. Pass 2,
/// 8 scatterers at a time: the 8 floats of each one's element (`uel`,
/// element-major, one 32-byte load each) transposed into the 8 nodal values
/// across the 8 scatterers, then the interpolation and cp_M_pl. GCC does not
/// emit AVX gathers for its generic tuning, and the nodal-major field's 8
/// emulated gathers of one float per scatterer were most of this kernel's
/// time (perf: 20 % of the paper frame). The rigid case passes a zero field.
PALPA_SIM_SIMD_CLONES
void to_probe_frame(int m, const ToProbeParams& params, const float* __restrict sx,
                    const float* __restrict sy, const float* __restrict sz, const float* __restrict uel,
                    int* __restrict elem, float* __restrict wax, float* __restrict way, float* __restrict tx,
                    float* __restrict ty, float* __restrict tz) noexcept {
  const ToProbeParams p = params;
  const auto& a = p.pl_M_ph;
  for (int j = 0; j < m; ++j) {
    const float qx = a[0][0] * sx[j] + a[0][1] * sy[j] + a[0][2] * sz[j] + a[0][3];
    const float qy = a[1][0] * sx[j] + a[1][1] * sy[j] + a[1][2] * sz[j] + a[1][3];
    const float qz = a[2][0] * sx[j] + a[2][1] * sy[j] + a[2][2] * sz[j] + a[2][3];
    const float fx = (qx - p.mx0) * p.inv_hx;
    const float fy = qy * p.inv_hy;
    const int ex = std::min(std::max(floor_int(fx), 0), p.nx - 1);
    const int ey = std::min(std::max(floor_int(fy), 0), p.ny - 1);
    wax[j] = std::min(std::max(fx - static_cast<float>(ex), 0.0f), 1.0f);
    way[j] = std::min(std::max(fy - static_cast<float>(ey), 0.0f), 1.0f);
    elem[j] = kElementFloats * (ey * p.nx + ex);
    tx[j] = qx;
    ty[j] = qy;
    tz[j] = qz;
  }
  const auto& b = p.cp_M_pl;
  // The interpolation and the transform of one scatterer (or 8) from its nodal
  // values. By reference: clang's baseline build has no AVX, and an 8-float
  // vector by value would change the ABI (-Wpsabi, as swap_pairs).
  const auto place = [&b](const auto& qx, const auto& qy, const auto& qz, const auto& ax, const auto& ay,
                          const auto* u, auto& ox, auto& oy, auto& oz) {
    const auto w00 = (1 - ax) * (1 - ay);
    const auto w10 = ax * (1 - ay);
    const auto w01 = (1 - ax) * ay;
    const auto w11 = ax * ay;
    const auto dx = qx + (w00 * u[0] + w10 * u[1] + w01 * u[2] + w11 * u[3]);
    const auto dy = qy + (w00 * u[4] + w10 * u[5] + w01 * u[6] + w11 * u[7]);
    ox = b[0][0] * dx + b[0][1] * dy + b[0][2] * qz + b[0][3];
    oy = b[1][0] * dx + b[1][1] * dy + b[1][2] * qz + b[1][3];
    oz = b[2][0] * dx + b[2][1] * dy + b[2][2] * qz + b[2][3];
  };
  int j = 0;
  for (; j + 8 <= m; j += 8) {
    Vec8 u[8];
    for (int l = 0; l < 8; ++l) {
      std::memcpy(&u[l], uel + elem[j + l], sizeof u[l]);
    }
    transpose8(u);
    Vec8 qx, qy, qz, ax, ay;
    std::memcpy(&qx, tx + j, sizeof qx);
    std::memcpy(&qy, ty + j, sizeof qy);
    std::memcpy(&qz, tz + j, sizeof qz);
    std::memcpy(&ax, wax + j, sizeof ax);
    std::memcpy(&ay, way + j, sizeof ay);
    Vec8 ox, oy, oz;
    place(qx, qy, qz, ax, ay, u, ox, oy, oz);
    std::memcpy(tx + j, &ox, sizeof ox);
    std::memcpy(ty + j, &oy, sizeof oy);
    std::memcpy(tz + j, &oz, sizeof oz);
  }
  for (; j < m; ++j) {
    const float qx = tx[j];
    const float qy = ty[j];
    const float qz = tz[j];
    place(qx, qy, qz, wax[j], way[j], uel + elem[j], tx[j], ty[j], tz[j]);
  }
}

/// Bins [lo, hi) of a line.
struct BinRange {
  int lo;
  int hi;
};

/// Per scatterer j of a block (probe-frame position tx, ty, tz): the echo's
/// first baseband bin j0 and kernel row q (its sub-bin position), its
/// complex amplitude a w_el e^{i ω0 δ} (δ the residual of the row's
/// quantised position), its stage-1 grid row m0 and the linear weights of
/// rows m0 and m0 + 1 (m0 = -1 if the echo is outside the image); widens
/// `touched` to the bins the echoes' aligned windows (splat_block) reach.
/// Element-wise and branch-free so that it
/// auto-vectorises (restrict pointers, a local copy of the constants).
/// Built for AVX-512, AVX2 and the baseline ISA; the loader picks the one
/// the CPU runs (GCC function multi-versioning).
template <bool Convex>
[[gnu::always_inline]] inline void
echo_geometry_body(int m, const EchoParams& params, const float* __restrict tx, const float* __restrict ty,
                   const float* __restrict tz, const float* __restrict amp, float* __restrict b_are,
                   float* __restrict b_aim, float* __restrict b_w0, float* __restrict b_w1,
                   int* __restrict b_col, int* __restrict b_row, int* __restrict b_grow,
                   BinRange& touched) noexcept {
  const EchoParams p = params;
  const BinRange in = touched;
  int lo = in.lo;
  int hi = in.hi;
  for (int j = 0; j < m; ++j) {
    const float z = tz[j];
    const float we = fast_exp(-z * z * p.inv_2se2); // elevation weight w_el(z)
    // Where the echo lands (the probe geometry; the rest of the kernel is the
    // same for both): its sample s = τ fs, its fractional stage-1 grid row,
    // and whether it faces the probe. Convex: range and angle about the arc's
    // centre (0, -R, 0), τ = 2 (r - R) / c, row θ Q_l / pitch + mid. Linear:
    // τ = 2 y / c, row x Q_l / pitch + mid (rows_per_rad is rows per m),
    // parallel lines along y, line l at x_l = (l - (L-1)/2) pitch.
    const float x = tx[j];
    float smp = 0.0f;
    float uf = 0.0f;
    bool facing = true;
    if constexpr (Convex) {
      const float yc = ty[j] + p.r0;
      const float r = std::sqrt(x * x + yc * yc);
      smp = (r - p.r0) * p.samples_per_m; // s = τ fs = 2 (r - R) fs / c
      const float yc_safe = yc > 0.0f ? yc : 1.0f;
      const float t = std::min(std::max(x / yc_safe, -1.0f), 1.0f);
      uf = fast_atan_unit(t) * p.rows_per_rad + p.row_mid; // fractional grid row
      facing = std::abs(x) < yc;
    } else {
      smp = ty[j] * p.samples_per_m;
      uf = x * p.rows_per_rad + p.row_mid;
    }
    const int m0 = floor_int(uf);
    const float f = uf - static_cast<float>(m0);
    // Non-short-circuit '&' of 0/1 ints keeps the loop branch-free.
    const bool valid = (static_cast<int>(std::abs(z) <= p.cut_e) & static_cast<int>(smp >= p.s_lo) &
                        static_cast<int>(smp <= p.s_hi) & static_cast<int>(facing) &
                        static_cast<int>(m0 >= 0) & static_cast<int>(m0 <= p.row_last)) != 0;
    const float s_safe = valid ? smp : 0.0f;
    // Stage-1 bins: x_g = (s - R1 + P) / D >= 0, j0 = floor(x_g) + 1,
    // φ = j0 - x_g in (0, 1], row q = round(φ Q), δ = D (φ - q / Q).
    const float xg = (s_safe + p.splat_origin) * p.inv_decimation;
    const int j0 = floor_int(xg) + 1;
    const float phi = static_cast<float>(j0) - xg;
    const int q = floor_int(phi * p.rows + 0.5f);
    const float delta = p.decimation * (phi - static_cast<float>(q) / p.rows); // samples
    // e^{i ω0 δ}, |ω0 δ| <= 0.2 rad: Taylor to φ^6 / φ^7 (error < 1e-8).
    const float ph = p.phase_per_sample * delta;
    const float p2 = ph * ph;
    const float cs = 1.0f - p2 * (0.5f - p2 * (1.0f / 24 - p2 * (1.0f / 720)));
    const float sn = ph * (1.0f - p2 * (1.0f / 6 - p2 * (1.0f / 120 - p2 * (1.0f / 5040))));
    const float a = amp[j] * p.scale * we * (valid ? 1.0f : 0.0f); // unconditional load
    b_are[j] = a * cs;
    b_aim[j] = a * sn;
    b_w0[j] = 1.0f - f;
    b_w1[j] = f;
    // Aligned window (splat_block): base = j0 rounded down to kSplatAlign bins, offset o.
    const int o = j0 & (kSplatAlign - 1);
    b_col[j] = valid ? j0 - o : 0;
    b_row[j] = valid ? o * (kBasebandRows + 1) + q : 0;
    b_grow[j] = valid ? m0 : -1;
    // The bins its window reaches (a min/max reduction here: a separate
    // loop with a branch on `valid` mispredicted, 5 % of the paper frame),
    // an echo outside the image moved 2^28 bins out of the range (a select
    // in the reduction kept GCC from vectorising the loop).
    const int out = static_cast<int>(!valid) << 28;
    lo = std::min(lo, j0 - o + out);
    hi = std::max(hi, j0 - o + p.window - out);
  }
  touched = BinRange{lo, hi};
}

PALPA_SIM_SIMD_CLONES
void echo_geometry_convex(int m, const EchoParams& p, const float* tx, const float* ty, const float* tz,
                          const float* amp, float* b_are, float* b_aim, float* b_w0, float* b_w1, int* b_col,
                          int* b_row, int* b_grow, BinRange& touched) noexcept {
  echo_geometry_body<true>(m, p, tx, ty, tz, amp, b_are, b_aim, b_w0, b_w1, b_col, b_row, b_grow, touched);
}

PALPA_SIM_SIMD_CLONES
void echo_geometry_linear(int m, const EchoParams& p, const float* tx, const float* ty, const float* tz,
                          const float* amp, float* b_are, float* b_aim, float* b_w0, float* b_w1, int* b_col,
                          int* b_row, int* b_grow, BinRange& touched) noexcept {
  echo_geometry_body<false>(m, p, tx, ty, tz, amp, b_are, b_aim, b_w0, b_w1, b_col, b_row, b_grow, touched);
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

BasebandPlan baseband_plan(const RfParams& rf, const PulseShape& pulse, const ProbeParams& probe) {
  BasebandPlan b;
  const double fs = probe.sampling_frequency_hz;
  b.sigma_samples = pulse.sigma_t_s * fs;
  b.sigma1_samples = b.sigma_samples / std::sqrt(2.0); // σ1 = σ2, σ1² + σ2² = σ²
  const double sigma_p = 0.5 * b.sigma_samples;        // σ1 σ2 / σ
  b.r1_samples = rf.pulse_support_sigmas * b.sigma1_samples;
  b.reach_samples = static_cast<int>(std::ceil(rf.pulse_support_sigmas * b.sigma_samples));
  // The largest D whose sampling ripple 2 exp(-2π² σ_p² / D²) stays below
  // kBasebandRipple and whose stage-1 window fits 8 (else 16) taps.
  const double min_ratio = std::sqrt(std::log(2.0 / kBasebandRipple) / (2.0 * M_PI * M_PI));
  b.decimation = 0;
  for (const int taps : {8, 16}) {
    for (int d = std::max(1, static_cast<int>(sigma_p / min_ratio)); d >= 1 && b.decimation == 0; --d) {
      const int need = static_cast<int>(std::ceil(2.0 * b.r1_samples / d)) + 1;
      if (sigma_p / d >= min_ratio && need <= taps) {
        b.decimation = d;
        b.taps1 = taps;
      }
    }
    if (b.decimation != 0) {
      break;
    }
  }
  if (b.decimation == 0) {
    throw ScenarioError(fmt::format(
        "RF synthesis: the pulse envelope is {:.2f} samples long (sigma_t * fs; "
        "rf.center_frequency_hz {} Hz, rf.fractional_bandwidth {}, probe.sampling_frequency_hz {} Hz): "
        "expected at least {:.2f} samples (sample faster or narrow the bandwidth)",
        b.sigma_samples, rf.center_frequency_hz, rf.fractional_bandwidth, fs, 2.0 * min_ratio));
  }
  const int d = b.decimation;
  b.rows = kBasebandRows;
  const double r2 = b.r1_samples; // stage 2 has the same σ and support
  b.q_min = static_cast<int>(std::ceil(-r2 / d));
  const int q_max = static_cast<int>(std::floor((d - 1 + r2) / d));
  b.taps2 = q_max - b.q_min + 1;
  // Origin P: the first splat bin of the earliest echo (s = -reach) is >= 0,
  // and so is the first stage-2 tap of output 0.
  b.origin_samples = static_cast<int>(
      std::ceil(std::max(b.r1_samples + b.reach_samples, static_cast<double>(-b.q_min * d))));
  const int last_splat = static_cast<int>(std::floor(
                             (probe.samples - 1 + b.reach_samples - b.r1_samples + b.origin_samples) / d)) +
                         1 + b.taps1 + kSplatAlign; // the aligned window (splat_block)
  const int last_interp = (probe.samples - 1 + b.origin_samples) / d + q_max;
  b.bins = std::max(last_splat, last_interp) + 1;
  b.bins = (b.bins + kSplatAlign - 1) / kSplatAlign * kSplatAlign; // rows start 32-byte aligned
  // Stage-1 grid: Q_l rows per line pitch; the lateral sum at the arc
  // (the widest beam in angle) takes the rows within 2.5 σ_l.
  b.sub_lines = kLateralSubLines;
  const double row_arc_m =
      (probe.convex ? probe.radius_m * probe.line_pitch_rad : probe.line_pitch_m) / b.sub_lines;
  b.lateral_half =
      static_cast<int>(std::ceil(beam_cutoff_sigmas * sigma_of_fwhm(rf.lateral_fwhm_m) / row_arc_m));
  b.grid_rows = (probe.lines - 1) * b.sub_lines + 1 + 2 * b.lateral_half;
  return b;
}

io::ProbeGeometry probe_geometry(const ProbeParams& probe, const RfParams& rf) {
  io::ProbeGeometry g;
  g.convex = probe.convex;
  g.transducer_radius_m = probe.convex ? probe.radius_m : 0.0;
  g.scan_line_pitch = probe.convex ? probe.line_pitch_rad : probe.line_pitch_m;
  g.transmit_frequency_hz = rf.center_frequency_hz;
  g.sampling_frequency_hz = probe.sampling_frequency_hz;
  g.axial_resolution_m = probe.sound_speed_m_per_s / (2.0 * probe.sampling_frequency_hz);
  return g;
}

namespace {
/// splitmix64 of (seed, cell): the seed of one elevation cell's generator.
std::uint64_t cell_seed(std::uint64_t seed, int cell) noexcept {
  std::uint64_t st = seed ^ (0xC311ULL << 48) ^ static_cast<std::uint64_t>(static_cast<std::int64_t>(cell));
  (void)splitmix64(st);
  return splitmix64(st);
}
} // namespace

void RfSimulator::plan_field() {
  const ProbeParams& pr = sc_.probe;
  const RfParams& rf = sc_.rf;
  FieldRegion& f = field_;
  const CrossSection sec = section_for(sc_.phantom, initial_pose(sc_));
  f.ph_M_pl0 = sec.ph_M_pl;
  // Density: scatterers_per_cell per resolution cell (FWHM box), at the
  // densest region's ratio (thinned to each region's density).
  const double cell_m3 = pulse_.axial_fwhm_m * rf.lateral_fwhm_m * rf.elevation_fwhm_m;
  f.max_ratio = 1.0;
  for (const auto& inc : sc_.phantom.inclusions) {
    f.max_ratio = std::max(f.max_ratio, inc.scatterer_density_ratio);
  }
  f.rho = rf.scatterers_per_cell / cell_m3 * f.max_ratio;
  // In-plane generation region (initial section frame): the image sector
  // plus a margin for later lateral probe motion.
  f.r0 = pr.radius_m;
  f.depth = pr.depth_m();
  f.margin = rf.lateral_margin_m + beam_cutoff_sigmas * sigma_of_fwhm(rf.lateral_fwhm_m);
  f.half_angle = std::min(pr.half_aperture_rad(), 0.5 * M_PI);
  const double x_reach = pr.convex ? (f.r0 + f.depth) * std::sin(f.half_angle) + f.margin
                                   : 0.5 * (pr.lines - 1) * pr.line_pitch_m + f.margin;
  f.x_lo = std::max(sec.x_min_m, -x_reach);
  f.x_hi = std::min(sec.x_max_m, x_reach);
  f.y_hi = std::min(sc_.phantom.size_m.y(), f.depth + f.margin);
  f.mean_per_cell = f.rho * (f.x_hi - f.x_lo) * f.y_hi * kElevationCell_m;
  // Cells the phantom spans in the initial section frame's elevation.
  const Eigen::Isometry3d pl0_M_ph = f.ph_M_pl0.inverse();
  double z_lo = std::numeric_limits<double>::infinity();
  double z_hi = -z_lo;
  const Eigen::Vector3d& size = sc_.phantom.size_m;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1) != 0 ? 0.5 * size.x() : -0.5 * size.x(),
                                 (c & 2) != 0 ? size.y() : 0.0,
                                 (c & 4) != 0 ? 0.5 * size.z() : -0.5 * size.z());
    const double z = (pl0_M_ph * corner).z();
    z_lo = std::min(z_lo, z);
    z_hi = std::max(z_hi, z);
  }
  f.cell_lo = static_cast<int>(std::floor(z_lo / kElevationCell_m));
  f.cell_hi = static_cast<int>(std::floor(z_hi / kElevationCell_m)) + 1;
  // Pool: twice the cells an untilted elevation beam reaches (±2.5 σ_e, the
  // deformation margin, one cell of rounding each side), at least 24.
  const double cut_e = beam_cutoff_sigmas * sigma_of_fwhm(rf.elevation_fwhm_m);
  const int reach = static_cast<int>(std::ceil(2.0 * cut_e / kElevationCell_m)) + 3;
  slots_ = std::max(24, 2 * reach);
  slot_capacity_ = static_cast<int>(std::ceil(f.mean_per_cell + 10.0 * std::sqrt(f.mean_per_cell) + 16.0));
  const auto pool = static_cast<std::size_t>(slots_) * static_cast<std::size_t>(slot_capacity_);
  for (auto* v : {&pool_x_, &pool_y_, &pool_z_, &pool_a_}) {
    v->assign(pool, 0.0f);
  }
  slot_cell_.assign(static_cast<std::size_t>(slots_), std::numeric_limits<int>::min());
  slot_count_.assign(static_cast<std::size_t>(slots_), 0);
  slot_stamp_.assign(static_cast<std::size_t>(slots_), 0);
  slot_sub_.assign(static_cast<std::size_t>(slots_) * (kKeyGroups + 1), 0);
  frame_cells_.assign(static_cast<std::size_t>(slots_), FrameCell{});
  sort_key_.assign(static_cast<std::size_t>(slot_capacity_), 0.0);
  sort_index_.assign(static_cast<std::size_t>(slot_capacity_), 0);
  sort_tmp_.assign(static_cast<std::size_t>(slot_capacity_), 0.0f);
}

/// Where a point (x, y) of the initial section frame lies about the initial
/// image (the field's generation and sort key; echo_geometry_body is the per-frame
/// counterpart): range below the face, line coordinate floor-able to a scan
/// line bucket (pitches from the centre line), inside the image + margin,
/// and a fraction < 1 increasing with the range (the key's last term).
RfSimulator::FieldPlace RfSimulator::field_place(const ProbeParams& pr, const FieldRegion& f, double x,
                                                 double y) noexcept {
  if (pr.convex) {
    const double yc = y + f.r0;
    const double r = std::hypot(x, yc);
    const double th = std::atan2(x, yc);
    return {r - f.r0, th / pr.line_pitch_rad,
            !(r > f.r0 + f.depth + f.margin || std::abs(th) > f.half_angle + f.margin / r),
            r / (f.r0 + f.depth + f.margin + 1.0)};
  }
  const double half = 0.5 * (pr.lines - 1) * pr.line_pitch_m;
  return {y, x / pr.line_pitch_m, y <= f.depth + f.margin && std::abs(x) <= half + f.margin,
          y / (f.depth + f.margin + 1.0)};
}

void RfSimulator::realise_cell(int cell, int slot) noexcept {
  const FieldRegion& f = field_;
  const ProbeParams& pr = sc_.probe;
  std::mt19937_64 gen(cell_seed(sc_.rf.seed, cell));
  std::poisson_distribution<long long> count(f.mean_per_cell);
  const long long drawn = std::min<long long>(count(gen), slot_capacity_);
  std::uniform_real_distribution<double> ux(f.x_lo, f.x_hi);
  std::uniform_real_distribution<double> uy(0.0, f.y_hi);
  std::uniform_real_distribution<double> uz(cell * kElevationCell_m, (cell + 1) * kElevationCell_m);
  std::uniform_real_distribution<double> keep(0.0, 1.0);
  std::bernoulli_distribution sign(0.5);
  const std::size_t base = static_cast<std::size_t>(slot) * static_cast<std::size_t>(slot_capacity_);
  int n = 0;
  for (long long i = 0; i < drawn; ++i) {
    // One draw per statement: the order in which a call's arguments are
    // evaluated is unspecified (g++ right to left, clang++ left to right),
    // and drawing inside one constructor call made another speckle with
    // each compiler. This is g++'s order (its realisations unchanged).
    const double z_draw = uz(gen);
    const double y_draw = uy(gen);
    const double x_draw = ux(gen);
    const Eigen::Vector3d p_pl(x_draw, y_draw, z_draw);
    const double u_keep = keep(gen);
    const double a = sign(gen) ? 1.0 : -1.0; // unit magnitude, random sign
    // Inside the image (+ margin) of the initial probe pose?
    const FieldPlace place = field_place(pr, f, p_pl.x(), p_pl.y());
    if (!place.inside) {
      continue;
    }
    const Eigen::Vector3d p_ph = f.ph_M_pl0 * p_pl;
    if (!sc_.phantom.inside(p_ph)) {
      continue;
    }
    const int k = sc_.phantom.region(p_ph);
    const double dens =
        k < 0 ? 1.0 : sc_.phantom.inclusions[static_cast<std::size_t>(k)].scatterer_density_ratio;
    const double ampl =
        k < 0 ? 1.0 : sc_.phantom.inclusions[static_cast<std::size_t>(k)].scatterer_amplitude_ratio;
    if (u_keep >= dens / f.max_ratio) { // thinning to the region's density
      continue;
    }
    const auto at = base + static_cast<std::size_t>(n);
    pool_x_[at] = static_cast<float>(p_ph.x());
    pool_y_[at] = static_cast<float>(p_ph.y());
    pool_z_[at] = static_cast<float>(p_ph.z());
    pool_a_[at] = static_cast<float>(a * ampl);
    // Sort key: range band (kRangeBand_m), then elevation sub-slab, then
    // scan line, then range, so a frame can take each band's sub-slabs its
    // beam reaches as one run, and the splat sweeps all cells' echoes of a
    // band across the grid before the next band (a band's rows of the grid,
    // ~100 kB, stay in cache; with sub-slab first each cell swept the whole
    // 5.6 MB grid again). Range alone within a (band, sub-slab) group, so
    // that consecutive echoes land on other rows, measured slower
    // (BM_RfFramePaper +20 %: the rows' cache lines, not the stores, limit).
    const double band = std::clamp(std::floor(place.range_m / kRangeBand_m), 0.0, kRangeBands - 1.0);
    const double bucket = std::clamp(std::floor(place.line) + 0.5 * kBucketKeys, 0.0, kBucketKeys - 1.0);
    const double sub = std::clamp(std::floor((p_pl.z() / kElevationCell_m - cell) * kSubSlabs), 0.0,
                                  static_cast<double>(kSubSlabs - 1));
    sort_key_[static_cast<std::size_t>(n)] =
        (band * kSubSlabs + sub) * kBucketKeys + bucket + place.key_fraction;
    sort_index_[static_cast<std::size_t>(n)] = static_cast<std::uint32_t>(n);
    ++n;
  }
  const auto idx_end = sort_index_.begin() + n;
  std::sort(sort_index_.begin(), idx_end, [this](std::uint32_t a, std::uint32_t b) {
    return sort_key_[a] < sort_key_[b] || (sort_key_[a] == sort_key_[b] && a < b);
  });
  for (auto* v : {&pool_x_, &pool_y_, &pool_z_, &pool_a_}) {
    for (int i = 0; i < n; ++i) {
      sort_tmp_[static_cast<std::size_t>(i)] = (*v)[base + sort_index_[static_cast<std::size_t>(i)]];
    }
    std::copy_n(sort_tmp_.begin(), n, v->begin() + static_cast<std::ptrdiff_t>(base));
  }
  // (Band, sub-slab) starts of the sorted cell.
  int* starts = slot_sub_.data() + static_cast<std::size_t>(slot) * (kKeyGroups + 1);
  std::fill_n(starts, kKeyGroups + 1, 0);
  for (int i = 0; i < n; ++i) {
    const double key = sort_key_[sort_index_[static_cast<std::size_t>(i)]];
    ++starts[static_cast<int>(std::floor(key / kBucketKeys)) + 1];
  }
  std::partial_sum(starts, starts + kKeyGroups + 1, starts);
  slot_cell_[static_cast<std::size_t>(slot)] = cell;
  slot_count_[static_cast<std::size_t>(slot)] = n;
  ++cells_realised_;
}

int RfSimulator::slot_for(int cell) noexcept {
  int victim = 0;
  for (int s = 0; s < slots_; ++s) {
    const auto su = static_cast<std::size_t>(s);
    if (slot_cell_[su] == cell) {
      slot_stamp_[su] = frame_counter_;
      return s;
    }
    if (slot_stamp_[su] < slot_stamp_[static_cast<std::size_t>(victim)]) {
      victim = s; // least recently used (never one of this frame: stamps are < frame_counter_)
    }
  }
  realise_cell(cell, victim);
  slot_stamp_[static_cast<std::size_t>(victim)] = frame_counter_;
  return victim;
}

Scatterers RfSimulator::cell_scatterers(int cell) {
  const int slot = slot_for(cell);
  const std::size_t base = static_cast<std::size_t>(slot) * static_cast<std::size_t>(slot_capacity_);
  Scatterers out;
  for (int i = 0; i < slot_count_[static_cast<std::size_t>(slot)]; ++i) {
    const std::size_t at = base + static_cast<std::size_t>(i);
    out.push_back(Eigen::Vector3d(pool_x_[at], pool_y_[at], pool_z_[at]), pool_a_[at]);
  }
  return out;
}

RfSimulator::RfSimulator(const Scenario& sc) : sc_(sc) {
  const ProbeParams& pr = sc_.probe;
  const RfParams& rf = sc_.rf;
  pulse_ = pulse_shape(rf, pr.sound_speed_m_per_s);
  const double fs = pr.sampling_frequency_hz;
  bb_ = baseband_plan(rf, pulse_, pr);
  const double w0 = two_pi * rf.center_frequency_hz / fs; // ω0, rad per sample
  const double sig1 = bb_.sigma1_samples;
  // Stage-1 kernel rows: g1(x) e^{i ω0 x}, x = D (t + q/Q) - R1, at offset o
  // < kSplatAlign bins in an aligned window of taps1 + kSplatAlign bins
  // (row o (Q + 1) + q; splat_block).
  const auto width = 2 * static_cast<std::size_t>(bb_.taps1 + kSplatAlign);
  splat_a_.assign(static_cast<std::size_t>(kSplatAlign * (bb_.rows + 1)) * width, 0.0f);
  for (int o = 0; o < kSplatAlign; ++o) {
    for (int q = 0; q <= bb_.rows; ++q) {
      for (int t = 0; t < bb_.taps1; ++t) {
        const double x = bb_.decimation * (t + static_cast<double>(q) / bb_.rows) - bb_.r1_samples;
        const double g = std::exp(-x * x / (2.0 * sig1 * sig1));
        const std::size_t at =
            static_cast<std::size_t>(o * (bb_.rows + 1) + q) * width + 2 * static_cast<std::size_t>(o + t);
        splat_a_[at] = static_cast<float>(g * std::cos(w0 * x));
        splat_a_[at + 1] = static_cast<float>(g * std::sin(w0 * x));
      }
    }
  }
  // Stage-2 taps per output phase p: N g2(x) e^{i ω0 x}, x = p - D q,
  // q = q_min + t; N = D σ / (sqrt(2π) σ1 σ2) makes the cascade env(n - s).
  const double sig = bb_.sigma_samples;
  const double norm = bb_.decimation * sig / (std::sqrt(two_pi) * sig1 * sig1);
  interp_re_.assign(static_cast<std::size_t>(bb_.decimation) * static_cast<std::size_t>(bb_.taps2), 0.0f);
  interp_im_.assign(interp_re_.size(), 0.0f);
  for (int ph = 0; ph < bb_.decimation; ++ph) {
    for (int t = 0; t < bb_.taps2; ++t) {
      const double x = ph - bb_.decimation * static_cast<double>(bb_.q_min + t);
      const double g = norm * std::exp(-x * x / (2.0 * sig1 * sig1));
      const std::size_t at =
          static_cast<std::size_t>(ph) * static_cast<std::size_t>(bb_.taps2) + static_cast<std::size_t>(t);
      interp_re_[at] = static_cast<float>(g * std::cos(w0 * x));
      interp_im_[at] = static_cast<float>(g * std::sin(w0 * x));
    }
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

  const auto bins = static_cast<std::size_t>(bb_.bins);
  // 32-byte aligned rows (splat_block): 8 floats of slack for the offset.
  grid_.assign(kRfParts * static_cast<std::size_t>(bb_.grid_rows) * 2 * bins + 8, 0.0f);
  grid_off_ = (32 - reinterpret_cast<std::uintptr_t>(grid_.data()) % 32) % 32 / sizeof(float);
  // Lateral weights of the grid's rows t = 0..T from a line, per bin j:
  // w_lat(r_j t h), r_j the range of the bin's sample D j - P (at least the
  // arc's), zero beyond 2.5 σ_l (the same cut as the elevation's).
  {
    const double sig_l = sigma_of_fwhm(rf.lateral_fwhm_m);
    const double cut_l = beam_cutoff_sigmas * sig_l;
    const double h = (pr.convex ? pr.line_pitch_rad : pr.line_pitch_m) / bb_.sub_lines;
    const int half = bb_.lateral_half;
    const auto taps = static_cast<std::size_t>(half) + 1;
    lat_w_.assign(taps * 2 * bins, 0.0f);
    lat_bins_.assign(taps, 0);
    for (int t = 0; t <= half; ++t) {
      for (std::size_t j = 0; j < bins; ++j) {
        const double n = std::max(0.0, static_cast<double>(bb_.decimation) * static_cast<double>(j) -
                                           static_cast<double>(bb_.origin_samples));
        // Lateral distance of tap t: the arc length r_j t h (convex), t h (linear).
        const double s_m =
            pr.convex ? (pr.radius_m + n * pr.sound_speed_m_per_s / (2.0 * fs)) * t * h : t * h;
        if (s_m > cut_l) {
          break; // r_j grows with j: the tap is cut for every later bin too
        }
        const auto w = static_cast<float>(std::exp(-s_m * s_m / (2.0 * sig_l * sig_l)));
        const std::size_t at = static_cast<std::size_t>(t) * 2 * bins + 2 * j;
        lat_w_[at] = w;
        lat_w_[at + 1] = w;
        lat_bins_[static_cast<std::size_t>(t)] = static_cast<int>(j) + 1;
      }
    }
  }
  parts_.resize(kRfParts);
  for (Part& w : parts_) {
    for (auto* v : {&w.b_x, &w.b_y, &w.b_z, &w.b_are, &w.b_aim, &w.b_w0, &w.b_w1, &w.b_ax, &w.b_ay}) {
      v->assign(block_, 0.0f);
    }
    for (auto* v : {&w.b_col, &w.b_row, &w.b_grow, &w.b_elem}) {
      v->assign(block_, 0);
    }
    w.touched_lo = bb_.bins; // nothing touched yet
    w.touched_hi = 0;
    w.lateral.assign(2 * bins, 0.0f);
    w.beta_re.assign(bins, 0.0f);
    w.beta_im.assign(bins, 0.0f);
    w.phase_out.assign(bins, 0.0f);
    w.line_out.assign(static_cast<std::size_t>(pr.samples), 0.0f);
  }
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
  // FEM workspace for the largest section of the block (its diagonal).
  const double diag = std::hypot(sc_.phantom.size_m.x(), sc_.phantom.size_m.z());
  const Mesh big = make_mesh(0.0, diag, sc_.phantom.size_m.y(), sc_.fem.element_size_m);
  u_nodes_ = Eigen::VectorXd::Zero(Eigen::Index{2} * (big.nx + 2) * (big.ny + 2));
  u_nodes_f_.assign(static_cast<std::size_t>(u_nodes_.size()), 0.0f);
  u_elem_f_.assign(static_cast<std::size_t>(kElementFloats) * static_cast<std::size_t>(big.nx + 2) *
                       static_cast<std::size_t>(big.ny + 2),
                   0.0f);
  plan_field();
  pl0_M_ph_ = field_.ph_M_pl0.inverse();
  frame_runs_.assign(static_cast<std::size_t>(slots_) * static_cast<std::size_t>(kRangeBands) + 1, Run{});
}

void RfSimulator::set_scatterers(Scatterers s) {
  // Elevation cells: a stable sort by cell keeps each cell's (line, range)
  // order; a frame then takes the one contiguous run of cells its beam can reach.
  const std::size_t n = s.size();
  std::vector<int> cell(n);
  int lo = 0;
  int hi = -1;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p_pl0 = pl0_M_ph_ * Eigen::Vector3d(s.x_m[i], s.y_m[i], s.z_m[i]);
    cell[i] = static_cast<int>(std::floor(p_pl0.z() / kElevationCell_m));
    lo = i == 0 ? cell[i] : std::min(lo, cell[i]);
    hi = i == 0 ? cell[i] : std::max(hi, cell[i]);
  }
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return cell[a] < cell[b]; });
  Scatterers sorted;
  for (auto* v : {&sorted.x_m, &sorted.y_m, &sorted.z_m, &sorted.amplitude}) {
    v->reserve(n);
  }
  cell_first_ = lo;
  const int span = hi - lo + 2;
  cell_start_.assign(static_cast<std::size_t>(span), 0);
  for (const std::size_t i : order) {
    sorted.x_m.push_back(s.x_m[i]);
    sorted.y_m.push_back(s.y_m[i]);
    sorted.z_m.push_back(s.z_m[i]);
    sorted.amplitude.push_back(s.amplitude[i]);
    const int c = cell[i] - lo + 1;
    ++cell_start_[static_cast<std::size_t>(c)];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  scat_ = std::move(sorted);
  explicit_ = true;
}

io::RfFrame RfSimulator::make_frame() const {
  return io::RfFrame(probe_geometry(sc_.probe, sc_.rf), sc_.probe.lines, sc_.probe.samples);
}

bool RfSimulator::synthesize(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp, double t_s,
                             std::uint64_t frame_id, io::RfFrame& out) noexcept {
  if (!prepare_frame(solution, ph_M_cp, t_s, frame_id, out)) {
    return false;
  }
  for (int p = 0; p < kRfParts; ++p) {
    splat_part(p);
  }
  for (int p = 0; p < kRfParts; ++p) {
    finish_part(p, out);
  }
  return true;
}

std::size_t RfSimulator::last_frame_scatterers() const noexcept {
  std::size_t n = 0;
  for (const Part& w : parts_) {
    n += w.processed;
  }
  return n;
}

float* RfSimulator::part_grid(int part) noexcept {
  return grid_.data() + grid_off_ +
         static_cast<std::size_t>(part) * static_cast<std::size_t>(bb_.grid_rows) * 2 *
             static_cast<std::size_t>(bb_.bins);
}

RfSimulator::LineRange RfSimulator::grid_rows_of(LineRange lines) const noexcept {
  if (lines.last <= lines.first) {
    return {0, 0};
  }
  // Line k sits on row k Q_l + T and reads rows k Q_l .. k Q_l + 2 T.
  return {lines.first * bb_.sub_lines, (lines.last - 1) * bb_.sub_lines + 2 * bb_.lateral_half + 1};
}

RfSimulator::LineRange RfSimulator::part_lines(int part) const noexcept {
  const int lines = sc_.probe.lines;
  const int each = (lines + kRfParts - 1) / kRfParts;
  return {std::min(lines, part * each), std::min(lines, (part + 1) * each)};
}

void RfSimulator::clear_rows(LineRange rows) noexcept {
  const auto row_stride = 2 * static_cast<std::size_t>(bb_.bins);
  for (int p = 0; p < kRfParts; ++p) {
    const Part& w = parts_[static_cast<std::size_t>(p)];
    const int lo = std::max(0, w.touched_lo);
    const int hi = std::min(bb_.bins, w.touched_hi);
    if (lo >= hi) {
      continue;
    }
    float* g = part_grid(p);
    for (int r = rows.first; r < rows.last; ++r) {
      std::fill_n(g + static_cast<std::size_t>(r) * row_stride + 2 * static_cast<std::size_t>(lo),
                  2 * static_cast<std::size_t>(hi - lo), 0.0f);
    }
  }
}

void RfSimulator::process(Part& w, float* grid, const float* sx, const float* sy, const float* sz,
                          const float* sa, std::size_t count) noexcept {
  w.processed += count;
  const auto row_stride = 2 * static_cast<std::size_t>(bb_.bins);
  const SplatBlock blk{w.b_are.data(), w.b_aim.data(), w.b_w0.data(),  w.b_w1.data(),
                       w.b_col.data(), w.b_row.data(), w.b_grow.data()};
  const float* uel = u_elem_f_.data();
  for (std::size_t off = 0; off < count; off += block_) {
    const int m = static_cast<int>(std::min<std::size_t>(block_, count - off));
    // Phase A (element lookups): deformed scatterer in the probe frame.
    to_probe_frame(m, to_probe_, sx + off, sy + off, sz + off, uel, w.b_elem.data(), w.b_ax.data(),
                   w.b_ay.data(), w.b_x.data(), w.b_y.data(), w.b_z.data());
    // Phase B (element-wise, auto-vectorised): echo bin, phase, grid row,
    // weights, and the bins the block's echoes reach.
    BinRange touched{w.touched_lo, w.touched_hi};
    (sc_.probe.convex ? echo_geometry_convex : echo_geometry_linear)(
        m, echo_, w.b_x.data(), w.b_y.data(), w.b_z.data(), sa + off, w.b_are.data(), w.b_aim.data(),
        w.b_w0.data(), w.b_w1.data(), w.b_col.data(), w.b_row.data(), w.b_grow.data(), touched);
    w.touched_lo = touched.lo;
    w.touched_hi = touched.hi;
    // Phase C (stage 1): splat into the two grid rows of each echo.
    if (bb_.taps1 == 8) {
      splat_block8(m, row_stride, splat_a_.data(), blk, grid);
    } else {
      splat_block16(m, row_stride, splat_a_.data(), blk, grid);
    }
  }
}

void RfSimulator::splat_part(int part) noexcept {
  if (part < 0 || part >= kRfParts) {
    return;
  }
  Part& w = parts_[static_cast<std::size_t>(part)];
  w.processed = 0;
  float* grid = part_grid(part);
  const float* xs = explicit_ ? scat_.x_m.data() : pool_x_.data();
  const float* ys = explicit_ ? scat_.y_m.data() : pool_y_.data();
  const float* zs = explicit_ ? scat_.z_m.data() : pool_z_.data();
  const float* as = explicit_ ? scat_.amplitude.data() : pool_a_.data();
  // Part p takes the p-th share of the frame's scatterers in run order (a
  // fixed split, whatever the threads): the runs go band by band, so part 0
  // takes the nearer ranges and part 1 the deeper ones, and each part's grid
  // holds echoes in about its share of the bins only (finish_part reads and
  // clears no more of it).
  const std::size_t from = frame_scatterers_ * static_cast<std::size_t>(part) / kRfParts;
  const std::size_t to = frame_scatterers_ * static_cast<std::size_t>(part + 1) / kRfParts;
  const auto share = [&](int i) {
    const Run& r = frame_runs_[static_cast<std::size_t>(i)];
    const std::size_t a = r.before;
    const std::size_t lo = std::clamp(from, a, a + r.count);
    const std::size_t hi = std::clamp(to, a, a + r.count);
    return Run{r.first + (lo - a), hi - lo};
  };
  for (int i = 0; i < frame_run_count_; ++i) {
    const Run mine = share(i);
    if (mine.count == 0) {
      continue;
    }
    // The next run's share of the four streams while this one is worked on:
    // a run is a few hundred scatterers of one (band, cell), too short for the
    // hardware prefetcher (perf: phase A's time was its first loads of x, y, z).
    if (i + 1 < frame_run_count_) {
      const Run next = share(i + 1);
      const std::size_t n = std::min(next.count, kPrefetchScatterers);
      for (std::size_t k = 0; k < n; k += 16) { // 16 floats: one 64-byte line
        __builtin_prefetch(xs + next.first + k);
        __builtin_prefetch(ys + next.first + k);
        __builtin_prefetch(zs + next.first + k);
        __builtin_prefetch(as + next.first + k);
      }
    }
    process(w, grid, xs + mine.first, ys + mine.first, zs + mine.first, as + mine.first, mine.count);
  }
}

bool RfSimulator::prepare_frame(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp, double t_s,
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
  // grid_ is zero here but for the rows both parts' lines read, in the
  // bins the parts' echoes reached: the constructor zeroes it,
  // finish_part(p) clears the rows only its lines read once it is past them
  // (while they are in cache), and the shared ones are cleared here
  // (finish_part may run concurrently).
  {
    static_assert(kRfParts == 2, "one band of grid rows shared by the two parts' lines");
    const LineRange r0 = grid_rows_of(part_lines(0));
    const LineRange r1 = grid_rows_of(part_lines(1));
    clear_rows({r1.first, std::max(r1.first, r0.last)});
    for (Part& w : parts_) {
      w.touched_lo = bb_.bins;
      w.touched_hi = 0;
    }
  }

  const auto r0 = static_cast<float>(pr.radius_m);
  const auto samples_per_m = static_cast<float>(2.0 * pr.sampling_frequency_hz / pr.sound_speed_m_per_s);
  const auto pitch = static_cast<float>(pr.convex ? pr.line_pitch_rad : pr.line_pitch_m);
  const auto mid = static_cast<float>(0.5 * (pr.lines - 1));
  const auto sig_e = static_cast<float>(sigma_of_fwhm(rf.elevation_fwhm_m));
  const float inv_2se2 = 1.0f / (2.0f * sig_e * sig_e);
  const float cut_e = static_cast<float>(beam_cutoff_sigmas) * sig_e;
  const auto s_lo = static_cast<float>(-bb_.reach_samples);
  const auto s_hi = static_cast<float>(pr.samples - 1 + bb_.reach_samples);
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
  // The field element-major (to_probe_frame): element (ex, ey)'s four nodes'
  // ux, then their uy, from the nodal dofs (ux, uy interleaved, node (ex, ey)
  // at 2 (ey (nx + 1) + ex)).
  for (int ey = 0; ey < ny; ++ey) {
    for (int ex = 0; ex < nx; ++ex) {
      const std::size_t i00 = 2 * (static_cast<std::size_t>(ey) * static_cast<std::size_t>(nx + 1) +
                                   static_cast<std::size_t>(ex));
      const std::size_t i01 = i00 + 2 * static_cast<std::size_t>(nx + 1);
      float* e = u_elem_f_.data() +
                 static_cast<std::size_t>(kElementFloats) * static_cast<std::size_t>(ey * nx + ex);
      const std::size_t node[4] = {i00, i00 + 2, i01, i01 + 2};
      for (int c = 0; c < 4; ++c) {
        e[c] = u_nodes_f_[node[c]];
        e[4 + c] = u_nodes_f_[node[c] + 1];
      }
    }
  }
  const auto phase_per_sample =
      static_cast<float>(two_pi * rf.center_frequency_hz / pr.sampling_frequency_hz); // ω0
  ToProbeParams& ap = to_probe_;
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
  echo_ = EchoParams{inv_2se2,
                     r0,
                     samples_per_m,
                     cut_e,
                     s_lo,
                     s_hi,
                     phase_per_sample,
                     scale,
                     static_cast<float>(bb_.origin_samples - bb_.r1_samples),
                     1.0f / static_cast<float>(bb_.decimation),
                     static_cast<float>(bb_.decimation),
                     static_cast<float>(bb_.rows),
                     static_cast<float>(bb_.sub_lines) / pitch,
                     mid * static_cast<float>(bb_.sub_lines) + static_cast<float>(bb_.lateral_half),
                     bb_.grid_rows - 2,
                     bb_.taps1 + kSplatAlign};
  // The elevation cells the beam can reach: the corners of the box
  // |x| <= X, -R <= y <= depth + reach, |z| <= cut_e in cp, expressed in the
  // initial section frame, plus the largest in-plane displacement where the
  // section is not parallel to it.
  ++frame_counter_;
  float u_max = 0.0f;
  for (int i = 0; i < dofs; ++i) {
    u_max = std::max(u_max, std::abs(u_nodes_f_[static_cast<std::size_t>(i)]));
  }
  const Eigen::Isometry3d pl0_M_cp = pl0_M_ph_ * ph_M_cp;
  const Eigen::Matrix3d pl0_R_pl = (pl0_M_ph_ * ph_M_pl).linear();
  const double reach_m = pr.depth_m() + static_cast<double>(bb_.reach_samples) / samples_per_m;
  // Linear: the lines' span plus the lateral beam's cut, from the face up by the pulse's reach.
  const double x_box = pr.convex ? pr.radius_m + reach_m
                                 : 0.5 * (pr.lines - 1) * pr.line_pitch_m +
                                       beam_cutoff_sigmas * sigma_of_fwhm(rf.lateral_fwhm_m);
  const double y_box = pr.convex ? pr.radius_m : static_cast<double>(bb_.reach_samples) / samples_per_m;
  double z_lo = std::numeric_limits<double>::infinity();
  double z_hi = -z_lo;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1) != 0 ? x_box : -x_box, (c & 2) != 0 ? reach_m : -y_box,
                                 (c & 4) != 0 ? cut_e : -cut_e);
    const double z = (pl0_M_cp * corner).z();
    z_lo = std::min(z_lo, z);
    z_hi = std::max(z_hi, z);
  }
  const double margin = u_max * pl0_R_pl.row(2).head<2>().norm();
  int c_lo = static_cast<int>(std::floor((z_lo - margin) / kElevationCell_m));
  int c_hi = static_cast<int>(std::floor((z_hi + margin) / kElevationCell_m)) + 1; // exclusive

  frame_run_count_ = 0;
  if (explicit_) {
    const auto cells = static_cast<int>(cell_start_.size()) - 1;
    const int e_lo = std::clamp(c_lo - cell_first_, 0, cells);
    const int e_hi = std::clamp(c_hi - cell_first_, e_lo, cells);
    const std::size_t first = cell_start_[static_cast<std::size_t>(e_lo)];
    frame_runs_[0] = Run{first, cell_start_[static_cast<std::size_t>(e_hi)] - first};
    frame_run_count_ = 1;
  } else {
    // The field: cells inside the phantom, at most the pool's size (a beam
    // tilted so far that it needs more keeps the central ones, counted).
    c_lo = std::max(c_lo, field_.cell_lo);
    c_hi = std::max(c_lo, std::min(c_hi, field_.cell_hi));
    if (c_hi - c_lo > slots_) {
      const int extra = c_hi - c_lo - slots_;
      cells_dropped_ += extra;
      c_lo += extra / 2;
      c_hi = c_lo + slots_;
    }
    // Within a cell, only the elevation sub-slabs that overlap the reach
    // [z_lo - margin, z_hi + margin] (their scatterers are the only ones
    // the beam weighs; the others would add zeros).
    const double sub_m = kElevationCell_m / kSubSlabs;
    int cells = 0;
    for (int c = c_lo; c < c_hi; ++c) {
      const int slot = slot_for(c);
      const double z0 = c * kElevationCell_m;
      constexpr double slack = 1e-6; // sub-slabs, against round-off at a boundary
      const int sub_lo =
          std::clamp(static_cast<int>(std::floor((z_lo - margin - z0) / sub_m - slack)), 0, kSubSlabs);
      const int sub_hi = std::clamp(static_cast<int>(std::floor((z_hi + margin - z0) / sub_m + slack)) + 1,
                                    sub_lo, kSubSlabs);
      frame_cells_[static_cast<std::size_t>(cells++)] = FrameCell{slot, sub_lo, sub_hi};
    }
    // Runs band by band across the cells (each band's rows of the grid
    // stay in cache while all cells add to them), each the cell's
    // sub-slabs [sub_lo, sub_hi) of the band.
    for (int band = 0; band < static_cast<int>(kRangeBands); ++band) {
      for (int i = 0; i < cells; ++i) {
        const FrameCell& fc = frame_cells_[static_cast<std::size_t>(i)];
        const int* starts = slot_sub_.data() + static_cast<std::size_t>(fc.slot) * (kKeyGroups + 1);
        const int lo = starts[band * kSubSlabs + fc.sub_lo];
        const int hi = starts[band * kSubSlabs + fc.sub_hi];
        if (hi > lo) {
          frame_runs_[static_cast<std::size_t>(frame_run_count_++)] =
              Run{static_cast<std::size_t>(fc.slot) * static_cast<std::size_t>(slot_capacity_) +
                      static_cast<std::size_t>(lo),
                  static_cast<std::size_t>(hi - lo)};
        }
      }
    }
  }
  frame_scatterers_ = 0;
  for (int i = 0; i < frame_run_count_; ++i) {
    Run& r = frame_runs_[static_cast<std::size_t>(i)];
    r.before = frame_scatterers_;
    frame_scatterers_ += r.count;
  }
  // Stage 2's noise: the table holds two frames of N(0,1); a random start in
  // the first frame's span makes each frame's noise a fresh, unwrapped window.
  noise_start_ = splitmix64(rng_state_) % out.size();
  out.timestamp_s = t_s;
  out.frame_id = frame_id;
  out.geometry = probe_geometry(pr, rf);
  return true;
}

void RfSimulator::finish_part(int part, io::RfFrame& out) noexcept {
  const ProbeParams& pr = sc_.probe;
  if (part < 0 || part >= kRfParts || out.lines != pr.lines || out.samples != pr.samples) {
    return;
  }
  Part& w = parts_[static_cast<std::size_t>(part)];
  const LineRange lines = part_lines(part);
  // Per line: the lateral sum over both parts' grids (β), then stage 2,
  // RF[n] = Σ_j Re{β_j h2(n - t_j)} by output phase, + noise, int16.
  const auto row_stride = 2 * static_cast<std::size_t>(bb_.bins);
  const int dec = bb_.decimation;
  const int origin = bb_.origin_samples;
  const int q_l = bb_.sub_lines;
  // The rows only this part's lines read (cleared once passed); the others
  // are prepare_frame's to clear.
  static_assert(kRfParts == 2, "one other part");
  const LineRange mine = grid_rows_of(lines);
  const LineRange other = grid_rows_of(part_lines(1 - part));
  const int own_lo = part == 0 ? mine.first : std::max(mine.first, other.last);
  const int own_hi = part == 0 ? std::min(mine.last, other.first) : mine.last;
  float* g0 = part_grid(0);
  float* g1 = part_grid(1);
  // A line's floats [0, 2 J) in segments by the grids that hold echoes there
  // (the parts' touched bins; the rest of a grid is zero): none, g0 or g1
  // alone, or both. Reading only those keeps the same sums (a zero grid adds
  // exact zeros) and reads about one grid instead of two.
  struct Segment {
    int lo, hi;
    bool in0, in1;
  };
  std::array<Segment, 5> seg{};
  int segments = 0;
  {
    const int floats = 2 * bb_.bins;
    const auto ext = [&](int p) {
      const Part& q = parts_[static_cast<std::size_t>(p)];
      const int lo = std::clamp(2 * q.touched_lo, 0, floats);
      return LineRange{lo, std::clamp(2 * q.touched_hi, lo, floats)};
    };
    const LineRange e0 = ext(0);
    const LineRange e1 = ext(1);
    std::array<int, 6> cuts{0, floats, e0.first, e0.last, e1.first, e1.last};
    std::sort(cuts.begin(), cuts.end());
    for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
      const int lo = cuts[c];
      const int hi = cuts[c + 1];
      if (lo < hi) {
        seg[static_cast<std::size_t>(segments++)] =
            Segment{lo, hi, e0.first <= lo && hi <= e0.last, e1.first <= lo && hi <= e1.last};
      }
    }
  }
  for (int k = lines.first; k < lines.last; ++k) {
    const std::size_t centre = static_cast<std::size_t>(k * q_l + bb_.lateral_half) * row_stride;
    for (int s_i = 0; s_i < segments; ++s_i) {
      const Segment& sg = seg[static_cast<std::size_t>(s_i)];
      if (sg.in0 && sg.in1) {
        lateral_sum2(sg.lo, sg.hi, 2 * bb_.bins, bb_.lateral_half, row_stride, lat_w_.data(),
                     lat_bins_.data(), g0 + centre, g1 + centre, w.lateral.data());
      } else if (sg.in0 || sg.in1) {
        lateral_sum1(sg.lo, sg.hi, 2 * bb_.bins, bb_.lateral_half, row_stride, lat_w_.data(),
                     lat_bins_.data(), (sg.in0 ? g0 : g1) + centre, w.lateral.data());
      } else {
        std::fill(w.lateral.begin() + sg.lo, w.lateral.begin() + sg.hi, 0.0f);
      }
    }
    for (int j = 0; j < bb_.bins; ++j) {
      const auto re = 2 * static_cast<std::size_t>(j);
      w.beta_re[static_cast<std::size_t>(j)] = w.lateral[re];
      w.beta_im[static_cast<std::size_t>(j)] = w.lateral[re + 1];
    }
    // Rows below the next line's first are done: clear this part's own.
    const int c_lo = std::max(own_lo, k * q_l);
    const int c_hi = k + 1 == lines.last ? own_hi : std::min(own_hi, (k + 1) * q_l);
    if (c_lo < c_hi) {
      clear_rows({c_lo, c_hi});
    }
    float* y = w.line_out.data();
    for (int ph = 0; ph < dec; ++ph) {
      // Outputs n = D mi + ph - P in [0, samples): mi in [m_lo, m_hi].
      const int m_lo = (origin - ph + dec - 1) / dec;
      const int m_hi = (pr.samples - 1 + origin - ph) / dec;
      const int count = m_hi - m_lo + 1;
      if (count <= 0) {
        continue;
      }
      const int first_bin = m_lo + bb_.q_min;
      const auto first = static_cast<std::size_t>(first_bin);
      const std::size_t taps_at = static_cast<std::size_t>(ph) * static_cast<std::size_t>(bb_.taps2);
      interpolate_phase(count, bb_.taps2, interp_re_.data() + taps_at, interp_im_.data() + taps_at,
                        w.beta_re.data() + first, w.beta_im.data() + first, w.phase_out.data());
      for (int i = 0; i < count; ++i) {
        y[dec * (m_lo + i) + ph - origin] = w.phase_out[static_cast<std::size_t>(i)];
      }
    }
    const std::size_t line_at = static_cast<std::size_t>(k) * static_cast<std::size_t>(pr.samples);
    add_noise_quantize(pr.samples, y, noise_sigma_.data(), noise_table_.data() + noise_start_ + line_at,
                       out.data.data() + line_at);
  }
}

} // namespace palpa::sim
