#pragma once
/// @file
/// The independent peers of the OpenIGTLink tests, built from
/// libOpenIGTLink's own classes (Debian libopenigtlink-dev 1.11): a
/// PLUS-like server that sends RF IMAGE messages as PLUS does (igtl::
/// ImageMessage packed by the library) and a Slicer-like client
/// (igtl::ClientSocket, messages unpacked by the library with its CRC check).
/// Loopback only: the PLUS-like server listens on 127.0.0.1 (the library's
/// ServerSocket would bind every interface), and the library's igtl::Socket
/// then sends on the accepted connection.

#include <cstdint>
#include <string>
#include <vector>

#include <igtlClientSocket.h>
#include <igtlImageMessage.h>
#include <igtlMessageHeader.h>
#include <igtlSocket.h>
#include <igtlTransformMessage.h>

#include "palpa/transport/igtl/socket.hpp"

namespace palpa::test {

/// A listening socket on 127.0.0.1 (free port) handing out accepted
/// connections as igtl::Socket objects.
class PlusLikeServer {
public:
  PlusLikeServer();
  [[nodiscard]] int port() const noexcept { return port_; }
  /// Waits up to timeout_s for the scanner to connect; null on timeout.
  [[nodiscard]] igtl::Socket::Pointer accept(double timeout_s);

private:
  transport::igtl::Fd listen_;
  int port_ = 0;
};

/// An RF frame packed by the library as PLUS sends it: size (samples, lines,
/// 1), int16 (or `scalar`), `components`, endian as asked (the pixel bytes
/// written in that order), device name, time stamp.
struct RfImageSpec {
  int lines = 0, samples = 0;
  int scalar = igtl::ImageMessage::TYPE_INT16;
  int components = 1;
  bool big_endian = false;
  std::string device = "Image";
  unsigned sec = 0, frac = 0;
};
[[nodiscard]] igtl::ImageMessage::Pointer make_rf_image(const RfImageSpec& spec,
                                                        const std::vector<std::int16_t>& data);

/// The library's Send() of a packed message; false if it failed.
bool send(igtl::Socket* s, igtl::MessageBase* m);

/// One message as the Slicer-like client received it.
struct Received {
  std::string type, device;
  int unpack = 0; ///< the library's Unpack(1) result (UNPACK_BODY set: CRC ok)
  igtl::ImageMessage::Pointer image;
  igtl::TransformMessage::Pointer transform;
  unsigned sec = 0, frac = 0;
};
/// Receives one message (header, then body) with the library; false on a
/// closed socket or an unknown type (its body is skipped).
bool receive(igtl::ClientSocket* c, Received& out);

/// Seeded random int16 samples.
[[nodiscard]] std::vector<std::int16_t> random_rf(std::size_t n, unsigned seed);

} // namespace palpa::test
