#pragma once
// palpa's ROS 2 robot backend set up for the arm a WorldStation simulates:
// its joints, and the product's URDF, links and sensor/probe mounting.
#include "palpa/geometry/se3.hpp"
#include "palpa/runtime/session_config.hpp"
#include "palpa/runtime/world_station.hpp"
#include "palpa/transport/ros2/robot.hpp"

namespace palpa::test {

[[nodiscard]] inline transport::ros2::Ros2RobotParams
station_robot_params(const runtime::SessionConfig& cfg, const runtime::WorldStation& station,
                     double stale_after_s) {
  transport::ros2::Ros2RobotParams rp;
  rp.joints = station.joint_names();
  rp.urdf = cfg.product.robot.urdf;
  rp.base_link = cfg.product.robot.base_link;
  rp.tip_link = cfg.product.robot.tip_link;
  rp.e_M_s =
      geometry::make_pose(geometry::Matrix3::Identity(), {0.0, 0.0, cfg.product.robot.sensor_offset_m});
  rp.s_M_cp = cfg.product.robot.s_M_cp();
  rp.stale_after_s = stale_after_s;
  return rp;
}

} // namespace palpa::test
