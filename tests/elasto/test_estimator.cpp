// Accuracy, ROI invariance, signs, zero allocation and input checks of the
// displacement/strain estimator, on seeded synthetic RF (synthetic_rf.hpp).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/metrics.hpp"
#include "synthetic_rf.hpp"

namespace palpa::elasto {
namespace {

using test::SyntheticParams;

// Mask over the strain map from a predicate on (scan line, sample) positions.
std::vector<std::uint8_t> mask_of(const io::FloatMap& m, const std::function<bool(double, double)>& inside) {
  std::vector<std::uint8_t> mask(m.size());
  for (int i = 0; i < m.lines; ++i) {
    for (int j = 0; j < m.samples; ++j) {
      const double u = m.offset[0] + i * m.spacing[0];
      const double v = m.offset[1] + j * m.spacing[1];
      mask[static_cast<std::size_t>(i * m.samples + j)] = inside(u, v) ? 1 : 0;
    }
  }
  return mask;
}

std::vector<float> truth_of(const io::FloatMap& m, const std::function<double(double, double)>& f) {
  std::vector<float> t(m.size());
  for (int i = 0; i < m.lines; ++i) {
    for (int j = 0; j < m.samples; ++j) {
      t[static_cast<std::size_t>(i * m.samples + j)] =
          static_cast<float>(f(m.offset[0] + i * m.spacing[0], m.offset[1] + j * m.spacing[1]));
    }
  }
  return t;
}

io::FloatMap run(const EstimatorParams& p, const test::RfPair& pair) {
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const Status s = estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws));
  EXPECT_EQ(s, Status::ok) << to_string(s);
  return ws.strain;
}

// Uniform 1 % compression at 40 dB: |bias| < 3 % of the applied strain, SNRe >= 15.
void check_uniform(const io::ProbeGeometry& geo, double strain, const char* label) {
  SyntheticParams sp;
  sp.geometry = geo;
  sp.seed = 11;
  const auto pair = test::make_pair(sp, test::uniform_strain(strain));
  const EstimatorParams p;
  const auto m = run(p, pair);
  const auto all = mask_of(m, [](double, double) { return true; });
  const auto r = region_stats(m.data, all);
  const auto truth = truth_of(m, [strain](double, double) { return strain; });
  const auto err = error_vs_truth(m.data, truth, all);
  std::printf("[%s] applied %.4f mean %.6f bias %.3f %% of applied, SNRe %.1f, rmse %.2e, "
              "valid %zu/%zu\n",
              label, strain, r.mean, 100.0 * err.bias / strain, std::abs(snre(r)), err.rmse, r.count,
              m.size());
  EXPECT_LT(std::abs(err.bias), 0.03 * std::abs(strain));
  EXPECT_GE(std::abs(snre(r)), 15.0);
  EXPECT_GE(static_cast<double>(r.count), 0.99 * static_cast<double>(m.size()));
  // Without the stretching pass the same data give a lower SNRe (strain decorrelation).
  Workspace ws1(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, ws1, pair.pre, pair.post), Status::ok);
  const auto r1 = region_stats(ws1.strain.data, all);
  std::printf("[%s] single pass (no stretching): mean %.6f SNRe %.1f\n", label, r1.mean, std::abs(snre(r1)));
  EXPECT_GT(std::abs(snre(r)), std::abs(snre(r1)));
  EXPECT_EQ(m.geometry, geo); // geometry kept in the output
}

TEST(Estimator, UniformCompression1PercentConvex) {
  check_uniform(io::ProbeGeometry{}, 0.01, "convex");
}

TEST(Estimator, UniformCompression1PercentLinear) {
  io::ProbeGeometry lin;
  lin.convex = false;
  lin.transducer_radius_m = 0.0;
  lin.scan_line_pitch = 0.3e-3;
  check_uniform(lin, 0.01, "linear");
}

// A high transmit frequency at 1 % strain: the carrier period is 5.3 samples at
// 15 MHz / 80 MHz, and a 2 mm window (208 samples) drifts by 2 samples across
// itself, so pass 1 without stretching finds no peak above min_correlation.
// The two-pass estimate must still find the strain (issue 13: 3-15 MHz,
// 20-80 MHz), through its prestretch search.
void check_high_frequency(double f0_hz, double fs_hz, double strain, const char* label) {
  SyntheticParams sp;
  sp.samples = 3000;
  sp.centre_frequency_hz = f0_hz;
  sp.geometry.sampling_frequency_hz = fs_hz;
  sp.geometry.transmit_frequency_hz = f0_hz;
  sp.geometry.axial_resolution_m = 1540.0 / (2.0 * fs_hz);
  sp.seed = 21;
  const auto pair = test::make_pair(sp, test::uniform_strain(strain));
  const EstimatorParams p;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  // Without stretching nothing (or nearly nothing) is valid: the case is a real one.
  ASSERT_EQ(estimate(p, ws, pair.pre, pair.post), Status::ok);
  const auto all0 = mask_of(ws.strain, [](double, double) { return true; });
  const auto r0 = region_stats(ws.strain.data, all0);
  EXPECT_LT(static_cast<double>(r0.count), 0.2 * static_cast<double>(ws.strain.size())) << label;
  double eps_used = 0.0;
  ASSERT_EQ(estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws), &eps_used), Status::ok);
  const auto all = mask_of(ws.strain, [](double, double) { return true; });
  const auto r = region_stats(ws.strain.data, all);
  std::printf(
      "[%s] single pass valid %zu/%zu; two-pass prestretch %.5f, mean %.6f, SNRe %.1f, valid %zu/%zu\n",
      label, r0.count, ws.strain.size(), eps_used, r.mean, std::abs(snre(r)), r.count, ws.strain.size());
  EXPECT_NEAR(eps_used, strain, 0.1 * strain) << label;
  EXPECT_NEAR(r.mean, strain, 0.03 * strain) << label;
  EXPECT_GE(std::abs(snre(r)), 15.0) << label;
  EXPECT_GE(static_cast<double>(r.count), 0.95 * static_cast<double>(ws.strain.size())) << label;
}

TEST(Estimator, FindsOnePercentStrainAt15MHzSampledAt80MHz) {
  check_high_frequency(15e6, 80e6, 0.01, "15 MHz / 80 MHz, 1 %");
}

TEST(Estimator, FindsTwoPercentStrainAt12MHzSampledAt40MHz) {
  check_high_frequency(12e6, 40e6, 0.02, "12 MHz / 40 MHz, 2 %");
}

TEST(Estimator, DecompressionGivesNegativeStrain) {
  SyntheticParams sp;
  sp.seed = 5;
  const auto pair = test::make_pair(sp, test::uniform_strain(-0.01));
  const auto m = run(EstimatorParams{}, pair);
  const auto r = region_stats(m.data, mask_of(m, [](double, double) { return true; }));
  EXPECT_LT(r.mean, 0.0);
  EXPECT_NEAR(r.mean, -0.01, 0.03 * 0.01);
}

TEST(Estimator, ZeroCompressionGivesNearZeroStrain) {
  SyntheticParams sp;
  sp.seed = 3;
  const auto pair = test::make_pair(sp, test::uniform_strain(0.0));
  const auto m = run(EstimatorParams{}, pair);
  const auto all = mask_of(m, [](double, double) { return true; });
  const auto err = error_vs_truth(m.data, truth_of(m, [](double, double) { return 0.0; }), all);
  std::printf("[zero] bias %.2e rmse %.2e over %zu\n", err.bias, err.rmse, err.count);
  EXPECT_LT(std::abs(err.bias), 5e-4); // mean |strain| under 0.05 %
  EXPECT_LT(err.rmse, 5e-4);           // and its RMS too
  float worst = 0.0f;
  for (const float v : m.data) {
    worst = std::isfinite(v) ? std::max(worst, std::abs(v)) : worst;
  }
  std::printf("[zero] max |strain| %.2e\n", static_cast<double>(worst));
  EXPECT_LT(worst, 5e-4f); // every valid estimate under 0.05 %
}

// Stiff inclusion (3x stiffer: a third of the background strain).
struct InclusionCase {
  SyntheticParams sp;
  test::Inclusion inc;
  InclusionCase() {
    sp.lines = 48;
    sp.samples = 2400;
    sp.seed = 21;
    inc.centre_line = 24.0;
    inc.centre_sample = 1200.0;
    inc.radius_lines = 14.0;
    inc.radius_samples = 450.0;
    inc.strain_out = 0.01;
    inc.strain_in = 0.01 / 3.0;
  }
};

TEST(Estimator, StiffInclusionRatioAndCnr) {
  const InclusionCase c;
  const auto pair = test::make_pair(c.sp, test::inclusion_field(c.inc));
  const EstimatorParams p;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws)), Status::ok);
  const auto& m = ws.strain;
  const Grid& g = ws.grid();
  // Stay a full kernel support (window + kernel span) away from the disc edge.
  const double margin = g.window_samples + (g.kernel_windows - 1) * g.step_samples;
  const auto target = mask_of(m, [&](double u, double v) {
    return c.inc.inside(u, v) && c.inc.axial_distance_to_edge(u, v) > margin;
  });
  const auto background = mask_of(m, [&](double u, double v) {
    return !c.inc.inside(u, v) && c.inc.axial_distance_to_edge(u, v) > margin;
  });
  const auto rt = region_stats(m.data, target);
  const auto rb = region_stats(m.data, background);
  const double ratio = strain_ratio(rb, rt);
  const double true_ratio = c.inc.strain_out / c.inc.strain_in;
  const auto all = mask_of(m, [](double, double) { return true; });
  const auto truth = truth_of(m, [&](double u, double v) { return c.inc.strain(u, v); });
  const auto err = error_vs_truth(m.data, truth, all);
  std::printf("[inclusion] ratio %.3f (true %.3f), CNR %.1f dB, SNRe_b %.1f, SNRe_t %.1f, "
              "rmse %.2e, target n=%zu background n=%zu\n",
              ratio, true_ratio, cnr_db(rb, rt), snre(rb), snre(rt), err.rmse, rt.count, rb.count);
  ASSERT_GT(rt.count, 100u);
  ASSERT_GT(rb.count, 100u);
  EXPECT_NEAR(ratio, true_ratio, 0.15 * true_ratio);
  EXPECT_GE(cnr_db(rb, rt), 20.0);
}

TEST(Estimator, RoiRunEqualsSameRegionOfFullRun) {
  const InclusionCase c;
  const auto pair = test::make_pair(c.sp, test::inclusion_field(c.inc));
  const EstimatorParams p;
  Workspace full(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate_two_pass(p, full, pair.pre, pair.post, full_region(full)), Status::ok);
  Workspace roi_ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const Region roi{10, 20, 700, 900};
  ASSERT_EQ(estimate_two_pass(p, roi_ws, pair.pre, pair.post, roi), Status::ok);
  const auto& f = full.strain;
  const auto& r = roi_ws.strain;
  ASSERT_GT(r.samples, 10);
  EXPECT_EQ(r.lines, roi.lines);
  EXPECT_EQ(r.spacing[1], f.spacing[1]);
  // The ROI grid is a sub-grid of the full one, inside the ROI.
  const double jf = (r.offset[1] - f.offset[1]) / f.spacing[1];
  ASSERT_EQ(jf, std::round(jf));
  EXPECT_GE(r.offset[1], roi.sample0);
  EXPECT_LE(r.offset[1] + (r.samples - 1) * r.spacing[1], roi.sample0 + roi.samples - 1);
  EXPECT_LT(r.offset[1] - r.spacing[1], roi.sample0); // and it is the whole of it
  const int j0 = static_cast<int>(jf);
  int mismatches = 0;
  for (int i = 0; i < r.lines; ++i) {
    for (int j = 0; j < r.samples; ++j) {
      const float a = r.at(i, j);
      const float b = f.at(roi.line0 + i, j0 + j);
      if (!(a == b || (std::isnan(a) && std::isnan(b)))) {
        ++mismatches;
      }
    }
  }
  EXPECT_EQ(mismatches, 0); // bitwise equal, NaN where NaN
}

TEST(Estimator, LowCorrelationIsInvalidNotSmoothed) {
  SyntheticParams sp;
  sp.seed = 8;
  auto pair = test::make_pair(sp, test::uniform_strain(0.01));
  // Replace a band of the post frame by unrelated speckle: those windows decorrelate.
  SyntheticParams other = sp;
  other.seed = 99;
  const auto noise = test::make_pair(other, test::uniform_strain(0.0));
  for (int u = 0; u < sp.lines; ++u) {
    for (int v = 900; v < 1100; ++v) {
      pair.post.at(u, v) = noise.post.at(u, v);
    }
  }
  const EstimatorParams p;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, ws, pair.pre, pair.post), Status::ok);
  const auto& m = ws.strain;
  // Strain points whose kernel lies in the replaced band are NaN; far from it they are valid.
  const auto band = mask_of(m, [](double, double v) { return v > 960 && v < 1040; });
  const auto far = mask_of(m, [](double, double v) { return v < 600 || v > 1400; });
  const auto rb = region_stats(m.data, band);
  const auto rf = region_stats(m.data, far);
  EXPECT_EQ(rb.count, 0u);
  EXPECT_GT(rb.invalid, 0u);
  EXPECT_NEAR(rf.mean, 0.01, 0.0005);
}

// Below a decorrelated band the peak is found again even where the lag jumped
// out of the guided search's reach from the last valid window above (a slip of
// 30 samples hidden in the band: the guided block and its 4 re-centrings reach
// 3 + 16 lags). A line that lost its peak seeds from that last valid lag for
// at most K - 1 windows, then searches wide again (estimator.hpp), so the
// strain is back within about one strain kernel below the band. Seeding from
// the stale lag for ever would leave every line invalid below the band.
TEST(Estimator, BelowADecorrelatedBandALagJumpIsFoundAgainWithinAKernel) {
  SyntheticParams sp;
  sp.seed = 8;
  constexpr double kStrain = 0.01;
  constexpr double kSlip = 30.0; // samples, post - pre, below the band
  constexpr int kBandLo = 900;
  constexpr int kBandHi = 1100;
  auto pair = test::make_pair(
      sp, [](int, double z) { return -kStrain * z + (z >= 0.5 * (kBandLo + kBandHi) ? kSlip : 0.0); });
  SyntheticParams other = sp;
  other.seed = 99;
  const auto noise = test::make_pair(other, test::uniform_strain(0.0));
  for (int u = 0; u < sp.lines; ++u) {
    for (int v = kBandLo; v < kBandHi; ++v) {
      pair.post.at(u, v) = noise.post.at(u, v);
    }
  }
  const EstimatorParams p;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, ws, pair.pre, pair.post, full_region(ws), kStrain), Status::ok);
  const Grid& g = ws.grid();
  // Windows from the band's end on: K - 1 stale seeds, then a wide search; the strain
  // points whose kernel starts after that are valid again.
  const double back = kBandHi + (g.kernel_windows + 1) * g.step_samples + g.window_samples +
                      0.5 * (g.kernel_windows - 1) * g.step_samples;
  const auto below = mask_of(ws.strain, [back](double, double v) { return v > back; });
  const auto above = mask_of(ws.strain, [](double, double v) { return v < kBandLo - 200; });
  const auto rb = region_stats(ws.strain.data, below);
  const auto ra = region_stats(ws.strain.data, above);
  std::printf(
      "below the band (from sample %.0f): %zu valid, %zu invalid, mean %.5f; above: %zu valid, mean %.5f\n",
      back, rb.count, rb.invalid, rb.mean, ra.count, ra.mean);
  ASSERT_GT(rb.count + rb.invalid, 0u);
  EXPECT_GE(static_cast<double>(rb.count), 0.98 * static_cast<double>(rb.count + rb.invalid));
  EXPECT_NEAR(rb.mean, kStrain, 0.03 * kStrain);
  EXPECT_NEAR(ra.mean, kStrain, 0.03 * kStrain);
  // The displacement below the band carries the slip (samples, at the window's centre).
  const io::FloatMap& d = ws.displacement_samples;
  const int w = d.samples - 1;
  const double z = d.offset[1] + w * d.spacing[1];
  for (int u = 0; u < d.lines; ++u) {
    EXPECT_NEAR(d.at(u, w), -kStrain * z + kSlip, 1.0) << "line " << u;
  }
}

TEST(Estimator, NoAllocationPerFrame) {
  SyntheticParams sp;
  sp.seed = 4;
  const auto pair = test::make_pair(sp, test::uniform_strain(0.01));
  const EstimatorParams p;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, ws, pair.pre, pair.post), Status::ok);
  palpa::test::AllocationCounter counter;
  Status s1 = estimate(p, ws, pair.pre, pair.post);
  Status s2 = estimate_two_pass(p, ws, pair.pre, pair.post, Region{3, 10, 500, 600});
  Status s3 = estimate(p, ws, pair.pre, pair.post);
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_EQ(s1, Status::ok);
  EXPECT_EQ(s2, Status::ok);
  EXPECT_EQ(s3, Status::ok);
}

TEST(Estimator, GridOffsetAndSpacingFollowTheWindows) {
  const EstimatorParams p;
  const io::ProbeGeometry geo;
  const Grid g = Grid::make(p, geo, 2000);
  EXPECT_EQ(g.window_samples % 8, 0);
  EXPECT_NEAR(g.window_samples * geo.axial_resolution_m, p.window_length_m,
              4 * geo.axial_resolution_m); // rounded to a multiple of 8 samples
  EXPECT_EQ(g.step_samples, static_cast<int>(std::lround((1.0 - p.window_overlap) * g.window_samples)));
  EXPECT_EQ(g.windows, (2000 - g.window_samples) / g.step_samples + 1);
  Workspace ws(p, geo, 4, 2000);
  // Before any estimate the maps already carry the full-frame grid (consumers
  // build scan converters and ROI grids from it at configure time).
  const io::FloatMap before = ws.strain;
  const io::FloatMap disp_before = ws.displacement_samples;
  SyntheticParams sp;
  sp.lines = 4;
  const auto pair = test::make_pair(sp, test::uniform_strain(0.0));
  ASSERT_EQ(estimate(p, ws, pair.pre, pair.post), Status::ok);
  for (int k = 0; k < 2; ++k) {
    EXPECT_DOUBLE_EQ(before.offset[k], ws.strain.offset[k]);
    EXPECT_DOUBLE_EQ(before.spacing[k], ws.strain.spacing[k]);
    EXPECT_DOUBLE_EQ(disp_before.offset[k], ws.displacement_samples.offset[k]);
    EXPECT_DOUBLE_EQ(disp_before.spacing[k], ws.displacement_samples.spacing[k]);
  }
  EXPECT_EQ(before.lines, ws.strain.lines);
  EXPECT_EQ(before.samples, ws.strain.samples);
  EXPECT_DOUBLE_EQ(ws.strain.offset[1],
                   0.5 * (g.window_samples - 1) + 0.5 * (g.kernel_windows - 1) * g.step_samples);
  EXPECT_DOUBLE_EQ(ws.strain.spacing[1], g.step_samples);
  EXPECT_DOUBLE_EQ(ws.strain.offset[0], 0.0);
  EXPECT_DOUBLE_EQ(ws.strain.spacing[0], 1.0);
  EXPECT_EQ(ws.strain.samples, g.strain_points);
  EXPECT_DOUBLE_EQ(ws.displacement_samples.offset[1], 0.5 * (g.window_samples - 1));
}

TEST(Estimator, BadParametersThrowNamingTheKey) {
  EstimatorParams p;
  p.window_overlap = 1.0;
  try {
    (void)Grid::make(p, io::ProbeGeometry{}, 2000);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window_overlap"), std::string::npos);
  }
  io::ProbeGeometry bad_geo;
  bad_geo.axial_resolution_m = 0.0;
  EXPECT_THROW((void)Grid::make(EstimatorParams{}, bad_geo, 2000), std::invalid_argument);
  EXPECT_THROW((void)Grid::make(EstimatorParams{}, io::ProbeGeometry{}, 50), std::invalid_argument);
}

TEST(Estimator, InconsistentInputsReturnAStatus) {
  const EstimatorParams p;
  const io::ProbeGeometry geo;
  io::RfFrame a(geo, 8, 1000), b(geo, 8, 1000), small(geo, 8, 900);
  Workspace ws(p, geo, 8, 1000);
  EXPECT_EQ(estimate(p, ws, a, small), Status::size_mismatch);
  io::ProbeGeometry other = geo;
  other.convex = false;
  io::RfFrame c(other, 8, 1000);
  EXPECT_EQ(estimate(p, ws, a, c), Status::geometry_mismatch);
  EXPECT_EQ(estimate(p, ws, a, b, Region{6, 4, 0, 1000}), Status::roi_outside_frame);
  EXPECT_EQ(estimate(p, ws, a, b, Region{0, 8, -1, 100}), Status::roi_outside_frame);
  EXPECT_EQ(estimate(p, ws, a, b, Region{0, 8, 0, 20}), Status::roi_too_small);
  EXPECT_EQ(estimate(p, ws, a, b, full_region(ws), 0.7), Status::prestretch_out_of_range);
}

} // namespace
} // namespace palpa::elasto

namespace palpa::elasto {
namespace {

// Known sub-sample shifts of a whole frame (zero strain): cosine vs parabolic
// interpolation of the NCC peak. Bias (mean signed error) and mean |error| of
// the displacement, in samples.
struct ShiftError {
  double bias = 0.0, mean_abs = 0.0;
};
ShiftError shift_error(Interpolator kind, double shift) {
  test::SyntheticParams sp;
  sp.lines = 16;
  sp.samples = 1200;
  sp.seed = 31;
  const auto pair = test::make_pair(sp, [shift](int, double) { return shift; });
  EstimatorParams p;
  p.interpolator = kind;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  EXPECT_EQ(estimate(p, ws, pair.pre, pair.post), Status::ok);
  ShiftError e;
  std::size_t n = 0;
  for (const float d : ws.displacement_samples.data) {
    if (std::isfinite(d)) {
      e.bias += d - shift;
      e.mean_abs += std::abs(d - shift);
      ++n;
    }
  }
  e.bias /= static_cast<double>(n);
  e.mean_abs /= static_cast<double>(n);
  return e;
}

TEST(Estimator, CosineInterpolationBeatsParabolicOnKnownShifts) {
  double sum_cos = 0.0, sum_par = 0.0;
  for (const double shift : {0.1, 0.25, 0.4, 0.7, 1.3}) {
    const auto e_cos = shift_error(Interpolator::cosine, shift);
    const auto e_par = shift_error(Interpolator::parabolic, shift);
    std::printf("[shift %.2f] bias cosine %+.4f parabolic %+.4f, mean |error| cosine %.4f "
                "parabolic %.4f samples\n",
                shift, e_cos.bias, e_par.bias, e_cos.mean_abs, e_par.mean_abs);
    EXPECT_LT(e_cos.mean_abs, e_par.mean_abs) << "shift " << shift;
    EXPECT_LT(std::abs(e_cos.bias), 0.002) << "shift " << shift; // cosine: unbiased
    sum_cos += std::abs(e_cos.bias);
    sum_par += std::abs(e_par.bias);
  }
  EXPECT_LT(sum_cos, 0.25 * sum_par); // the parabola pulls towards the integer lag
}

} // namespace
} // namespace palpa::elasto

namespace palpa::elasto {
namespace {

TEST(Estimator, PoolingNeighbouringLinesRaisesSnreAtLowSnr) {
  SyntheticParams sp;
  sp.seed = 13;
  sp.snr_db = 15.0; // noisy: single-line NCC peaks jitter
  const auto pair = test::make_pair(sp, test::uniform_strain(0.01));
  EstimatorParams plain;
  EstimatorParams pooled;
  pooled.pool_half_lines = 1; // 3-line 2-D kernel
  const auto all = [](const io::FloatMap& m) { return mask_of(m, [](double, double) { return true; }); };
  const auto m0 = run(plain, pair);
  const auto m1 = run(pooled, pair);
  const auto r0 = region_stats(m0.data, all(m0));
  const auto r1 = region_stats(m1.data, all(m1));
  std::printf("[pool] 15 dB: SNRe single line %.1f (valid %zu), 3-line kernel %.1f (valid %zu)\n", snre(r0),
              r0.count, snre(r1), r1.count);
  EXPECT_GT(snre(r1), 1.3 * snre(r0)); // independent speckle per line: ~sqrt(3) expected
  EXPECT_NEAR(r1.mean, 0.01, 0.03 * 0.01);
}

TEST(Estimator, PooledRoiRunEqualsFullRunAndDoesNotAllocate) {
  SyntheticParams sp;
  sp.seed = 17;
  const auto pair = test::make_pair(sp, test::uniform_strain(0.01));
  EstimatorParams p;
  p.pool_half_lines = 2;
  Workspace full(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  Workspace roi_ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, full, pair.pre, pair.post, 0.01), Status::ok);
  const Region roi{5, 12, 400, 900};
  ASSERT_EQ(estimate(p, roi_ws, pair.pre, pair.post, roi, 0.01), Status::ok);
  palpa::test::AllocationCounter counter;
  ASSERT_EQ(estimate(p, roi_ws, pair.pre, pair.post, roi, 0.01), Status::ok);
  EXPECT_EQ(counter.count(), 0u);
  const auto& f = full.strain;
  const auto& r = roi_ws.strain;
  const int j0 = static_cast<int>(std::lround((r.offset[1] - f.offset[1]) / f.spacing[1]));
  int mismatches = 0;
  for (int i = 0; i < r.lines; ++i) {
    for (int j = 0; j < r.samples; ++j) {
      const float a = r.at(i, j), b = f.at(roi.line0 + i, j0 + j);
      mismatches += (a == b || (std::isnan(a) && std::isnan(b))) ? 0 : 1;
    }
  }
  EXPECT_EQ(mismatches, 0);
  EstimatorParams bad;
  bad.pool_half_lines = 5;
  EXPECT_THROW(Workspace(bad, pair.pre.geometry, 8, 2000), std::invalid_argument);
}

} // namespace
} // namespace palpa::elasto

namespace palpa::elasto {
namespace {

// A caller (runtime layer) may split a frame into line ranges, e.g. one per thread, each
// with its own workspace: the union equals the full-frame run.
TEST(Estimator, LineRangesTileTheFullFrameExactly) {
  const InclusionCase c;
  const auto pair = test::make_pair(c.sp, test::inclusion_field(c.inc));
  const EstimatorParams p;
  const double eps_s = 0.008;
  Workspace full(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(estimate(p, full, pair.pre, pair.post, eps_s), Status::ok);
  const int half = pair.pre.lines / 2;
  int mismatches = 0;
  for (const Region part :
       {Region{0, half, 0, pair.pre.samples}, Region{half, pair.pre.lines - half, 0, pair.pre.samples}}) {
    Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
    ASSERT_EQ(estimate(p, ws, pair.pre, pair.post, part, eps_s), Status::ok);
    ASSERT_EQ(ws.strain.samples, full.strain.samples);
    ASSERT_EQ(ws.strain.offset[1], full.strain.offset[1]);
    for (int i = 0; i < ws.strain.lines; ++i) {
      for (int j = 0; j < ws.strain.samples; ++j) {
        const float a = ws.strain.at(i, j), b = full.strain.at(part.line0 + i, j);
        mismatches += (a == b || (std::isnan(a) && std::isnan(b))) ? 0 : 1;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
}

} // namespace
} // namespace palpa::elasto
