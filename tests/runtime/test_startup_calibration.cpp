// The start-up calibration as a product procedure on hw:: devices, against a
// world written here: a robot that integrates the commanded twist exactly
// (rotation and translation, in the probe frame), and a sensor whose reading
// is the closed-form gravity wrench of a known load plus a bias.
#include <cmath>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "palpa/runtime/startup_calibration.hpp"

using namespace palpa;
using geometry::Matrix3;
using geometry::Matrix4;
using geometry::Vector3;
using geometry::Vector6;

namespace {

constexpr double kRate = 1000.0;
constexpr double kG = 9.81;

class RigidRobot final : public hw::ProbeRobot {
public:
  explicit RigidRobot(const Matrix4& start) : pose_(start) {}
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  hw::Status read(double now_s, hw::RobotState& out) noexcept override {
    out.t_s = now_s;
    out.br_M_cp = pose_;
    return status;
  }
  hw::Status write(double /*now_s*/, const Vector6& v_cp) noexcept override {
    v_ = v_cp;
    ++writes;
    return hw::Status::ok;
  }
  /// One period of the commanded twist, in the probe frame: exact exponential.
  void advance() {
    const Matrix3 R = geometry::rotation(pose_);
    const Vector3 w = v_.tail<3>() / kRate;
    pose_.topLeftCorner<3, 3>() =
        R * Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? w.normalized() : Vector3::UnitX()).toRotationMatrix();
    pose_.topRightCorner<3, 1>() += R * v_.head<3>() / kRate;
  }
  [[nodiscard]] const Matrix4& pose() const { return pose_; }
  [[nodiscard]] const Vector6& command() const { return v_; }
  hw::Status status = hw::Status::ok;
  int writes = 0;

private:
  Matrix4 pose_;
  Vector6 v_ = Vector6::Zero();
};

/// f = m s_R_b g_b + f0, τ = c × (m s_R_b g_b) + τ0, with s = cp ∘ (s_M_cp)⁻¹.
class LoadedSensor final : public hw::ForceSensor {
public:
  LoadedSensor(const RigidRobot& r, const Matrix4& s_M_cp) : robot_(r), cp_M_s_(geometry::inverse(s_M_cp)) {}
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  hw::Status read(double now_s, hw::Wrench& out) noexcept override {
    const Matrix3 b_R_s = geometry::rotation(robot_.pose() * cp_M_s_);
    const Vector3 fg = mass * (b_R_s.transpose() * Vector3(0.0, 0.0, -kG));
    out.t_s = now_s;
    out.w.head<3>() = fg + f0;
    out.w.tail<3>() = com.cross(fg) + t0;
    return status;
  }
  double mass = 0.62;
  Vector3 com = Vector3(0.002, -0.003, 0.065);
  Vector3 f0 = Vector3(0.8, -0.5, 1.2);
  Vector3 t0 = Vector3(0.02, -0.01, 0.015);
  hw::Status status = hw::Status::ok;

private:
  const RigidRobot& robot_;
  Matrix4 cp_M_s_;
};

Matrix4 start_pose() {
  Matrix3 R; // y_cp down (−z of the base), as a probe over a table
  R.col(0) = Vector3::UnitX();
  R.col(1) = -Vector3::UnitZ();
  R.col(2) = Vector3::UnitY();
  return geometry::make_pose(R, Vector3(0.5, 0.0, 0.2));
}

runtime::RobotSetup tool() {
  runtime::RobotSetup r;
  r.probe_length_m = 0.15;
  return r;
}

/// Runs the procedure as a session does: the world's period, then the step.
control::GravityCalibration run(runtime::StartupCalibration& cal, RigidRobot& robot, LoadedSensor& sensor,
                                long* steps = nullptr) {
  long k = 0;
  for (;; ++k) {
    if (cal.moving()) {
      robot.advance();
    }
    if (cal.step(static_cast<double>(k) / kRate, robot, sensor)) {
      break;
    }
  }
  if (steps != nullptr) {
    *steps = k;
  }
  return cal.result();
}

} // namespace

TEST(StartupCalibration, RecoversTheLoadAndBiasAndReturnsToTheStartPose) {
  const runtime::CalibrationSetup setup{};
  const Matrix4 s_M_cp = tool().s_M_cp();
  RigidRobot robot(start_pose());
  LoadedSensor sensor(robot, s_M_cp);
  runtime::StartupCalibration cal(setup, kRate, start_pose(), s_M_cp);
  // 8 poses of (0.4 + 0.15) s servo and 0.1 s averaging at 1 kHz.
  EXPECT_EQ(cal.ticks(), 8 * (550 + 100));
  long steps = 0;
  const control::GravityCalibration c = run(cal, robot, sensor, &steps);
  EXPECT_EQ(steps, cal.ticks()); // the step after the last tick commands rest
  EXPECT_TRUE(cal.done());
  EXPECT_EQ(c.samples, 8);
  EXPECT_NEAR(c.mass_kg, sensor.mass, 1e-3);
  EXPECT_LT((c.com_s_m - sensor.com).norm(), 1e-3);
  EXPECT_LT((c.force_bias_N - sensor.f0).norm(), 1e-3);
  EXPECT_LT((c.torque_bias_Nm - sensor.t0).norm(), 1e-4);
  // The servo tilts about the apex and comes back: the probe ends where it started, at rest.
  EXPECT_LT((robot.pose() - start_pose()).norm(), 1e-3);
  EXPECT_EQ(robot.command(), Vector6::Zero());
}

TEST(StartupCalibration, ThePosesAreTiltedAsConfigured) {
  runtime::CalibrationSetup setup;
  setup.tilt_rad = 0.3;
  const Matrix4 s_M_cp = tool().s_M_cp();
  RigidRobot robot(start_pose());
  LoadedSensor sensor(robot, s_M_cp);
  runtime::StartupCalibration cal(setup, kRate, start_pose(), s_M_cp);
  const long per_pose = 650;
  double max_tilt = 0.0;
  for (long k = 0; cal.moving(); ++k) {
    robot.advance();
    (void)cal.step(static_cast<double>(k) / kRate, robot, sensor);
    if (k % per_pose == per_pose - 1) { // held: the last averaged tick of a pose
      const Matrix3 d = geometry::rotation(start_pose()).transpose() * geometry::rotation(robot.pose());
      max_tilt = std::max(max_tilt, Eigen::AngleAxisd(d).angle());
    }
  }
  EXPECT_NEAR(max_tilt, 0.3, 0.01); // reached and held within 1 % of the tilt
}

TEST(StartupCalibration, FailsWithAReasonWhenADeviceDoesNot) {
  const Matrix4 s_M_cp = tool().s_M_cp();
  {
    RigidRobot robot(start_pose());
    LoadedSensor sensor(robot, s_M_cp);
    sensor.status = hw::Status::stale;
    runtime::StartupCalibration cal({}, kRate, start_pose(), s_M_cp);
    try {
      (void)run(cal, robot, sensor);
      FAIL() << "a stale sensor must fail the calibration";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("no valid force sample"), std::string::npos) << e.what();
    }
  }
  {
    RigidRobot robot(start_pose());
    LoadedSensor sensor(robot, s_M_cp);
    robot.status = hw::Status::fault;
    runtime::StartupCalibration cal({}, kRate, start_pose(), s_M_cp);
    try {
      (void)run(cal, robot, sensor);
      FAIL() << "a robot fault must fail the calibration";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("robot's state"), std::string::npos) << e.what();
    }
    EXPECT_EQ(robot.pose(), start_pose()); // held still
  }
  runtime::StartupCalibration unfinished({}, kRate, start_pose(), s_M_cp);
  EXPECT_THROW((void)unfinished.result(), std::runtime_error);
  runtime::CalibrationSetup bad;
  bad.move_s = 0.0;
  EXPECT_THROW(runtime::StartupCalibration(bad, kRate, start_pose(), s_M_cp), std::invalid_argument);
}
