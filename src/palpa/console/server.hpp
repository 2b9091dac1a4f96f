#pragma once
/// @file
/// The console server (web/PROTOCOL.md): HTTP for the built front-end and the
/// robot's URDF, one WebSocket at /ws, on its own thread (Boost.Beast over
/// Boost.Asio, one io_context: every handler runs on that thread, so the
/// server's state needs no lock; the session is reached only through the
/// Bridge).
///
/// Per viewer, outgoing messages are never queued without bound: replies go
/// first, then the newest telemetry, then the newest images; a viewer slower
/// than the images simply skips some (latest value wins). Several viewers may
/// watch; one holds control at a time (take_control), and only its commands
/// and handler input reach the session, except `stop`, accepted from anyone.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "palpa/console/bridge.hpp"
#include "palpa/control/controller.hpp"

namespace palpa::console {

struct ServerOptions {
  std::string bind = "127.0.0.1";
  unsigned short port = 8080;     ///< 0: any free port (see Server::port())
  std::filesystem::path web_root; ///< the built front-end (index.html)
  std::filesystem::path urdf;     ///< served at /robot.urdf
  std::string hello_json;         ///< the `hello` message without client_id / controller_id
  ProtocolLimits limits{};
  control::ControllerParams controller{}; ///< set_params are checked against these with the new values
  double telemetry_rate_hz = 30.0;
  /// Image sets to viewers at most this often (the newest set each time):
  /// paper.yaml's RF frame rate, so every frame can go out. The server polls
  /// the bridge at twice the larger of the two rates and sends a new set at
  /// the first poll 0.75 / image_rate_hz or more after the last one, so a
  /// frame rate up to image_rate_hz passes unthinned despite timer jitter; a
  /// viewer that acknowledges its images (`image_ack`) gets only as many as
  /// it draws.
  double image_rate_hz = 40.0;
};

/// Replaces the given parameters in `c` (the server checks, the session applies).
void apply_params(const std::array<std::optional<double>, kParamCount>& p, control::ControllerParams& c);

class Server {
public:
  /// Binds and listens (throws std::runtime_error naming the address and
  /// port on failure, e.g. in use); serving starts with start().
  Server(ServerOptions options, Bridge& bridge);
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;
  Server(Server&&) = delete;
  Server& operator=(Server&&) = delete;
  ~Server(); ///< stops the thread, closes every connection

  void start();
  [[nodiscard]] unsigned short port() const noexcept;
  [[nodiscard]] std::string url() const;
  /// Counters (any thread).
  [[nodiscard]] int viewers() const noexcept;
  [[nodiscard]] std::uint64_t images_sent() const noexcept;
  [[nodiscard]] std::uint64_t telemetry_sent() const noexcept;

  struct Impl;

private:
  std::unique_ptr<Impl> impl_;
};

} // namespace palpa::console
