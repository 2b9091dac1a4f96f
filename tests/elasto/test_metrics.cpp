// Quality metrics against closed forms.
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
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

TEST(Metrics, AReleasePairScoresAsACompression) {
  // The same field released (strain negated): its region figures are the
  // compression's (a run averages both kinds of pair), its bias changes sign.
  const io::FloatMap truth = gradient_truth();
  io::FloatMap est = truth;
  for (std::size_t k = 0; k < est.data.size(); ++k) {
    est.data[k] += (k % 3 == 0 ? 0.0008f : -0.0002f);
  }
  io::FloatMap truth_r = truth, est_r = est;
  for (std::size_t k = 0; k < est.data.size(); ++k) {
    truth_r.data[k] = -truth.data[k];
    est_r.data[k] = -est.data[k];
  }
  const TruthComparison c = compare_to_truth(est, truth, 2.0);
  const TruthComparison r = compare_to_truth(est_r, truth_r, 2.0);
  EXPECT_FALSE(c.release);
  EXPECT_TRUE(r.release);
  EXPECT_GT(c.snre, 0.0);
  EXPECT_NEAR(r.snre, c.snre, 1e-9 * c.snre);
  EXPECT_NEAR(r.cnr_db, c.cnr_db, 1e-9);
  EXPECT_NEAR(r.truth_cnr_db, c.truth_cnr_db, 1e-9);
  EXPECT_NEAR(r.strain_ratio, c.strain_ratio, 1e-9);
  EXPECT_GT(c.strain_ratio, 2.0); // the soft background over the stiff block, not its inverse
  EXPECT_EQ(r.target, c.target);
  EXPECT_NEAR(r.bias, -c.bias, 1e-12);
  EXPECT_NEAR(r.nrmse, c.nrmse, 1e-9);
}

TEST(Metrics, RegionsGivenPerTruthElement) {
  // Two targets on a 24 x 60 grid, each with a shell beside it, background
  // elsewhere with a depth gradient, a few elements excluded; the figures
  // against the closed forms of each region's own mean and SD.
  io::FloatMap truth(io::ProbeGeometry{}, 24, 60);
  std::vector<std::int16_t> labels(truth.size(), kBackgroundLabel);
  std::vector<std::uint8_t> in0(truth.size()), in1(truth.size()), sh0(truth.size()), sh1(truth.size()),
      back(truth.size());
  for (int u = 0; u < truth.lines; ++u) {
    for (int v = 0; v < truth.samples; ++v) {
      const auto k = static_cast<std::size_t>(u) * 60 + static_cast<std::size_t>(v);
      truth.at(u, v) = static_cast<float>(0.006 + 0.006 * v / 60.0);
      if (v >= 10 && v < 20 && u >= 10 && u < 14) {
        labels[k] = 0;
        truth.at(u, v) = 0.002f;
      } else if (v >= 10 && v < 20 && (u < 6 || u >= 18)) {
        labels[k] = shell_label(0);
      } else if (v >= 40 && v < 50 && u >= 10 && u < 14) {
        labels[k] = 1;
        truth.at(u, v) = 0.004f;
      } else if (v >= 40 && v < 50 && u >= 16 && u < 20) {
        labels[k] = shell_label(1);
      } else if (v == 30) {
        labels[k] = kExcludedLabel;
      }
      in0[k] = labels[k] == 0;
      in1[k] = labels[k] == 1;
      sh0[k] = labels[k] == shell_label(0);
      sh1[k] = labels[k] == shell_label(1);
      back[k] = labels[k] == kBackgroundLabel || sh0[k] != 0 || sh1[k] != 0;
    }
  }
  io::FloatMap est = truth;
  for (std::size_t k = 0; k < est.data.size(); ++k) {
    est.data[k] += static_cast<float>(0.0004 * std::sin(0.7 * static_cast<double>(k)));
  }
  const TruthComparison c = compare_to_truth(est, truth, labels);
  const double cnr0 = cnr_db(region_stats(est.data, sh0), region_stats(est.data, in0));
  const double cnr1 = cnr_db(region_stats(est.data, sh1), region_stats(est.data, in1));
  EXPECT_EQ(c.targets, 2);
  EXPECT_NEAR(c.cnr_db, 0.5 * (cnr0 + cnr1), 1e-9);
  EXPECT_NEAR(c.snre, snre(region_stats(est.data, back)), 1e-9);
  const double ratio0 = strain_ratio(region_stats(truth.data, sh0), region_stats(truth.data, in0));
  const double ratio1 = strain_ratio(region_stats(truth.data, sh1), region_stats(truth.data, in1));
  EXPECT_NEAR(c.truth_ratio, 0.5 * (ratio0 + ratio1), 1e-9);
  EXPECT_EQ(c.target, 80u);
  EXPECT_EQ(c.compared, truth.size()); // the error is over every point with a truth, labelled or not
  // A target with no shell is not scored: the CNR is target 0's alone.
  for (auto& l : labels) {
    l = l == shell_label(1) ? kBackgroundLabel : l;
  }
  const TruthComparison one = compare_to_truth(est, truth, labels);
  EXPECT_EQ(one.targets, 1);
  EXPECT_NEAR(one.cnr_db, cnr0, 1e-9);
  // Labels off the strain's grid are refused, naming both sizes.
  labels.pop_back();
  try {
    (void)compare_to_truth(est, truth, labels);
    FAIL() << "a short label array was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("1439 labels"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("24 x 60"), std::string::npos) << e.what();
  }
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
