#include "palpa/transport/igtl/server.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <ctime>
#include <limits>
#include <span>
#include <utility>

#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include "palpa/io/yaml_section.hpp"
#include "palpa/util/require.hpp"

namespace palpa::transport::igtl {

namespace {
using io::kMmPerM;

bool same_grid(const io::FloatMap& a, const io::FloatMap& b) noexcept {
  return a.lines == b.lines && a.samples == b.samples && a.offset[0] == b.offset[0] &&
         a.offset[1] == b.offset[1] && a.spacing[0] == b.spacing[0] && a.spacing[1] == b.spacing[1];
}
} // namespace

void IgtlServerParams::validate() const {
  const ParamCheck require("igtl_server");
  require(!bind_address.empty(), "bind_address", 0.0, "an IPv4 address (127.0.0.1: loopback only)");
  require(port >= 0 && port <= 65535, "port", port, "a TCP port in 0..65535 (0: any free port)");
  require(max_clients >= 1 && max_clients <= kMaxClientsLimit, "max_clients", max_clients, "1..64");
  require(pixel_size_m >= 0.05e-3 && pixel_size_m <= 5e-3, "pixel_size_m", pixel_size_m, "0.05e-3 .. 5e-3 m");
  for (const auto* d : {&bmode_device, &strain_device, &transform_device}) {
    require(!d->empty() && d->size() <= kNameSize, "device names", static_cast<double>(d->size()),
            "1..20 characters (OpenIGTLink device name)");
  }
}

void load(const io::YamlSection& parent, const char* name, IgtlServerParams& p) {
  const io::YamlSection s =
      parent.section(name, {"bind_address", "port", "max_clients", "pixel_size_m", "dynamic_range_db",
                            "bmode_device", "strain_device", "transform_device"});
  s.text("bind_address", p.bind_address);
  s.integer("port", p.port, 0, 65535);
  s.integer("max_clients", p.max_clients, 1, kMaxClientsLimit);
  s.real("pixel_size_m", p.pixel_size_m, 0.05e-3, 5e-3);
  s.real("dynamic_range_db", p.bmode.dynamic_range_db, 0.0, 200.0, true);
  for (const auto& [key, field] :
       {std::pair{"bmode_device", &p.bmode_device}, std::pair{"strain_device", &p.strain_device},
        std::pair{"transform_device", &p.transform_device}}) {
    s.text(key, *field);
    if (field->empty() || field->size() > kNameSize) {
      io::config_fail(s.source(), s.key(key), *field, "1..20 characters (OpenIGTLink device name)");
    }
  }
  p.validate();
}

IgtlServer::IgtlServer(IgtlServerParams p, const io::RfFrame& rf_template,
                       const io::FloatMap& strain_template)
    : p_((p.validate(), std::move(p))), strain_tpl_(strain_template),
      bmode_(p_.bmode, rf_template.geometry, rf_template.lines, rf_template.samples),
      conv_b_(elasto::ScanConvertParams{p_.pixel_size_m}, rf_template.geometry, rf_template.lines,
              rf_template.samples, bmode_.image),
      conv_s_(elasto::ScanConvertParams{p_.pixel_size_m}, rf_template.geometry, rf_template.lines,
              rf_template.samples, strain_template) {
  if (conv_b_.width() > std::numeric_limits<std::uint16_t>::max() ||
      conv_b_.height() > std::numeric_limits<std::uint16_t>::max()) {
    throw std::invalid_argument("igtl_server.pixel_size_m: the Cartesian image exceeds 65535 pixels a side");
  }
  const auto n = static_cast<std::size_t>(conv_b_.width()) * static_cast<std::size_t>(conv_b_.height());
  cart_.assign(n, 0.0f);
  bmode_px_.assign(n, 0);
  strain_px_.assign(n, 0.0f);
  ImageLayout b, s;
  b.size[0] = s.size[0] = static_cast<std::uint16_t>(conv_b_.width());
  b.size[1] = s.size[1] = static_cast<std::uint16_t>(conv_b_.height());
  s.scalar = static_cast<std::uint8_t>(ScalarType::float32);
  Slot init;
  init.rf = rf_template;
  init.strain = strain_template;
  buffer_ = std::make_unique<util::TripleBuffer<Slot>>(init);
  out_ =
      std::make_unique<Broadcaster>(p_.bind_address, p_.port, p_.max_clients,
                                    image_message_size(b) + image_message_size(s) + kTransformMessageSize,
                                    [this](std::span<std::uint8_t> block) { return encode_newest(block); });
}

IgtlServer::~IgtlServer() = default;

bool IgtlServer::publish(const io::RfFrame& rf, const io::FloatMap* strain,
                         const Eigen::Matrix4d& br_M_cp) noexcept {
  Slot& s = buffer_->write_buffer();
  if (rf.lines != s.rf.lines || rf.samples != s.rf.samples || rf.data.size() != s.rf.data.size() ||
      (strain != nullptr &&
       (!same_grid(*strain, strain_tpl_) || strain->data.size() != s.strain.data.size()))) {
    return false;
  }
  std::copy(rf.data.begin(), rf.data.end(), s.rf.data.begin());
  s.rf.timestamp_s = rf.timestamp_s;
  s.rf.frame_id = rf.frame_id;
  s.has_strain = strain != nullptr;
  if (strain != nullptr) {
    std::copy(strain->data.begin(), strain->data.end(), s.strain.data.begin());
  }
  s.br_M_cp = br_M_cp;
  s.seq = ++published_;
  buffer_->publish();
  n_published_.store(published_, std::memory_order_relaxed);
  out_->wake();
  return true;
}

IgtlServerStats IgtlServer::stats() const {
  const BroadcastStats b = out_->stats();
  IgtlServerStats s;
  s.published = n_published_.load();
  s.encoded = b.encoded;
  s.sent = b.sent;
  s.dropped = b.dropped;
  s.accepted = b.accepted;
  s.disconnected = b.disconnected;
  s.refused = b.refused;
  s.clients = b.clients;
  return s;
}

double IgtlServer::sender_cpu_s() const {
  return out_->sender_cpu_s();
}

std::size_t IgtlServer::encode_newest(std::span<std::uint8_t> block) {
  return buffer_->has_new() ? encode(buffer_->read(), block) : 0;
}

std::size_t IgtlServer::encode(const Slot& s, std::span<std::uint8_t> frame) {
  const std::uint64_t ts = to_timestamp(s.rf.timestamp_s);
  const io::ProbeGeometry& g = s.rf.geometry;
  const double px = conv_b_.pixel_size_m();
  const int w = conv_b_.width(), h = conv_b_.height();
  const double radius = g.convex ? g.transducer_radius_m : 0.0;
  // Centre pixel in cp (m), then in br (mm): OpenIGTLink's origin.
  const Eigen::Vector3d c_cp(conv_b_.x_min_m() + 0.5 * (w - 1) * px,
                             conv_b_.z_min_m() + 0.5 * (h - 1) * px - radius, 0.0);
  const Eigen::Matrix3d R = s.br_M_cp.topLeftCorner<3, 3>();
  const Eigen::Vector3d c_br = (R * c_cp + s.br_M_cp.topRightCorner<3, 1>()) * kMmPerM;
  ImageLayout layout;
  layout.size[0] = static_cast<std::uint16_t>(w);
  layout.size[1] = static_cast<std::uint16_t>(h);
  for (int a = 0; a < 3; ++a) {
    for (int r = 0; r < 3; ++r) {
      layout.matrix[3 * a + r] = static_cast<float>(R(r, a) * px * kMmPerM);
    }
    layout.matrix[9 + a] = static_cast<float>(c_br(a));
  }
  const std::size_t n = cart_.size();
  std::size_t at = 0;

  // Bmode: envelope, log compression, scan conversion, 0..1 -> 0..255.
  (void)elasto::compute_bmode(p_.bmode, bmode_, s.rf);
  (void)conv_b_.apply(bmode_.image, 0.0f, cart_.data(), n);
  for (std::size_t k = 0; k < n; ++k) {
    bmode_px_[k] = static_cast<std::uint8_t>(std::lround(255.0f * std::clamp(cart_[k], 0.0f, 1.0f)));
  }
  layout.scalar = static_cast<std::uint8_t>(ScalarType::uint8);
  std::size_t len = image_message_size(layout);
  (void)write_image_message(p_.bmode_device, ts, layout, bmode_px_, frame.subspan(at, len));
  at += len;

  if (s.has_strain) {
    (void)conv_s_.apply(s.strain, std::numeric_limits<float>::quiet_NaN(), strain_px_.data(), n);
    layout.scalar = static_cast<std::uint8_t>(ScalarType::float32);
    len = image_message_size(layout);
    const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(strain_px_.data()),
                                              n * sizeof(float));
    (void)write_image_message(p_.strain_device, ts, layout, bytes, frame.subspan(at, len));
    at += len;
  }

  double m[16];
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      m[4 * r + c] = s.br_M_cp(r, c) * (c == 3 && r < 3 ? kMmPerM : 1.0);
    }
  }
  write_transform_message(p_.transform_device, ts, m, frame.subspan(at).first<kTransformMessageSize>());
  at += kTransformMessageSize;
  return at;
}

} // namespace palpa::transport::igtl
