#include "igtl_peer.hpp"

#include <cstring>
#include <random>

#include <poll.h>
#include <sys/socket.h>

namespace palpa::test {

namespace {
/// An igtl::Socket on a descriptor accepted elsewhere (m_SocketDescriptor
/// is protected; everything sent goes through the library's Send()).
class AdoptedSocket : public igtl::Socket {
public:
  static igtl::Socket::Pointer adopt(int fd) {
    igtl::Socket::Pointer p = new AdoptedSocket(fd);
    p->UnRegister(); // the library's New() idiom: objects start with one reference
    return p;
  }

private:
  explicit AdoptedSocket(int fd) { m_SocketDescriptor = fd; }
};
} // namespace

PlusLikeServer::PlusLikeServer() : listen_(transport::igtl::listen_tcp("127.0.0.1", 0, 4)) {
  port_ = transport::igtl::local_port(listen_.get());
}

igtl::Socket::Pointer PlusLikeServer::accept(double timeout_s) {
  pollfd p{listen_.get(), POLLIN, 0};
  if (::poll(&p, 1, static_cast<int>(timeout_s * 1000.0)) <= 0) {
    return {};
  }
  const int fd = ::accept(listen_.get(), nullptr, nullptr); // blocking, as the library expects
  if (fd < 0) {
    return {};
  }
  return AdoptedSocket::adopt(fd);
}

igtl::ImageMessage::Pointer make_rf_image(const RfImageSpec& spec, const std::vector<std::int16_t>& data) {
  auto m = igtl::ImageMessage::New();
  m->SetDimensions(spec.samples, spec.lines, 1);
  m->SetSpacing(0.0195f, 0.3f, 1.0f);
  m->SetScalarType(spec.scalar);
  m->SetNumComponents(spec.components);
  m->SetEndian(spec.big_endian ? igtl::ImageMessage::ENDIAN_BIG : igtl::ImageMessage::ENDIAN_LITTLE);
  m->SetDeviceName(spec.device.c_str());
  m->SetTimeStamp(spec.sec, spec.frac);
  m->AllocateScalars();
  auto* px = static_cast<std::uint8_t*>(m->GetScalarPointer());
  const std::size_t bytes = static_cast<std::size_t>(m->GetImageSize());
  std::memset(px, 0, bytes);
  // int16 samples in the requested byte order; other scalar types get the
  // same bytes (a wrong-type frame only has to be the wrong type).
  for (std::size_t k = 0; k < data.size() && 2 * k + 1 < bytes; ++k) {
    const auto v = static_cast<std::uint16_t>(data[k]);
    px[2 * k] = static_cast<std::uint8_t>(spec.big_endian ? v >> 8 : v & 0xff);
    px[2 * k + 1] = static_cast<std::uint8_t>(spec.big_endian ? v & 0xff : v >> 8);
  }
  m->Pack();
  return m;
}

bool send(igtl::Socket* s, igtl::MessageBase* m) {
  return s->Send(m->GetPackPointer(), m->GetPackSize()) != 0;
}

bool receive(igtl::ClientSocket* c, Received& out) {
  auto h = igtl::MessageHeader::New();
  h->InitPack();
  if (c->Receive(h->GetPackPointer(), h->GetPackSize()) != h->GetPackSize()) {
    return false;
  }
  h->Unpack();
  out = Received{};
  out.type = h->GetDeviceType();
  out.device = h->GetDeviceName();
  h->GetTimeStamp(&out.sec, &out.frac);
  igtl::MessageBase::Pointer body;
  if (out.type == "IMAGE") {
    out.image = igtl::ImageMessage::New();
    out.image->SetMessageHeader(h);
    out.image->AllocatePack();
    body = out.image;
  } else if (out.type == "TRANSFORM") {
    out.transform = igtl::TransformMessage::New();
    out.transform->SetMessageHeader(h);
    out.transform->AllocatePack();
    body = out.transform;
  } else {
    c->Skip(h->GetBodySizeToRead(), 0);
    return false;
  }
  if (c->Receive(body->GetPackBodyPointer(), body->GetPackBodySize()) != body->GetPackBodySize()) {
    return false;
  }
  out.unpack = body->Unpack(1);
  return true;
}

std::vector<std::int16_t> random_rf(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(-32768, 32767);
  std::vector<std::int16_t> v(n);
  for (auto& x : v) {
    x = static_cast<std::int16_t>(d(rng));
  }
  return v;
}

} // namespace palpa::test
