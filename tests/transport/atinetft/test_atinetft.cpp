// AtiNetFtSensor (transport/atinetft) against a small RDT responder written
// here from the protocol description (ATI Net F/T manual, "RDT"), not from
// our codec: requests are 8 bytes big-endian (0x1234, command, sample
// count) to the sensor's UDP port; records are 36 bytes big-endian
// (rdt_sequence, ft_sequence, status, Fx Fy Fz Tx Ty Tz as int32 counts),
// sent back to the request's source. All on 127.0.0.1.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/transport/atinetft/rdt.hpp"
#include "palpa/transport/atinetft/sensor.hpp"

namespace ati = palpa::transport::atinetft;
namespace hw = palpa::hw;
namespace io = palpa::io;

namespace {

template <class Pred>
bool wait_until(Pred pred, double timeout_s = 5.0) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return pred();
}

struct Request {
  std::uint16_t header = 0, command = 0;
  std::uint32_t count = 0;
};

// The sensor's side of RDT.
class Responder {
public:
  Responder() {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  ~Responder() { ::close(fd_); }
  Responder(const Responder&) = delete;
  Responder& operator=(const Responder&) = delete;
  Responder(Responder&&) = delete;
  Responder& operator=(Responder&&) = delete;
  [[nodiscard]] int port() const { return port_; }

  // Waits for one request (and remembers where it came from).
  bool receive(Request& r, int timeout_ms = 3000) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) != 1) {
      return false;
    }
    std::uint8_t b[64];
    socklen_t len = sizeof peer_;
    const ssize_t n = ::recvfrom(fd_, b, sizeof b, 0, reinterpret_cast<sockaddr*>(&peer_), &len);
    if (n != 8) {
      ADD_FAILURE() << "request of " << n << " bytes";
      return false;
    }
    std::uint16_t h = 0, c = 0;
    std::uint32_t k = 0;
    std::memcpy(&h, b, 2);
    std::memcpy(&c, b + 2, 2);
    std::memcpy(&k, b + 4, 4);
    r = {ntohs(h), ntohs(c), ntohl(k)};
    have_peer_ = true;
    return true;
  }
  // One datagram of records (rdt_sequence, ft_sequence, status, six counts each).
  void send(const std::vector<std::array<std::uint32_t, 9>>& records) {
    std::vector<std::uint8_t> d(records.size() * 36);
    for (std::size_t r = 0; r < records.size(); ++r) {
      for (std::size_t f = 0; f < 9; ++f) {
        const std::uint32_t be = htonl(records[r][f]);
        std::memcpy(d.data() + r * 36 + f * 4, &be, 4);
      }
    }
    send_raw(d);
  }
  void send_raw(const std::vector<std::uint8_t>& d) {
    ASSERT_TRUE(have_peer_);
    ASSERT_EQ(::sendto(fd_, d.data(), d.size(), 0, reinterpret_cast<sockaddr*>(&peer_), sizeof peer_),
              static_cast<ssize_t>(d.size()));
  }

private:
  int fd_ = -1;
  int port_ = 0;
  sockaddr_in peer_{};
  bool have_peer_ = false;
};

std::uint32_t u(std::int32_t v) {
  return static_cast<std::uint32_t>(v);
}

ati::AtiNetFtParams params(int port) {
  ati::AtiNetFtParams p;
  p.host = "127.0.0.1";
  p.port = port;
  p.counts_per_force = 1'000'000.0;
  p.counts_per_torque = 2'000'000.0;
  p.stale_after_s = 0.005;
  p.restart_after_s = 0.2;
  return p;
}

struct Log {
  std::mutex m;
  std::vector<std::string> lines;
  ati::AtiNetFtSensor::LogSink sink() {
    return [this](const std::string& s) {
      const std::lock_guard lock(m);
      lines.push_back(s);
    };
  }
  std::vector<std::string> copy() {
    const std::lock_guard lock(m);
    return lines;
  }
};

} // namespace

TEST(AtiNetFt, StreamsScaledWrenchesAndReportsStatusStaleBadAndLostRecords) {
  Responder sensor_side;
  Log log;
  ati::AtiNetFtSensor s(params(sensor_side.port()), log.sink());
  s.configure();
  hw::Wrench w;
  EXPECT_EQ(s.read(0.0, w), hw::Status::no_data); // not active
  s.activate();
  EXPECT_NE(s.local_port(), 0);

  Request r;
  ASSERT_TRUE(sensor_side.receive(r));
  EXPECT_EQ(r.header, 0x1234);
  EXPECT_EQ(r.command, 0x0002); // real-time high-speed streaming
  EXPECT_EQ(r.count, 0u);       // until stopped
  EXPECT_EQ(s.read(0.0, w), hw::Status::no_data);

  // Fx = 1.5 N, Fy = -2.25 N, Fz = 0.000001 N; Tx = 0.5 N·m, Ty = -0.125 N·m, Tz = 1000 N·m.
  sensor_side.send({{7, 1000, 0, u(1'500'000), u(-2'250'000), 1, 1'000'000, u(-250'000), 2'000'000'000}});
  double now = 1.0;
  ASSERT_TRUE(wait_until([&] { return s.stats().records == 1; }));
  ASSERT_EQ(s.read(now, w), hw::Status::ok);
  EXPECT_DOUBLE_EQ(w.w(0), 1.5);
  EXPECT_DOUBLE_EQ(w.w(1), -2.25);
  EXPECT_DOUBLE_EQ(w.w(2), 1e-6);
  EXPECT_DOUBLE_EQ(w.w(3), 0.5);
  EXPECT_DOUBLE_EQ(w.w(4), -0.125);
  EXPECT_DOUBLE_EQ(w.w(5), 1000.0);
  EXPECT_DOUBLE_EQ(w.t_s, now);
  // No newer record: stale once older than stale_after_s on the caller's clock.
  EXPECT_EQ(s.read(now + 0.004, w), hw::Status::ok);
  EXPECT_EQ(s.read(now + 0.006, w), hw::Status::stale);

  // read() in the 1 kHz loop: no allocation, also while a status fault is
  // formatted (and while records keep arriving on the receiver thread).
  {
    std::size_t allocations = 0;
    {
      const palpa::test::AllocationCounter count;
      for (int k = 0; k < 1000; ++k) {
        (void)s.read(now + 1e-3 * k, w);
      }
      allocations = count.count();
    }
    EXPECT_EQ(allocations, 0U);
  }

  // A buffered datagram of three records: the newest counts; the gap 7 -> 10 is 2 lost.
  sensor_side.send({{10, 1001, 0, 0, 0, 0, 0, 0, 0},
                    {11, 1002, 0, 0, 0, 0, 0, 0, 0},
                    {12, 1003, 0, u(-3'000'000), 0, 0, 0, 0, 0}});
  now = 2.0;
  ASSERT_TRUE(wait_until([&] { return s.stats().records == 2; }));
  ASSERT_EQ(s.read(now, w), hw::Status::ok);
  EXPECT_DOUBLE_EQ(w.w(0), -3.0);
  EXPECT_EQ(s.stats().lost, 2u);

  // Status word non-zero: a named fault, once per episode; cleared by a healthy record.
  sensor_side.send({{13, 1004, 0x80010000U, 0, 0, 0, 0, 0, 0}});
  ASSERT_TRUE(wait_until([&] { return s.stats().records == 3; }));
  {
    const palpa::test::AllocationCounter count;
    EXPECT_EQ(s.read(now, w), hw::Status::fault);
    EXPECT_EQ(s.read(now, w), hw::Status::fault);
    EXPECT_EQ(count.count(), 0U);
  }
  ASSERT_TRUE(s.error().active());
  EXPECT_NE(std::string(s.error().message()).find("status word 0x80010000"), std::string::npos)
      << s.error().message();
  EXPECT_NE(std::string(s.error().message()).find("127.0.0.1"), std::string::npos);
  EXPECT_EQ(s.error().count(), 2u);
  sensor_side.send({{14, 1005, 0, 42, 0, 0, 0, 0, 0}});
  ASSERT_TRUE(wait_until([&] { return s.stats().records == 4; }));
  EXPECT_EQ(s.read(now, w), hw::Status::ok);
  EXPECT_FALSE(s.error().active());
  EXPECT_DOUBLE_EQ(w.w(0), 42e-6);

  // Not whole records: counted and logged once, the last good record stays.
  sensor_side.send_raw(std::vector<std::uint8_t>(35, 0xFF));
  sensor_side.send_raw(std::vector<std::uint8_t>(37, 0xFF));
  ASSERT_TRUE(wait_until([&] { return s.stats().bad_datagrams == 2; }));
  EXPECT_EQ(s.stats().records, 4u);
  EXPECT_EQ(s.read(now, w), hw::Status::ok);
  EXPECT_DOUBLE_EQ(w.w(0), 42e-6);
  const auto lines = log.copy();
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("a datagram of 35 bytes"), std::string::npos) << lines[0];

  // The stream stops (no record for restart_after_s): the start request again.
  ASSERT_TRUE(sensor_side.receive(r, 2000));
  EXPECT_EQ(r.header, 0x1234);
  EXPECT_EQ(r.command, 0x0002);
  // Counted once sent (sensor.cpp): the datagram can arrive here first.
  EXPECT_TRUE(wait_until([&] { return s.stats().requests >= 2u; })) << s.stats().requests;

  s.deactivate();
  ASSERT_TRUE(sensor_side.receive(r));
  while (r.command == 0x0002) { // a restart request may have crossed the stop
    ASSERT_TRUE(sensor_side.receive(r));
  }
  EXPECT_EQ(r.header, 0x1234);
  EXPECT_EQ(r.command, 0x0000); // stop streaming
  EXPECT_EQ(s.read(now, w), hw::Status::no_data);
  EXPECT_NE(log.copy().back().find("4 records, 2 lost, 2 bad datagrams"), std::string::npos)
      << log.copy().back();
}

TEST(AtiNetFt, TheCodecMatchesTheProtocolBytes) {
  const auto req = ati::encode_request(ati::RdtCommand::set_software_bias, 0x01020304U);
  EXPECT_EQ(req, (std::array<std::uint8_t, 8>{0x12, 0x34, 0x00, 0x42, 0x01, 0x02, 0x03, 0x04}));
  std::array<std::uint8_t, 36> rec{};
  rec[3] = 9; // rdt_sequence 9
  rec[4] = 0xFF;
  rec[5] = 0xFF;
  rec[6] = 0xFF;
  rec[7] = 0xFE; // ft_sequence 2^32 - 2
  rec[8] = 0x40; // status 0x40000000
  rec[12] = 0xFF;
  rec[13] = 0xFF;
  rec[14] = 0xFF;
  rec[15] = 0xFF; // Fx = -1
  rec[35] = 0x80; // Tz = 128
  ati::RdtRecord r;
  const ati::RdtParse p = ati::parse_datagram(rec, r);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p.records, 1u);
  EXPECT_EQ(r.rdt_sequence, 9u);
  EXPECT_EQ(r.ft_sequence, 0xFFFFFFFEU);
  EXPECT_EQ(r.status, 0x40000000U);
  EXPECT_EQ(r.counts[0], -1);
  EXPECT_EQ(r.counts[5], 128);
  ati::RdtRecord untouched;
  untouched.rdt_sequence = 77;
  EXPECT_EQ(ati::parse_datagram(std::span(rec).first(35), untouched).error, ati::RdtError::not_whole_records);
  EXPECT_EQ(ati::parse_datagram({}, untouched).error, ati::RdtError::empty);
  EXPECT_EQ(untouched.rdt_sequence, 77u);
}

TEST(AtiNetFt, ParamsFromYamlNameTheFileAndKey) {
  const YAML::Node n = io::load_yaml(
      "host: 192.168.1.50\ncounts_per_force: 1000000\ncounts_per_torque: 1000\n", "devices.yaml");
  const io::YamlSection sec(n, "devices.yaml", "force_sensor",
                            {"backend", "host", "port", "counts_per_force", "counts_per_torque",
                             "stale_after_s", "restart_after_s"});
  const ati::AtiNetFtParams p = ati::AtiNetFtParams::from_yaml(sec);
  EXPECT_EQ(p.host, "192.168.1.50");
  EXPECT_EQ(p.port, 49152);
  EXPECT_DOUBLE_EQ(p.counts_per_torque, 1000.0);
  for (const char* bad :
       {"host: sensor.local\n", "counts_per_force: 0\n", "port: 70000\n", "stale_after_s: -1\n"}) {
    const YAML::Node b = io::load_yaml(bad, "devices.yaml");
    const io::YamlSection sb(b, "devices.yaml", "force_sensor",
                             {"host", "port", "counts_per_force", "stale_after_s"});
    try {
      (void)ati::AtiNetFtParams::from_yaml(sb);
      ADD_FAILURE() << bad << " accepted";
    } catch (const io::ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("devices.yaml"), std::string::npos) << e.what();
    }
  }
}
