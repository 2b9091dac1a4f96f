// The safety supervisor: each fault reaches SafeStop in the tick that sees
// it, with the stated reaction; degraded modes; fixtures and limits; reset.
#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/runtime/supervisor.hpp"

using namespace palpa;
using runtime::Fault;
using runtime::Supervisor;
using runtime::SupervisorInput;
using runtime::SupervisorParams;

namespace {
geometry::Matrix4 probe_down(const geometry::Vector3& p) {
  geometry::Matrix3 R; // y_cp = −z_br
  R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  return geometry::make_pose(R, p);
}

SupervisorInput nominal(double t) {
  SupervisorInput in;
  in.t_s = t;
  in.f_meas_N = 5.0;
  in.force_stamp_s = t;
  in.robot_stamp_s = t;
  in.haptic_stamp_s = t;
  in.rf_stamp_s = t;
  in.br_M_cp = probe_down({0.0, 0.0, 0.0});
  in.v_cmd << 0.001, 0.002, 0.0, 0.0, 0.0, 0.01;
  return in;
}

// Steps the nominal command long enough for the acceleration limit to let it through.
void settle(Supervisor& s, double t_end) {
  for (double t = 0.0; t < t_end; t += 1e-3) {
    (void)s.step(nominal(t));
  }
}
} // namespace

TEST(Supervisor, PassesANominalCommandUnchanged) {
  Supervisor s{SupervisorParams{}};
  settle(s, 0.05);
  const auto& out = s.step(nominal(0.05));
  EXPECT_FALSE(out.safe_stop);
  EXPECT_LT((out.v_cp - nominal(0.0).v_cmd).norm(), 1e-15);
  EXPECT_FALSE(out.limited);
}

TEST(Supervisor, ForceCeilingRetractsThenHoldsAndIsLatched) {
  SupervisorParams p;
  Supervisor s(p);
  (void)s.step(nominal(0.0));
  auto in = nominal(0.001);
  in.f_meas_N = 21.0;
  const auto& out = s.step(in);
  ASSERT_TRUE(out.safe_stop); // the same tick
  EXPECT_EQ(out.fault, Fault::force_ceiling);
  EXPECT_DOUBLE_EQ(out.v_cp(1), -p.retract_speed_m_per_s);
  EXPECT_DOUBLE_EQ(out.v_cp.norm(), p.retract_speed_m_per_s);
  // Still retracting while in contact, holding once the force is released.
  in = nominal(0.002);
  in.f_meas_N = 3.0;
  EXPECT_LT(s.step(in).v_cp(1), 0.0);
  in.f_meas_N = 0.2;
  EXPECT_EQ(s.step(in).v_cp.norm(), 0.0);
  in.f_meas_N = 5.0;
  EXPECT_EQ(s.step(in).v_cp.norm(), 0.0); // no resumption without reset
  EXPECT_TRUE(s.last().safe_stop);
  EXPECT_FALSE(s.reset(25.0)); // not while the force is too high
  EXPECT_TRUE(s.reset(0.2));
  EXPECT_FALSE(s.step(nominal(0.01)).safe_stop);
}

TEST(Supervisor, SensorAndCommandFaultsHoldStill) {
  struct Case {
    const char* name;
    void (*mutate)(SupervisorInput&);
    Fault fault;
  };
  const Case cases[] = {
      {"stale force", [](SupervisorInput& in) { in.force_stamp_s = in.t_s - 0.006; }, Fault::force_stale},
      {"stale robot state", [](SupervisorInput& in) { in.robot_stamp_s = in.t_s - 0.006; },
       Fault::robot_stale},
      {"NaN force", [](SupervisorInput& in) { in.f_meas_N = std::nan(""); }, Fault::force_invalid},
      {"NaN command", [](SupervisorInput& in) { in.v_cmd(3) = std::nan(""); }, Fault::command_invalid},
      {"Inf pose", [](SupervisorInput& in) { in.br_M_cp(0, 3) = INFINITY; }, Fault::pose_invalid},
      {"operator stop", [](SupervisorInput& in) { in.stop_requested = true; }, Fault::operator_stop},
  };
  for (const auto& c : cases) {
    Supervisor s{SupervisorParams{}};
    (void)s.step(nominal(0.0));
    auto in = nominal(0.001);
    c.mutate(in);
    const auto& out = s.step(in);
    EXPECT_TRUE(out.safe_stop) << c.name;
    EXPECT_EQ(out.fault, c.fault) << c.name;
    EXPECT_EQ(out.v_cp.norm(), 0.0) << c.name;
    EXPECT_TRUE(out.v_cp.allFinite());
  }
  // A force sample just inside the timeout is still fresh.
  Supervisor s{SupervisorParams{}};
  auto in = nominal(1.0);
  in.force_stamp_s = 1.0 - 0.0049;
  EXPECT_FALSE(s.step(in).safe_stop);
}

TEST(Supervisor, ConsecutiveOverrunsOnly) {
  SupervisorParams p;
  p.max_consecutive_overruns = 3;
  Supervisor s(p);
  for (int k = 0; k < 10; ++k) { // every other tick overruns: never 3 in a row
    auto in = nominal(1e-3 * k);
    in.missed_periods = k % 2 == 0 ? 1 : 0;
    EXPECT_FALSE(s.step(in).safe_stop);
  }
  EXPECT_EQ(s.last().total_overruns, 5);
  for (int k = 10; k < 13; ++k) {
    auto in = nominal(1e-3 * k);
    in.missed_periods = 1;
    EXPECT_EQ(s.step(in).safe_stop, k == 12) << k;
  }
  EXPECT_EQ(s.last().fault, Fault::overrun);
}

TEST(Supervisor, AStallCountsEveryMissedPeriod) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  {
    Supervisor s(p);
    auto in = nominal(0.010);
    in.missed_periods = 4; // the first tick after a 4 ms stall
    EXPECT_FALSE(s.step(in).safe_stop);
    EXPECT_EQ(s.last().consecutive_overruns, 4);
    EXPECT_FALSE(s.step(nominal(0.011)).safe_stop); // on time again: the count restarts
    EXPECT_EQ(s.last().consecutive_overruns, 0);
    EXPECT_EQ(s.last().total_overruns, 4);
  }
  Supervisor s(p);
  auto in = nominal(0.050);
  in.missed_periods = 40;
  EXPECT_TRUE(s.step(in).safe_stop);
  EXPECT_EQ(s.last().fault, Fault::overrun);
  EXPECT_EQ(s.last().v_cp.norm(), 0.0);
}

TEST(Supervisor, IndentationLimitBoundsTheDepthWhateverTheSensorSays) {
  SupervisorParams p;
  p.max_indentation_m = 0.01;
  p.contact_force_N = 1.0;
  Supervisor s(p);
  // Above the surface, then the first contact at z = 0.100 m (probe down: depth = −z).
  auto in = nominal(0.0);
  in.f_meas_N = 0.1;
  in.br_M_cp = probe_down({0.0, 0.0, 0.105});
  (void)s.step(in);
  EXPECT_EQ(s.last().indentation_m, 0.0);
  in = nominal(0.001);
  in.f_meas_N = 1.2;
  in.br_M_cp = probe_down({0.0, 0.0, 0.100});
  (void)s.step(in);
  // A sensor reading low (drifting) cannot move the reference: deeper with a small reading.
  for (int k = 2; k < 12; ++k) {
    in = nominal(1e-3 * k);
    in.f_meas_N = 0.3;
    in.br_M_cp = probe_down({0.0, 0.0, 0.100 - 0.001 * (k - 1)});
    const auto& out = s.step(in);
    EXPECT_NEAR(out.indentation_m, 0.001 * (k - 1), 1e-12);
    EXPECT_FALSE(out.safe_stop) << k;
  }
  in = nominal(0.012);
  in.f_meas_N = 0.3;
  in.br_M_cp = probe_down({0.0, 0.0, 0.100 - 0.0105});
  const auto& out = s.step(in);
  ASSERT_TRUE(out.safe_stop);
  EXPECT_EQ(out.fault, Fault::indentation_limit);
  EXPECT_DOUBLE_EQ(out.v_cp(1), -p.retract_speed_m_per_s); // backs out along −y_cp
  EXPECT_DOUBLE_EQ(out.v_cp.norm(), p.retract_speed_m_per_s);
  // Retracts until back at the contact depth, then holds.
  in.br_M_cp = probe_down({0.0, 0.0, 0.0995});
  EXPECT_LT(s.step(in).v_cp(1), 0.0);
  in.br_M_cp = probe_down({0.0, 0.0, 0.1001});
  EXPECT_EQ(s.step(in).v_cp.norm(), 0.0);
  in.br_M_cp = probe_down({0.0, 0.0, 0.0995});
  EXPECT_EQ(s.step(in).v_cp.norm(), 0.0); // latched: no second retraction, no motion
  // Reset forgets the contact: the next contact sets a new reference.
  EXPECT_TRUE(s.reset(0.3));
  in = nominal(0.1);
  in.f_meas_N = 1.5;
  in.br_M_cp = probe_down({0.0, 0.0, 0.09});
  EXPECT_EQ(s.step(in).indentation_m, 0.0);
  EXPECT_FALSE(s.last().safe_stop);
}

TEST(Supervisor, StaleHapticStopsTeleoperationAndStaleRfFadesHapticsBothLatched) {
  Supervisor s{SupervisorParams{}};
  settle(s, 1.0);
  auto in = nominal(1.0);
  in.teleoperation_active = true;
  in.haptic_stamp_s = 1.0 - 0.099; // inside the timeout: nothing
  EXPECT_FALSE(s.step(in).haptic_lost);
  in.haptic_stamp_s = 1.0 - 0.101;
  const auto& out = s.step(in);
  EXPECT_FALSE(out.safe_stop);
  EXPECT_TRUE(out.haptic_lost);
  EXPECT_TRUE(out.fade_haptics);
  // Only the force axis moves.
  EXPECT_DOUBLE_EQ(out.v_cp(1), in.v_cmd(1));
  EXPECT_EQ(out.v_cp(0), 0.0);
  EXPECT_EQ(out.v_cp(5), 0.0);
  // Fresh data again: still degraded until the operator resets.
  in = nominal(1.2);
  in.teleoperation_active = true;
  EXPECT_TRUE(s.step(in).haptic_lost);
  EXPECT_EQ(s.last().v_cp(0), 0.0);
  EXPECT_TRUE(s.reset(5.0));
  EXPECT_FALSE(s.step(in).haptic_lost);
  EXPECT_FALSE(s.last().fade_haptics);

  // No new elastogram during haptic feedback: fade, no SafeStop, latched.
  auto h = nominal(2.0);
  h.haptics_active = true;
  h.rf_stamp_s = 2.0 - 0.199;
  EXPECT_FALSE(s.step(h).fade_haptics);
  h.rf_stamp_s = 2.0 - 0.201;
  EXPECT_TRUE(s.step(h).fade_haptics);
  EXPECT_FALSE(s.last().haptic_lost);
  EXPECT_FALSE(s.last().safe_stop);
  h.rf_stamp_s = 2.0;
  EXPECT_TRUE(s.step(h).fade_haptics);
  // Outside haptic feedback an old elastogram is no fault.
  Supervisor q{SupervisorParams{}};
  auto p = nominal(3.0);
  p.rf_stamp_s = 0.0;
  EXPECT_FALSE(q.step(p).fade_haptics);
}

TEST(Supervisor, SpeedAndAccelerationLimitsPreserveDirection) {
  SupervisorParams p;
  Supervisor s(p);
  auto in = nominal(0.0);
  in.v_cmd << 0.3, 0.0, 0.4, 0.0, 0.0, 0.0; // 0.5 m/s
  geometry::Vector6 out = geometry::Vector6::Zero();
  for (int k = 0; k < 200; ++k) {
    in.t_s = in.force_stamp_s = in.robot_stamp_s = in.haptic_stamp_s = in.rf_stamp_s = 1e-3 * k;
    const geometry::Vector6 prev = out;
    out = s.step(in).v_cp;
    EXPECT_LE((out - prev).head<3>().norm(), p.max_linear_acceleration_m_per_s2 * 1e-3 + 1e-12);
    EXPECT_NEAR(out(0) * 0.4, out(2) * 0.3, 1e-12); // same direction
  }
  EXPECT_NEAR(out.head<3>().norm(), p.max_linear_speed_m_per_s, 1e-12);
}

TEST(Supervisor, WorkspaceAndTiltFixtures) {
  SupervisorParams p;
  p.max_linear_acceleration_m_per_s2 = 1e6; // isolate the fixtures
  p.max_angular_acceleration_rad_per_s2 = 1e6;
  Supervisor s(p);
  // At the lower wall (z_br = min): moving down (+y_cp = −z_br) is removed, up is kept.
  auto in = nominal(0.0);
  in.br_M_cp = probe_down({0.0, 0.0, p.workspace_min_br.z()});
  in.v_cmd << 0.01, 0.02, 0.0, 0.0, 0.0, 0.0;
  auto out = s.step(in).v_cp;
  EXPECT_EQ(out(1), 0.0);
  EXPECT_DOUBLE_EQ(out(0), 0.01);
  in.v_cmd(1) = -0.02;
  EXPECT_DOUBLE_EQ(s.step(in).v_cp(1), -0.02);
  // At the maximum tilt: tilting further is blocked, tilting back is not.
  const geometry::Matrix3 tilted =
      Eigen::AngleAxisd(p.max_tilt_rad + 0.01, geometry::Vector3::UnitY()).toRotationMatrix() *
      geometry::rotation(probe_down({0, 0, 0}));
  in.br_M_cp = geometry::make_pose(tilted, {0.0, 0.0, 0.0});
  in.v_cmd.setZero();
  in.v_cmd.tail<3>() = tilted.transpose() * geometry::Vector3(0.0, 0.2, 0.0); // about +y_br: more tilt
  EXPECT_LT(s.step(in).v_cp.tail<3>().norm(), 1e-12);
  in.v_cmd.tail<3>() = tilted.transpose() * geometry::Vector3(0.0, -0.2, 0.0); // back toward the normal
  EXPECT_NEAR(s.step(in).v_cp.tail<3>().norm(), 0.2, 1e-12);
}

TEST(Supervisor, StepDoesNotAllocate) {
  Supervisor s{SupervisorParams{}};
  double sink = 0.0;
  const palpa::test::AllocationCounter counter;
  for (int k = 0; k < 5000; ++k) {
    sink += s.step(nominal(1e-3 * k)).v_cp(1);
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

// ---- missed periods by cause (the policy that tells jitter from a stall that matters)

namespace {
// The robot still, the probe in the air: the console before Take control.
SupervisorInput idle_in_air(double t) {
  SupervisorInput in = nominal(t);
  in.f_meas_N = 0.0;
  in.v_cmd.setZero();
  return in;
}
long by_cause(const Supervisor& s, runtime::OverrunCause c) {
  return s.last().overruns_by_cause[static_cast<std::size_t>(c)];
}
} // namespace

TEST(SupervisorOverrunPolicy, JitterWithTheRobotStillAndOutOfContactIsCountedNotAStop) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  Supervisor s(p);
  for (int k = 0; k < 200; ++k) {
    auto in = idle_in_air(1e-3 * k);
    in.missed_periods = 3; // every tick late by 3 periods: far beyond 5 in a row
    ASSERT_FALSE(s.step(in).safe_stop) << k;
  }
  EXPECT_EQ(s.last().total_overruns, 600);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::idle), 600);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::in_contact), 0);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::moving), 0);
  EXPECT_EQ(s.last().consecutive_overruns, 0);
  EXPECT_EQ(s.last().v_cp.norm(), 0.0);
}

TEST(SupervisorOverrunPolicy, TheStrictPolicyStopsOnIdleJitterToo) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  p.idle_overruns_stop = true;
  Supervisor s(p);
  auto in = idle_in_air(0.01);
  in.missed_periods = 5;
  EXPECT_TRUE(s.step(in).safe_stop);
  EXPECT_EQ(s.last().fault, Fault::overrun);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::idle), 5);
}

TEST(SupervisorOverrunPolicy, AStallInContactStopsAsBefore) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  Supervisor s(p);
  auto in = idle_in_air(0.05);
  in.f_meas_N = 1.5;      // just above contact_force_N (1 N), robot still
  in.missed_periods = 50; // the control_stall fault: 50 ms
  EXPECT_TRUE(s.step(in).safe_stop);
  EXPECT_EQ(s.last().fault, Fault::overrun);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::in_contact), 50);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::idle), 0);
}

TEST(SupervisorOverrunPolicy, AStallWhileCommandedToMoveInTheAirStops) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  {
    Supervisor s(p);
    auto in = idle_in_air(0.05);
    in.v_cmd(1) = 0.005; // approaching the tissue along y_cp
    in.missed_periods = 5;
    EXPECT_TRUE(s.step(in).safe_stop);
    EXPECT_EQ(by_cause(s, runtime::OverrunCause::moving), 5);
  }
  {
    // The last twist sent was a rotation; the new command is zero: the robot
    // may still be turning when the periods were missed.
    Supervisor s(p);
    auto in = idle_in_air(0.0);
    in.v_cmd(5) = 0.002; // rad/s, over still_angular_speed_rad_per_s
    (void)s.step(in);
    ASSERT_GT(s.last().v_cp.norm(), 0.0);
    auto late = idle_in_air(0.01);
    late.missed_periods = 6;
    EXPECT_TRUE(s.step(late).safe_stop);
    EXPECT_EQ(by_cause(s, runtime::OverrunCause::moving), 6);
  }
  {
    // Under the still threshold: idle.
    Supervisor s(p);
    auto in = idle_in_air(0.05);
    in.v_cmd(1) = 0.5e-4;
    in.missed_periods = 50;
    EXPECT_FALSE(s.step(in).safe_stop);
    EXPECT_EQ(by_cause(s, runtime::OverrunCause::idle), 50);
  }
}

TEST(SupervisorOverrunPolicy, IdleJitterDoesNotCountTowardsAStopInContact) {
  SupervisorParams p;
  p.max_consecutive_overruns = 5;
  Supervisor s(p);
  auto a = idle_in_air(0.01);
  a.missed_periods = 4; // idle: not in the row
  EXPECT_FALSE(s.step(a).safe_stop);
  auto b = nominal(0.02);
  b.missed_periods = 4; // in contact: 4 in a row, under 5
  EXPECT_FALSE(s.step(b).safe_stop);
  EXPECT_EQ(s.last().consecutive_overruns, 4);
  auto c = nominal(0.021);
  c.missed_periods = 1; // the fifth: stop
  EXPECT_TRUE(s.step(c).safe_stop);
  EXPECT_EQ(s.last().total_overruns, 9);
}

TEST(SupervisorOverrunPolicy, ANonFiniteForceCountsAsContact) {
  SupervisorParams p;
  Supervisor s(p);
  auto in = idle_in_air(0.01);
  in.f_meas_N = std::numeric_limits<double>::quiet_NaN();
  in.missed_periods = 2;
  (void)s.step(in);
  EXPECT_EQ(by_cause(s, runtime::OverrunCause::in_contact), 2);
}

TEST(SupervisorOverrunPolicy, RejectsANonPositiveStillThreshold) {
  SupervisorParams p;
  p.still_linear_speed_m_per_s = 0.0;
  EXPECT_THROW(p.validate(), std::invalid_argument);
}
