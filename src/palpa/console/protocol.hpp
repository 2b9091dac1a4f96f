#pragma once
/// @file
/// The console's message protocol (web/PROTOCOL.md, version 4): parsing and
/// validation of client messages, encoding of server messages. Pure: no I/O,
/// no threads; a bad message throws ProtocolError naming the field, the value
/// and what is expected (the server replies with it and changes nothing).
/// State-dependent checks (who holds control, what the current mode allows)
/// belong to the server and the session, not here.

#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace palpa::console {

/// 2: `refused` replies (the session's refusals, apart from `error`), the
/// handler stream's gap statistics in telemetry, `handler_limits.timeout_s`.
/// 3: the live Young's modulus map (`modulus_map` images, `hello.modulus`).
/// 4: `image_ack` (a viewer that acknowledges the images it drew gets the
/// next of a kind only after acknowledging the last one).
inline constexpr int kProtocolVersion = 4;

class ProtocolError : public std::runtime_error {
public:
  ProtocolError(const std::string& what, std::optional<long> id) : std::runtime_error(what), id_(id) {}
  [[nodiscard]] std::optional<long> id() const noexcept { return id_; }

private:
  std::optional<long> id_;
};

enum class CommandName : std::uint8_t { start_palpation, teleoperation, haptic_feedback, stop, reset };
[[nodiscard]] const char* to_string(CommandName c) noexcept;

/// The palpation parameters a console may set (names as in the protocol).
enum class Param : std::uint8_t { f0_N, delta_f_N, period_s, lambda_f_per_s, lambda_te_per_s };
inline constexpr std::size_t kParamCount = 5;
[[nodiscard]] const char* to_string(Param p) noexcept;

/// The image kinds (PROTOCOL.md "Images"), in the order the server sends a set.
enum class ImageKind : std::uint8_t { bmode_fan, strain_fan, strain_map, modulus_map };
inline constexpr std::size_t kImageKinds = 4;
[[nodiscard]] const char* to_string(ImageKind k) noexcept;

struct Range {
  double lo = 0.0;
  double hi = 0.0;
};

/// What the server accepts (sent to the client in `hello`).
struct ProtocolLimits {
  std::array<Range, kParamCount> params{{{1.0, 10.0}, {0.0, 6.0}, {0.5, 10.0}, {1.0, 50.0}, {0.5, 20.0}}};
  double handler_translation_m = 0.05; ///< per component
  double handler_rotation_rad = 0.5;   ///< norm of θu
  /// The session's haptic watchdog for the virtual handler, s (sent in hello
  /// as handler_limits.timeout_s; the session sets it from its console options).
  double handler_timeout_s = 0.1;
  int lines = 128;    ///< RF frame: ROI u in [0, lines − 1]
  int samples = 5120; ///< ROI v in [0, samples − 1]
};

struct HandlerInput {
  bool deadman = false;
  std::array<double, 3> translation_m{};
  std::array<double, 3> rotation_rad{}; ///< θu
};

struct ClientMessage {
  enum class Type : std::uint8_t {
    take_control,
    release_control,
    command,
    set_params,
    handler,
    roi,
    recording,
    image_ack
  };
  Type type = Type::take_control;
  std::optional<long> id;
  CommandName command = CommandName::stop;
  std::array<std::optional<double>, kParamCount> params{}; ///< set_params: the given ones
  HandlerInput handler{};
  double u = 0.0, v = 0.0;                ///< roi
  bool on = false;                        ///< recording
  ImageKind image = ImageKind::bmode_fan; ///< image_ack
};

/// Parses one text message. Throws ProtocolError (with the message's id
/// when it had a valid one).
[[nodiscard]] ClientMessage parse_client_message(std::string_view text, const ProtocolLimits& limits);

/// `{"type":"ack","id":N}`, `{"type":"error","id":N|null,"message":...}`
/// (the message was wrong or not this client's to send) and
/// `{"type":"refused","id":N|null,"reason":...}` (a valid request the
/// session refused in its current state: the mode machine's reason).
[[nodiscard]] std::string encode_ack(long id);
[[nodiscard]] std::string encode_error(std::optional<long> id, std::string_view message);
[[nodiscard]] std::string encode_refused(std::optional<long> id, std::string_view reason);
[[nodiscard]] std::string encode_control(std::optional<int> controller_id, int viewers);

/// A binary image message: 4-byte little-endian header length, the JSON
/// header, then the pixels.
[[nodiscard]] std::string encode_image(std::string_view header_json, const std::uint8_t* pixels,
                                       std::size_t count);
/// Splits a binary image message (for tests and tools). Throws ProtocolError.
struct DecodedImage {
  std::string header_json;
  std::vector<std::uint8_t> pixels;
};
[[nodiscard]] DecodedImage decode_image(std::string_view message);

/// Strain → byte: 0-254 over [lo, hi] (clamped), 255 for non-finite (invalid).
[[nodiscard]] std::uint8_t encode_strain(float strain, float lo, float hi) noexcept;

/// Young's modulus (Pa) → byte on a log scale over [min_kPa, max_kPa]
/// (PROTOCOL.md `modulus_map`): b = round(254 ln(E/min) / ln(max/min)),
/// clamped to 0-254; 255 for a non-finite or non-positive modulus (no
/// estimate) or an empty range. Decoded E = min (max/min)^(b/254) kPa: one
/// step is (max/min)^(1/254), 2.8 % for 1-1000 kPa.
[[nodiscard]] std::uint8_t encode_modulus(float modulus_pa, float min_kPa, float max_kPa) noexcept;

} // namespace palpa::console
