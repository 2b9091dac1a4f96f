#include "ros2_observer.hpp"

#include <cmath>
#include <stdexcept>
#include <utility>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "palpa/control/gravity_compensation.hpp"
#include "palpa/runtime/control_loop.hpp"

namespace palpa::apps {

namespace ros2 = transport::ros2;
using geometry::Matrix3;
using geometry::Vector3;

void Ros2ObserverParams::validate() const {
  if (!(std::isfinite(rate_hz) && rate_hz > 0.0 && rate_hz <= 1000.0)) {
    throw std::invalid_argument(fmt::format("--ros2-rate {}: expected a rate in (0, 1000] Hz", rate_hz));
  }
  domain.validate();
}

Ros2Observer::Ros2Observer(Ros2ObserverParams p, std::ostream* progress)
    : p_(std::move(p)), progress_(progress) {
  p_.validate();
  base_ = ros2::make_name(p_.base_frame, "base frame");
  probe_ = ros2::make_name(p_.probe_frame, "probe frame");
  handler_ = ros2::make_name(p_.handler_frame, "handler frame");
}

Ros2Observer::~Ros2Observer() {
  // Publishers before their participant (pubsub.hpp).
  wrench_.reset();
  haptic_.reset();
  pose_.reset();
  mode_.reset();
  participant_.reset();
}

void Ros2Observer::on_configured(const runtime::SessionView& view) {
  const double rate = view.config.product.controller.palpation.rate_hz;
  every_ = std::max(1L, std::lround(rate / p_.rate_hz));
  participant_ = std::make_unique<ros2::Participant>(p_.domain);
  using ros2::QosProfile;
  wrench_ = std::make_unique<ros2::Publisher<ros2::WrenchStampedValue>>(*participant_, "/palpa/wrench",
                                                                        QosProfile::sensor_data);
  pose_ = std::make_unique<ros2::Publisher<ros2::PoseStampedValue>>(*participant_, "/palpa/probe_pose",
                                                                    QosProfile::sensor_data);
  haptic_ = std::make_unique<ros2::Publisher<ros2::WrenchStampedValue>>(*participant_, "/palpa/haptic_force",
                                                                        QosProfile::sensor_data);
  mode_ = std::make_unique<ros2::Publisher<ros2::StringValue>>(*participant_, "/palpa/mode",
                                                               QosProfile::sensor_data);
  if (progress_ != nullptr) {
    *progress_ << fmt::format("sim: ROS 2 topics /palpa/{{wrench,probe_pose,haptic_force,mode}} at {:g} Hz, "
                              "domain {}\n",
                              rate / static_cast<double>(every_), p_.domain.domain_id)
               << std::flush;
  }
}

void Ros2Observer::after_tick(const runtime::TickView& v) noexcept {
  if (tick_++ % every_ != 0 || !wrench_) {
    return;
  }
  const runtime::TickOutput& o = v.out;
  const ros2::Stamp now = ros2::stamp_now();
  if (o.robot_read == hw::Status::ok) {
    ros2::PoseStampedValue pose;
    pose.stamp = now;
    pose.frame_id = base_;
    const Eigen::Quaterniond q(geometry::rotation(o.robot.br_M_cp));
    for (int i = 0; i < 3; ++i) {
      pose.p[static_cast<std::size_t>(i)] = o.robot.br_M_cp(i, 3);
    }
    pose.q = {q.x(), q.y(), q.z(), q.w()};
    (void)pose_->publish(pose);
    if (o.force_read == hw::Status::ok) {
      // The contact wrench: gravity and bias removed (the loop's calibration),
      // then moved from the sensor frame s to the probe frame cp:
      // f_cp = cp_R_s f_s, τ_cp = cp_R_s (τ_s − s_t_cp × f_s) (about the apex).
      const runtime::ProductConfig& c = v.loop.config();
      const Matrix3 b_R_s = geometry::rotation(o.robot.br_M_cp * geometry::inverse(c.s_M_cp));
      const geometry::Vector6 w_s = control::compensate(c.calibration, b_R_s, o.wrench.w);
      const Matrix3 cp_R_s = geometry::rotation(c.s_M_cp).transpose();
      const Vector3 s_t_cp = c.s_M_cp.topRightCorner<3, 1>();
      const Vector3 f = cp_R_s * w_s.head<3>();
      const Vector3 t = cp_R_s * (w_s.tail<3>() - s_t_cp.cross(w_s.head<3>()));
      ros2::WrenchStampedValue w;
      w.stamp = now;
      w.frame_id = probe_;
      w.w = {f.x(), f.y(), f.z(), t.x(), t.y(), t.z()};
      (void)wrench_->publish(w);
    }
  }
  ros2::WrenchStampedValue h;
  h.stamp = now;
  h.frame_id = handler_;
  h.w[2] = o.haptic_on ? o.haptic_fz_N : 0.0;
  (void)haptic_->publish(h);
  ros2::StringValue m;
  ros2::copy_name(runtime::to_string(v.loop.mode()).data(), m.data);
  (void)mode_->publish(m);
}

void Ros2Observer::on_end(std::vector<std::string>& notes) {
  if (!wrench_) {
    return;
  }
  notes.push_back(
      fmt::format("ROS 2: /palpa/wrench {} written, {} dropped; /palpa/probe_pose {} written, {} dropped; "
                  "/palpa/haptic_force {} written; /palpa/mode {} written",
                  wrench_->written(), wrench_->dropped(), pose_->written(), pose_->dropped(),
                  haptic_->written(), mode_->written()));
}

} // namespace palpa::apps
