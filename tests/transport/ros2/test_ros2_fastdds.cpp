// Interop with an independent implementation: Fast DDS 2.9 (ROS 2's default
// middleware) with hand-written Fast CDR types (fastdds_peer.cpp). Each test
// has its own domain id; all on 127.0.0.1 with multicast off on both sides.
#include <string>

#include <gtest/gtest.h>

#include "fastdds_peer.hpp"
#include "palpa/transport/ros2/pubsub.hpp"
#include "wait.hpp"

namespace r2 = palpa::transport::ros2;
namespace fd = palpa::test::fastdds;
using palpa::test::wait_until;

namespace {

r2::DomainParams domain(int id) {
  r2::DomainParams p;
  p.domain_id = id;
  p.range = r2::DiscoveryRange::localhost;
  return p;
}

// What a ROS 2 node on Fast DDS sees for an absent match: nothing, for a
// while; 3 s is many discovery rounds on loopback.
constexpr double kNoMatchWait_s = 3.0;

} // namespace

TEST(Ros2FastDds, FastDdsReceivesPalpasWrenchAndPoseExactlyInPlainCdr) {
  const r2::Participant palpa(domain(160));
  fd::Peer peer(160);
  auto& wrench_in = peer.subscribe<fd::WrenchStamped>(
      "rt/palpa/wrench", "geometry_msgs::msg::dds_::WrenchStamped_", fd::Reliability::best_effort, 5);
  auto& pose_in = peer.subscribe<fd::PoseStamped>(
      "rt/palpa/probe_pose", "geometry_msgs::msg::dds_::PoseStamped_", fd::Reliability::reliable, 10);
  r2::Publisher<r2::WrenchStampedValue> wrench_out(palpa, "/palpa/wrench", r2::QosProfile::sensor_data);
  r2::Publisher<r2::PoseStampedValue> pose_out(palpa, "/palpa/probe_pose", r2::QosProfile::reliable);
  ASSERT_TRUE(wait_until([&] {
    return wrench_out.matched() == 1 && pose_out.matched() == 1 && wrench_in.matched() == 1 &&
           pose_in.matched() == 1;
  }));

  r2::WrenchStampedValue w;
  w.stamp = {1765951200, 123456789U};
  w.frame_id = r2::make_name("probe_contact", "frame");
  w.w = {0.5, -4.25, 1e-3, -0.125, 3.5e-4, 7.0};
  r2::PoseStampedValue p;
  p.stamp = {1765951201, 999999999U};
  p.frame_id = r2::make_name("base_link", "frame");
  p.p = {0.4, -0.1, 0.25};
  p.q = {0.0, 0.70710678118654752, 0.0, 0.70710678118654752};
  // Best effort may lose the first samples right after the match: repeat
  // until some arrive, then check every one of them.
  ASSERT_TRUE(wait_until([&] {
    (void)wrench_out.publish(w);
    (void)pose_out.publish(p);
    return wrench_in.size() >= 3 && pose_in.size() >= 3;
  }));
  for (const auto& got : wrench_in.samples()) {
    EXPECT_EQ(got.header.sec, w.stamp.sec);
    EXPECT_EQ(got.header.nanosec, w.stamp.nanosec);
    EXPECT_EQ(got.header.frame_id, "probe_contact");
    for (int i = 0; i < 6; ++i) {
      EXPECT_EQ(got.w[i], w.w[i]) << i; // bit-exact: CDR copies IEEE doubles
    }
  }
  for (const auto& got : pose_in.samples()) {
    EXPECT_EQ(got.header.sec, p.stamp.sec);
    EXPECT_EQ(got.header.nanosec, p.stamp.nanosec);
    EXPECT_EQ(got.header.frame_id, "base_link");
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(got.p[i], p.p[i]) << i;
    }
    for (int i = 0; i < 4; ++i) {
      EXPECT_EQ(got.q[i], p.q[i]) << i;
    }
  }
  // XCDR1 little endian (CDR_LE, 0x0001), not XCDR2 (0x0007 / 0x0009).
  EXPECT_EQ(wrench_in.encapsulation.last.load(), 0x0001);
  EXPECT_EQ(pose_in.encapsulation.last.load(), 0x0001);
}

TEST(Ros2FastDds, PalpaReceivesFastDdsJointStatesAndHandlerPose) {
  const r2::Participant palpa(domain(161));
  fd::Peer peer(161);
  auto& js_out = peer.advertise<fd::JointState>("rt/joint_states", "sensor_msgs::msg::dds_::JointState_",
                                                fd::Reliability::reliable, 10);
  auto& pose_out = peer.advertise<fd::PoseStamped>("rt/haptic/pose", "geometry_msgs::msg::dds_::PoseStamped_",
                                                   fd::Reliability::best_effort, 5);
  r2::Subscriber<r2::JointStateValue> js_in(palpa, "/joint_states", r2::QosProfile::reliable);
  r2::Subscriber<r2::PoseStampedValue> pose_in(palpa, "/haptic/pose", r2::QosProfile::sensor_data);
  ASSERT_TRUE(
      wait_until([&] { return js_out.matched() == 1 && pose_out.matched() == 1 && js_in.matched() == 1; }));

  fd::JointState js;
  js.header = {17, 250000000U, ""};
  js.name = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
             "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  js.position = {0.1, -1.2, 1.3, -1.4, -1.5707963267948966, 0.0};
  js.velocity = {0.01, 0.02, 0.03, 0.04, 0.05, 0.06};
  js.effort = {1.0, 2.0, 3.0, 4.0, 5.0, 6.0};
  fd::PoseStamped hp;
  hp.header = {18, 1U, "haptic_base"};
  hp.p = {0.01, 0.02, -0.03};
  hp.q = {0.0, 0.0, 0.38268343236508978, 0.92387953251128674};
  r2::JointStateValue got_js;
  r2::PoseStampedValue got_p;
  ASSERT_TRUE(wait_until([&] {
    (void)js_out.write(js);
    (void)pose_out.write(hp);
    return js_in.latest(got_js) > 0 && pose_in.latest(got_p) > 0;
  }));
  EXPECT_EQ(got_js.stamp.sec, 17);
  EXPECT_EQ(got_js.stamp.nanosec, 250000000U);
  ASSERT_EQ(got_js.n, 6);
  EXPECT_EQ(got_js.n_positions, 6U);
  EXPECT_EQ(got_js.n_velocities, 6U);
  EXPECT_TRUE(got_js.has_velocity);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(r2::view(got_js.name[i]), js.name[i]);
    EXPECT_EQ(got_js.position[i], js.position[i]);
    EXPECT_EQ(got_js.velocity[i], js.velocity[i]);
  }
  EXPECT_EQ(r2::view(got_p.frame_id), "haptic_base");
  EXPECT_EQ(got_p.stamp.sec, 18);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(got_p.p[i], hp.p[i]);
  }
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(got_p.q[i], hp.q[i]);
  }
}

TEST(Ros2FastDds, AWrongTypeNameDoesNotMatch) {
  const r2::Participant palpa(domain(162));
  fd::Peer peer(162);
  // Right topic, type name without ROS 2's "dds_" module (what a plain DDS
  // application would register): no match. The control topic with the right
  // name must match in the same time, so the negative result is not a
  // discovery failure.
  auto& wrong = peer.subscribe<fd::WrenchStamped>("rt/palpa/wrench", "geometry_msgs::msg::WrenchStamped",
                                                  fd::Reliability::best_effort, 5);
  auto& right = peer.subscribe<fd::PoseStamped>(
      "rt/palpa/probe_pose", "geometry_msgs::msg::dds_::PoseStamped_", fd::Reliability::best_effort, 5);
  r2::Publisher<r2::WrenchStampedValue> wrench_out(palpa, "/palpa/wrench", r2::QosProfile::sensor_data);
  r2::Publisher<r2::PoseStampedValue> pose_out(palpa, "/palpa/probe_pose", r2::QosProfile::sensor_data);
  ASSERT_TRUE(wait_until([&] { return pose_out.matched() == 1 && right.matched() == 1; }));
  EXPECT_FALSE(wait_until([&] { return wrench_out.matched() > 0 || wrong.matched() > 0; }, kNoMatchWait_s));
  r2::WrenchStampedValue w;
  for (int i = 0; i < 50; ++i) {
    (void)wrench_out.publish(w);
  }
  EXPECT_FALSE(wait_until([&] { return wrong.size() > 0; }, 0.5));
}

TEST(Ros2FastDds, AReliableReaderDoesNotMatchABestEffortWriter) {
  const r2::Participant palpa(domain(163));
  fd::Peer peer(163);
  auto& reliable = peer.subscribe<fd::WrenchStamped>(
      "rt/palpa/wrench", "geometry_msgs::msg::dds_::WrenchStamped_", fd::Reliability::reliable, 10);
  auto& control = peer.subscribe<fd::PoseStamped>(
      "rt/palpa/probe_pose", "geometry_msgs::msg::dds_::PoseStamped_", fd::Reliability::best_effort, 5);
  r2::Publisher<r2::WrenchStampedValue> wrench_out(palpa, "/palpa/wrench", r2::QosProfile::sensor_data);
  r2::Publisher<r2::PoseStampedValue> pose_out(palpa, "/palpa/probe_pose", r2::QosProfile::sensor_data);
  ASSERT_TRUE(wait_until([&] { return pose_out.matched() == 1 && control.matched() == 1; }));
  EXPECT_FALSE(
      wait_until([&] { return wrench_out.matched() > 0 || reliable.matched() > 0; }, kNoMatchWait_s));
}
