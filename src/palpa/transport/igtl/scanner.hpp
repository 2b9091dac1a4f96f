#pragma once
/// @file
/// IgtlScanner: an hw::UltrasoundScanner that receives RF frames from a PLUS
/// server (or any OpenIGTLink server) as IMAGE messages (layout: wire.hpp,
/// "RF from PLUS": int16, one component, size = samples x lines x 1).
///
/// A client: it connects to host:port, and its receiver thread reads every
/// message; IMAGE messages of `device_name` are checked (header, body size,
/// CRC-64, image header) and decoded straight into the write slot of a
/// latest-value buffer (util::TripleBuffer); any other message is skipped.
/// The probe geometry comes from the configuration (OpenIGTLink v2 carries
/// none): io::RfFrame's geometry fields, stamped on every frame.
///
/// Faults (never a crash): a frame of the wrong size, scalar type or
/// component count, a malformed header or body, a CRC mismatch, a lost
/// connection. Each cause is logged once, when first seen (a sentence naming
/// what was received and what was expected), and counted; stats() has the
/// counts and deactivate() logs them. After a bad message, and while
/// disconnected, latest() returns Status::fault until the next good frame. A
/// malformed header (the stream cannot be trusted any more), a receive
/// timeout or a closed connection drops the connection; the receiver then
/// reconnects every `reconnect_interval_s` until the server is back. A
/// wrong-size or wrong-type IMAGE is skipped whole, the stream stays in sync.
///
/// Frame stamps: frame_id counts the good frames received (1, 2, ...);
/// timestamp_s is the message's OpenIGTLink time stamp (the sender's clock,
/// s since its epoch; PLUS sends its system time).
///
/// Threads: configure()/activate()/deactivate()/stats() from one owner
/// thread; latest() from one consumer thread (real-time: noexcept, no lock,
/// no allocation, no system call); the receiver thread is internal.

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <pthread.h>

#include "palpa/hw/interfaces.hpp"
#include "palpa/io/image.hpp"
#include "palpa/transport/igtl/wire.hpp"
#include "palpa/util/triple_buffer.hpp"

namespace palpa::io {
class YamlSection;
}

namespace palpa::transport::igtl {

struct IgtlScannerParams {
  std::string host = "127.0.0.1";
  int port = 18944;                  ///< PLUS's and Slicer's default OpenIGTLink port
  std::string device_name = "Image"; ///< IMAGE device to take (PlusServer's image name); empty: any
  int lines = 128;                   ///< expected scan lines (IMAGE size j)
  int samples = 5120;                ///< expected samples per line (IMAGE size i)
  io::ProbeGeometry geometry{};      ///< stamped on every frame
  double connect_timeout_s = 1.0;
  double reconnect_interval_s = 0.5;
  double receive_timeout_s = 2.0;     ///< no byte for this long: the connection is dropped
  double max_other_message_mb = 64.0; ///< largest non-RF message skipped, MB (10^6 bytes)
  /// Throws std::invalid_argument naming the field and the allowed range.
  void validate() const;
};

/// Reads the mapping `name` of `parent` (e.g. a devices file's `scanner`):
/// keys host, port, device_name, lines, samples, convex,
/// transducer_radius_m, scan_line_pitch, transmit_frequency_hz,
/// sampling_frequency_hz, axial_resolution_m, connect_timeout_s,
/// reconnect_interval_s, receive_timeout_s, max_other_message_mb; each
/// range-checked, an unknown key or a bad value is an io::ConfigError naming
/// the file and the key; absent keys keep `p`'s values.
void load(const io::YamlSection& parent, const char* name, IgtlScannerParams& p);

/// Causes of a scanner fault: the connection, then each WireError.
inline constexpr int kConnectFailed = 0;
inline constexpr int kConnectionLost = 1;
inline constexpr int kReceiveTimeout = 2;
inline constexpr int kFirstWireCause = 3; ///< cause kFirstWireCause + k - 1 is WireError k
inline constexpr int kCauseCount = kFirstWireCause + static_cast<int>(WireError::count_) - 1;
[[nodiscard]] const char* cause_name(int cause) noexcept;

struct CauseCount {
  std::string cause; ///< cause_name()
  std::uint64_t count = 0;
  std::string first; ///< the first occurrence's message
};

struct IgtlScannerStats {
  std::uint64_t frames = 0;   ///< good RF frames received
  std::uint64_t connects = 0; ///< successful connections
  std::uint64_t skipped = 0;  ///< other messages skipped (other types or devices)
  bool connected = false;
  std::vector<CauseCount> faults; ///< causes seen at least once
  [[nodiscard]] std::uint64_t count(const char* cause) const;
};

class IgtlScanner final : public hw::UltrasoundScanner {
public:
  using LogSink = std::function<void(const std::string&)>;
  /// `log` receives the once-per-cause lines (default: stderr).
  explicit IgtlScanner(IgtlScannerParams p, LogSink log = {});
  ~IgtlScanner() override;
  IgtlScanner(const IgtlScanner&) = delete;
  IgtlScanner& operator=(const IgtlScanner&) = delete;
  IgtlScanner(IgtlScanner&&) = delete;
  IgtlScanner& operator=(IgtlScanner&&) = delete;

  /// Validates the parameters and allocates the buffers (throws).
  void configure() override;
  /// Starts the receiver thread (it connects in the background).
  void activate() override;
  /// Stops and joins the receiver thread, closes the connection, logs the
  /// fault counts.
  void deactivate() override;

  /// Real-time safe. The newest good frame if its id > last_frame_id
  /// (Status::ok, copied into `out`, which must have the configured size);
  /// Status::fault while disconnected or after a bad message; no_data
  /// otherwise.
  [[nodiscard]] hw::Status latest(double now_s, std::uint64_t last_frame_id,
                                  io::RfFrame& out) noexcept override;
  [[nodiscard]] io::RfFrame frame_template() const override;

  [[nodiscard]] IgtlScannerStats stats() const;
  /// CPU time of the receiver thread so far, s (0 when not running).
  [[nodiscard]] double receiver_cpu_s() const;
  [[nodiscard]] const IgtlScannerParams& params() const noexcept { return p_; }

private:
  void run();
  void receive(int fd);
  bool skip(int fd, std::uint64_t n);
  void record(int cause, const std::string& message);
  void record(const WireResult& r);
  void pause(double s) const;

  IgtlScannerParams p_;
  LogSink log_;
  RfShape shape_{};
  std::vector<std::uint8_t> body_;    ///< one RF IMAGE body
  std::vector<std::uint8_t> scratch_; ///< skipped bytes
  std::unique_ptr<util::TripleBuffer<io::RfFrame>> buffer_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> connected_{false};
  std::atomic<bool> faulted_{true}; ///< disconnected or last message bad
  std::atomic<std::uint64_t> frames_{0}, connects_{0}, skipped_{0};
  std::array<std::atomic<std::uint64_t>, kCauseCount> counts_{};
  mutable std::mutex messages_mutex_;
  std::array<std::string, kCauseCount> first_message_;
  std::thread thread_;
  pthread_t native_{}; ///< thread_'s handle (for its CPU clock)
};

} // namespace palpa::transport::igtl
