#include "palpa/elasto/estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "palpa/elasto/lag_search.hpp"
#include "palpa/elasto/ncc_kernel.hpp"
#include "palpa/elasto/robust.hpp"

namespace palpa::elasto {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// 2-D kernel: at most 2 * 4 + 1 scan lines pooled (pool_half_lines <= 4).
constexpr int kMaxPoolHalf = 4;
constexpr int kMaxPoolLines = 2 * kMaxPoolHalf + 1;
// Scan lines the plain estimator searches together, window by window (without pooling).
constexpr int kInterleave = 2;
// Largest |prestretch_strain| accepted (a physical bound, not a tunable).
constexpr double kMaxPrestretch = 0.5;
// Pass 1 of the two-pass estimate searches the prestretch when fewer than this fraction
// of its unstretched estimates are valid, over +-kPrestretchSearchStep .. +-steps * step.
// The step is what a 2 mm window at 15 MHz / 80 MHz tolerates (a residual drift of about a
// sample across it); the range covers the strains of freehand and robotic palpation.
constexpr double kMinCoarseValid = 0.5;
constexpr double kPrestretchSearchStep = 0.005;
constexpr int kPrestretchSearchSteps = 10;

[[noreturn]] void bad(const std::string& key, double value, const std::string& expected) {
  throw std::invalid_argument("elasto::EstimatorParams: " + key + " = " + std::to_string(value) +
                              ", expected " + expected);
}

std::size_t idx(int i) {
  return static_cast<std::size_t>(i);
}

void resize_map(io::FloatMap& m, const io::ProbeGeometry& g, int lines, int samples, double offset_line,
                double offset_sample, double spacing_sample) noexcept {
  m.geometry = g;
  m.lines = lines;
  m.samples = samples;
  // Within the capacity reserved by the Workspace constructor: no allocation.
  m.data.resize(static_cast<std::size_t>(lines) * static_cast<std::size_t>(samples));
  m.offset[0] = offset_line;
  m.offset[1] = offset_sample;
  m.spacing[0] = 1.0;
  m.spacing[1] = spacing_sample;
}

/// rho(k, lag0 + l), l = 0..7, for the pre window starting at sample a.
struct PeakSearch {
  // Pre and post lines as float (post zero outside the frame), indexed by absolute sample;
  // `lines` of them when the NCC is pooled over neighbouring scan lines (2-D kernel).
  const float* x[kMaxPoolLines]{};
  const float* y[kMaxPoolLines]{};
  int lines = 1;
  int n = 0; // window length
  int max_steps = 0;
  NccCross8 cross{}; // single line: the cross terms of the last block evaluated

  /// c[l] = q(lag0 + l); returns the index of the first maximum.
  int block(int a, int lag0, float* c) noexcept {
    if (lines == 1) {
      return ncc_block8_peak(x[0] + a, y[0] + a + lag0, n, c, &cross); // rho |rho|, 8 lags
    }
    const float* xs[kMaxPoolLines];
    const float* ys[kMaxPoolLines];
    for (int i = 0; i < lines; ++i) {
      xs[i] = x[i] + a;
      ys[i] = y[i] + a + lag0;
    }
    ncc_block8_pooled(xs, ys, lines, n, c);
    return detail::argmax8(c);
  }

  /// The block at lag0_c evaluated after the last block(a, lag0, c), exact on the lanes
  /// the two blocks share (single line: from the last block's cross terms).
  void rebase(int a, int lag0, int lag0_c, float* c) noexcept {
    if (lines == 1) {
      ncc_block8_rebase(cross, lag0_c - lag0, y[0] + a + lag0_c, n, c);
      return;
    }
    (void)block(a, lag0_c, c);
  }
};

// Checks at entry of estimate() (always on).
Status check_inputs(const EstimatorParams& p, const Workspace& ws, const io::RfFrame& pre,
                    const io::RfFrame& post, const Region& roi, double prestretch_strain) noexcept {
  const Grid& g = ws.grid();
  if (pre.lines != post.lines || pre.samples != post.samples || pre.lines != ws.lines() ||
      pre.samples != g.samples || pre.data.size() != pre.size() || post.data.size() != post.size()) {
    return Status::size_mismatch;
  }
  if (!(pre.geometry == post.geometry) || !(pre.geometry == ws.geometry())) {
    return Status::geometry_mismatch;
  }
  if (roi.line0 < 0 || roi.lines < 1 || roi.line0 + roi.lines > pre.lines || roi.sample0 < 0 ||
      roi.samples < 1 || roi.sample0 + roi.samples > pre.samples) {
    return Status::roi_outside_frame;
  }
  if (!(std::abs(prestretch_strain) <= kMaxPrestretch)) {
    return Status::prestretch_out_of_range;
  }
  if (p.method == Method::robust && p.max_lateral_lines != ws.max_lateral_lines()) {
    return Status::lateral_out_of_range;
  }
  return Status::ok;
}

} // namespace

const char* to_string(Status s) noexcept {
  switch (s) {
  case Status::ok: return "ok";
  case Status::size_mismatch: return "pre and post frames differ in size (or from the workspace)";
  case Status::geometry_mismatch:
    return "pre and post frames differ in probe geometry (or from the workspace)";
  case Status::roi_outside_frame: return "ROI lies (partly) outside the frame";
  case Status::roi_too_small: return "ROI contains no strain grid point";
  case Status::prestretch_out_of_range: return "prestretch strain outside [-0.5, 0.5]";
  case Status::lateral_out_of_range: return "max_lateral_lines differs from the workspace's (robust method)";
  }
  return "unknown status";
}

const char* to_string(Method m) noexcept {
  return m == Method::robust ? "robust" : "plain";
}

Grid Grid::make(const EstimatorParams& p, const io::ProbeGeometry& geo, int samples) {
  const double ar = geo.axial_resolution_m;
  if (!(ar > 0.0) || !std::isfinite(ar)) {
    bad("geometry.axial_resolution_m", ar, "> 0");
  }
  if (!(p.window_length_m > 0.0)) {
    bad("window_length_m", p.window_length_m, "> 0");
  }
  if (!(p.window_overlap >= 0.0 && p.window_overlap < 1.0)) {
    bad("window_overlap", p.window_overlap, "in [0, 1)");
  }
  if (!(p.strain_kernel_length_m > 0.0)) {
    bad("strain_kernel_length_m", p.strain_kernel_length_m, "> 0");
  }
  if (!(p.max_displacement_m > 0.0)) {
    bad("max_displacement_m", p.max_displacement_m, "> 0");
  }
  if (!(p.min_correlation >= -1.0 && p.min_correlation < 1.0)) {
    bad("min_correlation", p.min_correlation, "in [-1, 1)");
  }
  if (p.max_guided_steps < 0) {
    bad("max_guided_steps", p.max_guided_steps, ">= 0");
  }
  if (p.method != Method::plain && p.method != Method::robust) {
    bad("method", static_cast<double>(p.method), "plain (0) or robust (1)");
  }
  if (p.max_lateral_lines < 0 || p.max_lateral_lines > kMaxLateralLines) {
    bad("max_lateral_lines", p.max_lateral_lines, "in [0, " + std::to_string(kMaxLateralLines) + "]");
  }
  if (!(p.regularisation_axial >= 0.0 && p.regularisation_axial <= 1e4)) {
    bad("regularisation_axial", p.regularisation_axial, "in [0, 1e4]");
  }
  if (!(p.regularisation_lateral >= 0.0 && p.regularisation_lateral <= 1e4)) {
    bad("regularisation_lateral", p.regularisation_lateral, "in [0, 1e4]");
  }
  if (!(p.regularisation_curvature >= 0.0 && p.regularisation_curvature <= 1e6)) {
    bad("regularisation_curvature", p.regularisation_curvature, "in [0, 1e6]");
  }
  if (!(p.robust_scale_samples > 0.0 && p.robust_scale_samples <= 1e3)) {
    bad("robust_scale_samples", p.robust_scale_samples, "in (0, 1e3]");
  }
  if (p.robust_iterations < 1 || p.robust_iterations > 10) {
    bad("robust_iterations", p.robust_iterations, "in [1, 10]");
  }
  if (p.relaxation_sweeps < 1 || p.relaxation_sweeps > 10) {
    bad("relaxation_sweeps", p.relaxation_sweeps, "in [1, 10]");
  }
  if (!(p.robust_min_correlation >= -1.0 && p.robust_min_correlation < 1.0)) {
    bad("robust_min_correlation", p.robust_min_correlation, "in [-1, 1)");
  }
  Grid g;
  g.samples = samples;
  const double n_exact = p.window_length_m / ar;
  g.window_samples = std::max(kLagBlock, static_cast<int>(std::lround(n_exact / kLagBlock)) *
                                             kLagBlock); // N, a multiple of the SIMD width
  g.step_samples =
      std::max(1, static_cast<int>(std::lround((1.0 - p.window_overlap) * g.window_samples))); // step
  g.kernel_windows =
      std::max(2, static_cast<int>(std::lround(p.strain_kernel_length_m / (ar * g.step_samples))) + 1); // K
  g.max_lag_samples =
      std::max(kLagBlock, static_cast<int>(std::ceil(p.max_displacement_m / ar))); // wide range
  if (samples < g.window_samples + kLagBlock) {
    bad("samples", samples, "at least window + 8 = " + std::to_string(g.window_samples + 8));
  }
  g.windows = (samples - g.window_samples) / g.step_samples + 1;
  g.strain_points = g.windows - g.kernel_windows + 1;
  if (g.strain_points < 1) {
    bad("strain_kernel_length_m", p.strain_kernel_length_m,
        "a kernel that fits in a line of " + std::to_string(samples) + " samples");
  }
  g.window_centre0 = 0.5 * (g.window_samples - 1);
  g.strain_centre0 = g.window_centre0 + 0.5 * (g.kernel_windows - 1) * g.step_samples;
  return g;
}

Workspace::Workspace(const EstimatorParams& p, const io::ProbeGeometry& geometry, int lines, int samples)
    : grid_(Grid::make(p, geometry, samples)), geometry_(geometry), lines_(lines) {
  if (lines <= 0) {
    throw std::invalid_argument("elasto::Workspace: lines = " + std::to_string(lines) + ", expected > 0");
  }
  // The maps start on the full-frame grid (the one estimate() on the full
  // frame produces), so their geometry is right before the first estimate:
  // consumers build scan converters and ROI grids from it.
  const double step = grid_.step_samples;
  strain = io::FloatMap(geometry, lines, grid_.strain_points);
  resize_map(strain, geometry, lines, grid_.strain_points, 0.0, grid_.strain_centre0, step);
  displacement_samples = io::FloatMap(geometry, lines, grid_.windows);
  resize_map(displacement_samples, geometry, lines, grid_.windows, 0.0, grid_.window_centre0, step);
  correlation = io::FloatMap(geometry, lines, grid_.windows);
  resize_map(correlation, geometry, lines, grid_.windows, 0.0, grid_.window_centre0, step);
  if (p.pool_half_lines < 0 || p.pool_half_lines > kMaxPoolHalf) {
    bad("pool_half_lines", p.pool_half_lines, "in [0, " + std::to_string(kMaxPoolHalf) + "]");
  }
  pool_half_lines_ = p.pool_half_lines;
  buffer_lines_ = pool_half_lines_ > 0 ? lines : kInterleave; // pooled: every line kept as float
  pre_f.assign(idx(buffer_lines_) * idx(samples), 0.0f);
  // + kLagBlock: ncc_block8 reads one vector past the last lag (lane 7, unused).
  post_f.assign(idx(buffer_lines_) * idx(samples + 2 * grid_.max_lag_samples + kLagBlock), 0.0f);
  wide_ncc.assign(idx(2 * grid_.max_lag_samples + 2 * kLagBlock), 0.0);
  prev_line_lag.assign(idx(grid_.windows), kNaN);
  const std::size_t peaks = idx(kInterleave) * idx(grid_.windows); // lines searched together
  peak_lag.assign(peaks, 0);
  peak_cm.assign(peaks, 0.0f);
  peak_c0.assign(peaks, 1.0f);
  peak_cp.assign(peaks, 0.0f);
  peak_delta.assign(peaks, 0.0f);
  peak_valid.assign(peaks, 0);
  // LS slope coefficients c_i = (i - (K-1)/2) / (step * sum (i - (K-1)/2)^2).
  const int k = grid_.kernel_windows;
  const double mid = 0.5 * (k - 1);
  double sum_sq = 0.0;
  for (int i = 0; i < k; ++i) {
    sum_sq += (i - mid) * (i - mid);
  }
  strain_coeff.resize(idx(k));
  strain_slope.assign(idx(grid_.windows), 0.0);
  for (int i = 0; i < k; ++i) {
    strain_coeff[idx(i)] = (i - mid) / (grid_.step_samples * sum_sq);
  }
  // Method::robust scratch (small next to the frame: one float per window).
  max_lateral_lines_ = p.max_lateral_lines;
  const std::size_t cells = idx(lines) * idx(grid_.windows);
  rob_residual_hat.assign(cells, 0.0f);
  rob_weight0.assign(cells, 0.0f);
  rob_residual.assign(cells, 0.0f);
  rob_weight.assign(cells, 0.0f);
  rob_band.assign(idx(grid_.windows), 0.0);
  rob_factor.assign(3 * cells, 0.0);
  rob_score.assign(idx(2 * kMaxLateralLines + 1), 0.0f);
  rob_line_lag.assign(3 * idx(grid_.windows), 0.0f);
  post_lat.assign(idx(samples), 0.0f);
  lateral_shift_lines.assign(idx(lines), 0.0f);
}

Region full_region(const Workspace& ws) noexcept {
  return {0, ws.lines(), 0, ws.grid().samples};
}

Status estimate(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre, const io::RfFrame& post,
                double prestretch_strain) noexcept {
  return estimate(p, ws, pre, post, full_region(ws), prestretch_strain);
}

Status estimate(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre, const io::RfFrame& post,
                const Region& roi, double prestretch_strain) noexcept {
  const Grid& g = ws.grid();
  if (const Status c = check_inputs(p, ws, pre, post, roi, prestretch_strain); c != Status::ok) {
    return c;
  }
  if (p.method == Method::robust) {
    return detail::estimate_robust(p, ws, pre, post, roi, prestretch_strain, false, nullptr);
  }
  const double stretch = 1.0 - prestretch_strain; // s: post sample read for pre sample v is v s
  const int n = g.window_samples;
  const int step = g.step_samples;
  const int kk = g.kernel_windows;
  // Strain points whose centre lies inside the ROI: j0..j1.
  const int j0 = std::max(0, static_cast<int>(std::ceil((roi.sample0 - g.strain_centre0) / step)));
  const int j1 =
      std::min(g.strain_points - 1,
               static_cast<int>(std::floor((roi.sample0 + roi.samples - 1 - g.strain_centre0) / step)));
  if (j0 > j1) {
    return Status::roi_too_small;
  }
  const int k0 = j0;          // first window
  const int k1 = j1 + kk - 1; // last window
  const int n_win = k1 - k0 + 1;
  const int n_strain = j1 - j0 + 1;
  resize_map(ws.strain, pre.geometry, roi.lines, n_strain, roi.line0, g.strain_centre0 + j0 * step, step);
  resize_map(ws.displacement_samples, pre.geometry, roi.lines, n_win, roi.line0, g.window_centre0 + k0 * step,
             step);
  resize_map(ws.correlation, pre.geometry, roi.lines, n_win, roi.line0, g.window_centre0 + k0 * step, step);

  const int max_lag = g.max_lag_samples;
  const int s_total = g.samples;
  // Sample ranges touched on this line: pre [x0, x1), post [y0, y1). The post
  // line is zero outside the frame, so every window has the full lag range
  // [-max_lag, max_lag] (a shallow window can bracket its peak at lag 0).
  const int x0 = k0 * step;
  const int x1 = k1 * step + n;
  const int y0 = x0 - max_lag;
  const int y1 = x1 + max_lag;
  const int pad = g.max_lag_samples; // post buffers index sample v at v + pad

  const int h = ws.pool_half_lines();
  const std::size_t x_stride = ws.pre_f.size() / idx(ws.buffer_lines());
  const std::size_t y_stride = ws.post_f.size() / idx(ws.buffer_lines());
  // --- Lines to float; the post line optionally stretched, zero outside the frame.
  auto load_line = [&](int u, int row) {
    const std::int16_t* xp = pre.data.data() + static_cast<std::size_t>(u) * idx(s_total);
    const std::int16_t* yp = post.data.data() + static_cast<std::size_t>(u) * idx(s_total);
    float* xr = ws.pre_f.data() + idx(row) * x_stride;
    float* yr = ws.post_f.data() + idx(row) * y_stride + pad;
    convert_line(xp, s_total, x0, x1, xr + x0);
    if (stretch == 1.0) {
      convert_line(yp, s_total, y0, y1, yr + y0);
    } else {
      resample_line(yp, s_total, stretch, y0, y1, yr + y0); // from int16, no float copy
    }
  };
  if (h > 0) { // the ROI's lines and h neighbours each side, clamped to the frame
    for (int u = std::max(0, roi.line0 - h); u < std::min(pre.lines, roi.line0 + roi.lines + h); ++u) {
      load_line(u, u);
    }
  }
  std::fill(ws.prev_line_lag.begin(), ws.prev_line_lag.begin() + n_win, kNaN);
  const float q_min = detail::q_threshold(p.min_correlation);
  const detail::LagRange range(max_lag);

  // Lines are searched kInterleave at a time (one without pooling), window by window, line
  // after line within a window: each window's search waits on the previous window's peak
  // (its seed), so one line alone leaves the core idle through every block's reduction and
  // peak; two independent chains fill it. The order of the reads and writes of
  // prev_line_lag is that of the lines one after the other, so each line's result is the
  // same as alone.
  struct Line {
    PeakSearch search;
    float* disp = nullptr;
    float* corr = nullptr;
    int* lag = nullptr;
    float* cm = nullptr;
    float* c0 = nullptr;
    float* cp = nullptr;
    float* delta = nullptr;
    std::uint8_t* valid = nullptr;
    bool prev_valid = false; // previous window on this line valid
    bool any_valid = false;  // an earlier window on this line valid
    int last_lag = 0;        // the peak lag of the last of them
    int stale = 0;           // windows seeded from last_lag since a peak or a wide search
  };
  const int group = h == 0 ? kInterleave : 1;

  // --- Search of window w of one line.
  const auto search_window = [&](Line& ln, int w) {
    const int a = (k0 + w) * step;
    ln.disp[w] = kNaN;
    ln.corr[w] = kNaN;
    ln.valid[w] = 0;
    const float seed_line = ws.prev_line_lag[idx(w)];
    ws.prev_line_lag[idx(w)] = kNaN;
    if (!range.has_room()) {
      ln.prev_valid = false;
      return; // no room for a lag block
    }
    PeakSearch& search = ln.search;
    const auto block = [&search, a](int l0, float* out) { return search.block(a, l0, out); };
    // --- Seed: previous window of this line, else same window of the previous line,
    //     else the last valid window above on this line (K - 1 windows in a row at
    //     most), else the best lag of a wide search over [lo, hi] (estimator.hpp).
    int seed = 0;
    if (ln.prev_valid) {
      seed = ln.last_lag;
    } else if (!std::isnan(seed_line)) {
      seed = static_cast<int>(seed_line);
    } else if (ln.any_valid && ln.stale < kk - 1) {
      seed = ln.last_lag;
      ++ln.stale;
    } else {
      seed = detail::wide_search(block, range, ws.wide_ncc.data());
      ln.stale = 0;
    }
    // --- Guided search: an 8-lag block around the seed, re-centred on its maximum.
    float c[kLagBlock];
    const detail::GuidedPeak gp = detail::guided_search(block, range, seed, search.max_steps, c);
    if (!gp.bracketed()) {
      ln.prev_valid = false;
      return; // maximum not bracketed: no peak found
    }
    int lag0 = gp.lag0;
    int m = gp.m;
    const int d_star = lag0 + m; // integer peak lag
    // Canonical block (lags d* - 3 .. d* + 4): the values used below depend only on (k, d*),
    // not on the search path, so an ROI run and a full run agree exactly.
    const int lag0_c = std::clamp(d_star - detail::kSeedBefore, range.lo, range.lag0_max);
    if (lag0_c != lag0) {
      // The peak and its neighbours lie in both blocks: the canonical block's values
      // there from the cross terms already summed (ncc_block8_rebase, bitwise).
      search.rebase(a, lag0, lag0_c, c);
      lag0 = lag0_c;
      m = d_star - lag0;
    }
    // Still q = rho |rho|: rho = sign(q) sqrt(|q|) of the peaks is taken for the whole
    // line at once, below; the threshold on q decides as the one on rho would.
    ln.corr[w] = c[m];
    if (!(c[m] >= q_min)) {
      ln.prev_valid = false;
      return; // low confidence: invalid
    }
    // Peak kept for the batch sub-sample step below.
    ln.lag[w] = d_star;
    ln.cm[w] = c[m - 1];
    ln.c0[w] = c[m];
    ln.cp[w] = c[m + 1];
    ln.valid[w] = 1;
    ws.prev_line_lag[idx(w)] = static_cast<float>(d_star);
    ln.prev_valid = true;
    ln.any_valid = true;
    ln.stale = 0;
    ln.last_lag = d_star;
  };

  // --- Sub-sample peaks, displacement and strain of line r (of the ROI).
  const auto finish_line = [&](Line& ln, int r) {
    // Sub-sample peaks of the whole line at once (independent, vectorised).
    signed_sqrt(ln.corr, n_win); // NaN (no peak) stays NaN
    signed_sqrt(ln.cm, n_win);
    signed_sqrt(ln.c0, n_win);
    signed_sqrt(ln.cp, n_win);
    subsample_offsets(p.interpolator == Interpolator::cosine, ln.cm, ln.c0, ln.cp, n_win, ln.delta);
    for (int w = 0; w < n_win; ++w) {
      if (ln.valid[w] == 0) {
        continue; // invalid: disp stays NaN
      }
      // Residual lag r against the stretched post line -> displacement d = (z + r) s - z.
      const double z_c = (k0 + w) * step + g.window_centre0;
      const double r_lag = ln.lag[w] + static_cast<double>(ln.delta[w]);
      ln.disp[w] = static_cast<float>((z_c + r_lag) * stretch - z_c);
    }
    // Least-squares strain over K displacement estimates, compression positive.
    float* strain = ws.strain.data.data() + static_cast<std::size_t>(r) * idx(n_strain);
    // d(displacement)/d(depth), NaN if any estimate is invalid.
    detail::ls_slope(ws.strain_coeff.data(), kk, ln.disp, n_strain, ws.strain_slope.data());
    for (int j = 0; j < n_strain; ++j) {
      strain[j] = static_cast<float>(-ws.strain_slope[idx(j)]);
    }
  };

  // The next group's int16 samples are prefetched while this group is searched, a few
  // cache lines per window: a frame does not stay in cache, and converting a line would
  // otherwise wait on memory at every load.
  constexpr int kPerCacheLine = 64 / static_cast<int>(sizeof(std::int16_t));
  const int x_lo = std::clamp(x0, 0, s_total), x_hi = std::clamp(x1, 0, s_total);
  const int y_lo = std::clamp(static_cast<int>(std::floor(y0 * stretch)) - 1, 0, s_total);
  const int y_hi = std::clamp(static_cast<int>(std::ceil(y1 * stretch)) + 2, y_lo, s_total);
  const int prefetch_per_window =
      (std::max(x_hi - x_lo, y_hi - y_lo) / kPerCacheLine + n_win) / std::max(1, n_win);
  struct Stream {
    const std::int16_t* at;
    const std::int16_t* end;
  };

  for (int r0 = 0; r0 < roi.lines; r0 += group) {
    const int lines_here = std::min(group, roi.lines - r0);
    Line lines[kInterleave];
    Stream streams[2 * kInterleave];
    int n_streams = 0;
    for (int i = 0; i < lines_here; ++i) {
      const int r = r0 + i;
      const int u = roi.line0 + r;
      Line& ln = lines[i];
      ln.search = PeakSearch{{}, {}, 1, n, p.max_guided_steps};
      if (h == 0) {
        load_line(u, i);
        ln.search.x[0] = ws.pre_f.data() + idx(i) * x_stride;
        ln.search.y[0] = ws.post_f.data() + idx(i) * y_stride + pad;
        if (const int next = u + group; next < roi.line0 + roi.lines) {
          const std::size_t row = static_cast<std::size_t>(next) * idx(s_total);
          streams[n_streams++] = {pre.data.data() + row + x_lo, pre.data.data() + row + x_hi};
          streams[n_streams++] = {post.data.data() + row + y_lo, post.data.data() + row + y_hi};
        }
      } else {
        ln.search.lines = 0;
        for (int q = std::max(0, u - h); q <= std::min(pre.lines - 1, u + h); ++q) {
          ln.search.x[ln.search.lines] = ws.pre_f.data() + idx(q) * x_stride;
          ln.search.y[ln.search.lines] = ws.post_f.data() + idx(q) * y_stride + pad;
          ++ln.search.lines;
        }
      }
      const std::size_t win = idx(i) * idx(g.windows); // this line's part of the per-window scratch
      ln.disp = ws.displacement_samples.data.data() + static_cast<std::size_t>(r) * idx(n_win);
      ln.corr = ws.correlation.data.data() + static_cast<std::size_t>(r) * idx(n_win);
      ln.lag = ws.peak_lag.data() + win;
      ln.cm = ws.peak_cm.data() + win;
      ln.c0 = ws.peak_c0.data() + win;
      ln.cp = ws.peak_cp.data() + win;
      ln.delta = ws.peak_delta.data() + win;
      ln.valid = ws.peak_valid.data() + win;
      ln.prev_valid = false;
      ln.any_valid = false;
      ln.stale = 0;
      ln.last_lag = 0;
    }
    for (int w = 0; w < n_win; ++w) {
      for (int i = 0; i < n_streams; ++i) {
        for (int j = 0; j < prefetch_per_window && streams[i].at < streams[i].end; ++j) {
          __builtin_prefetch(streams[i].at, 0, 2);
          streams[i].at += kPerCacheLine;
        }
      }
      for (int i = 0; i < lines_here; ++i) {
        search_window(lines[i], w);
      }
    }
    for (int i = 0; i < lines_here; ++i) {
      finish_line(lines[i], r0 + i);
    }
  }
  return Status::ok;
}

namespace {
/// Order-preserving integer key of a float that is not NaN (-0 and +0 both 0).
std::int32_t float_key(float v) noexcept {
  std::int32_t b = 0;
  std::memcpy(&b, &v, sizeof(b));
  return b >= 0 ? b : -(b & 0x7fffffff);
}
float key_float(std::int32_t k) noexcept {
  const std::uint32_t b =
      k >= 0 ? static_cast<std::uint32_t>(k) : (static_cast<std::uint32_t>(-k) | 0x80000000u);
  float v = 0.0f;
  std::memcpy(&v, &b, sizeof(v));
  return v;
}

} // namespace

float detail::q_threshold(double min_correlation) noexcept {
  const auto passes = [min_correlation](float q) {
    return static_cast<double>(std::copysign(std::sqrt(std::abs(q)), q)) >= min_correlation;
  };
  constexpr float kInf = std::numeric_limits<float>::infinity();
  std::int64_t lo = float_key(-kInf); // fails
  std::int64_t hi = float_key(kInf);  // passes
  if (passes(-kInf)) {
    return -kInf;
  }
  if (!passes(kInf)) {
    return std::numeric_limits<float>::quiet_NaN(); // q >= NaN is false for every q
  }
  while (hi - lo > 1) { // invariant: lo fails, hi passes
    const std::int64_t mid = lo + (hi - lo) / 2;
    (passes(key_float(static_cast<std::int32_t>(mid))) ? hi : lo) = mid;
  }
  return key_float(static_cast<std::int32_t>(hi));
}

void detail::ls_slope(const double* coeff, int kk, const float* disp, int n_strain, double* slope) noexcept {
  std::fill(slope, slope + n_strain, 0.0);
  for (int i = 0; i < kk; ++i) {
    const double c = coeff[i];
    const float* d = disp + i;
    for (int j = 0; j < n_strain; ++j) {
      slope[j] += c * static_cast<double>(d[j]);
    }
  }
}

bool strain_confidence(const Workspace& ws, io::FloatMap& out) noexcept {
  const io::FloatMap& st = ws.strain;
  const io::FloatMap& corr = ws.correlation;
  const int kk = ws.grid().kernel_windows;
  if (out.data.size() != st.data.size() || corr.lines != st.lines || corr.samples != st.samples + kk - 1) {
    return false;
  }
  out.geometry = st.geometry;
  out.lines = st.lines;
  out.samples = st.samples;
  out.offset[0] = st.offset[0];
  out.offset[1] = st.offset[1];
  out.spacing[0] = st.spacing[0];
  out.spacing[1] = st.spacing[1];
  out.frame_id = st.frame_id;
  const auto n_strain = static_cast<std::size_t>(st.samples);
  const auto n_win = static_cast<std::size_t>(corr.samples);
  for (std::size_t u = 0; u < static_cast<std::size_t>(st.lines); ++u) {
    const float* c = corr.data.data() + u * n_win;
    float* o = out.data.data() + u * n_strain;
    for (std::size_t j = 0; j < n_strain; ++j) {
      float lowest = c[j];
      for (std::size_t i = 1; i < static_cast<std::size_t>(kk); ++i) {
        lowest = std::isnan(c[j + i]) || c[j + i] < lowest ? c[j + i] : lowest;
      }
      o[j] = std::isnan(c[j]) ? std::numeric_limits<float>::quiet_NaN() : lowest;
    }
  }
  return true;
}

double mean_valid(const io::FloatMap& m) noexcept {
  double sum = 0.0;
  std::size_t count = 0;
  for (const float v : m.data) {
    if (std::isfinite(v)) {
      sum += v;
      ++count;
    }
  }
  return count > 0 ? sum / static_cast<double>(count) : std::numeric_limits<double>::quiet_NaN();
}

namespace {
int count_valid(const io::FloatMap& m) noexcept {
  return static_cast<int>(
      std::count_if(m.data.begin(), m.data.end(), [](float v) { return std::isfinite(v); }));
}
double valid_fraction(const io::FloatMap& m) noexcept {
  return m.data.empty() ? 0.0 : static_cast<double>(count_valid(m)) / static_cast<double>(m.data.size());
}
} // namespace

Status estimate_two_pass(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre,
                         const io::RfFrame& post, const Region& roi, double* prestretch_used) noexcept {
  if (p.method == Method::robust) { // its own pass 1 (lateral search, then the mean strain)
    if (const Status c = check_inputs(p, ws, pre, post, roi, 0.0); c != Status::ok) {
      return c;
    }
    return detail::estimate_robust(p, ws, pre, post, roi, 0.0, true, prestretch_used);
  }
  // Pass 1: central band of scan lines, no stretching.
  const int band = std::clamp(p.coarse_pass_lines, 1, ws.lines());
  const Region coarse{(ws.lines() - band) / 2, band, 0, ws.grid().samples};
  Status s = estimate(p, ws, pre, post, coarse, 0.0);
  if (s != Status::ok) {
    return s;
  }
  double eps_s = mean_valid(ws.strain);
  if (valid_fraction(ws.strain) < kMinCoarseValid) {
    // Strain decorrelation: at a high carrier frequency (or a large strain) the unstretched
    // windows hold no peak above min_correlation. Search the prestretch on the same band,
    // nearest candidates first; keep the one with the most valid estimates (the first of
    // equals, so the smallest |eps|), and its total mean strain.
    int best_valid = count_valid(ws.strain);
    for (int i = 1; i <= kPrestretchSearchSteps; ++i) {
      for (const double sign : {1.0, -1.0}) {
        const double candidate = sign * i * kPrestretchSearchStep;
        if (estimate(p, ws, pre, post, coarse, candidate) != Status::ok) {
          continue;
        }
        if (const int valid = count_valid(ws.strain); valid > best_valid) {
          best_valid = valid;
          eps_s = mean_valid(ws.strain);
        }
      }
    }
  }
  if (!std::isfinite(eps_s)) {
    eps_s = 0.0;
  }
  eps_s = std::clamp(eps_s, -kMaxPrestretch, kMaxPrestretch);
  if (prestretch_used != nullptr) {
    *prestretch_used = eps_s;
  }
  // Pass 2: the requested region, post stretched by the pass-1 mean strain.
  return estimate(p, ws, pre, post, roi, eps_s);
}

} // namespace palpa::elasto
