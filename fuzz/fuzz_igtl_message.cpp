// Fuzzes the OpenIGTLink RF message decoder (transport/igtl/wire.hpp,
// decode_rf_message: header, body size, CRC-64, IMAGE header, pixels), the
// pure function IgtlScanner runs on every message from a PLUS server.
//
// Input: one whole message (58-byte header + body), decoded as an RF frame
// of 4 scan lines x 16 samples (body 72 + 128 bytes). Checked:
// - nothing throws, every result is ok or a named WireError with a message;
// - the output frame is written only when the result is ok;
// - an accepted message is exactly 58 + 200 bytes, its header CRC is the
//   CRC-64 of its body, and the frame holds the pixel bytes in the byte
//   order the image header states (naive re-decoding here).
// Seeds (fuzz/corpus/fuzz_igtl_message/): messages packed by libOpenIGTLink
// 1.11 (igtl::ImageMessage, igtl::TransformMessage) as the interop tests
// send them: a good frame in either byte order, a wrong size, a wrong scalar
// type, an RGB image, a TRANSFORM.
#include <cstdint>
#include <cstring>
#include <span>
#include <string>

#include "fuzz_support.hpp"
#include "palpa/transport/igtl/wire.hpp"

namespace {

using namespace palpa::transport::igtl;
namespace fuzz = palpa::fuzz;
constexpr const char* kName = "fuzz_igtl_message";
constexpr RfShape kShape{4, 16};
constexpr std::int16_t kSentinel = 0x5a5a;

void check(std::span<const std::uint8_t> msg) {
  std::int16_t out[4 * 16];
  for (auto& v : out) {
    v = kSentinel;
  }
  Header h;
  const WireResult r = decode_rf_message(msg, kShape, h, out);
  if (!r.ok()) {
    if (r.error == WireError::none || r.error >= WireError::count_ || describe(r).empty()) {
      fuzz::finding(kName, "an error without a name or a message");
    }
    for (const auto v : out) {
      if (v != kSentinel) {
        fuzz::finding(kName, std::string("the frame was written although decoding failed: ") + describe(r));
      }
    }
    fuzz::note(kName, describe(r));
    return;
  }
  if (msg.size() != kHeaderSize + kShape.body_size() || h.body_size != kShape.body_size()) {
    fuzz::finding(kName, "a message of another size accepted");
  }
  if (crc64(msg.subspan(kHeaderSize)) != h.crc) {
    fuzz::finding(kName, "a message whose CRC does not match accepted");
  }
  const std::uint8_t* px = msg.data() + kHeaderSize + kImageHeaderSize;
  const bool big = msg[kHeaderSize + 4] == kEndianBig;
  for (std::size_t k = 0; k < kShape.pixels(); ++k) {
    const unsigned hi = big ? px[2 * k] : px[2 * k + 1];
    const unsigned lo = big ? px[2 * k + 1] : px[2 * k];
    if (out[k] != static_cast<std::int16_t>(static_cast<std::uint16_t>((hi << 8) | lo))) {
      fuzz::finding(kName, "a decoded sample differs from the message's pixel bytes");
    }
  }
  fuzz::note(kName, "accepted");
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fuzz::guarded(kName, [&] { check({data, size}); });
  return 0;
}
