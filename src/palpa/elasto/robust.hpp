#pragma once
/// @file
/// Method::robust, the displacement estimator for real recordings, where
/// lateral and out-of-plane motion and electronic noise decorrelate the
/// echoes, the NCC peak of a window sometimes jumps to a neighbouring cycle
/// of the RF (peak hopping), and small strains (0.2-0.5 %) leave little
/// signal above the estimate's jitter. Selected by EstimatorParams::method;
/// estimate() and estimate_two_pass() (estimator.hpp) dispatch here, with the
/// same outputs and grid as the plain method.
///
/// 1. Lateral displacement, by search across scan lines (Konofagou & Ophir,
///    "A new elastographic method for estimation and imaging of lateral
///    displacements, lateral strains, corrected axial strains and Poisson's
///    ratios in tissues", Ultrasound Med. Biol. 24(8):1183-1199, 1998: lateral
///    search with interpolation between A-lines). The pre line u_c at the
///    centre of the region is tracked (guided NCC, below) against the post
///    lines u_c + l, l in [-max_lateral_lines, max_lateral_lines], on every
///    few windows; the mean peak NCC per offset, maximised with a parabolic
///    sub-line fit, is the lateral shift L_c. Two lines at 1/6 and 5/6 of the
///    region repeat it over L_c +- 2 lines, and a weighted least-squares line
///    L(u) = a + b (u - u_c) through the three (a rigid translation plus the
///    lateral Poisson expansion) is the lateral displacement, in scan lines
///    (Workspace::lateral_shift_lines). It is used: every post line is read at
///    u + L(u), linearly interpolated between the two neighbouring scan lines,
///    so the axial NCC compares echoes of the same scatterers. (A lateral
///    field varying with depth, or a lateral strain image, is not estimated.)
/// 2. Mean strain (estimate_two_pass only): least-squares slope of the
///    displacement of the best lateral offset's central line (outliers beyond
///    2 samples dropped, one refit), then temporal stretching of the post line
///    by it (Varghese & Ophir 1997, as the plain method).
/// 3. Axial NCC per window against the shifted, stretched post line: the
///    plain method's guided 8-lag search and cosine sub-sample fit give the
///    residual lag r^ and peak correlation rho of every window.
/// 4. Regularisation, a global energy over the residual lags r of the region
///    with continuity in both directions, as in dynamic programming (Rivaz,
///    Boctor, Foroughi, Zellars, Fichtinger, Hager, "Ultrasound elastography: a
///    dynamic programming approach", IEEE TMI 27(10):1373-1377, 2008) and GLUE
///    (Hashemi & Rivaz, "Global time-delay estimation in ultrasound
///    elastography", IEEE TUFFC 64(10):1625-1636, 2017):
///
///      E(r) = sum_{u,k} w0_{u,k} C(r_{u,k} - r^_{u,k})
///           + alpha_a sum (r_{u,k} - r_{u,k-1})^2 + alpha_c sum (r_{u,k+1} - 2 r_{u,k} + r_{u,k-1})^2
///           + alpha_l sum (r_{u,k} - r_{u-1,k})^2,
///
///    with the data weight w0 = rho^2 / (1 - rho^2), the inverse of the
///    decorrelation factor 1/rho^2 - 1 of the delay's Cramer-Rao bound (Walker
///    & Trahey 1995, metrics.hpp), 0 where no peak was found or rho <
///    robust_min_correlation; and the Cauchy function C(e) = tau^2 ln(1 +
///    (e/tau)^2)/2, which gives a hopped peak (e ~ one RF period) almost no
///    weight. Minimised by iteratively reweighted least squares with the
///    weights w0 / (1 + (e/tau)^2) (Rivaz, Boctor, Choti, Hager, "Real-time
///    regularized ultrasound elastography", IEEE TMI 30(4):928-945, 2011), each
///    quadratic problem by `relaxation_sweeps` symmetric block Gauss-Seidel
///    sweeps over the scan lines, each line's pentadiagonal system solved
///    exactly (banded Cholesky). Continuity is on the residual against the
///    stretched post line, so the first-difference term pulls towards the mean
///    strain, not towards zero strain; the second-difference (curvature) term
///    penalises changes of strain only, so it smooths the strain image
///    without pulling it towards any value (a uniform strain costs nothing):
///    it carries most of the regularisation (alpha_c >> alpha_a), which keeps
///    the strain ratio of an inclusion where the first-difference term alone
///    would shrink it. The defaults (alpha_a 5, alpha_c 1500, alpha_l 20, in
///    units of the data weight, ~3-6 at rho 0.87-0.93) were chosen on tuning
///    seeds of tests/elasto/realistic_rf.hpp distinct from the seeds the
///    tests score.
///    Chosen over DP/GLUE proper for the real-time budget: DP needs the NCC at
///    every lag of a range for every window (a cost table several times the
///    plain method's work), while the guided NCC plus this continuous,
///    robust energy costs the plain NCC plus a few passes over one float per
///    window; the robust weights stand in for DP's global choice of the
///    integer peak.
/// 5. Strain: the plain method's least-squares kernel on the regularised
///    displacement d = (z + r) s - z; NaN where fewer than half of the kernel's
///    windows carried a data weight.
///
/// Real-time contract as estimate(): noexcept, no allocation (the scratch is
/// in the Workspace), deterministic, single thread.

#include "palpa/elasto/estimator.hpp"

namespace palpa::elasto {

/// Largest EstimatorParams::max_lateral_lines.
inline constexpr int kMaxLateralLines = 32;

namespace detail {
/// The robust estimate of `roi` (inputs already checked by the caller). With
/// find_prestretch, the mean strain comes from step 2 and is written to
/// *prestretch_used (if not null); else `prestretch` is used.
[[nodiscard]] Status estimate_robust(const EstimatorParams& p, Workspace& ws, const io::RfFrame& pre,
                                     const io::RfFrame& post, const Region& roi, double prestretch,
                                     bool find_prestretch, double* prestretch_used) noexcept;
} // namespace detail

} // namespace palpa::elasto
