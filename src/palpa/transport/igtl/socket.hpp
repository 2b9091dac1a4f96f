#pragma once
/// @file
/// The few POSIX TCP calls the OpenIGTLink client and server need (IPv4),
/// on their own threads only: every wait is a poll() in slices of at most
/// `kPollSlice`, so a stop request is seen within that time. Not real-time.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>

namespace palpa::transport::igtl {

/// An owned file descriptor (closed on destruction).
class Fd {
public:
  Fd() = default;
  explicit Fd(int fd) noexcept : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  Fd(Fd&& o) noexcept : fd_(o.release()) {}
  Fd& operator=(Fd&& o) noexcept;
  ~Fd() { reset(); }
  [[nodiscard]] int get() const noexcept { return fd_; }
  [[nodiscard]] bool valid() const noexcept { return fd_ >= 0; }
  int release() noexcept {
    const int f = fd_;
    fd_ = -1;
    return f;
  }
  void reset() noexcept;

private:
  int fd_ = -1;
};

inline constexpr int kPollSliceMs = 50;

enum class IoStatus : std::uint8_t { ok, closed, timeout, stopped, error };

/// Connects to host:port (IPv4 name or address) within `timeout_s`; on
/// failure returns an invalid Fd and the reason in `error`.
[[nodiscard]] Fd connect_tcp(const std::string& host, int port, double timeout_s, std::string& error);
/// A listening socket on address:port (port 0: any free port), non-blocking.
/// Throws std::runtime_error naming the address and the reason.
[[nodiscard]] Fd listen_tcp(const std::string& address, int port, int backlog);
/// The local port a socket is bound to.
[[nodiscard]] int local_port(int fd);
/// Reads exactly n bytes; gives up after `timeout_s` without any byte, or
/// when `stop` becomes true.
[[nodiscard]] IoStatus read_exact(int fd, std::uint8_t* p, std::size_t n, double timeout_s,
                                  const std::atomic<bool>& stop) noexcept;
/// Sets O_NONBLOCK and TCP_NODELAY.
void set_nonblocking_nodelay(int fd) noexcept;

} // namespace palpa::transport::igtl
