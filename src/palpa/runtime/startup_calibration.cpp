#include "palpa/runtime/startup_calibration.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace palpa::runtime {

using geometry::Matrix3;
using geometry::Vector3;
using geometry::Vector6;

namespace {

/// The static poses: tilted by ±a about the probe's x and z axes and
/// combined, starting and ending untilted.
std::vector<Vector3> calibration_tilts(double a) {
  return {Vector3::Zero(),
          Vector3(a, 0, 0),
          Vector3(-a, 0, 0),
          Vector3(0, 0, a),
          Vector3(0, 0, -a),
          Vector3(a, 0, a) / std::sqrt(2.0),
          Vector3(-a, 0, a) / std::sqrt(2.0),
          Vector3::Zero()};
}

} // namespace

StartupCalibration::StartupCalibration(const CalibrationSetup& setup, double rate_hz,
                                       const geometry::Matrix4& br_M_cp_start,
                                       const geometry::Matrix4& s_M_cp)
    : setup_(setup), s_M_cp_(s_M_cp), tilts_(calibration_tilts(setup.tilt_rad)) {
  if (!(std::isfinite(rate_hz) && rate_hz > 0.0)) {
    throw std::invalid_argument(fmt::format("calibration: control rate {} Hz: expected > 0", rate_hz));
  }
  if (!(setup.move_s > 0.0 && setup.settle_s >= 0.0 && setup.average_s > 0.0)) {
    throw std::invalid_argument(
        fmt::format("calibration: move_s {} s, settle_s {} s, average_s {} s: expected "
                    "move_s > 0, settle_s >= 0, average_s > 0",
                    setup.move_s, setup.settle_s, setup.average_s));
  }
  servo_.lambda_te_per_s = 4.0 / setup.move_s;
  poses_.br_M_cp0 = br_M_cp_start;
  n_move_ = std::lround((setup.move_s + setup.settle_s) * rate_hz);
  n_avg_ = std::max(1L, std::lround(setup.average_s * rate_hz));
  total_ = (n_move_ + n_avg_) * static_cast<long>(tilts_.size());
  samples_.reserve(tilts_.size());
}

bool StartupCalibration::step(double clock_s, hw::ProbeRobot& robot, hw::ForceSensor& sensor) noexcept {
  if (done_) {
    return true;
  }
  if (tick_ >= total_) {
    (void)robot.write(clock_s, Vector6::Zero()); // rest: the timeline starts from here
    done_ = true;
    return true;
  }
  const long per_pose = n_move_ + n_avg_;
  const auto pose = static_cast<std::size_t>(tick_ / per_pose);
  const long j = tick_ % per_pose;
  poses_.b_M_h = geometry::make_pose(geometry::rotation_from_theta_u(tilts_[pose]), Vector3::Zero());
  hw::RobotState rs;
  if (robot.read(clock_s, rs) != hw::Status::ok) {
    robot_failed_ = true;
    (void)robot.write(clock_s, Vector6::Zero());
  } else {
    poses_.br_M_cp = rs.br_M_cp;
    (void)robot.write(clock_s, control::teleoperation(servo_, poses_).v_te);
    hw::Wrench wrench;
    if (j >= n_move_ && sensor.read(clock_s, wrench) == hw::Status::ok) {
      sum_ += wrench.w;
      // The mean orientation over the window with the mean wrench: the model
      // is linear in s_R_b (gravity_compensation.hpp), so the two means are
      // consistent even while the servo still converges (the last tick's
      // orientation alone biased f_0 by ~10 mN: 1.4 mrad left of a 0.35 rad
      // tilt after 5.5 servo time constants).
      R_sum_ += geometry::rotation(rs.br_M_cp * geometry::inverse(s_M_cp_));
      ++averaged_;
    }
  }
  if (j == per_pose - 1) { // the pose's last averaged tick
    if (averaged_ == 0) {
      pose_without_sample_ = true;
    } else {
      samples_.push_back({R_sum_ / static_cast<double>(averaged_), sum_ / static_cast<double>(averaged_)});
    }
    sum_.setZero();
    R_sum_.setZero();
    averaged_ = 0;
  }
  ++tick_;
  return false;
}

control::GravityCalibration StartupCalibration::result() const {
  if (!done_) {
    throw std::runtime_error(fmt::format("calibration: not finished ({} of {} ticks)", tick_, total_));
  }
  if (robot_failed_) {
    throw std::runtime_error("calibration: the robot's state was not available during the calibration poses");
  }
  if (pose_without_sample_) {
    throw std::runtime_error(
        "calibration: a calibration pose got no valid force sample (the sensor was stale or invalid)");
  }
  return control::calibrate(samples_, setup_.gravity_m_per_s2);
}

} // namespace palpa::runtime
