// The estimator's confidence map as the haptic renderer uses it: the lowest
// peak NCC over each strain kernel, and low confidence lowering the ROI
// weight of the virtual probe (on synthetic RF, tests/elasto/synthetic_rf).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "palpa/elasto/estimator.hpp"
#include "palpa/haptics/virtual_probe.hpp"
#include "palpa/runtime/imaging.hpp"
#include "synthetic_rf.hpp"

namespace palpa {
namespace {

TEST(ElastogramConfidence, LowCorrelationLowersTheRoiWeight) {
  elasto::test::SyntheticParams sp;
  sp.seed = 8;
  auto pair = elasto::test::make_pair(sp, elasto::test::uniform_strain(0.01));
  // Samples 900..1100 of the post frame: mostly unrelated speckle (NCC ~ 0.35).
  elasto::test::SyntheticParams other = sp;
  other.seed = 99;
  const auto noise = elasto::test::make_pair(other, elasto::test::uniform_strain(0.0));
  for (int u = 0; u < sp.lines; ++u) {
    for (int v = 900; v < 1100; ++v) {
      pair.post.at(u, v) =
          static_cast<std::int16_t>(std::lround(0.35 * pair.post.at(u, v) + 0.94 * noise.post.at(u, v)));
    }
  }
  elasto::EstimatorParams p;
  p.min_correlation = 0.0; // keep the poorly correlated estimates as strain: the confidence tells
  elasto::Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(elasto::estimate(p, ws, pair.pre, pair.post), elasto::Status::ok);
  io::FloatMap conf = ws.strain;
  ASSERT_TRUE(elasto::strain_confidence(ws, conf));
  ASSERT_EQ(conf.samples, ws.strain.samples);
  ASSERT_EQ(conf.offset[1], ws.strain.offset[1]);

  // The lowest NCC of the kernel: high far from the band (1 % strain, no
  // stretching: some decorrelation), low inside it.
  const int kk = ws.grid().kernel_windows;
  int far_low = 0, far_n = 0, band_low = 0, band_n = 0, mismatches = 0;
  for (int u = 0; u < conf.lines; ++u) {
    for (int j = 0; j < conf.samples; ++j) {
      const double v = conf.offset[1] + j * conf.spacing[1];
      const float c = conf.at(u, j);
      float lowest = ws.correlation.at(u, j);
      for (int i = 1; i < kk; ++i) {
        lowest = std::fmin(lowest, ws.correlation.at(u, j + i));
      }
      mismatches += std::isfinite(c) && c != lowest ? 1 : 0;
      if ((v < 600 || v > 1400) && std::isfinite(c)) { // (NaN: a window without a peak, no estimate)
        ++far_n;
        far_low += !(c >= 0.75f) ? 1 : 0; // the default min_correlation: a valid estimate
      } else if (v > 960 && v < 1040) {
        ++band_n;
        band_low += !(c >= 0.5f) ? 1 : 0;
      }
    }
  }
  std::printf("confidence below 0.75 far from the band: %d / %d; below 0.5 in the band: %d / %d\n", far_low,
              far_n, band_low, band_n);
  EXPECT_EQ(mismatches, 0);
  EXPECT_LT(far_low, far_n / 5);        // most of the well-correlated region (> 80 %)
  EXPECT_GT(band_low, 9 * band_n / 10); // > 90 % of the decorrelated band

  // The virtual probe's ROI weight: lowered in the band, unchanged far from it.
  haptics::VirtualProbeParams vpp; // min_confidence 0.5
  vpp.roi_width_m = 2e-3;
  vpp.roi_height_m = 2e-3;
  haptics::VirtualProbe vp(vpp, haptics::GridGeometry::of(ws.strain), 0.02);
  vp.set_centre(16.0, 1000.0);
  const haptics::RoiStrain band_with = vp.strain(ws.strain, &conf);
  const haptics::RoiStrain band_without = vp.strain(ws.strain, nullptr);
  EXPECT_GT(band_without.valid_weight, 0.0);
  EXPECT_LT(band_with.valid_weight, 0.2 * band_without.valid_weight);
  vp.set_centre(16.0, 400.0);
  const haptics::RoiStrain far_with = vp.strain(ws.strain, &conf);
  const haptics::RoiStrain far_without = vp.strain(ws.strain, nullptr);
  EXPECT_TRUE(far_with.valid);
  EXPECT_GT(far_with.valid_weight, 0.9 * far_without.valid_weight);
  EXPECT_NEAR(far_with.mean, 0.01, 0.001);
}

TEST(ElastogramConfidence, AMapOfTheWrongSizeIsRefused) {
  elasto::test::SyntheticParams sp;
  const auto pair = elasto::test::make_pair(sp, elasto::test::uniform_strain(0.01));
  const elasto::EstimatorParams p;
  elasto::Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ASSERT_EQ(elasto::estimate(p, ws, pair.pre, pair.post), elasto::Status::ok);
  io::FloatMap small(pair.pre.geometry, 4, 4);
  small.data.assign(small.data.size(), 7.0f);
  EXPECT_FALSE(elasto::strain_confidence(ws, small));
  EXPECT_EQ(small.data[0], 7.0f);
}

} // namespace

// A scanner stamps its frames on its own clock (Unix time over ROS 2 or
// OpenIGTLink); the haptic loop and the supervisor measure an elastogram's
// age on the product's clock. The published elastogram carries the time the
// product took its post frame, the strain map the frame's own stamp.
TEST(ImagingPipeline, TheElastogramsTimeIsWhenTheProductTookThePostFrameNotTheScannersStamp) {
  elasto::test::SyntheticParams sp;
  sp.seed = 8;
  auto pair = elasto::test::make_pair(sp, elasto::test::uniform_strain(0.01));
  constexpr double kUnix = 1.7e9; // the scanner's clock
  runtime::ImagingPipeline imaging(runtime::ImagingParams{}, pair.pre);
  EXPECT_EQ(imaging.latest(), nullptr);
  const auto push = [&](const io::RfFrame& f, double stamp, double taken) {
    imaging.input().data = f.data;
    imaging.input().timestamp_s = stamp;
    imaging.input().frame_id = f.frame_id;
    imaging.submit(taken);
    imaging.wait();
  };
  push(pair.pre, kUnix, 12.000);
  push(pair.post, kUnix + 0.025, 12.031);
  const haptics::Elastogram* e = imaging.latest();
  ASSERT_NE(e, nullptr);
  ASSERT_NE(e->strain, nullptr);
  EXPECT_DOUBLE_EQ(e->timestamp_s, 12.031);
  EXPECT_DOUBLE_EQ(e->strain->timestamp_s, kUnix + 0.025);
}

} // namespace palpa
