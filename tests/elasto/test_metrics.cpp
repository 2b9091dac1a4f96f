// Quality metrics against closed forms.
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/elasto/metrics.hpp"

namespace palpa::elasto {
namespace {

TEST(Metrics, RegionStatsMeanAndPopulationStd) {
  const std::vector<float> v{1, 2, 3, 4, 100, std::numeric_limits<float>::quiet_NaN()};
  const std::vector<std::uint8_t> m{1, 1, 1, 1, 0, 1};
  const auto r = region_stats(v, m);
  EXPECT_EQ(r.count, 4u);
  EXPECT_EQ(r.invalid, 1u);
  EXPECT_DOUBLE_EQ(r.mean, 2.5);
  EXPECT_DOUBLE_EQ(r.stddev, std::sqrt(1.25)); // population: mean of (1.5^2, .5^2, .5^2, 1.5^2)
  EXPECT_DOUBLE_EQ(snre(r), 2.5 / std::sqrt(1.25));
}

TEST(Metrics, CnrClosedForm) {
  RegionStats b{0.01, 0.001, 10, 0};
  RegionStats t{0.004, 0.0005, 10, 0};
  // 2 (0.006)^2 / (1e-6 + 0.25e-6) = 57.6 -> 17.604 dB
  EXPECT_NEAR(cnr_db(b, t), 10.0 * std::log10(57.6), 1e-9);
  EXPECT_DOUBLE_EQ(strain_ratio(b, t), 2.5);
}

TEST(Metrics, BiasAndRmseAgainstTruth) {
  const std::vector<float> e{1.0f, 2.0f, 4.0f, 7.0f};
  const std::vector<float> t{1.0f, 1.0f, 1.0f, 1.0f};
  const std::vector<std::uint8_t> m{1, 1, 1, 0};
  const auto r = error_vs_truth(e, t, m);
  EXPECT_EQ(r.count, 3u);
  EXPECT_DOUBLE_EQ(r.bias, (0.0 + 1.0 + 3.0) / 3.0);
  EXPECT_DOUBLE_EQ(r.rmse, std::sqrt((0.0 + 1.0 + 9.0) / 3.0));
}

/// A non-uniform truth (a depth gradient in the background, a soft-strain
/// block as the stiff target) on a 24 x 60 grid.
io::FloatMap gradient_truth() {
  io::FloatMap t(io::ProbeGeometry{}, 24, 60);
  for (int u = 0; u < t.lines; ++u) {
    for (int v = 0; v < t.samples; ++v) {
      const bool target = u >= 8 && u < 16 && v >= 20 && v < 40;
      t.at(u, v) = target ? 0.003f : static_cast<float>(0.008 + 0.004 * v / t.samples);
    }
  }
  return t;
}

TEST(Metrics, NormalisedRmsErrorAndTheTruthsOwnContrast) {
  const io::FloatMap truth = gradient_truth();
  // The estimate equal to the truth: no error, and its SNRe/CNR are the truth's own.
  const TruthComparison same = compare_to_truth(truth, truth, 2.0);
  EXPECT_DOUBLE_EQ(same.nrmse, 0.0);
  EXPECT_DOUBLE_EQ(same.snre, same.truth_snre);
  EXPECT_DOUBLE_EQ(same.cnr_db, same.truth_cnr_db);
  // The gradient alone limits the background's SNRe (mean / SD of the truth):
  // finite, not the infinity of a uniform field.
  EXPECT_GT(same.truth_snre, 5.0);
  EXPECT_LT(same.truth_snre, 20.0);
  // An alternating error of 0.0005: RMS error 0.0005, over the truth's RMS.
  io::FloatMap est = truth;
  double truth_sq = 0.0;
  for (std::size_t k = 0; k < est.data.size(); ++k) {
    est.data[k] += (k % 2 == 0 ? 0.0005f : -0.0005f);
    truth_sq += static_cast<double>(truth.data[k]) * truth.data[k];
  }
  const TruthComparison c = compare_to_truth(est, truth, 2.0);
  const double truth_rms = std::sqrt(truth_sq / static_cast<double>(truth.data.size()));
  EXPECT_NEAR(c.nrmse, 0.0005 / truth_rms, 1e-5);
  EXPECT_NEAR(c.truth_rms, truth_rms, 1e-9);       // what a run pools its pairs with (TruthScorer)
  EXPECT_DOUBLE_EQ(c.truth_snre, same.truth_snre); // the truth's figures do not depend on the estimate
  EXPECT_DOUBLE_EQ(c.truth_cnr_db, same.truth_cnr_db);
  EXPECT_LT(c.cnr_db, c.truth_cnr_db); // the error adds variance to both regions
}

TEST(Metrics, SizeMismatchThrows) {
  const std::vector<float> v{1, 2};
  const std::vector<std::uint8_t> m{1};
  EXPECT_THROW((void)region_stats(v, m), std::invalid_argument);
  EXPECT_THROW((void)error_vs_truth(v, v, m), std::invalid_argument);
}

TEST(Metrics, CrlbDecreasesWithWindowAndMatchesFormula) {
  StrainFilterInputs in{2.6e-6, 4.5e6, 2.7e6, 0.99, 100.0, 2.6e-6};
  const double b = 2.7e6, f0 = 4.5e6, t = 2.6e-6;
  const double factor = (1.0 + 1e-4) * (1.0 + 1e-4) / (0.99 * 0.99) - 1.0;
  const double expect = std::sqrt(
      3.0 / (2.0 * std::numbers::pi * std::numbers::pi * t * (b * b * b + 12.0 * b * f0 * f0)) * factor);
  EXPECT_NEAR(delay_crlb_s(in), expect, 1e-20);
  auto longer = in;
  longer.window_s *= 4.0;
  EXPECT_NEAR(delay_crlb_s(longer), expect / 2.0, 1e-20); // sigma ~ 1/sqrt(T)
  EXPECT_NEAR(strain_filter_snre_bound(in, 0.01), 0.01 * t / (std::sqrt(2.0) * expect), 1e-9);
}

} // namespace
} // namespace palpa::elasto
