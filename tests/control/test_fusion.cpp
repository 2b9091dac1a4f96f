// Eq. (10)-(11): the force task keeps priority; teleoperation acts in its
// null space and still converges there.
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/SVD>
#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/control/controller.hpp"
#include "test_support.hpp"

using namespace palpa;
using geometry::Matrix4;
using geometry::Matrix6;
using geometry::Vector3;
using geometry::Vector6;

TEST(Fusion, TeleoperationNeverDisturbsTheForceAxis) {
  std::mt19937 rng(41);
  std::normal_distribution<double> n(0.0, 1.0);
  const control::ForceTask force{control::PalpationParams{}};
  for (int i = 0; i < 500; ++i) {
    const Matrix4 cps_M_cp = test::random_pose(rng, 3.0, 0.1);
    const Matrix6 L = control::L_te(cps_M_cp);
    Vector6 e;
    for (int j = 0; j < 6; ++j) {
      e(j) = n(rng);
    }
    const Vector6 v_f = force.velocity(n(rng) * 3.0, control::ForceSetpoint{5.0, 0.0});
    const auto f = control::fuse(v_f, force.P_f(), L, -6.0 * e, true);
    EXPECT_EQ(f.rank, 5);
    EXPECT_NEAR(f.v_te_tilde(1), 0.0, 1e-14);
    EXPECT_NEAR(f.v_p(1), v_f(1), 1e-14);
    // ṽ_te solves the least-squares problem in the null space: its residual
    // is orthogonal to the range of L_te P_f.
    const Matrix6 LP = L * force.P_f();
    const Vector6 residual = LP * f.v_te_tilde - (-6.0 * e - L * v_f);
    EXPECT_LT((LP.transpose() * residual).norm(), 1e-12 * (1.0 + e.norm()));
  }
}

TEST(Fusion, HapticModeSetsTheTeleoperationTermToZero) {
  const control::ForceTask force{control::PalpationParams{}};
  const Vector6 v_f = force.velocity(3.0, control::ForceSetpoint{5.0, 0.0});
  const auto f = control::fuse(v_f, force.P_f(), Matrix6::Identity(), Vector6::Ones(), false);
  EXPECT_EQ(f.v_te_tilde.norm(), 0.0);
  EXPECT_EQ((f.v_p - v_f).norm(), 0.0);
}

namespace {
control::ControllerParams constant_force_params() {
  control::ControllerParams p;
  p.palpation.ramp_s = 0.2;
  p.palpation.oscillation_delay_s = 1e9; // hold F0: convergence checks need a fixed set point
  p.palpation.contact_stiffness_N_per_m = 1000.0;
  return p;
}
} // namespace

// Both tasks on a probe pressing a plane spring: at every tick the probe's y
// velocity is v_f's; the force converges; the teleoperation error converges
// in every direction the force task leaves free.
TEST(Fusion, BothTasksConvergeWithTheForceTaskOnTop) {
  std::mt19937 rng(42);
  const double dt = 1e-3;
  for (int trial = 0; trial < 10; ++trial) {
    control::FusedController ctrl(constant_force_params());
    test::PlaneSpring spring;
    spring.stiffness_N_per_m = 1400.0; // the estimate K is 1000
    Matrix4 br_M_cp = test::probe_facing_down(Vector3(0.0, 0.0, 0.002));
    const Matrix4 b_M_h0 = test::random_pose(rng, 3.0, 0.2);
    ctrl.engage_palpation(0.0, spring.force_along_y(br_M_cp));
    ctrl.start_teleoperation(b_M_h0, br_M_cp);
    // A handler displacement with a component along the probe axis too,
    // which the force task must win.
    const Matrix4 b_M_h = b_M_h0 * test::random_pose(rng, 0.3, 0.02);
    double e0 = 0.0;
    control::ControllerOutput out;
    for (int k = 0; k <= 4000; ++k) {
      control::ControllerInput in;
      in.t_s = k * dt;
      in.f_meas_N = spring.force_along_y(br_M_cp);
      in.br_M_cp = br_M_cp;
      in.b_M_h = b_M_h;
      out = ctrl.step(in);
      ASSERT_EQ(out.status, control::ControlStatus::ok);
      ASSERT_NEAR(out.v_p(1), out.v_f(1), 1e-14 + 1e-12 * std::abs(out.v_f(1)));
      if (k == 0) {
        e0 = out.e_te.norm();
      }
      br_M_cp = br_M_cp * geometry::exp_twist(out.v_p, dt);
    }
    EXPECT_NEAR(out.e_f_N, 0.0, 1e-3) << "trial " << trial;
    // Left null vector n of L_te P_f at the final state: the one error
    // direction the teleoperation cannot act on without moving along y_cp.
    const control::TeleoperationParams tp;
    control::TeleoperationPoses fin;
    fin.b_M_h0 = b_M_h0;
    fin.b_M_h = b_M_h;
    fin.br_M_cp0 = test::probe_facing_down(Vector3(0.0, 0.0, 0.002));
    fin.br_M_cp = br_M_cp;
    const auto terms = control::teleoperation(tp, fin);
    const Eigen::JacobiSVD<Matrix6> svd_fin(terms.L_te * ctrl.force_task().P_f(), Eigen::ComputeFullU);
    const Vector6 n = svd_fin.matrixU().col(5);
    const Vector6 free_part = terms.e_te - n * n.dot(terms.e_te);
    EXPECT_LT(free_part.norm(), 1e-4 * e0) << "trial " << trial;
  }
}

TEST(Controller, NotEngagedAndInvalidInputGiveAZeroTwist) {
  control::FusedController ctrl(constant_force_params());
  control::ControllerInput in;
  in.f_meas_N = 1.0;
  EXPECT_EQ(ctrl.step(in).status, control::ControlStatus::not_engaged);
  EXPECT_EQ(ctrl.last().v_p.norm(), 0.0);
  ctrl.engage_palpation(0.0, 0.0);
  in.t_s = 0.5;
  EXPECT_EQ(ctrl.step(in).status, control::ControlStatus::ok);
  EXPECT_GT(ctrl.last().v_p.norm(), 0.0);
  for (int which = 0; which < 3; ++which) {
    control::ControllerInput bad = in;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    if (which == 0) {
      bad.f_meas_N = nan;
    } else if (which == 1) {
      bad.br_M_cp(0, 3) = std::numeric_limits<double>::infinity();
    } else {
      bad.t_s = nan;
    }
    EXPECT_EQ(ctrl.step(bad).status, control::ControlStatus::invalid_input) << which;
    EXPECT_EQ(ctrl.last().v_p.norm(), 0.0);
  }
  // A NaN handler pose matters only while teleoperating.
  control::ControllerInput nan_handler = in;
  nan_handler.b_M_h(1, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(ctrl.step(nan_handler).status, control::ControlStatus::ok);
  ctrl.start_teleoperation(Matrix4::Identity(), Matrix4::Identity());
  EXPECT_EQ(ctrl.step(nan_handler).status, control::ControlStatus::invalid_input);
}

TEST(Controller, StoppingTeleoperationLeavesOnlyTheForceTask) {
  control::FusedController ctrl(constant_force_params());
  ctrl.engage_palpation(0.0, 0.0);
  ctrl.start_teleoperation(Matrix4::Identity(), Matrix4::Identity());
  control::ControllerInput in;
  in.t_s = 0.3;
  in.f_meas_N = 2.0;
  in.b_M_h = geometry::make_pose(geometry::Matrix3::Identity(), Vector3(0.01, 0.0, 0.02));
  EXPECT_GT(ctrl.step(in).v_te_tilde.norm(), 0.0);
  ctrl.stop_teleoperation();
  const auto& out = ctrl.step(in);
  EXPECT_EQ(out.v_te_tilde.norm(), 0.0);
  EXPECT_EQ((out.v_p - out.v_f).norm(), 0.0);
  EXPECT_FALSE(out.teleoperation_active);
}

TEST(Controller, HoldRampsTheSetPointToF0AndStopsTheOscillationUntilReengaged) {
  control::ControllerParams p; // the paper's profile: F0 5 N, ΔF 3 N, T 2 s, ramp 1 s, delay 2.5 s
  control::FusedController ctrl(p);
  ctrl.engage_palpation(0.0, 0.0);
  control::ControllerInput in;
  in.f_meas_N = 5.0;
  const auto setpoint = [&](double t) {
    in.t_s = t;
    return ctrl.step(in).desired;
  };
  const double t_hold = 2.5 + 0.5; // a quarter period into Eq. (1): mid-way up
  const double before = setpoint(t_hold).f_N;
  EXPECT_NEAR(before, control::desired_force(p.palpation, t_hold, 0.0).f_N, 1e-12);
  EXPECT_GT(before, 5.5);
  ctrl.hold_force(t_hold);
  EXPECT_TRUE(ctrl.holding());
  EXPECT_NEAR(setpoint(t_hold).f_N, before, 1e-12); // no step
  // The raised-cosine ramp to F0 (mid-way after half the ramp), then F0 for good.
  EXPECT_NEAR(setpoint(t_hold + 0.5 * p.palpation.ramp_s).f_N, 0.5 * (before + p.palpation.f0_N), 1e-9);
  for (double t = t_hold + p.palpation.ramp_s; t < t_hold + 20.0; t += 0.37) {
    const auto d = setpoint(t);
    EXPECT_DOUBLE_EQ(d.f_N, p.palpation.f0_N) << t;
    EXPECT_EQ(d.df_N_per_s, 0.0);
  }
  ctrl.hold_force(t_hold + 30.0); // already holding: nothing changes
  EXPECT_DOUBLE_EQ(setpoint(t_hold + 30.0).f_N, p.palpation.f0_N);
  // Re-engaging starts the profile again: ramp, hold, then Eq. (1).
  ctrl.engage_palpation(100.0, 5.0);
  EXPECT_FALSE(ctrl.holding());
  EXPECT_NEAR(setpoint(100.0 + t_hold - 2.5 + 2.5).f_N, before, 1e-9);
}

TEST(Controller, StepDoesNotAllocate) {
  control::FusedController ctrl(constant_force_params());
  ctrl.engage_palpation(0.0, 0.0);
  ctrl.start_teleoperation(Matrix4::Identity(), test::probe_facing_down(Vector3::Zero()));
  std::mt19937 rng(43);
  const Matrix4 b_M_h = test::random_pose(rng, 0.5, 0.05);
  Matrix4 br_M_cp = test::probe_facing_down(Vector3::Zero());
  double sink = 0.0;
  const palpa::test::AllocationCounter counter;
  for (int k = 0; k < 5000; ++k) {
    control::ControllerInput in;
    in.t_s = k * 1e-3;
    in.f_meas_N = 4.0 + 0.001 * k;
    in.br_M_cp = br_M_cp;
    in.b_M_h = b_M_h;
    const auto& out = ctrl.step(in);
    br_M_cp = br_M_cp * geometry::exp_twist(out.v_p, 1e-3);
    sink += out.v_p(0);
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(Controller, AllocationCounterSeesAllocations) {
  // Guards the guard: the counter must notice a real allocation.
  const palpa::test::AllocationCounter counter;
  // A direct call of operator new (unlike a new-expression) cannot be elided.
  void* p = ::operator new(64);
  ::operator delete(p);
  EXPECT_GE(counter.count(), 1u);
}
