// The robust, regularised estimator (robust.hpp) against the plain NCC on RF
// pairs from realistic_rf.hpp, a generator neither method was developed on:
// linear-probe pairs like the recordings of issue 13 (6.3 MHz, 40 MHz, 384
// lines, 0.07 mm pitch, 25 dB, lateral motion, out-of-plane decorrelation,
// attenuation) and convex pairs like the paper's 4DC7-3/40.
//
// The table of figures (plain vs robust) is printed by
//   build/tests/elasto/test_elasto --gtest_filter='RealData*'
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/metrics.hpp"
#include "realistic_rf.hpp"

namespace palpa::elasto {
namespace {

using test::InclusionMotion;
using test::RealisticPair;
using test::RealisticParams;

struct Figures {
  double cnr_db = 0.0, snre = 0.0, ratio = 0.0, truth_ratio = 0.0, valid = 0.0, nrmse = 0.0;
  std::size_t target = 0, background = 0;
};

// Scores a strain map against the known field: target = inside the inclusion, a kernel
// half-span (plus 0.5 mm laterally blurred) from its edge; background = the depths of the
// inclusion, within 3 radii laterally, the same margin outside it.
Figures score(const io::FloatMap& m, const RealisticPair& pair, const InclusionMotion& mo, double margin_m) {
  const io::ProbeGeometry& g = m.geometry;
  const double centre = 0.5 * (pair.pre.lines - 1);
  std::vector<std::uint8_t> tgt(m.size(), 0), bkg(m.size(), 0), all(m.size(), 0);
  std::vector<float> truth(m.size(), 0.0f);
  std::size_t valid = 0;
  for (int i = 0; i < m.lines; ++i) {
    for (int j = 0; j < m.samples; ++j) {
      const double u = m.offset[0] + i * m.spacing[0];
      const double v = m.offset[1] + j * m.spacing[1];
      const double r = v * g.axial_resolution_m;
      double x = 0.0, y = 0.0;
      if (g.convex) {
        const double th = (u - centre) * g.scan_line_pitch;
        x = (g.transducer_radius_m + r) * std::sin(th);
        y = (g.transducer_radius_m + r) * std::cos(th) - g.transducer_radius_m;
      } else {
        x = (u - centre) * g.scan_line_pitch;
        y = r;
      }
      const double d = std::hypot(x - mo.centre_x_m, y - mo.centre_y_m);
      const auto k =
          static_cast<std::size_t>(i) * static_cast<std::size_t>(m.samples) + static_cast<std::size_t>(j);
      tgt[k] = d < mo.radius_m - margin_m ? 1 : 0;
      bkg[k] = (d > mo.radius_m + margin_m && std::abs(y - mo.centre_y_m) <= mo.radius_m &&
                std::abs(x - mo.centre_x_m) <= 3.0 * mo.radius_m)
                   ? 1
                   : 0;
      const int ti = static_cast<int>(std::lround(u));
      const int tj =
          std::clamp(static_cast<int>(std::lround(v / pair.truth.spacing[1])), 0, pair.truth.samples - 1);
      truth[k] = pair.truth.at(std::clamp(ti, 0, pair.truth.lines - 1), tj);
      all[k] = 1;
      valid += std::isfinite(m.data[k]) ? 1u : 0u;
    }
  }
  const auto rt = region_stats(m.data, tgt);
  const auto rb = region_stats(m.data, bkg);
  const auto tt = region_stats(truth, tgt);
  const auto tb = region_stats(truth, bkg);
  const auto err = error_vs_truth(m.data, truth, all);
  const auto tall = region_stats(truth, all);
  Figures f;
  f.cnr_db = cnr_db(rb, rt);
  f.snre = snre(rb);
  f.ratio = strain_ratio(rb, rt);
  f.truth_ratio = strain_ratio(tb, tt);
  f.valid = static_cast<double>(valid) / static_cast<double>(m.size());
  f.nrmse = err.rmse / std::abs(tall.mean);
  f.target = rt.count;
  f.background = rb.count;
  return f;
}

struct Case {
  const char* label;
  RealisticParams rp;
  InclusionMotion mo;
};

Case linear_case(double strain, double lateral_m, std::uint64_t seed) {
  Case c{"", {}, {}};
  c.rp.geometry = test::linear_probe();
  c.rp.seed = seed;
  c.mo.background_strain = strain;
  c.mo.centre_y_m = 0.02;
  c.mo.radius_m = 5e-3;
  c.mo.lateral_shift_m = lateral_m;
  return c;
}

Case convex_case(double strain, std::uint64_t seed) {
  Case c{"", {}, {}};
  c.rp.geometry = io::ProbeGeometry{}; // 4DC7-3/40: convex, 39.8 mm radius, 4.5 MHz, 40 MHz
  c.rp.lines = 128;
  c.rp.samples = 2560;
  c.rp.lateral_fwhm_m = 1.0e-3;
  c.rp.scatterers_per_mm2 = 60.0;
  c.rp.seed = seed;
  c.mo.background_strain = strain;
  c.mo.centre_y_m = 0.03;
  c.mo.radius_m = 6e-3;
  c.mo.lateral_shift_m = 0.3e-3;
  return c;
}

struct Both {
  Figures plain, robust;
  double lateral_centre = 0.0, lateral_slope = 0.0;
};

Both run_both(const Case& c, const RealisticPair& pair) {
  Both out;
  for (const Method method : {Method::plain, Method::robust}) {
    EstimatorParams p;
    p.method = method;
    Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
    double eps_used = 0.0;
    const Status s = estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws), &eps_used);
    EXPECT_EQ(s, Status::ok) << to_string(s);
    const double margin_m = kernel_half_span_samples(ws.grid()) * pair.pre.geometry.axial_resolution_m;
    const Figures f = score(ws.strain, pair, c.mo, margin_m);
    (method == Method::plain ? out.plain : out.robust) = f;
    if (method == Method::robust) {
      const int n = pair.pre.lines;
      out.lateral_centre = ws.lateral_shift_lines[static_cast<std::size_t>(n / 2)];
      out.lateral_slope =
          (ws.lateral_shift_lines[static_cast<std::size_t>(n - 1)] - ws.lateral_shift_lines[0]) / (n - 1.0);
    }
    std::printf("| %-34s | %-6s | %6.1f | %6.1f | %5.2f (%4.2f) | %5.3f | %5.3f |\n", c.label,
                method == Method::plain ? "plain" : "robust", f.cnr_db, f.snre, f.ratio, f.truth_ratio,
                f.nrmse, f.valid);
  }
  return out;
}

void header() {
  std::printf(
      "| pair                               | method |CNR dB | SNRe_b | ratio (true) | nRMSE | valid |\n");
}

TEST(RealDataLinear, SmallStrain03Percent25dB) {
  header();
  Case c = linear_case(0.003, 0.3e-3, 101);
  c.label = "linear 0.3 %, 25 dB, lateral 0.3 mm";
  const auto pair = test::make_realistic_pair(c.rp, c.mo);
  const Both b = run_both(c, pair);
  EXPECT_GE(b.robust.cnr_db, 12.0);
  EXPECT_NEAR(b.robust.ratio, b.robust.truth_ratio, 0.2 * b.robust.truth_ratio);
  EXPECT_NEAR(b.robust.truth_ratio, 3.0, 0.05); // the truth itself: a 3x stiffer inclusion
  EXPECT_GT(b.robust.target, 200u);
  EXPECT_GT(b.robust.background, 2000u);
  // The lateral displacement: the rigid 0.3 mm shift (4.3 lines) at the centre.
  std::printf("lateral: centre %.2f lines (true %.2f), slope %.5f lines/line (true %.5f)\n", b.lateral_centre,
              c.mo.lateral_shift_m / c.rp.geometry.scan_line_pitch, b.lateral_slope,
              c.mo.poisson * c.mo.background_strain);
  EXPECT_NEAR(b.lateral_centre, c.mo.lateral_shift_m / c.rp.geometry.scan_line_pitch, 0.5);
}

TEST(RealDataLinear, OnePercent25dB) {
  header();
  Case c = linear_case(0.01, 0.4e-3, 202);
  c.label = "linear 1 %, 25 dB, lateral 0.4 mm";
  const auto pair = test::make_realistic_pair(c.rp, c.mo);
  const Both b = run_both(c, pair);
  EXPECT_GE(b.robust.snre, 15.0);
  EXPECT_GE(b.robust.cnr_db, 20.0);
  EXPECT_NEAR(b.robust.ratio, b.robust.truth_ratio, 0.2 * b.robust.truth_ratio);
  std::printf("lateral: centre %.2f lines (true %.2f), slope %.5f lines/line (true %.5f)\n", b.lateral_centre,
              c.mo.lateral_shift_m / c.rp.geometry.scan_line_pitch, b.lateral_slope,
              c.mo.poisson * c.mo.background_strain);
  EXPECT_NEAR(b.lateral_centre, c.mo.lateral_shift_m / c.rp.geometry.scan_line_pitch, 0.5);
  EXPECT_NEAR(b.lateral_slope, c.mo.poisson * c.mo.background_strain,
              0.5 * c.mo.poisson * c.mo.background_strain);
}

// Without lateral motion the plain NCC is usable; the robust method still wins on noise.
TEST(RealDataLinear, OnePercentNoLateralMotion) {
  header();
  Case c = linear_case(0.01, 0.0, 505);
  c.mo.poisson = 0.0;
  c.label = "linear 1 %, 25 dB, no lateral motion";
  const auto pair = test::make_realistic_pair(c.rp, c.mo);
  const Both b = run_both(c, pair);
  EXPECT_GE(b.robust.cnr_db, b.plain.cnr_db);
  EXPECT_GE(b.robust.snre, b.plain.snre);
  EXPECT_NEAR(b.lateral_centre, 0.0, 0.5);
}

TEST(RealDataConvex, OnePercent25dB) {
  header();
  Case c = convex_case(0.01, 303);
  c.label = "convex 4DC7 1 %, 25 dB, lateral 0.3 mm";
  const auto pair = test::make_realistic_pair(c.rp, c.mo);
  const Both b = run_both(c, pair);
  EXPECT_GE(b.robust.cnr_db, b.plain.cnr_db);
  EXPECT_NEAR(b.robust.ratio, b.robust.truth_ratio, 0.2 * b.robust.truth_ratio);
}

TEST(RealDataRobust, DoesNotAllocateAndChecksParameters) {
  Case c = linear_case(0.005, 0.2e-3, 404);
  c.rp.lines = 96;
  c.rp.samples = 1400;
  c.mo.centre_y_m = 0.013;
  c.mo.radius_m = 3e-3;
  const auto pair = test::make_realistic_pair(c.rp, c.mo);
  EstimatorParams p;
  p.method = Method::robust;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const Region roi{30, 32, 300, 1000};
  ASSERT_EQ(estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws)), Status::ok);
  {
    palpa::test::AllocationCounter counter;
    double eps = 0.0;
    ASSERT_EQ(estimate_two_pass(p, ws, pair.pre, pair.post, full_region(ws), &eps), Status::ok);
    ASSERT_EQ(estimate_two_pass(p, ws, pair.pre, pair.post, roi, &eps), Status::ok);
    ASSERT_EQ(estimate(p, ws, pair.pre, pair.post, roi, eps), Status::ok);
    EXPECT_EQ(counter.count(), 0u);
    EXPECT_NEAR(eps, 0.005, 0.002);
  }
  EXPECT_EQ(ws.strain.lines, roi.lines);
  // The workspace was sized for its max_lateral_lines.
  EstimatorParams other = p;
  other.max_lateral_lines = 4;
  EXPECT_EQ(estimate(other, ws, pair.pre, pair.post, roi, 0.0), Status::lateral_out_of_range);
  // Out-of-range tunables name themselves.
  auto throws_naming = [&](EstimatorParams q, const char* key) {
    try {
      Workspace bad(q, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
      ADD_FAILURE() << key << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  EstimatorParams q = p;
  q.max_lateral_lines = 33;
  throws_naming(q, "max_lateral_lines");
  q = p;
  q.regularisation_axial = -1.0;
  throws_naming(q, "regularisation_axial");
  q = p;
  q.regularisation_lateral = 2e4;
  throws_naming(q, "regularisation_lateral");
  q = p;
  q.robust_scale_samples = 0.0;
  throws_naming(q, "robust_scale_samples");
  q = p;
  q.robust_iterations = 0;
  throws_naming(q, "robust_iterations");
  q = p;
  q.relaxation_sweeps = 11;
  throws_naming(q, "relaxation_sweeps");
  q = p;
  q.robust_min_correlation = 1.0;
  throws_naming(q, "robust_min_correlation");
}

} // namespace
} // namespace palpa::elasto
