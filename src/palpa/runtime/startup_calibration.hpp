#pragma once
/// @file
/// The start-up gravity/bias calibration as a product procedure on any
/// devices (hw:: interfaces only): with the probe in the air, the robot tilts
/// it through static poses about its start pose, each reached by a pose
/// servo (Eq. 6-7 with the start as br_M_cp0 and the pose's rotation as the
/// displacement, so the apex stays where it was and the probe ends where it
/// started), holds it, and the sensor is averaged there; then the
/// least-squares fit of control/gravity_compensation.hpp on the mean wrench
/// and the mean sensor orientation of each held pose.
///
/// Poses: untilted, ±tilt about the probe's x and z axes, and the two
/// combined diagonals, ending untilted (8 poses). Each takes
/// lround((move_s + settle_s)·rate) servo ticks and lround(average_s·rate)
/// averaged ticks.
///
/// The caller owns the clock and the tick: step() once per control period
/// (a simulated world advances its physics between steps).

#include <vector>

#include "palpa/control/gravity_compensation.hpp"
#include "palpa/control/teleoperation.hpp"
#include "palpa/geometry/se3.hpp"
#include "palpa/hw/interfaces.hpp"
#include "palpa/runtime/product_setup.hpp"

namespace palpa::runtime {

class StartupCalibration final {
public:
  /// `br_M_cp_start`: the probe pose to tilt about; `s_M_cp`: the tool
  /// mounting (sensor → probe contact frame). Throws std::invalid_argument on
  /// a bad setup.
  StartupCalibration(const CalibrationSetup& setup, double rate_hz, const geometry::Matrix4& br_M_cp_start,
                     const geometry::Matrix4& s_M_cp);

  /// The tick count of the whole procedure (the servo and averaging ticks of
  /// every pose; then one more step commands rest).
  [[nodiscard]] long ticks() const noexcept { return total_; }
  /// True while the robot is still to be moved (ticks() steps); the step
  /// after commands rest and finishes.
  [[nodiscard]] bool moving() const noexcept { return tick_ < total_; }
  [[nodiscard]] bool done() const noexcept { return done_; }

  /// One control period: reads the robot, commands the pose servo, and
  /// averages the sensor while a pose is held. After the last pose it
  /// commands rest and returns true. A robot read that is not ok holds the
  /// probe (zero twist) and fails the procedure; a sensor sample that is not
  /// ok is left out of the average.
  bool step(double clock_s, hw::ProbeRobot& robot, hw::ForceSensor& sensor) noexcept;

  /// The fit (configure time). Throws std::runtime_error naming what failed:
  /// not done, the robot's state unavailable, a pose without a valid sensor
  /// sample, or the fit's own check (control::calibrate).
  [[nodiscard]] control::GravityCalibration result() const;

private:
  CalibrationSetup setup_;
  geometry::Matrix4 s_M_cp_;
  control::TeleoperationParams servo_{};
  control::TeleoperationPoses poses_{};
  std::vector<geometry::Vector3> tilts_;
  long n_move_ = 0, n_avg_ = 0, total_ = 0;
  long tick_ = 0;
  std::vector<control::StaticSample> samples_;
  geometry::Vector6 sum_ = geometry::Vector6::Zero();
  geometry::Matrix3 R_sum_ = geometry::Matrix3::Zero();
  int averaged_ = 0;
  bool robot_failed_ = false, pose_without_sample_ = false, done_ = false;
};

} // namespace palpa::runtime
