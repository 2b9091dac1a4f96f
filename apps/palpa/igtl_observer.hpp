#pragma once
/// @file
/// `palpa sim --igtl`: the session's images and probe pose to 3D Slicer (or
/// any OpenIGTLink client) through transport::igtl::IgtlServer: IMAGE
/// `Bmode` and `Strain` placed by the probe pose, TRANSFORM
/// `ProbeToReference`, for every RF frame the imaging pipeline takes (the
/// strain only with a newly published elastogram).
///
/// The pose: the product's robot state of the latest control tick, handed
/// from the control thread to the imaging thread through a latest-value
/// buffer; the frame is placed where the probe was when its imaging ran
/// (within one or two frame periods of its acquisition: < 1 mm at the
/// teleoperation's speeds).

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "palpa/runtime/imaging.hpp"
#include "palpa/runtime/session.hpp"
#include "palpa/transport/igtl/server.hpp"
#include "palpa/util/triple_buffer.hpp"

namespace palpa::apps {

class IgtlObserver final : public runtime::SessionObserver, public runtime::ImagingObserver {
public:
  /// `progress` (optional) gets the address once the server listens.
  explicit IgtlObserver(transport::igtl::IgtlServerParams p, std::ostream* progress = nullptr);
  ~IgtlObserver() override;
  IgtlObserver(const IgtlObserver&) = delete;
  IgtlObserver& operator=(const IgtlObserver&) = delete;
  IgtlObserver(IgtlObserver&&) = delete;
  IgtlObserver& operator=(IgtlObserver&&) = delete;

  /// Binds and listens (throws naming the address).
  void on_configured(const runtime::SessionView& view) override;
  [[nodiscard]] runtime::ImagingObserver* imaging_observer() noexcept override { return this; }
  void after_tick(const runtime::TickView& v) noexcept override;
  void on_frame(const runtime::ImagingFrame& f) override;
  void on_end(std::vector<std::string>& notes) override;

  /// The port listened on (after on_configured).
  [[nodiscard]] int port() const noexcept;

private:
  transport::igtl::IgtlServerParams p_;
  std::ostream* progress_;
  std::unique_ptr<transport::igtl::IgtlServer> server_;
  util::TripleBuffer<Eigen::Matrix4d> pose_;
  bool have_pose_ = false; ///< imaging thread: a pose was published
  long rejected_ = 0;      ///< frames the server refused (shape)
};

} // namespace palpa::apps
