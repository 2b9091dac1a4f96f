#include "palpa/transport/igtl/rf_server.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <utility>

#include "palpa/transport/igtl/wire.hpp"
#include "palpa/util/require.hpp"

namespace palpa::transport::igtl {

namespace {
using io::kMmPerM;

ImageLayout rf_layout(int lines, int samples, float axial_mm, float lateral_mm) {
  ImageLayout l;
  l.scalar = static_cast<std::uint8_t>(ScalarType::int16);
  l.components = 1;
  l.coordinates = kCoordRas;
  l.size[0] = static_cast<std::uint16_t>(samples);
  l.size[1] = static_cast<std::uint16_t>(lines);
  l.size[2] = 1;
  const float m[12] = {axial_mm, 0, 0, 0, lateral_mm, 0, 0, 0, 1, 0, 0, 0};
  std::copy(std::begin(m), std::end(m), std::begin(l.matrix));
  return l;
}
} // namespace

void RfServerParams::validate() const {
  const ParamCheck require("rf_server");
  require(!bind_address.empty(), "bind_address", 0.0, "an IPv4 address (127.0.0.1: loopback only)");
  require(port >= 0 && port <= 65535, "port", port, "a TCP port in 0..65535 (0: any free port)");
  require(max_clients >= 1 && max_clients <= kMaxClientsLimit, "max_clients", max_clients, "1..64");
  require(!device_name.empty() && device_name.size() <= kNameSize, "device_name",
          static_cast<double>(device_name.size()), "1..20 characters (OpenIGTLink device name)");
}

RfServer::RfServer(RfServerParams p, const io::RfFrame& rf_template)
    : p_((p.validate(), std::move(p))), lines_(rf_template.lines), samples_(rf_template.samples) {
  constexpr int kMax = std::numeric_limits<std::uint16_t>::max();
  if (lines_ < 1 || samples_ < 1 || lines_ > kMax || samples_ > kMax ||
      rf_template.data.size() != static_cast<std::size_t>(lines_) * static_cast<std::size_t>(samples_)) {
    throw std::invalid_argument("rf_server: the RF frame template must have 1..65535 lines and samples "
                                "and lines * samples values");
  }
  const io::ProbeGeometry& g = rf_template.geometry;
  axial_mm_ = static_cast<float>(g.axial_resolution_m * kMmPerM);
  lateral_mm_ = static_cast<float>(g.line_spacing_m() * kMmPerM);
  buffer_ = std::make_unique<util::TripleBuffer<io::RfFrame>>(rf_template);
  out_ =
      std::make_unique<Broadcaster>(p_.bind_address, p_.port, p_.max_clients,
                                    image_message_size(rf_layout(lines_, samples_, axial_mm_, lateral_mm_)),
                                    [this](std::span<std::uint8_t> block) { return encode_newest(block); });
}

RfServer::~RfServer() = default;

bool RfServer::publish(const io::RfFrame& rf) noexcept {
  io::RfFrame& s = buffer_->write_buffer();
  if (rf.lines != lines_ || rf.samples != samples_ || rf.data.size() != s.data.size()) {
    rejected_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  std::copy(rf.data.begin(), rf.data.end(), s.data.begin());
  s.timestamp_s = rf.timestamp_s;
  s.frame_id = rf.frame_id;
  buffer_->publish();
  published_.fetch_add(1, std::memory_order_relaxed);
  out_->wake();
  return true;
}

RfServerStats RfServer::stats() const {
  RfServerStats s;
  s.published = published_.load();
  s.rejected = rejected_.load();
  s.out = out_->stats();
  return s;
}

std::size_t RfServer::encode_newest(std::span<std::uint8_t> block) {
  if (!buffer_->has_new()) {
    return 0;
  }
  const io::RfFrame& f = buffer_->read();
  const ImageLayout layout = rf_layout(lines_, samples_, axial_mm_, lateral_mm_);
  const std::size_t n = image_message_size(layout);
  const std::span<const std::uint8_t> pixels(reinterpret_cast<const std::uint8_t*>(f.data.data()),
                                             f.data.size() * sizeof(std::int16_t));
  return write_image_message(p_.device_name, to_timestamp(f.timestamp_s), layout, pixels, block.first(n)) ? n
                                                                                                          : 0;
}

} // namespace palpa::transport::igtl
