// The live modulus stage on its thread: what it takes (one pair per
// 1/rate_hz, the forces at the pair's frame stamps from the ForceHistory),
// when it publishes (lock-step: 1/rate_hz after the post frame; paced: when
// done, dropping what comes while it is busy), and that the force it passes
// sets the map's scale (doubling the force doubles E, mechanics/modulus.hpp).
// In palpa_threads_tests: scripts/tsan.sh runs it under ThreadSanitizer.
#include <cmath>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/runtime/force_history.hpp"
#include "palpa/runtime/modulus_stage.hpp"

using namespace palpa;

namespace {

struct Rig {
  io::RfFrame frame;
  io::FloatMap strain;
  runtime::ForceHistory forces{8192};

  /// The paper's probe (128 lines, 5120 samples); a strain grid of 128 x 60
  /// points every 80 samples from sample 125, 0.5 % compression everywhere;
  /// the force F(t) = scale (5 + 2 t) N sampled at 1 kHz for 4 s.
  explicit Rig(double scale) : frame(io::ProbeGeometry{}, 128, 64) {
    frame.geometry.axial_resolution_m = 1.925e-5;
    strain = io::FloatMap(frame.geometry, 128, 60);
    strain.offset[1] = 125.0;
    strain.spacing[1] = 80.0;
    std::fill(strain.data.begin(), strain.data.end(), 0.005f);
    for (int j = 0; j < 4000; ++j) {
      const double t = 1e-3 * j;
      forces.push(t, scale * (5.0 + 2.0 * t));
    }
  }
  /// Frame k at 40 Hz (stamp 0.025 k), paired with frame k − 4.
  void feed(runtime::ModulusStage& s, std::uint64_t k) {
    frame.timestamp_s = 0.025 * static_cast<double>(k);
    frame.frame_id = k + 1;
    const runtime::ImagingFrame f{frame, k, k >= 4, k >= 4 ? k - 4 : 0, strain, frame.timestamp_s};
    s.on_frame(f);
  }
};

runtime::ModulusSetup setup() {
  runtime::ModulusSetup m;
  m.enabled = true;
  m.rate_hz = 2.0;
  m.params.iterations = 3; // cost: the test is about the stage, not the accuracy
  m.min_force_increment_N = 0.05;
  m.force_window_s = 0.0; // the force interpolated at each stamp (the window mean: test_force_history)
  return m;
}

} // namespace

TEST(ModulusStage, LockStepTakesOnePairPerPeriodWithTheForcesAtItsFrameStamps) {
  Rig rig(1.0);
  runtime::ModulusStage stage(setup(), rig.frame, rig.strain, rig.forces, false);
  std::vector<runtime::PublishedModulus> seen;
  stage.on_published([&](const runtime::PublishedModulus& m) { seen.push_back(m); });
  for (std::uint64_t k = 0; k < 70; ++k) { // 1.75 s of frames
    rig.feed(stage, k);
  }
  stage.finish();
  // Taken at frames 4 (t = 0.1 s), 24, 44, 64; each collected at the frame
  // 0.5 s after its post frame (the last one by finish()).
  ASSERT_EQ(stage.taken(), 4);
  EXPECT_EQ(stage.published(), 4);
  EXPECT_EQ(stage.warm_maps(), 3); // the first cold, the next warm (cold_start_every 8)
  EXPECT_EQ(stage.dropped_busy(), 0);
  EXPECT_EQ(stage.failed(), 0);
  ASSERT_EQ(seen.size(), 4u);
  for (std::size_t i = 0; i < seen.size(); ++i) {
    const double t_post = 0.025 * static_cast<double>(4 + 20 * i);
    const double t_pre = t_post - 0.1;
    EXPECT_NEAR(seen[i].timestamp_s, t_post, 1e-12);
    EXPECT_NEAR(seen[i].pre_timestamp_s, t_pre, 1e-12);
    EXPECT_NEAR(seen[i].force_pre_N, 5.0 + 2.0 * t_pre, 1e-9);
    EXPECT_NEAR(seen[i].force_increment_N, 0.2, 1e-9);
  }
  // The control thread's view: the last one.
  const runtime::PublishedModulus* m = stage.latest();
  ASSERT_NE(m, nullptr);
  EXPECT_NEAR(m->timestamp_s, 0.025 * 64, 1e-12);
  EXPECT_EQ(m->modulus.lines, rig.strain.lines);
  EXPECT_EQ(m->modulus.samples, rig.strain.samples);
}

// palpa run: a scanner stamps its frames on its own clock (here 1.7e9 s,
// unix time), the force samples are on the product's (0..4 s), and the
// product takes each frame after a delay that varies: 4 ms at every 4th
// frame, up to 23 ms more at the others (transport, and the wait for the
// control loop's frame boundary). With FrameClock::taken each frame's own
// stamp is mapped onto the force clock by the least delay (4 ms): ΔF spans
// the frames' own 0.1 s whatever the delays of the two frames were (taking
// the force at each frame's taking would put their difference, up to
// 2 N/s x 23 ms = 0.046 N, into ΔF). The maps keep the frames' own stamps.
// With FrameClock::frame the same frames find no force sample and are
// skipped. Tolerance: a stamp near 1.7e9 s is a double to 0.24 µs, 0.5 µN
// of this 2 N/s ramp.
TEST(ModulusStage, WithTheTakenClockTheForcesAreAtTheFramesOwnStampsOnTheForceClock) {
  constexpr double kScannerEpoch = 1.7e9;
  constexpr double kLeastDelay = 0.004;
  const auto delay = [](std::uint64_t k) {
    return kLeastDelay + (k % 4 == 0 ? 0.0 : 1e-3 * static_cast<double>((k * 7) % 24));
  };
  for (const auto clock :
       {runtime::ModulusStage::FrameClock::taken, runtime::ModulusStage::FrameClock::frame}) {
    Rig rig(1.0);
    runtime::ModulusStage stage(setup(), rig.frame, rig.strain, rig.forces, false, clock);
    std::vector<runtime::PublishedModulus> seen;
    stage.on_published([&](const runtime::PublishedModulus& m) { seen.push_back(m); });
    for (std::uint64_t k = 0; k < 70; ++k) {
      rig.frame.timestamp_s = kScannerEpoch + 0.025 * static_cast<double>(k);
      rig.frame.frame_id = k + 1;
      stage.on_frame(
          {rig.frame, k, k >= 4, k >= 4 ? k - 4 : 0, rig.strain, 0.025 * static_cast<double>(k) + delay(k)});
    }
    stage.finish();
    if (clock == runtime::ModulusStage::FrameClock::frame) {
      EXPECT_EQ(stage.taken(), 0);
      EXPECT_GT(stage.skipped_force(), 0);
      continue;
    }
    ASSERT_EQ(seen.size(), 4u); // frames 4, 24, 44, 64
    for (std::size_t i = 0; i < seen.size(); ++i) {
      const double k_post = 4.0 + 20.0 * static_cast<double>(i);
      EXPECT_NEAR(seen[i].timestamp_s, kScannerEpoch + 0.025 * k_post, 1e-6);
      EXPECT_NEAR(seen[i].pre_timestamp_s, kScannerEpoch + 0.025 * (k_post - 4.0), 1e-6);
      // The pre frame (k_post − 4, a multiple of 4) came after the least delay.
      EXPECT_NEAR(seen[i].force_pre_N, 5.0 + 2.0 * (0.025 * (k_post - 4.0) + kLeastDelay), 1e-6);
      EXPECT_NEAR(seen[i].force_increment_N, 0.2, 1e-6);
    }
  }
  // A frame whose delay varies alone: the post frame 24 taken 23 ms late,
  // the pre frame 20 on time; ΔF is still the frames' own 0.2 N. Both forces
  // are later by the least delay's creep over the one frame since the last
  // least delay (1 ms/s x 25 ms).
  Rig rig(1.0);
  runtime::ModulusStage stage(setup(), rig.frame, rig.strain, rig.forces, false,
                              runtime::ModulusStage::FrameClock::taken);
  std::vector<runtime::PublishedModulus> seen;
  stage.on_published([&](const runtime::PublishedModulus& m) { seen.push_back(m); });
  for (std::uint64_t k = 0; k < 30; ++k) {
    rig.frame.timestamp_s = kScannerEpoch + 0.025 * static_cast<double>(k);
    rig.frame.frame_id = k + 1;
    const double late = k == 24 ? 0.023 : 0.0;
    stage.on_frame({rig.frame, k, k >= 4, k >= 4 ? k - 4 : 0, rig.strain,
                    0.025 * static_cast<double>(k) + kLeastDelay + late});
  }
  stage.finish();
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_EQ(seen[1].post_push, 24u);
  EXPECT_NEAR(seen[1].force_increment_N, 0.2, 1e-6);
  EXPECT_NEAR(seen[1].force_pre_N, 5.0 + 2.0 * (0.025 * 20.0 + kLeastDelay + 1e-3 * 0.025), 1e-6);
}

// Persistence (ModulusSetup::average_s): each published map is the mean of
// the reconstructions of the last average_s. Pairs of alternately 0.5 % and
// 1 % strain (maps of E and about E / 2), one every 0.5 s: with average_s
// 0.5 s the map published is, pixel by pixel, the mean of the last two
// reconstructions (the first alone), which are those a stage without
// averaging publishes (each reconstruction starts warm from the last
// reconstruction, not from the mean).
TEST(ModulusStage, PersistenceAveragesTheReconstructionsOfTheLastAverageS) {
  const auto run = [](double average_s) {
    Rig rig(1.0);
    runtime::ModulusSetup s = setup();
    s.average_s = average_s;
    runtime::ModulusStage stage(s, rig.frame, rig.strain, rig.forces, false);
    std::vector<runtime::PublishedModulus> seen;
    stage.on_published([&](const runtime::PublishedModulus& m) { seen.push_back(m); });
    for (std::uint64_t k = 0; k < 70; ++k) {
      std::fill(rig.strain.data.begin(), rig.strain.data.end(), (k / 20) % 2 == 0 ? 0.005F : 0.01F);
      rig.feed(stage, k);
    }
    stage.finish();
    return std::make_pair(seen, stage.mean_maps_averaged());
  };
  const auto [alone, alone_mean] = run(0.0);
  const auto [averaged, averaged_mean] = run(0.5);
  ASSERT_EQ(alone.size(), 4u);
  ASSERT_EQ(averaged.size(), 4u);
  EXPECT_DOUBLE_EQ(alone_mean, 1.0);
  EXPECT_DOUBLE_EQ(averaged_mean, (1.0 + 2.0 + 2.0 + 2.0) / 4.0);
  // The two kinds of pair give maps a factor of about 2 apart.
  const std::vector<float>& e0 = alone[0].modulus.data;
  const std::vector<float>& e1 = alone[1].modulus.data;
  int finite = 0;
  double ratio_sum = 0.0;
  for (std::size_t p = 0; p < e0.size(); ++p) {
    if (std::isfinite(e0[p]) && std::isfinite(e1[p])) {
      ratio_sum += e0[p] / e1[p];
      ++finite;
    }
  }
  ASSERT_GT(finite, 100);
  EXPECT_NEAR(ratio_sum / finite, 2.0, 0.3);
  for (std::size_t i = 0; i < averaged.size(); ++i) {
    EXPECT_EQ(averaged[i].maps_averaged, i == 0 ? 1 : 2);
    const std::vector<float>& a = averaged[i].modulus.data;
    for (std::size_t p = 0; p < a.size(); ++p) {
      const float now = alone[i].modulus.data[p];
      const float before = i == 0 ? now : alone[i - 1].modulus.data[p];
      if (i == 0 && std::isnan(now)) {
        ASSERT_TRUE(std::isnan(a[p])) << "pixel " << p;
      } else if (std::isfinite(now) && std::isfinite(before)) {
        ASSERT_FLOAT_EQ(a[p], (now + before) / 2.0F) << "map " << i << " pixel " << p;
      }
    }
  }
}

// Warm starts: every map but every cold_start_every-th starts from the one
// before; warm_start false makes every map cold.
TEST(ModulusStage, MapsStartWarmButEveryColdStartEveryTh) {
  for (const auto& [warm, every, expect] : {std::tuple{true, 2, 2}, std::tuple{false, 8, 0}}) {
    Rig rig(1.0);
    runtime::ModulusSetup m = setup();
    m.warm_start = warm;
    m.cold_start_every = every;
    runtime::ModulusStage stage(m, rig.frame, rig.strain, rig.forces, false);
    for (std::uint64_t k = 0; k < 70; ++k) {
      rig.feed(stage, k);
    }
    stage.finish();
    ASSERT_EQ(stage.published(), 4);
    EXPECT_EQ(stage.warm_maps(), expect) << warm << " " << every;
  }
}

TEST(ModulusStage, TheMeasuredForceSetsTheScaleOfTheMap) {
  // E is linear in the force: the same strain under twice the force (F_pre
  // and ΔF) is twice the modulus everywhere: started from twice E_0, every
  // iterate is twice the other's (the model's indentations, hence its
  // strains and the update factors, are unchanged when E and F scale
  // together), so the force the stage passes is the map's scale.
  std::vector<float> maps[2];
  for (const int s : {1, 2}) {
    Rig rig(s);
    runtime::ModulusSetup m = setup();
    m.params.initial_modulus_pa *= s;
    runtime::ModulusStage stage(m, rig.frame, rig.strain, rig.forces, false);
    for (std::uint64_t k = 0; k < 5; ++k) {
      rig.feed(stage, k);
    }
    stage.finish();
    ASSERT_EQ(stage.published(), 1);
    maps[s - 1] = stage.latest()->modulus.data;
  }
  int finite = 0;
  for (std::size_t i = 0; i < maps[0].size(); ++i) {
    if (std::isfinite(maps[0][i])) {
      ++finite;
      EXPECT_NEAR(maps[1][i] / maps[0][i], 2.0, 1e-4) << i;
    }
  }
  EXPECT_GT(finite, static_cast<int>(maps[0].size() / 2));
}

TEST(ModulusStage, PacedItDropsWhatComesWhileBusyAndSkipsPairsWithoutForce) {
  Rig rig(1.0);
  runtime::ModulusStage stage(setup(), rig.frame, rig.strain, rig.forces, true);
  // Frames as fast as the loop can feed them: a reconstruction takes far
  // longer than this whole sequence, so every due pair after the first finds
  // the stage busy.
  for (std::uint64_t k = 0; k < 120; ++k) {
    rig.feed(stage, k);
  }
  stage.finish();
  EXPECT_GE(stage.taken(), 1);
  EXPECT_EQ(stage.published() + stage.failed(), stage.taken());
  EXPECT_GT(stage.dropped_busy(), 0);
  // Beyond the sampled force (t > 4 s): no force, nothing taken.
  runtime::ModulusStage late(setup(), rig.frame, rig.strain, rig.forces, true);
  for (std::uint64_t k = 200; k < 230; ++k) {
    rig.feed(late, k);
  }
  late.finish();
  EXPECT_EQ(late.taken(), 0);
  EXPECT_GT(late.skipped_force(), 0);
  EXPECT_EQ(late.latest(), nullptr);
}

// Paced palpa run: the imaging thread sees a frame a few ms after the
// product took it, before the force samples of the next force_window_s
// exist. The window then ends at the taken time, so the pair still finds
// its forces (a window centred on it found none on an idle machine).
// Tolerance: a stamp near 1.7e9 s rounds to 0.24 µs (0.5 µN of the ramp).
TEST(ModulusStage, WithTheTakenClockTheForceWindowEndsWhenTheFrameWasTaken) {
  Rig rig(1.0);
  runtime::ForceHistory live{8192}; // filled only up to each frame's taken time
  runtime::ModulusSetup s = setup();
  s.force_window_s = 0.01;
  runtime::ModulusStage stage(s, rig.frame, rig.strain, live, false,
                              runtime::ModulusStage::FrameClock::taken);
  std::vector<runtime::PublishedModulus> seen;
  stage.on_published([&](const runtime::PublishedModulus& m) { seen.push_back(m); });
  int pushed = 0;
  for (std::uint64_t k = 0; k < 30; ++k) {
    const double taken = 0.025 * static_cast<double>(k) + 0.004;
    for (; 1e-3 * pushed <= taken + 1e-9; ++pushed) {
      live.push(1e-3 * pushed, 5.0 + 2.0 * (1e-3 * pushed));
    }
    rig.frame.timestamp_s = 1.7e9 + 0.025 * static_cast<double>(k);
    rig.frame.frame_id = k + 1;
    stage.on_frame({rig.frame, k, k >= 4, k >= 4 ? k - 4 : 0, rig.strain, taken});
  }
  stage.finish();
  ASSERT_EQ(seen.size(), 2u) << "skipped for the force: " << stage.skipped_force();
  // Frame 0's window would start before the first sample: its pair is
  // skipped, the next one taken.
  EXPECT_EQ(seen[0].pre_push, 1u);
  for (const auto& m : seen) {
    // F = 5 + 2 t is linear: the line through the samples of
    // [taken − 2w, taken] gives F(taken − w).
    const double taken_pre = 0.025 * static_cast<double>(m.pre_push) + 0.004;
    EXPECT_NEAR(m.force_pre_N, 5.0 + 2.0 * (taken_pre - 0.01), 1e-6);
    EXPECT_NEAR(m.force_increment_N, 2.0 * 0.025 * static_cast<double>(m.post_push - m.pre_push), 1e-6);
  }
}
