#pragma once
/// @file
/// Axial displacement and axial strain from a pair of RF frames (quasi-static
/// elastography, Ophir et al., "Elastography: a quantitative method for imaging
/// the elasticity of biological tissues", Ultrason. Imaging 13:111-134, 1991).
///
/// Step 1, displacement. Each scan line u is cut into windows of N samples,
/// window k starting at sample a_k = k * step (a global grid, the same for a
/// full frame and for any ROI). For an integer lag d the normalised
/// cross-correlation between the pre window x and the post window y (shifted
/// by d) is
///
///   rho(k, d) = (Sxy - Sx Sy / N) / sqrt((Sxx - Sx^2/N) (Syy - Sy^2/N)),
///
/// where Sxy is the only dot product and Sy, Syy of the 8 lags of a block are
/// running sums, O(1) per lag (ncc_kernel.hpp, 8 lags per call). The search is
/// guided: a block of 8 lags centred on a seed (the previous window of the
/// same line, else the same window of the previous line, else the last valid
/// window above on the same line) is re-centred on its maximum until the
/// maximum is bracketed (at most max_guided_steps times); a wide search over
/// +-max_displacement is used where a line has no valid window yet, and after
/// K - 1 windows in a row seeded from that last valid one (the lag may have
/// jumped out of the guided reach across a decorrelated patch: the peak is
/// then found again within about one strain kernel). Without the last-valid
/// seed every window of a decorrelated patch searched wide, 27 blocks instead
/// of one or two (bench_elasto BM_StrainFullFrameHalfDecorrelated: 27.5 ms
/// against 7.1 ms, the same valid fraction). The peak is refined by the chosen sub-sample interpolator
/// (subsample.hpp). The displacement is d* + delta in samples (post position
/// minus pre position, positive away from the probe); the confidence is
/// rho(k, d*). Peaks with rho < min_correlation, or not bracketed, are invalid
/// (NaN). Optionally (pool_half_lines = h > 0) the NCC is a 2-D kernel pooled
/// over the scan lines u-h..u+h (clamped to the frame): sums of the
/// covariances and variances of the lines, rho = sum cov / sqrt(sum var_x sum
/// var_y), more robust at low SNR at the cost of lateral resolution and
/// (2h+1) times the NCC work.
///
/// Step 2, strain. Least-squares slope of the K displacement estimates
/// j..j+K-1 against their depth (Kallel & Ophir, "A least-squares strain
/// estimator for elastography", Ultrason. Imaging 19:195-208, 1997):
///
///   strain_j = -sum_i c_i d_{j+i},   c_i = (i - (K-1)/2) / (step * sum_i (i - (K-1)/2)^2),
///
/// dimensionless, compression positive (a compressed line has a displacement
/// decreasing with depth, towards the probe). Any invalid displacement in the
/// kernel makes the strain invalid (NaN): nothing is smoothed over.
///
/// Output grid (io::FloatMap offset/spacing, RF pixel units): the strain map
/// element (i, j) sits at scan line line0 + i and sample
/// (N-1)/2 + (K-1) step/2 + (j0 + j) step. An ROI run therefore samples the
/// same grid points as a full run; the values at a grid point come from a
/// canonical lag block (d* - 3 .. d* + 4) whatever the search path, so
/// an ROI run is bitwise equal to the same region of a full run whenever the
/// guided search settles on the same integer peak (it does whenever the seed
/// is within the block of the correlation maximum; tested). Where the search
/// ends on another block, the canonical block's values at d* and d* +- 1 are
/// rebuilt from the dot products already summed (only Sy, Syy depend on where
/// a block starts; ncc_block8_rebase, bitwise the same values).
///
/// Speed, same values: the peak of a block is found branch-free in the
/// kernel, the min_correlation test is made on q = rho |rho| (an exactly
/// equivalent threshold, detail::q_threshold) so the square roots are taken
/// a line at a time, the stretched post line is read straight from int16,
/// the next lines are prefetched, and two scan lines are searched window by
/// window together (each window waits on the previous one's peak, its seed;
/// two independent chains keep the core busy). Each line's result is what it
/// is alone (the previous-line seeds are read and written in line order).
///
/// Geometry (convex or linear) enters axial strain only through the axial
/// resolution (metres per sample) that converts the window and kernel lengths
/// to samples; it is copied into every output map.
///
/// Real-time contract: the Workspace constructor allocates and throws
/// std::invalid_argument on bad parameters; estimate() is noexcept, does no
/// allocation, I/O or threading, and returns a Status.

#include <cstdint>
#include <vector>

#include "palpa/elasto/subsample.hpp"
#include "palpa/io/image.hpp"

namespace palpa::elasto {

/// Displacement estimator: the plain windowed NCC above, or the robust,
/// regularised one of robust.hpp (lateral search and shift of the post line,
/// then a global energy with continuity in both directions, solved by IRLS).
enum class Method : std::uint8_t { plain, robust };

/// Tunables of the displacement and strain estimator (SI units).
struct EstimatorParams {
  Method method = Method::plain;                    ///< plain NCC or robust (robust.hpp)
  double window_length_m = 2.0e-3;                  ///< NCC window (rounded to a multiple of 8 samples)
  double window_overlap = 0.80;                     ///< fraction of a window shared with the next, [0, 1)
  double strain_kernel_length_m = 3.0e-3;           ///< axial span of the LS strain kernel (window centres)
  double max_displacement_m = 2.0e-3;               ///< half range of the wide (unguided) lag search
  double min_correlation = 0.75;                    ///< peak NCC below this: estimate invalid
  Interpolator interpolator = Interpolator::cosine; ///< sub-sample peak refinement
  int max_guided_steps = 4;                         ///< re-centrings of the 8-lag block per window
  int pool_half_lines = 0;                          ///< 2-D kernel: NCC pooled over u-h..u+h, h in [0, 4]
  int coarse_pass_lines = 4; ///< central scan lines of the two-pass prestretch estimate
  // --- Method::robust only (robust.hpp).
  int max_lateral_lines = 8;                ///< lateral search half range, scan lines, [0, 32]
  double regularisation_axial = 5.0;        ///< alpha_a, continuity weight along a line, [0, 1e4]
  double regularisation_lateral = 20.0;     ///< alpha_l, continuity weight across lines, [0, 1e4]
  double regularisation_curvature = 1500.0; ///< alpha_c, weight of second differences along a line, [0, 1e6]
  double robust_scale_samples = 1.0;        ///< tau, Cauchy scale of the data term, samples, > 0
  int robust_iterations = 2;                ///< IRLS reweightings, [1, 10]
  int relaxation_sweeps = 2;                ///< symmetric line-relaxation sweeps per reweighting, [1, 10]
  double robust_min_correlation = 0.3;      ///< NCC peaks below carry no weight, [-1, 1)
};

/// The estimator's sampling grid in RF samples, derived from the parameters
/// and the axial resolution.
struct Grid {
  int samples = 0;             ///< RF samples per line
  int window_samples = 0;      ///< N
  int step_samples = 0;        ///< window step (1 - overlap) N, >= 1
  int kernel_windows = 0;      ///< K, >= 2
  int max_lag_samples = 0;     ///< wide-search half range
  int windows = 0;             ///< windows per full line
  int strain_points = 0;       ///< strain estimates per full line: windows - K + 1
  double window_centre0 = 0.0; ///< centre of window 0: (N-1)/2
  double strain_centre0 = 0.0; ///< centre of strain point 0: (N-1)/2 + (K-1) step / 2

  /// Throws std::invalid_argument naming the offending parameter.
  static Grid make(const EstimatorParams& p, const io::ProbeGeometry& g, int samples);
  friend bool operator==(const Grid&, const Grid&) = default;
};

/// Half the axial span of RF samples behind one strain estimate (window plus
/// strain kernel), 0.5 (N + (K - 1) step): how far a region boundary blurs
/// into the strain map, the margin to leave out when scoring against a truth.
[[nodiscard]] inline double kernel_half_span_samples(const Grid& g) noexcept {
  return 0.5 * (g.window_samples + (g.kernel_windows - 1) * g.step_samples);
}

/// A rectangle of RF pixels: scan lines [line0, line0 + lines), samples
/// [sample0, sample0 + samples).
struct Region {
  int line0 = 0;
  int lines = 0;
  int sample0 = 0;
  int samples = 0;
};

enum class Status : std::uint8_t {
  ok,
  size_mismatch,           ///< pre/post dimensions differ from each other or the workspace
  geometry_mismatch,       ///< pre/post probe geometry differs from each other or the workspace
  roi_outside_frame,       ///< the region leaves the frame
  roi_too_small,           ///< the region holds no strain grid point
  prestretch_out_of_range, ///< |prestretch_strain| > 0.5 (or NaN)
  lateral_out_of_range,    ///< Method::robust: max_lateral_lines differs from the workspace's
};
[[nodiscard]] const char* to_string(Status s) noexcept;
/// "plain" or "robust" (the names of the CLI's --method and the YAML key elasto.method).
[[nodiscard]] const char* to_string(Method m) noexcept;

/// Every intermediate and output of estimate(); sized once for a frame of
/// `lines` x `samples` with geometry `geometry`.
class Workspace {
public:
  Workspace(const EstimatorParams& p, const io::ProbeGeometry& geometry, int lines, int samples);

  [[nodiscard]] const Grid& grid() const noexcept { return grid_; }
  [[nodiscard]] int lines() const noexcept { return lines_; }
  [[nodiscard]] const io::ProbeGeometry& geometry() const noexcept { return geometry_; }
  [[nodiscard]] int pool_half_lines() const noexcept { return pool_half_lines_; }
  [[nodiscard]] int buffer_lines() const noexcept { return buffer_lines_; }
  [[nodiscard]] int max_lateral_lines() const noexcept { return max_lateral_lines_; }

  /// Outputs of the last estimate(), covering the requested region.
  io::FloatMap strain;               ///< axial strain, NaN = invalid
  io::FloatMap displacement_samples; ///< axial displacement (post - pre), samples, NaN = invalid
  io::FloatMap correlation;          ///< peak NCC of each displacement estimate

  /// Scratch (a few scan lines at a time), public for the implementation only.
  std::vector<float> pre_f;         ///< pre line as float
  std::vector<float> post_f;        ///< post line as float, padded by max_lag zeros each side
  std::vector<float> wide_ncc;      ///< NCC per lag of a wide search
  std::vector<float> prev_line_lag; ///< integer peak lags of the previous line (NaN: none)
  // Per window of the lines searched together (plain: two, one after the other).
  std::vector<int> peak_lag;                    ///< integer peak lag d* of each window of the line
  std::vector<float> peak_cm, peak_c0, peak_cp; ///< rho(d*-1), rho(d*), rho(d*+1)
  std::vector<float> peak_delta;                ///< sub-sample offsets
  std::vector<std::uint8_t> peak_valid;         ///< 1 where the window holds a valid peak
  std::vector<double> strain_coeff;             ///< c_i of the LS kernel
  std::vector<double> strain_slope;             ///< sum_i c_i d_{j+i} of one line (ls_slope)
  // Method::robust (robust.cpp): one value per (line, window) of the region, row-major.
  std::vector<float> rob_residual_hat; ///< r^, NCC residual lag against the shifted, stretched post line
  std::vector<float> rob_weight0;      ///< data weight rho^2 / (1 - rho^2), 0 = no estimate
  std::vector<float> rob_residual;     ///< r, the regularised residual lag
  std::vector<float> rob_weight;       ///< IRLS weight of the current iteration
  std::vector<double> rob_band;        ///< banded solve of one line: one value per window
  std::vector<double> rob_factor;      ///< LDL' factors of every line: 3 values per window
  std::vector<float> rob_score;        ///< lateral search: mean NCC per lateral offset
  std::vector<float> rob_line_lag;     ///< lateral search: lags of the best offset
  std::vector<float> post_lat;         ///< post line interpolated at the lateral shift
  /// Lateral displacement (post - pre) of each line of the region, in scan
  /// lines, from the last Method::robust estimate (the model a + b (u - u_c)).
  std::vector<float> lateral_shift_lines;

private:
  Grid grid_;
  io::ProbeGeometry geometry_;
  int lines_ = 0;
  int pool_half_lines_ = 0;
  int buffer_lines_ = 1;
  int max_lateral_lines_ = 0;
};

/// Full-frame region of a workspace.
[[nodiscard]] Region full_region(const Workspace& ws) noexcept;

/// Estimates displacement, correlation and strain of `post` against `pre` on
/// the grid points inside `roi` (RF pixels). Results in ws.strain,
/// ws.displacement_samples, ws.correlation. noexcept, no allocation.
///
/// `prestretch_strain` (eps_s, default 0 = off) is a prior estimate of the
/// mean strain, e.g. the previous frame's or a coarse first pass
/// (estimate_prestretch()); the post line is then read stretched,
/// y_s(v) = y(v (1 - eps_s)) (temporal stretching, Varghese & Ophir,
/// "Enhancement of echo-signal correlation in elastography using temporal
/// stretching", IEEE TUFFC 44(1):173-180, 1997), which undoes most of the
/// strain decorrelation; the residual lag r is mapped back to the
/// displacement d = (z + r)(1 - eps_s) - z, so the output is unchanged in
/// meaning. It is an input, not a tunable: pass the same value to an ROI run
/// and a full run to compare them.
[[nodiscard]] Status estimate(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre,
                              const io::RfFrame& post, const Region& roi,
                              double prestretch_strain = 0.0) noexcept;

/// With p.method == Method::robust, estimate() and estimate_two_pass() run the
/// estimator of robust.hpp instead (same outputs; the ROI bitwise invariance
/// above is a property of the plain method only: the regularisation couples
/// every estimate of the region).

/// Full-frame estimate().
[[nodiscard]] Status estimate(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre,
                              const io::RfFrame& post, double prestretch_strain = 0.0) noexcept;

/// Confidence of each strain estimate of the last estimate(): the lowest
/// peak NCC (ws.correlation) over the K displacement estimates its LS kernel
/// uses, on the grid of ws.strain (NaN where one of them has no peak). `out`
/// must hold as many values as ws.strain; its grid is set to that of
/// ws.strain. Returns false (out untouched) otherwise. noexcept, no allocation.
bool strain_confidence(const Workspace& ws, io::FloatMap& out) noexcept;

/// Mean of the valid values of ws.strain (NaN if none). noexcept, no allocation.
[[nodiscard]] double mean_valid(const io::FloatMap& m) noexcept;

/// Two-pass estimate: (1) estimate() without stretching on the
/// p.coarse_pass_lines central scan lines of the full frame (independent of
/// `roi`), eps_s = mean valid strain there; (2) estimate() on `roi` with
/// prestretch eps_s. Where fewer than half of pass 1's estimates are valid
/// (strain decorrelation: a high carrier frequency or a large strain), pass 1
/// is repeated on the same band with prestretches +-0.5 %, +-1 %, ... +-5 %,
/// and the one with the most valid estimates gives eps_s (its mean total
/// strain). `prestretch_used` receives eps_s (0 if pass 1 found no valid
/// strain). noexcept, no allocation.
[[nodiscard]] Status estimate_two_pass(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre,
                                       const io::RfFrame& post, const Region& roi,
                                       double* prestretch_used = nullptr) noexcept;

namespace detail {
/// slope[j] = sum_{i<kk} coeff[i] disp[j + i], j < n_strain (the LS strain
/// kernel of step 2 before its sign; NaN where a displacement is NaN). Each
/// sum runs over i in ascending order, as a plain loop would, but the loop
/// nest is i outside, j inside: the sums of neighbouring j are independent
/// and vectorise instead of forming one dependent chain per point.
void ls_slope(const double* coeff, int kk, const float* disp, int n_strain, double* slope) noexcept;

/// The least float q whose rho = sign(q) sqrt(|q|), taken in float as the
/// estimator takes it, passes rho >= min_correlation (-inf if every q does,
/// NaN if none). rho is monotone in q, so `q >= q_threshold(t)` decides
/// exactly as `rho >= t` for every float q: the peak search tests q = rho |rho|
/// and takes the square roots of a whole line at once afterwards.
[[nodiscard]] float q_threshold(double min_correlation) noexcept;
} // namespace detail

} // namespace palpa::elasto
