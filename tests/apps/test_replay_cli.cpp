// `palpa replay` on a recording made by `palpa sim --record-rf`: the frames
// come back in their order and layout (a transposed or shuffled frame would
// decorrelate the pairs), and the strain they give follows the physics of
// the recorded palpation: it grows with the recorded force increment.
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <map>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "cli_support.hpp"

using namespace palpa;
namespace fs = std::filesystem;

namespace {

const std::string kScenario = std::string(PALPA_SOURCE_DIR) + "/scenarios/paper.yaml";

struct Replay {
  std::vector<double> t, force, mean_strain;
  std::vector<int> index, pre, post;
};

Replay read_replay(const fs::path& csv_path) {
  const auto csv = test::read_csv(csv_path);
  Replay r;
  const int ci = csv.column("index"), ct = csv.column("t"), cf = csv.column("contact_force");
  const int cp = csv.column("pre_frame"), cq = csv.column("post_frame"), cm = csv.column("mean_strain");
  for (const auto& row : csv.rows) {
    const auto at = [&](int c) { return row[static_cast<std::size_t>(c)]; };
    r.index.push_back(std::stoi(at(ci)));
    r.t.push_back(std::stod(at(ct)));
    r.force.push_back(std::stod(at(cf)));
    r.pre.push_back(std::stoi(at(cp)));
    r.post.push_back(std::stoi(at(cq)));
    r.mean_strain.push_back(at(cm).empty() ? std::nan("") : std::stod(at(cm)));
  }
  return r;
}

/// Pearson correlation and least-squares slope of y on x.
std::pair<double, double> correlation(const std::vector<double>& x, const std::vector<double>& y) {
  const auto n = static_cast<double>(x.size());
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    mx += x[i] / n;
    my += y[i] / n;
  }
  double sxy = 0, sxx = 0, syy = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
    syy += (y[i] - my) * (y[i] - my);
  }
  return {sxy / std::sqrt(sxx * syy), sxy / sxx};
}

class ReplayCli : public ::testing::Test {
protected:
  // One 6 s recording for the whole suite: the approach, the 1 s force ramp
  // to F0 = 5 N and 3.5 s of the ±3 N oscillation.
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("replay");
    const auto r = test::run_palpa("sim --scenario " + kScenario + " --duration 6 --no-figures --out " +
                                   (dir_->path() / "run").string() + " --record-rf " + recording().string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const std::regex written("RF recording .*: ([0-9]+) frames written, 0 dropped");
    std::smatch m;
    const std::string report = test::read_file(dir_->path() / "run" / "report.md");
    ASSERT_TRUE(std::regex_search(report, m, written)) << report;
    frames_written_ = std::stoi(m[1]);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path recording() { return dir_->path() / "rec.igs.mha"; }

  static test::TempDir* dir_;
  static int frames_written_;
};

test::TempDir* ReplayCli::dir_ = nullptr;
int ReplayCli::frames_written_ = 0;

} // namespace

TEST_F(ReplayCli, EveryRecordedFrameComesBackInOrderAndItsStrainFollowsTheForce) {
  ASSERT_GT(frames_written_, 200); // 40 Hz for 6 s
  const fs::path out = dir_->path() / "replay";
  const auto r =
      test::run_palpa("replay " + recording().string() + " --out " + out.string() + " --map-every 50");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(std::to_string(frames_written_) + " frames"), std::string::npos) << r.output;

  const Replay rp = read_replay(out / "replay.csv");
  // Consecutive pairing: one estimate per frame after the first.
  ASSERT_EQ(static_cast<int>(rp.index.size()), frames_written_ - 1);
  for (std::size_t i = 1; i < rp.t.size(); ++i) {
    EXPECT_NEAR(rp.t[i] - rp.t[i - 1], 0.025, 1e-6) << "frame " << rp.index[i]; // 40 Hz, none lost
    EXPECT_EQ(rp.pre[i], rp.post[i] - 1);
  }
  // The strain of each pair against the recorded force increment between its
  // frames: compression grows with the push (linear elasticity), so the two
  // correlate strongly and with a positive slope. Frames read transposed or
  // out of order would give uncorrelated noise.
  std::map<int, double> force_of;
  for (std::size_t i = 0; i < rp.index.size(); ++i) {
    force_of[rp.index[i]] = rp.force[i];
  }
  std::vector<double> df, strain;
  for (std::size_t i = 0; i < rp.index.size(); ++i) {
    if (force_of.count(rp.pre[i]) != 0 && std::isfinite(rp.mean_strain[i])) {
      df.push_back(rp.force[i] - force_of[rp.pre[i]]);
      strain.push_back(rp.mean_strain[i]);
    }
  }
  ASSERT_GT(df.size(), 150u);
  const auto [rho, slope] = correlation(df, strain);
  EXPECT_GT(rho, 0.7) << "strain vs force increment";
  // A few 1e-3 strain per newton: the paper phantom's ~1000 N/m over a
  // few centimetres of tissue.
  EXPECT_GT(slope, 1e-3);
  EXPECT_LT(slope, 3e-2);
  // --map-every 50: maps 0, 50, 100, ... written as MetaImage float maps.
  int maps = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    maps += e.path().extension() == ".mhd" ? 1 : 0;
  }
  EXPECT_EQ(maps, (frames_written_ - 2) / 50 + 1);
  // An ROI outside the recorded frame is refused with the frame's extent.
  const auto roi =
      test::run_palpa("replay " + recording().string() + " --map-every 0 --roi-center 9999,1 --out " +
                      (dir_->path() / "c").string());
  EXPECT_NE(roi.exit_code, 0);
  EXPECT_NE(roi.output.find("--roi-center '9999,1'"), std::string::npos) << roi.output;
}

TEST_F(ReplayCli, OtherEstimatorSettingsOnTheSameFrames) {
  const fs::path a = dir_->path() / "a", b = dir_->path() / "b";
  ASSERT_EQ(
      test::run_palpa("replay " + recording().string() + " --map-every 0 --out " + a.string()).exit_code, 0);
  const auto r = test::run_palpa("replay " + recording().string() +
                                 " --map-every 0 --window-length-m 0.004 --pairing band --out " + b.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Replay ra = read_replay(a / "replay.csv"), rb = read_replay(b / "replay.csv");
  // The same frames: one estimate per frame after the first either way.
  ASSERT_EQ(rb.index.size(), ra.index.size());
  // Band pairing reaches back to an earlier pre frame to get a strain in its
  // band (most pairs of a slow palpation at 40 Hz are below it); consecutive
  // pairing never does.
  int reaching_back = 0;
  for (std::size_t i = 0; i < rb.index.size(); ++i) {
    EXPECT_EQ(ra.index[i], rb.index[i]);
    EXPECT_EQ(ra.post[i] - ra.pre[i], 1);
    reaching_back += rb.post[i] - rb.pre[i] > 1 ? 1 : 0;
  }
  EXPECT_GT(reaching_back, static_cast<int>(rb.index.size()) / 2);
}

TEST(ReplayCliInput, BadInputIsNamed) {
  const auto missing = test::run_palpa("replay /nonexistent/rec.igs.mha");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("/nonexistent/rec.igs.mha"), std::string::npos) << missing.output;
  const test::TempDir d("replay-bad");
  const auto not_a_sequence = test::run_palpa("replay " + kScenario + " --out " + d.path().string());
  EXPECT_NE(not_a_sequence.exit_code, 0);
  EXPECT_NE(not_a_sequence.output.find("paper.yaml"), std::string::npos) << not_a_sequence.output;
}
