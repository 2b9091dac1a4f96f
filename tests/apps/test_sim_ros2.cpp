// `palpa sim --ros2` seen by an independent ROS 2-style peer on Fast DDS
// (tests/transport/ros2/fastdds_peer.hpp: hand-written types, ROS 2's type
// names): the probe pose and the compensated contact wrench arrive while the
// session runs, at the stated rate, with the physics of the palpation.
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <sys/wait.h>

#include "cli_support.hpp"
#include "fastdds_peer.hpp"

using namespace palpa;
namespace fd = palpa::test::fastdds;

namespace {
const std::string kScenario = std::string(PALPA_SOURCE_DIR) + "/scenarios/paper.yaml";
constexpr int kDomain = 178; // this test's own DDS domain (ports) on 127.0.0.1
} // namespace

TEST(SimRos2, AFastDdsPeerReceivesThePoseAndTheContactWrench) {
  fd::Peer peer(kDomain);
  auto& wrench = peer.subscribe<fd::WrenchStamped>(
      "rt/palpa/wrench", "geometry_msgs::msg::dds_::WrenchStamped_", fd::Reliability::best_effort, 5);
  auto& pose = peer.subscribe<fd::PoseStamped>(
      "rt/palpa/probe_pose", "geometry_msgs::msg::dds_::PoseStamped_", fd::Reliability::best_effort, 5);
  const test::TempDir d("sim-ros2");
  // 6 s paced in real time at 100 Hz: the approach, contact, the force ramp
  // to F0 = 5 N and the start of the oscillation.
  const auto r = test::run_palpa_env(
      "ROS_DOMAIN_ID=" + std::to_string(kDomain) + " ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST",
      "sim --scenario " + kScenario + " --duration 6 --realtime --no-figures --ros2 --ros2-rate 100 --out " +
          (d.path() / "run").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("ROS 2 topics"), std::string::npos) << r.output;
  const auto w = wrench.samples();
  const auto p = pose.samples();
  // Discovery takes a moment; best effort may lose a few: most of 6 s × 100 Hz.
  EXPECT_GT(w.size(), 400u);
  EXPECT_GT(p.size(), 400u);
  ASSERT_FALSE(w.empty());
  ASSERT_FALSE(p.empty());
  EXPECT_EQ(w.back().header.frame_id, "probe");
  EXPECT_EQ(p.back().header.frame_id, "base_link");
  // The probe over the phantom's centre, 0.50 m in front of the robot.
  EXPECT_NEAR(p.back().p[0], 0.50, 0.005);
  // In contact the tissue pushes the probe back along −y_cp: f_y = −F. In
  // the last half the Eq. (1) oscillation (F0 = 5 N, ±3 N) has begun: the
  // force swings by more than 3 N and stays a compression below 9.5 N.
  double fy_min = 0.0, fy_max = -100.0;
  for (std::size_t i = w.size() / 2; i < w.size(); ++i) {
    fy_min = std::min(fy_min, w[i].w[1]);
    fy_max = std::max(fy_max, w[i].w[1]);
  }
  EXPECT_LT(fy_min, -6.5);
  EXPECT_GT(fy_max - fy_min, 3.0);
  EXPECT_LT(fy_max, -0.5);
  EXPECT_GT(fy_min, -9.5);
  // The stamps are ROS time (wall clock), increasing, about 10 ms apart.
  const double t0 = w.front().header.sec + 1e-9 * w.front().header.nanosec;
  const double t1 = w.back().header.sec + 1e-9 * w.back().header.nanosec;
  EXPECT_NEAR((t1 - t0) / static_cast<double>(w.size() - 1), 0.010, 0.003);
  const std::string report = test::read_file(d.path() / "run" / "report.md");
  EXPECT_NE(report.find("ROS 2: /palpa/wrench"), std::string::npos) << report;
}
