#include "palpa/transport/igtl/wire.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

namespace palpa::transport::igtl {

static_assert(std::endian::native == std::endian::little,
              "the IMAGE writer and the RF decoder assume a little-endian host");

namespace {

constexpr std::uint64_t kCrcPolynomial = 0x42F0E1EBA9EA3693ULL; // ECMA-182

/// Tables of the non-reflected CRC-64 (MSB first), sliced by 8: t[0] is the
/// byte-wise table (the CRC of byte b followed by nothing), t[k][b] that
/// value pushed through k more zero bytes, so that 8 bytes are folded at
/// once: crc' = t[7][x_7] ^ ... ^ t[0][x_0], x = crc ^ (the next 8 bytes,
/// big-endian), x_7 its most significant byte (Kounavis & Berry's
/// slicing-by-8). About 5x the speed of the byte-wise loop on a 1.3 MB RF
/// body.
using CrcTables = std::array<std::array<std::uint64_t, 256>, 8>;
constexpr CrcTables make_crc_tables() {
  CrcTables t{};
  for (std::uint64_t b = 0; b < 256; ++b) {
    std::uint64_t c = b << 56;
    for (int k = 0; k < 8; ++k) {
      c = (c & (1ULL << 63)) != 0 ? (c << 1) ^ kCrcPolynomial : c << 1;
    }
    t[0][b] = c;
  }
  for (std::size_t k = 1; k < 8; ++k) {
    for (std::size_t b = 0; b < 256; ++b) {
      const std::uint64_t prev = t[k - 1][b];
      t[k][b] = (prev << 8) ^ t[0][prev >> 56];
    }
  }
  return t;
}
constexpr CrcTables kCrc = make_crc_tables();

std::uint16_t be16(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>((static_cast<unsigned>(p[0]) << 8) | p[1]);
}
std::uint64_t be64(const std::uint8_t* p) noexcept {
  std::uint64_t v = 0;
  for (int k = 0; k < 8; ++k) {
    v = (v << 8) | p[k];
  }
  return v;
}
void put16(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v >> 8);
  p[1] = static_cast<std::uint8_t>(v);
}
void put32(std::uint8_t* p, std::uint32_t v) noexcept {
  for (int k = 0; k < 4; ++k) {
    p[k] = static_cast<std::uint8_t>(v >> (24 - 8 * k));
  }
}
void put64(std::uint8_t* p, std::uint64_t v) noexcept {
  for (int k = 0; k < 8; ++k) {
    p[k] = static_cast<std::uint8_t>(v >> (56 - 8 * k));
  }
}
void put_float(std::uint8_t* p, float f) noexcept {
  put32(p, std::bit_cast<std::uint32_t>(f));
}

/// A NUL-padded ASCII field: printable characters, then only NULs.
bool valid_name(const std::uint8_t* p, std::size_t n) noexcept {
  std::size_t k = 0;
  while (k < n && p[k] != 0) {
    if (p[k] < 0x20 || p[k] > 0x7e) {
      return false;
    }
    ++k;
  }
  for (; k < n; ++k) {
    if (p[k] != 0) {
      return false;
    }
  }
  return true;
}

void put_name(std::uint8_t* p, std::size_t n, std::string_view s) noexcept {
  std::memset(p, 0, n);
  std::memcpy(p, s.data(), std::min(n, s.size()));
}

/// A NUL-terminated copy of `s` (truncated to N - 1 characters).
template <std::size_t N>
void set_name(std::array<char, N>& a, std::string_view s) noexcept {
  a.fill('\0');
  std::memcpy(a.data(), s.data(), std::min(N - 1, s.size()));
}

WireResult fail(WireError e, std::uint64_t expected = 0, std::uint64_t got = 0) noexcept {
  WireResult r;
  r.error = e;
  r.expected[0] = expected;
  r.got[0] = got;
  return r;
}

} // namespace

std::size_t scalar_size(std::uint8_t code) noexcept {
  switch (static_cast<ScalarType>(code)) {
  case ScalarType::int8:
  case ScalarType::uint8: return 1;
  case ScalarType::int16:
  case ScalarType::uint16: return 2;
  case ScalarType::int32:
  case ScalarType::uint32:
  case ScalarType::float32: return 4;
  case ScalarType::float64: return 8;
  }
  return 0;
}

const char* scalar_name(std::uint8_t code) noexcept {
  switch (static_cast<ScalarType>(code)) {
  case ScalarType::int8: return "int8";
  case ScalarType::uint8: return "uint8";
  case ScalarType::int16: return "int16";
  case ScalarType::uint16: return "uint16";
  case ScalarType::int32: return "int32";
  case ScalarType::uint32: return "uint32";
  case ScalarType::float32: return "float32";
  case ScalarType::float64: return "float64";
  }
  return "unknown";
}

std::uint64_t crc64(std::span<const std::uint8_t> data, std::uint64_t crc) noexcept {
  const std::uint8_t* p = data.data();
  std::size_t n = data.size();
  for (; n >= 8; n -= 8, p += 8) {
    const std::uint64_t x = crc ^ be64(p);
    crc = kCrc[7][x >> 56] ^ kCrc[6][(x >> 48) & 0xffu] ^ kCrc[5][(x >> 40) & 0xffu] ^
          kCrc[4][(x >> 32) & 0xffu] ^ kCrc[3][(x >> 24) & 0xffu] ^ kCrc[2][(x >> 16) & 0xffu] ^
          kCrc[1][(x >> 8) & 0xffu] ^ kCrc[0][x & 0xffu];
  }
  for (; n > 0; --n, ++p) {
    crc = kCrc[0][((crc >> 56) ^ *p) & 0xffu] ^ (crc << 8);
  }
  return crc;
}

std::uint64_t to_timestamp(double t_s) noexcept {
  if (!(t_s > 0.0) || t_s >= 4294967296.0) {
    return 0;
  }
  const double sec = std::floor(t_s);
  const double frac = std::min((t_s - sec) * 4294967296.0, 4294967295.0);
  return (static_cast<std::uint64_t>(sec) << 32) | static_cast<std::uint64_t>(frac);
}

double from_timestamp(std::uint64_t ts) noexcept {
  return static_cast<double>(ts >> 32) + static_cast<double>(ts & 0xffffffffULL) / 4294967296.0;
}

const char* to_string(WireError e) noexcept {
  switch (e) {
  case WireError::none: return "none";
  case WireError::truncated: return "truncated";
  case WireError::header_version: return "header_version";
  case WireError::header_name: return "header_name";
  case WireError::body_size: return "body_size";
  case WireError::crc: return "crc";
  case WireError::not_image: return "not_image";
  case WireError::image_header: return "image_header";
  case WireError::image_version: return "image_version";
  case WireError::image_components: return "image_components";
  case WireError::image_scalar_type: return "image_scalar_type";
  case WireError::image_endian: return "image_endian";
  case WireError::image_size: return "image_size";
  case WireError::image_subvolume: return "image_subvolume";
  case WireError::image_data_size: return "image_data_size";
  case WireError::count_: break;
  }
  return "unknown";
}

std::string describe(const WireResult& r) {
  const auto& e = r.expected;
  const auto& g = r.got;
  switch (r.error) {
  case WireError::none: return "no error";
  case WireError::truncated: return fmt::format("message truncated: {} bytes, expected {}", g[0], e[0]);
  case WireError::header_version:
    return fmt::format("header version {}, expected {} (OpenIGTLink protocol 1/2 header)", g[0], e[0]);
  case WireError::header_name:
    return "type or device name is not NUL-padded printable ASCII (header malformed)";
  case WireError::body_size: return fmt::format("body of {} bytes, expected at most {}", g[0], e[0]);
  case WireError::crc:
    return fmt::format("CRC-64 mismatch: body gives {:#018x}, header says {:#018x}", g[0], e[0]);
  case WireError::not_image: return "message is not an IMAGE";
  case WireError::image_header:
    return fmt::format("IMAGE body of {} bytes, shorter than its {}-byte image header", g[0], e[0]);
  case WireError::image_version: return fmt::format("IMAGE header version {}, expected {}", g[0], e[0]);
  case WireError::image_components:
    return fmt::format("IMAGE with {} components per pixel, expected {} (scalar RF)", g[0], e[0]);
  case WireError::image_scalar_type:
    return fmt::format("IMAGE scalar type {} ({}), expected {} ({})", g[0],
                       scalar_name(static_cast<std::uint8_t>(g[0])), e[0],
                       scalar_name(static_cast<std::uint8_t>(e[0])));
  case WireError::image_endian:
    return fmt::format("IMAGE endian code {}, expected 1 (big) or 2 (little)", g[0]);
  case WireError::image_size:
    return fmt::format("IMAGE of {} x {} x {} pixels, expected {} x {} x 1 (samples x scan lines, PLUS FM "
                       "orientation)",
                       g[0], g[1], g[2], e[0], e[1]);
  case WireError::image_subvolume:
    return fmt::format("IMAGE is a sub-volume ({} x {} x {} at offset {}, ...), expected the full frame",
                       g[0], g[1], g[2], e[0]);
  case WireError::image_data_size:
    return fmt::format("IMAGE body of {} bytes, expected {} (72-byte image header + int16 pixels)", g[0],
                       e[0]);
  case WireError::count_: break;
  }
  return "unknown error";
}

WireResult parse_header(std::span<const std::uint8_t, kHeaderSize> b, Header& out) noexcept {
  const std::uint8_t* p = b.data();
  out.version = be16(p);
  if (out.version != kHeaderVersion) {
    return fail(WireError::header_version, kHeaderVersion, out.version);
  }
  if (!valid_name(p + 2, kTypeSize) || !valid_name(p + 14, kNameSize) || p[2] == 0) {
    return fail(WireError::header_name);
  }
  out.type.fill('\0');
  out.device.fill('\0');
  std::memcpy(out.type.data(), p + 2, kTypeSize);
  std::memcpy(out.device.data(), p + 14, kNameSize);
  out.timestamp = be64(p + 34);
  out.body_size = be64(p + 42);
  out.crc = be64(p + 50);
  return {};
}

void write_header(const Header& h, std::span<std::uint8_t, kHeaderSize> out) noexcept {
  std::uint8_t* p = out.data();
  put16(p, h.version);
  put_name(p + 2, kTypeSize, h.type_name());
  put_name(p + 14, kNameSize, h.device_name());
  put64(p + 34, h.timestamp);
  put64(p + 42, h.body_size);
  put64(p + 50, h.crc);
}

namespace {

/// The image header checks of decode_rf_image(), then its data size.
WireResult check_rf_image(std::span<const std::uint8_t> body, const RfShape& shape) noexcept {
  if (body.size() < kImageHeaderSize) {
    return fail(WireError::image_header, kImageHeaderSize, body.size());
  }
  const std::uint8_t* p = body.data();
  const std::uint16_t version = be16(p);
  if (version != kImageVersion) {
    return fail(WireError::image_version, kImageVersion, version);
  }
  if (p[2] != 1) {
    return fail(WireError::image_components, 1, p[2]);
  }
  if (p[3] != static_cast<std::uint8_t>(ScalarType::int16)) {
    return fail(WireError::image_scalar_type, static_cast<std::uint8_t>(ScalarType::int16), p[3]);
  }
  const std::uint8_t endian = p[4];
  if (endian != kEndianBig && endian != kEndianLittle) {
    return fail(WireError::image_endian, kEndianLittle, endian);
  }
  const std::uint16_t size[3] = {be16(p + 6), be16(p + 8), be16(p + 10)};
  if (size[0] != shape.samples || size[1] != shape.lines || size[2] != 1) {
    WireResult r = fail(WireError::image_size);
    r.expected[0] = static_cast<std::uint64_t>(shape.samples);
    r.expected[1] = static_cast<std::uint64_t>(shape.lines);
    r.expected[2] = 1;
    std::copy(size, size + 3, r.got);
    return r;
  }
  const std::uint16_t sub_offset[3] = {be16(p + 60), be16(p + 62), be16(p + 64)};
  const std::uint16_t sub_size[3] = {be16(p + 66), be16(p + 68), be16(p + 70)};
  if (sub_offset[0] != 0 || sub_offset[1] != 0 || sub_offset[2] != 0 || sub_size[0] != size[0] ||
      sub_size[1] != size[1] || sub_size[2] != size[2]) {
    WireResult r = fail(WireError::image_subvolume);
    std::copy(sub_size, sub_size + 3, r.got);
    r.expected[0] = sub_offset[0];
    return r;
  }
  if (body.size() != shape.body_size()) {
    return fail(WireError::image_data_size, shape.body_size(), body.size());
  }
  return {};
}

} // namespace

WireResult decode_rf_image(std::span<const std::uint8_t> body, const RfShape& shape,
                           std::int16_t* out) noexcept {
  const WireResult r = check_rf_image(body, shape);
  if (!r.ok()) {
    return r;
  }
  const std::uint8_t* p = body.data();
  const std::uint8_t endian = p[4];
  const std::uint8_t* px = p + kImageHeaderSize;
  const std::size_t n = shape.pixels();
  if (endian == kEndianLittle) {
    std::memcpy(out, px, 2 * n);
  } else {
    for (std::size_t k = 0; k < n; ++k) {
      out[k] = static_cast<std::int16_t>(be16(px + 2 * k));
    }
  }
  return {};
}

WireResult check_oversized_rf(std::span<const std::uint8_t> head, const RfShape& shape,
                              std::uint64_t body_size) noexcept {
  WireResult r = check_rf_image(head.first(std::min(head.size(), kImageHeaderSize)), shape);
  if (r.ok() || r.error == WireError::image_data_size || r.error == WireError::image_header) {
    r = fail(WireError::image_data_size, shape.body_size(), body_size);
  }
  return r;
}

WireResult decode_rf_message(std::span<const std::uint8_t> message, const RfShape& shape, Header& header,
                             std::int16_t* out) noexcept {
  if (message.size() < kHeaderSize) {
    return fail(WireError::truncated, kHeaderSize, message.size());
  }
  const WireResult h = parse_header(message.first<kHeaderSize>(), header);
  if (!h.ok()) {
    return h;
  }
  if (header.type_name() != "IMAGE") {
    return fail(WireError::not_image);
  }
  const std::size_t have = message.size() - kHeaderSize;
  // The largest body a receiver reads: a frame of the expected shape. A
  // larger one is judged by its image header alone (a receiver skips it).
  if (header.body_size > shape.body_size()) {
    return check_oversized_rf(message.subspan(kHeaderSize, std::min(have, kImageHeaderSize)), shape,
                              header.body_size);
  }
  if (header.body_size != have) {
    return fail(WireError::truncated, kHeaderSize + header.body_size, message.size());
  }
  const auto body = message.subspan(kHeaderSize);
  const std::uint64_t crc = crc64(body);
  if (crc != header.crc) {
    return fail(WireError::crc, header.crc, crc);
  }
  return decode_rf_image(body, shape, out);
}

bool write_image_message(std::string_view device, std::uint64_t timestamp, const ImageLayout& layout,
                         std::span<const std::uint8_t> pixels, std::span<std::uint8_t> out) noexcept {
  const std::size_t n = layout.pixel_bytes();
  if (n == 0 || pixels.size() != n || out.size() != image_message_size(layout)) {
    return false;
  }
  std::uint8_t* b = out.data() + kHeaderSize;
  put16(b, kImageVersion);
  b[2] = layout.components;
  b[3] = layout.scalar;
  b[4] = kEndianLittle;
  b[5] = layout.coordinates;
  for (std::size_t k = 0; k < 3; ++k) {
    put16(b + 6 + 2 * k, layout.size[k]);
    put16(b + 60 + 2 * k, 0);
    put16(b + 66 + 2 * k, layout.size[k]);
  }
  for (std::size_t k = 0; k < 12; ++k) {
    put_float(b + 12 + 4 * k, layout.matrix[k]);
  }
  std::memcpy(b + kImageHeaderSize, pixels.data(), n);
  Header h;
  set_name(h.type, "IMAGE");
  set_name(h.device, device);
  h.timestamp = timestamp;
  h.body_size = kImageHeaderSize + n;
  h.crc = crc64(out.subspan(kHeaderSize));
  write_header(h, out.first<kHeaderSize>());
  return true;
}

void write_transform_message(std::string_view device, std::uint64_t timestamp, const double (&m)[16],
                             std::span<std::uint8_t, kTransformMessageSize> out) noexcept {
  std::uint8_t* b = out.data() + kHeaderSize;
  std::size_t at = 0;
  for (std::size_t col = 0; col < 4; ++col) {
    for (std::size_t row = 0; row < 3; ++row) {
      put_float(b + 4 * at++, static_cast<float>(m[4 * row + col]));
    }
  }
  Header h;
  set_name(h.type, "TRANSFORM");
  set_name(h.device, device);
  h.timestamp = timestamp;
  h.body_size = kTransformBodySize;
  h.crc = crc64(std::span<const std::uint8_t>(b, kTransformBodySize));
  write_header(h, out.first<kHeaderSize>());
}

} // namespace palpa::transport::igtl
