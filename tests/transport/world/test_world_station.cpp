// `palpa world`'s station (runtime/world_station.hpp) against clients we did
// not write: the Fast DDS peer reads /joint_states, the wrench and the
// handler pose and sends joint velocity commands and a haptic force;
// libOpenIGTLink's client receives the RF IMAGE frames; and palpa's own
// Ros2Robot, Ros2ForceSensor and IgtlScanner drive and read the station (the
// pairing `palpa run --devices` uses). Loopback, DDS domains 185..188 (no
// other test uses them), multicast off. The physics thread makes no heap
// allocation while it runs.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "fastdds_peer.hpp"
#include "igtl_peer.hpp"
#include "palpa/geometry/se3.hpp"
#include "palpa/runtime/world_station.hpp"
#include "palpa/transport/igtl/scanner.hpp"
#include "palpa/transport/ros2/force_sensor.hpp"
#include "palpa/transport/ros2/robot.hpp"
#include "station_robot.hpp"
#include "wait.hpp"

using namespace palpa;
namespace r2 = palpa::transport::ros2;
namespace fd = palpa::test::fastdds;
using palpa::test::wait_until;

namespace {

const std::filesystem::path kScenario = std::filesystem::path(PALPA_SOURCE_DIR) / "scenarios" / "paper.yaml";

runtime::WorldStationParams params(int domain_id, bool patient, bool clinician, bool rf) {
  runtime::WorldStationParams p;
  p.domain.domain_id = domain_id;
  p.patient = patient;
  p.clinician = clinician;
  p.rf = rf;
  p.rf_server.port = 0; // any free port
  p.realtime = false;
  return p;
}

double stamp_s(const fd::Header& h) {
  return static_cast<double>(h.sec) + 1e-9 * static_cast<double>(h.nanosec);
}

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// The station's run() on its own thread (the physics thread), counting the
/// heap allocations it makes; joined (and its result kept) by finish().
class Running {
public:
  Running(runtime::WorldStation& s, double duration_s)
      : thread_([this, &s, duration_s] {
          const palpa::test::AllocationCounter counter;
          result_ = s.run(duration_s, &stop_, nullptr);
          allocations_ = counter.count();
        }) {}
  Running(const Running&) = delete;
  Running& operator=(const Running&) = delete;
  Running(Running&&) = delete;
  Running& operator=(Running&&) = delete;
  ~Running() { (void)finish(); }
  const runtime::WorldStationResult& finish() {
    stop_.store(true);
    if (thread_.joinable()) {
      thread_.join();
    }
    return result_;
  }
  /// After finish(): allocations on the physics thread during run().
  [[nodiscard]] std::size_t allocations() const noexcept { return allocations_; }

private:
  std::atomic<bool> stop_{false};
  runtime::WorldStationResult result_;
  std::size_t allocations_ = 0;
  std::thread thread_;
};

} // namespace

TEST(WorldStation, FastDdsClientReadsJointStatesAndWrenchAndItsVelocityCommandsMoveTheArm) {
  const runtime::SessionConfig cfg = runtime::load_session_config(kScenario);
  runtime::WorldStation station(cfg, params(185, true, false, false));
  fd::Peer peer(185);
  auto& js = peer.subscribe<fd::JointState>("rt/joint_states", "sensor_msgs::msg::dds_::JointState_",
                                            fd::Reliability::best_effort, 10);
  auto& wrench = peer.subscribe<fd::WrenchStamped>(
      "rt/ft_sensor/wrench", "geometry_msgs::msg::dds_::WrenchStamped_", fd::Reliability::best_effort, 10);
  auto& cmd = peer.advertise<fd::Float64MultiArray>("rt/forward_velocity_controller/commands",
                                                    "std_msgs::msg::dds_::Float64MultiArray_",
                                                    fd::Reliability::reliable, 10);
  const std::vector<std::string> names = station.joint_names();
  ASSERT_EQ(names.size(), 6U);
  Running run(station, 30.0);
  ASSERT_TRUE(wait_until([&] { return js.size() > 200 && wrench.size() > 200 && cmd.matched() > 0; }, 20.0));

  // The last joint (the probe's own axis, in the air: no contact) at v for T.
  const double v = 0.2, T = 1.0;
  const double q_before = js.samples().back().position.at(5);
  fd::Float64MultiArray c;
  c.data.assign(6, 0.0);
  c.data[5] = v;
  const double t0 = now_s();
  double t_last = t0;
  while (now_s() - t0 < T) {
    ASSERT_TRUE(cmd.write(c));
    t_last = now_s();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  // Silence: the arm's watchdog (arm.command_timeout_s) stops it.
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  const auto states = js.samples();
  const auto& last = states.back();
  const double moved = last.position.at(5) - q_before;
  // q̇ follows the command with the actuator lag (τ: what it loses at the start
  // it keeps after the stop) and runs on for the watchdog's time-out.
  const double expected = v * (t_last - t0 + cfg.world.arm.command_timeout_s);
  EXPECT_GT(moved, 0.8 * expected) << "moved " << moved << " rad, expected " << expected;
  EXPECT_LT(moved, 1.1 * expected + 0.01) << "moved " << moved << " rad, expected " << expected;
  EXPECT_NEAR(last.velocity.at(5), 0.0, 1e-4) << "the watchdog stopped the joint";
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(last.position.at(static_cast<std::size_t>(i)),
                states.front().position.at(static_cast<std::size_t>(i)), 1e-9)
        << "joint " << i << " was not commanded";
  }
  EXPECT_EQ(last.name, names);

  // One JointState per 1 ms tick, stamped on the world's clock.
  std::vector<double> dt;
  for (std::size_t k = 1; k < states.size(); ++k) {
    dt.push_back(stamp_s(states[k].header) - stamp_s(states[k - 1].header));
  }
  std::sort(dt.begin(), dt.end());
  EXPECT_NEAR(dt[dt.size() / 2], 1e-3, 1e-6);
  EXPECT_GE(dt.front(), 1e-3 - 1e-6) << "stamps strictly increase, one period apart or more";

  const auto ws = wrench.samples();
  ASSERT_FALSE(ws.empty());
  EXPECT_EQ(ws.back().header.frame_id, "ft_sensor");
  const double f = std::hypot(ws.back().w[0], ws.back().w[1], ws.back().w[2]);
  EXPECT_TRUE(std::isfinite(f));
  EXPECT_GT(f, 0.1) << "the probe's weight (and the bias) on the sensor";

  const runtime::WorldStationResult& r = run.finish();
  EXPECT_GT(r.velocity_commands, 100U);
  EXPECT_EQ(r.bad_commands, 0U);
  EXPECT_GT(r.watchdog_ticks, 300) << "before the first and after the last command";
  EXPECT_EQ(r.publish_dropped, 0U);
  EXPECT_EQ(run.allocations(), 0U) << "the physics thread's ticks";
}

TEST(WorldStation, WrongJointCountIsRefusedAndStopsTheArm) {
  const runtime::SessionConfig cfg = runtime::load_session_config(kScenario);
  runtime::WorldStation station(cfg, params(186, true, false, false));
  fd::Peer peer(186);
  auto& js = peer.subscribe<fd::JointState>("rt/joint_states", "sensor_msgs::msg::dds_::JointState_",
                                            fd::Reliability::best_effort, 10);
  auto& cmd = peer.advertise<fd::Float64MultiArray>("rt/forward_velocity_controller/commands",
                                                    "std_msgs::msg::dds_::Float64MultiArray_",
                                                    fd::Reliability::reliable, 10);
  Running run(station, 30.0);
  ASSERT_TRUE(wait_until([&] { return js.size() > 100 && cmd.matched() > 0; }, 20.0));
  const double q_before = js.samples().back().position.at(0);
  fd::Float64MultiArray c;
  c.data.assign(4, 0.3); // four joints for a six-joint arm
  for (int k = 0; k < 200; ++k) {
    ASSERT_TRUE(cmd.write(c));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_NEAR(js.samples().back().position.at(0), q_before, 1e-9);
  const runtime::WorldStationResult& r = run.finish();
  EXPECT_GT(r.bad_commands, 50U);
  EXPECT_EQ(r.bad_commands, r.velocity_commands);
  EXPECT_EQ(run.allocations(), 0U) << "the physics thread's ticks";
}

TEST(WorldStation, PalpasRos2RobotAndForceSensorDriveTheStation) {
  const runtime::SessionConfig cfg = runtime::load_session_config(kScenario);
  runtime::WorldStation station(cfg, params(187, true, false, false));
  const r2::Participant palpa(params(187, true, false, false).domain);
  const r2::Ros2RobotParams rp = test::station_robot_params(cfg, station, 0.05);
  r2::Ros2Robot robot(palpa, rp);
  robot.configure();
  robot.activate();
  r2::Ros2ForceSensorParams fp;
  fp.frame_id = "ft_sensor";
  fp.stale_after_s = 0.05;
  r2::Ros2ForceSensor sensor(palpa, fp);
  sensor.configure();
  sensor.activate();
  Running run(station, 30.0);
  hw::RobotState s;
  ASSERT_TRUE(wait_until([&] { return robot.read(now_s(), s) == hw::Status::ok; }, 20.0));
  // The state palpa reconstructs is the world's start pose (its forward kinematics of the same URDF).
  const geometry::Matrix4 start = station.world().br_M_cp_start();
  EXPECT_LT((s.br_M_cp.topRightCorner<3, 1>() - start.topRightCorner<3, 1>()).norm(), 1e-5);
  hw::Wrench w;
  ASSERT_TRUE(wait_until([&] { return sensor.read(now_s(), w) == hw::Status::ok; }, 10.0));
  EXPECT_TRUE(w.w.allFinite());

  // A probe twist along its lateral axis x_cp for T, by palpa's own DLS into joint velocities.
  const double v = 0.01, T = 1.0;
  hw::Vector6 twist = hw::Vector6::Zero();
  twist(0) = v;
  const geometry::Vector3 p0 = s.br_M_cp.topRightCorner<3, 1>();
  const geometry::Vector3 x_cp = s.br_M_cp.topLeftCorner<3, 3>().col(0);
  const double t0 = now_s();
  double t_last = t0;
  while (now_s() - t0 < T) {
    (void)robot.read(now_s(), s);
    EXPECT_EQ(robot.write(now_s(), twist), hw::Status::ok);
    t_last = now_s();
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_EQ(robot.read(now_s(), s), hw::Status::ok);
  const geometry::Vector3 d = s.br_M_cp.topRightCorner<3, 1>() - p0;
  const double along = d.dot(x_cp);
  const double expected = v * (t_last - t0 + cfg.world.arm.command_timeout_s);
  EXPECT_GT(along, 0.8 * expected) << "moved " << along << " m along x_cp, expected " << expected;
  EXPECT_LT(along, 1.1 * expected + 1e-4);
  EXPECT_LT((d - along * x_cp).norm(), 0.1 * expected) << "off the commanded direction";
  robot.deactivate();
  const runtime::WorldStationResult& r = run.finish();
  EXPECT_GT(r.velocity_commands, 100U);
  EXPECT_EQ(r.bad_commands, 0U);
  EXPECT_EQ(run.allocations(), 0U) << "the physics thread's ticks";
}

TEST(WorldStation, RfFramesReachLibOpenIgtlinkAndIgtlScanner) {
  const runtime::SessionConfig cfg = runtime::load_session_config(kScenario);
  runtime::WorldStation station(cfg, params(188, true, false, true));
  const io::RfFrame tpl = station.world().scanner().frame_template();
  Running run(station, 60.0);

  // libOpenIGTLink's own client, its CRC check on.
  igtl::ClientSocket::Pointer client = igtl::ClientSocket::New();
  ASSERT_EQ(client->ConnectToServer("127.0.0.1", station.rf_port()), 0);
  std::vector<double> stamps;
  for (int k = 0; k < 4; ++k) {
    test::Received m;
    ASSERT_TRUE(test::receive(client, m));
    ASSERT_EQ(m.type, "IMAGE");
    EXPECT_EQ(m.device, "Image");
    EXPECT_TRUE((m.unpack & igtl::MessageHeader::UNPACK_BODY) != 0) << "CRC";
    ASSERT_TRUE(m.image);
    int size[3];
    m.image->GetDimensions(size);
    EXPECT_EQ(size[0], tpl.samples);
    EXPECT_EQ(size[1], tpl.lines);
    EXPECT_EQ(size[2], 1);
    EXPECT_EQ(m.image->GetScalarType(), igtl::ImageMessage::TYPE_INT16);
    EXPECT_EQ(m.image->GetNumComponents(), 1);
    float spacing[3];
    m.image->GetSpacing(spacing);
    const io::ProbeGeometry& g = tpl.geometry;
    EXPECT_NEAR(spacing[0], g.axial_resolution_m * 1e3, 1e-6);
    const double lateral = g.convex ? g.transducer_radius_m * g.scan_line_pitch : g.scan_line_pitch;
    EXPECT_NEAR(spacing[1], lateral * 1e3, 1e-5);
    const auto* px = static_cast<const std::int16_t*>(m.image->GetScalarPointer());
    const auto [lo, hi] = std::minmax_element(px, px + tpl.lines * tpl.samples);
    EXPECT_GT(*hi - *lo, 100) << "an echo, not a blank frame";
    stamps.push_back(m.sec + m.frac / 4294967296.0);
  }
  client->CloseSocket();
  const double period = station.world().scanner().frame_period_s();
  for (std::size_t k = 1; k < stamps.size(); ++k) {
    const double gap = stamps[k] - stamps[k - 1];
    EXPECT_NEAR(gap / period, std::round(gap / period), 1e-3) << "frames on the scanner's grid";
    EXPECT_GE(gap, period - 1e-6);
  }

  // palpa's own scanner backend against the station.
  transport::igtl::IgtlScannerParams sp;
  sp.port = station.rf_port();
  sp.lines = tpl.lines;
  sp.samples = tpl.samples;
  sp.geometry = tpl.geometry;
  std::vector<std::string> log;
  transport::igtl::IgtlScanner scanner(sp, [&log](const std::string& l) { log.push_back(l); });
  scanner.configure();
  scanner.activate();
  io::RfFrame f = scanner.frame_template();
  std::uint64_t last = 0;
  int got = 0;
  ASSERT_TRUE(wait_until(
      [&] {
        if (scanner.latest(now_s(), last, f) == hw::Status::ok) {
          EXPECT_GT(f.frame_id, last);
          last = f.frame_id;
          ++got;
        }
        return got >= 3;
      },
      20.0));
  scanner.deactivate();
  EXPECT_EQ(scanner.stats().faults.size(), 0U) << (log.empty() ? "" : log.front());
  const runtime::WorldStationResult& r = run.finish();
  EXPECT_GT(r.rf_frames, 4);
  EXPECT_EQ(run.allocations(), 0U) << "the physics thread's ticks, RF boundaries included";
}

TEST(WorldStation, HapticPoseOutForceCommandInAgainstFastDds) {
  const runtime::SessionConfig cfg = runtime::load_session_config(kScenario);
  runtime::WorldStation station(cfg, params(189, false, true, false));
  fd::Peer peer(189);
  auto& pose = peer.subscribe<fd::PoseStamped>("rt/haptic/pose", "geometry_msgs::msg::dds_::PoseStamped_",
                                               fd::Reliability::best_effort, 10);
  auto& joy = peer.subscribe<fd::Joy>("rt/haptic/buttons", "sensor_msgs::msg::dds_::Joy_",
                                      fd::Reliability::reliable, 10);
  auto& force = peer.advertise<fd::WrenchStamped>(
      "rt/haptic/force_command", "geometry_msgs::msg::dds_::WrenchStamped_", fd::Reliability::reliable, 10);
  Running run(station, 30.0);
  ASSERT_TRUE(wait_until([&] { return pose.size() > 100 && joy.size() > 10 && force.matched() > 0; }, 20.0));
  // The handler at rest (before the scenario's first motion), z up: a force
  // F along +z in the device base pushes the hand (stiffness K) to rest + F/K.
  const double F = 2.0;
  fd::WrenchStamped w;
  w.header.frame_id = "haptic_base";
  w.w = {0.0, 0.0, F, 0.0, 0.0, 0.0};
  for (int k = 0; k < 400; ++k) {
    ASSERT_TRUE(force.write(w));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const auto ps = pose.samples();
  const double rest_z = runtime::ScriptedOperator::b_M_h_rest()(2, 3);
  EXPECT_NEAR(ps.back().p[2], rest_z + F / cfg.world.hand.hand_stiffness_N_per_m, 0.3e-3);
  EXPECT_EQ(ps.back().header.frame_id, "haptic_base");
  const auto& q = ps.back().q;
  EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-9);
  EXPECT_FALSE(joy.samples().back().buttons.empty());
  const runtime::WorldStationResult& r = run.finish();
  EXPECT_GT(r.force_commands, 100U);
  EXPECT_NEAR(station.world().haptic().applied_force_N(), F, 1e-12);
  EXPECT_EQ(run.allocations(), 0U) << "the physics thread's ticks";
}
