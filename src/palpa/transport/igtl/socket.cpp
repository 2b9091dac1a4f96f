#include "palpa/transport/igtl/socket.hpp"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace palpa::transport::igtl {

Fd& Fd::operator=(Fd&& o) noexcept {
  if (this != &o) {
    reset();
    fd_ = o.release();
  }
  return *this;
}

void Fd::reset() noexcept {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
}

void set_nonblocking_nodelay(int fd) noexcept {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) {
    (void)::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  }
  const int one = 1;
  (void)::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

namespace {

int to_ms(double s) noexcept {
  return s <= 0.0 ? 0 : static_cast<int>(std::lround(s * 1000.0));
}

bool resolve(const std::string& host, int port, sockaddr_in& out, std::string& error) {
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const std::string service = std::to_string(port);
  const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
  if (rc != 0 || res == nullptr) {
    error = "cannot resolve '" + host + "': " + ::gai_strerror(rc);
    return false;
  }
  std::memcpy(&out, res->ai_addr, sizeof out);
  ::freeaddrinfo(res);
  return true;
}

} // namespace

Fd connect_tcp(const std::string& host, int port, double timeout_s, std::string& error) {
  sockaddr_in addr{};
  if (!resolve(host, port, addr, error)) {
    return {};
  }
  Fd fd(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
  if (!fd.valid()) {
    error = std::string("socket(): ") + std::strerror(errno);
    return {};
  }
  set_nonblocking_nodelay(fd.get());
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  int rc = ::connect(fd.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
  if (rc != 0 && errno != EINPROGRESS) {
    error = "connect to " + host + ":" + std::to_string(port) + ": " + std::strerror(errno);
    return {};
  }
  if (rc != 0) {
    pollfd p{fd.get(), POLLOUT, 0};
    rc = ::poll(&p, 1, to_ms(timeout_s));
    if (rc <= 0) {
      error = "connect to " + host + ":" + std::to_string(port) + ": timed out";
      return {};
    }
    int so_error = 0;
    socklen_t len = sizeof so_error;
    (void)::getsockopt(fd.get(), SOL_SOCKET, SO_ERROR, &so_error, &len);
    if (so_error != 0) {
      error = "connect to " + host + ":" + std::to_string(port) + ": " + std::strerror(so_error);
      return {};
    }
  }
  return fd;
}

Fd listen_tcp(const std::string& address, int port, int backlog) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  if (::inet_pton(AF_INET, address.c_str(), &addr.sin_addr) != 1) {
    throw std::runtime_error("OpenIGTLink server: bind address '" + address +
                             "' is not an IPv4 address (expected e.g. 127.0.0.1)");
  }
  Fd fd(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
  if (!fd.valid()) {
    throw std::runtime_error(std::string("OpenIGTLink server: socket(): ") + std::strerror(errno));
  }
  const int one = 1;
  (void)::setsockopt(fd.get(), SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  if (::bind(fd.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    throw std::runtime_error("OpenIGTLink server: cannot bind " + address + ":" + std::to_string(port) +
                             ": " + std::strerror(errno));
  }
  if (::listen(fd.get(), backlog) != 0) {
    throw std::runtime_error(std::string("OpenIGTLink server: listen(): ") + std::strerror(errno));
  }
  set_nonblocking_nodelay(fd.get());
  return fd;
}

int local_port(int fd) {
  sockaddr_in addr{};
  socklen_t len = sizeof addr;
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    return -1;
  }
  return ntohs(addr.sin_port);
}

IoStatus read_exact(int fd, std::uint8_t* p, std::size_t n, double timeout_s,
                    const std::atomic<bool>& stop) noexcept {
  using clock = std::chrono::steady_clock;
  auto last_byte = clock::now();
  std::size_t got = 0;
  while (got < n) {
    if (stop.load(std::memory_order_relaxed)) {
      return IoStatus::stopped;
    }
    const ssize_t r = ::recv(fd, p + got, n - got, 0);
    if (r > 0) {
      got += static_cast<std::size_t>(r);
      last_byte = clock::now();
      continue;
    }
    if (r == 0) {
      return IoStatus::closed;
    }
    if (errno == EINTR) {
      continue;
    }
    if (errno != EAGAIN && errno != EWOULDBLOCK) {
      return IoStatus::error;
    }
    if (std::chrono::duration<double>(clock::now() - last_byte).count() > timeout_s) {
      return IoStatus::timeout;
    }
    pollfd q{fd, POLLIN, 0};
    (void)::poll(&q, 1, kPollSliceMs);
  }
  return IoStatus::ok;
}

} // namespace palpa::transport::igtl
