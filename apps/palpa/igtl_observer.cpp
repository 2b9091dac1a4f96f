#include "igtl_observer.hpp"

#include <ostream>
#include <utility>

#include <fmt/format.h>

#include "palpa/runtime/control_loop.hpp"

namespace palpa::apps {

IgtlObserver::IgtlObserver(transport::igtl::IgtlServerParams p, std::ostream* progress)
    : p_(std::move(p)), progress_(progress), pose_(Eigen::Matrix4d::Identity()) {
  p_.validate();
}

IgtlObserver::~IgtlObserver() = default;

void IgtlObserver::on_configured(const runtime::SessionView& view) {
  server_ = std::make_unique<transport::igtl::IgtlServer>(p_, view.frame_template, view.strain_template);
  if (progress_ != nullptr) {
    *progress_ << fmt::format("sim: OpenIGTLink server at {}:{} (IMAGE {} and {}, TRANSFORM {})\n",
                              p_.bind_address, server_->port(), p_.bmode_device, p_.strain_device,
                              p_.transform_device)
               << std::flush;
  }
}

int IgtlObserver::port() const noexcept { return server_ ? server_->port() : 0; }

void IgtlObserver::after_tick(const runtime::TickView& v) noexcept {
  if (v.out.robot_read != hw::Status::ok) {
    return; // keep the last good pose
  }
  pose_.write_buffer() = v.out.robot.br_M_cp;
  pose_.publish();
}

void IgtlObserver::on_frame(const runtime::ImagingFrame& f) {
  have_pose_ = have_pose_ || pose_.has_new();
  if (!have_pose_ || !server_) {
    return; // no pose yet: nothing to place the image by
  }
  const Eigen::Matrix4d& br_M_cp = pose_.read();
  rejected_ += server_->publish(f.rf, f.published ? &f.strain : nullptr, br_M_cp) ? 0 : 1;
}

void IgtlObserver::on_end(std::vector<std::string>& notes) {
  if (!server_) {
    return;
  }
  const transport::igtl::IgtlServerStats s = server_->stats();
  notes.push_back(fmt::format("OpenIGTLink server port {}: {} frames published, {} encoded, {} sent to clients, {} "
                              "skipped by busy clients; {} clients connected, {} refused; {} frames rejected "
                              "(shape); sender CPU {:.2f} s",
                              server_->port(), s.published, s.encoded, s.sent, s.dropped, s.accepted, s.refused,
                              rejected_, server_->sender_cpu_s()));
}

} // namespace palpa::apps
