#pragma once
/// @file
/// OpenIGTLink version 1 wire format (protocol 2, what OpenIGTLink 1.11,
/// PLUS and 3D Slicer's OpenIGTLinkIF speak), written from the protocol
/// description (openigtlink.org, Documents/Protocol: header.md, image.md,
/// transform.md), not from the library: the tests check it against the
/// library's own classes and against hand-made bytes.
///
/// Message = 58-byte header + body, every number big-endian:
///
///   offset size field
///   0      2    V           header version (1)
///   2      12   TYPE        ASCII type name, NUL-padded ("IMAGE", "TRANSFORM")
///   14     20   DEVICE_NAME ASCII, NUL-padded
///   34     8    TIME_STAMP  upper 32 bits: seconds, lower 32: fraction (2^-32 s); 0 = unused
///   42     8    BODY_SIZE   bytes after the header
///   50     8    CRC         CRC-64 (ECMA-182: polynomial 0x42F0E1EBA9EA3693, not
///                           reflected, initial value 0, no final xor) of the body
///
/// IMAGE body: a 72-byte image header, then the pixels:
///
///   0  2   version (1)          2  1  components     3  1  scalar type
///   4  1   endian of the pixels (1 big, 2 little)   5  1  coordinates (1 RAS, 2 LPS)
///   6  6   size i, j, k (uint16)
///   12 48  float32 TX TY TZ, SX SY SZ, NX NY NZ: the i, j, k axes scaled by the
///          pixel size in mm; PX PY PZ: the position of the CENTRE of the volume
///          in mm (the library's convention, which the protocol adopted; Slicer
///          puts pixel (0,0,0) at P - (size-1)/2 * axes)
///   60 6   sub-volume offset i, j, k    66 6  sub-volume size i, j, k
///   72 ... pixels, i fastest, then j, then k; vector components interleaved
///
/// TRANSFORM body: 12 float32, the upper 3x4 of the 4x4 matrix column by
/// column: R11 R21 R31, R12 R22 R32, R13 R23 R33, TX TY TZ (mm).
///
/// RF from PLUS (the layout IgtlScanner expects): PLUS streams an RF frame as
/// an IMAGE in its `FM` orientation, the orientation it also stores RF in
/// (io/plus_sequence.hpp): i = the samples of one scan line (fastest), j =
/// the scan lines, k = 1; scalar type int16, one component, either endian
/// (PLUS writes the host's). That is palpa's memory order data[u * samples +
/// v], so a frame is copied (or byte-swapped) as it is. The image matrix
/// carries no probe geometry (OpenIGTLink v2 has none); it is ignored.
///
/// Every function here is pure: bytes in, values or a named error out, no
/// I/O, no allocation, noexcept (the fuzz target fuzz/fuzz_igtl_message.cpp
/// drives decode_rf_message()). describe() allocates its message.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace palpa::transport::igtl {

inline constexpr std::size_t kHeaderSize = 58;
inline constexpr std::size_t kImageHeaderSize = 72;
inline constexpr std::size_t kTransformBodySize = 48;
inline constexpr std::size_t kTypeSize = 12;
inline constexpr std::size_t kNameSize = 20;
inline constexpr std::uint16_t kHeaderVersion = 1;
inline constexpr std::uint16_t kImageVersion = 1;

/// IMAGE scalar type codes.
enum class ScalarType : std::uint8_t {
  int8 = 2,
  uint8 = 3,
  int16 = 4,
  uint16 = 5,
  int32 = 6,
  uint32 = 7,
  float32 = 10,
  float64 = 11,
};
inline constexpr std::uint8_t kEndianBig = 1;
inline constexpr std::uint8_t kEndianLittle = 2;
inline constexpr std::uint8_t kCoordRas = 1;
inline constexpr std::uint8_t kCoordLps = 2;

/// Bytes per pixel of a scalar type code; 0 for an unknown code.
[[nodiscard]] std::size_t scalar_size(std::uint8_t code) noexcept;
[[nodiscard]] const char* scalar_name(std::uint8_t code) noexcept;

/// CRC-64/ECMA-182 as OpenIGTLink uses it (see above); `crc` continues a
/// running value (0 to start).
[[nodiscard]] std::uint64_t crc64(std::span<const std::uint8_t> data, std::uint64_t crc = 0) noexcept;

/// OpenIGTLink time stamp <-> seconds.
[[nodiscard]] std::uint64_t to_timestamp(double t_s) noexcept;
[[nodiscard]] double from_timestamp(std::uint64_t ts) noexcept;

struct Header {
  std::uint16_t version = kHeaderVersion;
  std::array<char, kTypeSize + 1> type{};   ///< NUL-terminated
  std::array<char, kNameSize + 1> device{}; ///< NUL-terminated
  std::uint64_t timestamp = 0;
  std::uint64_t body_size = 0;
  std::uint64_t crc = 0;

  [[nodiscard]] std::string_view type_name() const noexcept { return type.data(); }
  [[nodiscard]] std::string_view device_name() const noexcept { return device.data(); }
};

/// What can be wrong with a message (one cause each; IgtlScanner logs each
/// once with its count).
enum class WireError : std::uint8_t {
  none,
  truncated,         ///< fewer bytes than the header (or its body size) says
  header_version,    ///< header version not 1
  header_name,       ///< type or device name not printable ASCII, NUL-padded
  body_size,         ///< body larger than the receiver accepts
  crc,               ///< CRC-64 of the body differs from the header's
  not_image,         ///< type is not IMAGE (where an IMAGE is required)
  image_header,      ///< IMAGE body shorter than its 72-byte header
  image_version,     ///< image header version not 1
  image_components,  ///< not 1 component (scalar) per pixel
  image_scalar_type, ///< not int16
  image_endian,      ///< endian code neither 1 nor 2
  image_size,        ///< size differs from (samples, lines, 1)
  image_subvolume,   ///< a partial (sub-volume) image
  image_data_size,   ///< body size differs from 72 + pixels * 2
  count_,
};
[[nodiscard]] const char* to_string(WireError e) noexcept;

/// An error with the values that make it readable (expected vs got).
struct WireResult {
  WireError error = WireError::none;
  std::uint64_t expected[3] = {0, 0, 0};
  std::uint64_t got[3] = {0, 0, 0};
  [[nodiscard]] bool ok() const noexcept { return error == WireError::none; }
};

/// A clear sentence: what was received and what was expected. Allocates.
[[nodiscard]] std::string describe(const WireResult& r);

/// Parses the 58 header bytes. Checks the version and the names; the body
/// size is the caller's to bound.
[[nodiscard]] WireResult parse_header(std::span<const std::uint8_t, kHeaderSize> bytes, Header& out) noexcept;
/// Writes `h` (names truncated to 12 / 20 characters, NUL-padded).
void write_header(const Header& h, std::span<std::uint8_t, kHeaderSize> out) noexcept;

/// The RF frame an IgtlScanner expects: `lines` scan lines of `samples` int16.
struct RfShape {
  int lines = 0;
  int samples = 0;
  [[nodiscard]] std::size_t pixels() const noexcept {
    return static_cast<std::size_t>(lines) * static_cast<std::size_t>(samples);
  }
  [[nodiscard]] std::size_t body_size() const noexcept { return kImageHeaderSize + 2 * pixels(); }
};

/// Decodes an IMAGE body holding one RF frame in PLUS's layout (above) into
/// `out` (shape.pixels() values, data[u * samples + v]), swapping bytes when
/// the pixels are big-endian. `out` is written only when the result is ok.
[[nodiscard]] WireResult decode_rf_image(std::span<const std::uint8_t> body, const RfShape& shape,
                                         std::int16_t* out) noexcept;

/// An RF IMAGE whose body (`body_size` bytes) is larger than the frame:
/// the cause its image header (`head`, its first bytes, up to 72) names
/// (size, scalar type, components, ...), else image_data_size. `head` only
/// is read: a receiver skips such a body.
[[nodiscard]] WireResult check_oversized_rf(std::span<const std::uint8_t> head, const RfShape& shape,
                                            std::uint64_t body_size) noexcept;

/// A whole message (header + body) that must be an RF IMAGE: header, body
/// size, CRC, then decode_rf_image(). `header` is filled when it parses.
[[nodiscard]] WireResult decode_rf_message(std::span<const std::uint8_t> message, const RfShape& shape,
                                           Header& header, std::int16_t* out) noexcept;

/// The geometry fields of an IMAGE header.
struct ImageLayout {
  std::uint8_t scalar = static_cast<std::uint8_t>(ScalarType::uint8);
  std::uint8_t components = 1;
  std::uint8_t coordinates = kCoordRas;
  std::uint16_t size[3] = {1, 1, 1};
  float matrix[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0}; ///< TX..TZ SX..SZ NX..NZ PX..PZ (mm)
  [[nodiscard]] std::size_t pixel_bytes() const noexcept {
    return scalar_size(scalar) * components * static_cast<std::size_t>(size[0]) * size[1] * size[2];
  }
};

/// Bytes of a whole IMAGE message for `layout`.
[[nodiscard]] inline std::size_t image_message_size(const ImageLayout& layout) noexcept {
  return kHeaderSize + kImageHeaderSize + layout.pixel_bytes();
}
/// Writes a whole IMAGE message into `out` (image_message_size() bytes):
/// header, image header (full volume, pixels little-endian as given in
/// `pixels`, host order on x86/arm64), pixels, CRC. Returns false if a size
/// does not match.
[[nodiscard]] bool write_image_message(std::string_view device, std::uint64_t timestamp,
                                       const ImageLayout& layout, std::span<const std::uint8_t> pixels,
                                       std::span<std::uint8_t> out) noexcept;

inline constexpr std::size_t kTransformMessageSize = kHeaderSize + kTransformBodySize;
/// Writes a whole TRANSFORM message: `m` row-major 4x4 (translation in mm).
void write_transform_message(std::string_view device, std::uint64_t timestamp, const double (&m)[16],
                             std::span<std::uint8_t, kTransformMessageSize> out) noexcept;

} // namespace palpa::transport::igtl
