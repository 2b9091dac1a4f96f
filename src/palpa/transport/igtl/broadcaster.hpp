#pragma once
/// @file
/// Broadcaster: the sending half of an OpenIGTLink server, shared by the
/// Slicer-facing IgtlServer (server.hpp) and the PLUS-like RF server
/// (rf_server.hpp). It listens on address:port, accepts up to `max_clients`
/// (more are refused, counted) and, on its own thread, sends the newest
/// block of encoded messages to every client without blocking: a client
/// still sending an older block when newer ones are encoded skips them
/// (counted in `dropped`) and then gets the newest; a new client gets the
/// newest block at once. A client that disconnects is removed (counted).
/// Whatever clients send is read and ignored.
///
/// The owner hands it an `Encode` callback, called on the sender thread after
/// every wake(): it writes the newest block into the span it is given
/// (`max_block_bytes`) and returns its size, or 0 when there is nothing new.
/// wake() is real-time safe (one eventfd write). The thread starts in the
/// constructor and is joined in the destructor: declare the Broadcaster after
/// everything the callback uses.

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include <pthread.h>

#include "palpa/transport/igtl/socket.hpp"

namespace palpa::transport::igtl {

struct BroadcastStats {
  std::uint64_t encoded = 0;      ///< blocks the callback produced
  std::uint64_t sent = 0;         ///< blocks completely written to a client, summed over clients
  std::uint64_t dropped = 0;      ///< blocks a client skipped while busy, summed over clients
  std::uint64_t accepted = 0;     ///< clients connected so far
  std::uint64_t disconnected = 0; ///< clients gone
  std::uint64_t refused = 0;      ///< connections beyond max_clients
  int clients = 0;                ///< connected now
};

/// The most clients a server accepts (max_clients of its parameters, 1..kMaxClientsLimit).
inline constexpr int kMaxClientsLimit = 64;

class Broadcaster final {
public:
  using Encode = std::function<std::size_t(std::span<std::uint8_t> block)>;
  /// Binds and listens (throws std::runtime_error naming the address),
  /// allocates the block buffers and starts the sender thread.
  Broadcaster(const std::string& bind_address, int port, int max_clients, std::size_t max_block_bytes,
              Encode encode);
  ~Broadcaster();
  Broadcaster(const Broadcaster&) = delete;
  Broadcaster& operator=(const Broadcaster&) = delete;
  Broadcaster(Broadcaster&&) = delete;
  Broadcaster& operator=(Broadcaster&&) = delete;

  /// Real-time safe: lets the sender thread call Encode.
  void wake() noexcept;
  [[nodiscard]] int port() const noexcept { return port_; }
  [[nodiscard]] BroadcastStats stats() const;
  /// CPU time of the sender thread so far, s.
  [[nodiscard]] double sender_cpu_s() const;

private:
  struct Client {
    Fd fd;
    std::vector<std::uint8_t> out;
    std::size_t size = 0, sent = 0;
    std::uint64_t last_seq = 0;
    bool started = false, dead = false;
  };
  void run();
  void accept_clients();
  void service(Client& c, short revents);

  int max_clients_;
  Encode encode_;
  std::vector<std::uint8_t> block_; ///< the newest encoded block
  std::size_t block_size_ = 0;
  std::uint64_t block_seq_ = 0;
  Fd listen_, wake_;
  int port_ = 0;
  std::vector<Client> clients_;
  std::vector<std::uint8_t> scratch_;
  std::atomic<std::uint64_t> encoded_{0}, sent_{0}, dropped_{0}, accepted_{0}, disconnected_{0}, refused_{0};
  std::atomic<int> n_clients_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
  pthread_t native_{};
};

} // namespace palpa::transport::igtl
