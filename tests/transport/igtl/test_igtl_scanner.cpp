// IgtlScanner against a PLUS-like server built from libOpenIGTLink's own
// classes (igtl::ImageMessage packed and igtl::Socket::Send by the library),
// over loopback: exact samples with the configured geometry, the named error
// and a fault for wrong frames, corrupt messages and a malformed header,
// reconnection, other messages skipped, latest() allocation-free.
#include <chrono>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "igtl_peer.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/transport/igtl/scanner.hpp"

namespace {

using namespace palpa;
using namespace palpa::transport::igtl;
using palpa::test::make_rf_image;
using palpa::test::PlusLikeServer;
using palpa::test::random_rf;
using palpa::test::RfImageSpec;

constexpr int kLines = 16;
constexpr int kSamples = 300;

/// The scanner's log lines, kept for the assertions.
struct Log {
  std::mutex m;
  std::vector<std::string> lines;
  IgtlScanner::LogSink sink() {
    return [this](const std::string& s) {
      const std::lock_guard<std::mutex> lock(m);
      lines.push_back(s);
    };
  }
  std::size_t count(const std::string& part) {
    const std::lock_guard<std::mutex> lock(m);
    return static_cast<std::size_t>(std::count_if(
        lines.begin(), lines.end(), [&](const std::string& l) { return l.find(part) != std::string::npos; }));
  }
};

IgtlScannerParams params(int port) {
  IgtlScannerParams p;
  p.port = port;
  p.lines = kLines;
  p.samples = kSamples;
  p.geometry.convex = false;
  p.geometry.transducer_radius_m = 0.0;
  p.geometry.scan_line_pitch = 0.3e-3;
  p.geometry.transmit_frequency_hz = 7.5e6;
  p.geometry.sampling_frequency_hz = 30e6;
  p.geometry.axial_resolution_m = 2.5e-5;
  p.reconnect_interval_s = 0.05;
  p.receive_timeout_s = 5.0;
  return p;
}

/// Polls latest() until it returns something other than no_data (or 5 s).
hw::Status wait_for(IgtlScanner& s, std::uint64_t last, io::RfFrame& out, hw::Status want) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  hw::Status st = hw::Status::no_data;
  while (std::chrono::steady_clock::now() < until) {
    st = s.latest(0.0, last, out);
    if (st == want) {
      return st;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return st;
}

class IgtlScannerTest : public ::testing::Test {
protected:
  void SetUp() override {
    scanner = std::make_unique<IgtlScanner>(params(plus.port()), log.sink());
    scanner->configure();
    scanner->activate();
    sock = plus.accept(5.0);
    ASSERT_TRUE(sock) << "the scanner did not connect";
    frame = scanner->frame_template();
  }
  void TearDown() override {
    if (scanner) {
      scanner->deactivate();
    }
  }
  bool send_rf(const std::vector<std::int16_t>& d, RfImageSpec spec = {kLines, kSamples}) {
    auto m = make_rf_image(spec, d);
    return palpa::test::send(sock, m);
  }

  PlusLikeServer plus;
  Log log;
  std::unique_ptr<IgtlScanner> scanner;
  igtl::Socket::Pointer sock;
  io::RfFrame frame;
};

TEST_F(IgtlScannerTest, YieldsExactlyTheSamplesWithTheConfiguredGeometry) {
  const auto geometry = params(0).geometry;
  std::uint64_t last = 0;
  for (unsigned k = 0; k < 3; ++k) {
    const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 100 + k);
    RfImageSpec spec{kLines, kSamples};
    spec.big_endian = k == 1; // PLUS writes the host's order; both are valid
    spec.sec = 1000 + k;
    spec.frac = 0x40000000u;
    ASSERT_TRUE(send_rf(d, spec));
    ASSERT_EQ(wait_for(*scanner, last, frame, hw::Status::ok), hw::Status::ok);
    EXPECT_EQ(frame.data, d) << "frame " << k;
    EXPECT_EQ(frame.geometry, geometry);
    EXPECT_EQ(frame.lines, kLines);
    EXPECT_EQ(frame.samples, kSamples);
    EXPECT_EQ(frame.frame_id, last + 1);
    EXPECT_DOUBLE_EQ(frame.timestamp_s, 1000.0 + k + 0.25);
    last = frame.frame_id;
    EXPECT_EQ(scanner->latest(0.0, last, frame), hw::Status::no_data);
  }
  EXPECT_EQ(scanner->stats().frames, 3u);
  EXPECT_TRUE(scanner->stats().faults.empty());
}

TEST_F(IgtlScannerTest, WrongSizeOrTypeIsANamedErrorAndAFaultLoggedOncePerCause) {
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 1);
  RfImageSpec narrow{kLines - 2, kSamples};
  RfImageSpec wide{kLines, kSamples + 10};
  RfImageSpec u16{kLines, kSamples};
  u16.scalar = igtl::ImageMessage::TYPE_UINT16;
  RfImageSpec rgb{kLines, kSamples};
  rgb.scalar = igtl::ImageMessage::TYPE_UINT8;
  rgb.components = 3;
  std::uint64_t last = 0;
  for (int rep = 0; rep < 3; ++rep) {
    for (const auto& spec : {narrow, wide, u16, rgb}) {
      ASSERT_TRUE(send_rf(d, spec));
      EXPECT_EQ(wait_for(*scanner, last, frame, hw::Status::fault), hw::Status::fault);
      // A good frame clears the fault: the stream stayed in sync.
      ASSERT_TRUE(send_rf(d));
      ASSERT_EQ(wait_for(*scanner, last, frame, hw::Status::ok), hw::Status::ok);
      last = frame.frame_id;
      EXPECT_EQ(frame.data, d);
    }
  }
  const auto s = scanner->stats();
  EXPECT_EQ(s.count("image_size"), 6u);
  EXPECT_EQ(s.count("image_data_size") + s.count("image_scalar_type") + s.count("image_components"), 6u);
  EXPECT_EQ(s.count("image_scalar_type"), 3u);
  EXPECT_EQ(s.count("image_components"), 3u);
  EXPECT_EQ(s.frames, 12u);
  // Logged once per cause, naming what was expected.
  EXPECT_EQ(log.count("image_size:"), 1u);
  EXPECT_EQ(log.count("expected 300 x 16 x 1"), 1u);
  EXPECT_EQ(log.count("scalar type 5 (uint16), expected 4 (int16)"), 1u);
  EXPECT_EQ(log.count("3 components per pixel, expected 1"), 1u);
  EXPECT_EQ(s.connects, 1u);
}

TEST_F(IgtlScannerTest, CrcMismatchIsAFaultAndTheStreamStaysInSync) {
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 2);
  auto m = make_rf_image(RfImageSpec{kLines, kSamples}, d);
  static_cast<std::uint8_t*>(m->GetPackBodyPointer())[200] ^= 0x10; // corrupt one body byte after packing
  ASSERT_TRUE(palpa::test::send(sock, m));
  EXPECT_EQ(wait_for(*scanner, 0, frame, hw::Status::fault), hw::Status::fault);
  ASSERT_TRUE(send_rf(d));
  ASSERT_EQ(wait_for(*scanner, 0, frame, hw::Status::ok), hw::Status::ok);
  EXPECT_EQ(frame.data, d);
  EXPECT_EQ(scanner->stats().count("crc"), 1u);
  EXPECT_EQ(log.count("CRC-64 mismatch"), 1u);
}

TEST_F(IgtlScannerTest, MalformedHeaderDropsTheConnectionAndItReconnects) {
  std::vector<std::uint8_t> junk(58, 0);
  junk[1] = 9; // header version 9
  ASSERT_NE(sock->Send(junk.data(), static_cast<int>(junk.size())), 0);
  EXPECT_EQ(wait_for(*scanner, 0, frame, hw::Status::fault), hw::Status::fault);
  auto again = plus.accept(5.0);
  ASSERT_TRUE(again) << "no reconnection after a malformed header";
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 3);
  auto m = make_rf_image(RfImageSpec{kLines, kSamples}, d);
  ASSERT_TRUE(palpa::test::send(again, m));
  ASSERT_EQ(wait_for(*scanner, 0, frame, hw::Status::ok), hw::Status::ok);
  EXPECT_EQ(frame.data, d);
  EXPECT_EQ(scanner->stats().count("header_version"), 1u);
  EXPECT_EQ(log.count("header version 9, expected 1"), 1u);
  EXPECT_EQ(scanner->stats().connects, 2u);
}

TEST_F(IgtlScannerTest, ServerGoneIsAFaultAndTheScannerReconnectsWhenItIsBack) {
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 4);
  ASSERT_TRUE(send_rf(d));
  ASSERT_EQ(wait_for(*scanner, 0, frame, hw::Status::ok), hw::Status::ok);
  sock->CloseSocket();
  sock = nullptr;
  EXPECT_EQ(wait_for(*scanner, frame.frame_id, frame, hw::Status::fault), hw::Status::fault);
  sock = plus.accept(5.0);
  ASSERT_TRUE(sock);
  const auto d2 = random_rf(static_cast<std::size_t>(kLines * kSamples), 5);
  ASSERT_TRUE(send_rf(d2));
  ASSERT_EQ(wait_for(*scanner, frame.frame_id, frame, hw::Status::ok), hw::Status::ok);
  EXPECT_EQ(frame.data, d2);
  EXPECT_EQ(frame.frame_id, 2u);
  EXPECT_GE(scanner->stats().count("connection_lost"), 1u);
}

TEST_F(IgtlScannerTest, SkipsOtherMessagesAndOtherDevices) {
  auto t = igtl::TransformMessage::New();
  t->SetDeviceName("ProbeToTracker");
  t->Pack();
  ASSERT_TRUE(palpa::test::send(sock, t));
  const auto other = random_rf(static_cast<std::size_t>(8 * 8), 6);
  RfImageSpec video{8, 8};
  video.device = "Video";
  ASSERT_TRUE(send_rf(other, video));
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 7);
  ASSERT_TRUE(send_rf(d));
  ASSERT_EQ(wait_for(*scanner, 0, frame, hw::Status::ok), hw::Status::ok);
  EXPECT_EQ(frame.data, d);
  EXPECT_EQ(scanner->stats().skipped, 2u);
  EXPECT_TRUE(scanner->stats().faults.empty());
}

TEST_F(IgtlScannerTest, LatestIsAllocationFree) {
  const auto d = random_rf(static_cast<std::size_t>(kLines * kSamples), 8);
  std::uint64_t last = 0;
  std::size_t allocations = 0;
  for (int k = 0; k < 20; ++k) {
    ASSERT_TRUE(send_rf(d));
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    hw::Status st = hw::Status::no_data;
    while (st != hw::Status::ok && std::chrono::steady_clock::now() < until) {
      const palpa::test::AllocationCounter c;
      st = scanner->latest(0.0, last, frame);
      allocations += c.count();
    }
    ASSERT_EQ(st, hw::Status::ok);
    last = frame.frame_id;
  }
  EXPECT_EQ(allocations, 0u);
}

TEST(IgtlScannerParamsTest, RejectsOutOfRangeValuesNamingTheField) {
  IgtlScannerParams p;
  p.lines = 0;
  EXPECT_THROW(p.validate(), std::invalid_argument);
  p = {};
  p.port = 70000;
  try {
    p.validate();
    FAIL() << "port 70000 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("igtl_scanner.port"), std::string::npos) << e.what();
  }
  p = {};
  p.device_name = std::string(21, 'x');
  EXPECT_THROW(p.validate(), std::invalid_argument);
}

TEST(IgtlScannerParamsTest, LoadsFromYamlAndNamesABadKeyOrValue) {
  const std::string text = "scanner:\n  host: 10.0.0.2\n  port: 18945\n  device_name: RF\n  lines: 64\n"
                           "  samples: 2048\n  convex: false\n  transducer_radius_m: 0\n"
                           "  scan_line_pitch: 0.0003\n";
  IgtlScannerParams p;
  load(io::YamlSection(io::load_yaml(text, "devices.yaml"), "devices.yaml", "", {"scanner"}), "scanner", p);
  EXPECT_EQ(p.host, "10.0.0.2");
  EXPECT_EQ(p.port, 18945);
  EXPECT_EQ(p.device_name, "RF");
  EXPECT_EQ(p.lines, 64);
  EXPECT_EQ(p.samples, 2048);
  EXPECT_FALSE(p.geometry.convex);
  EXPECT_DOUBLE_EQ(p.geometry.scan_line_pitch, 0.0003);
  EXPECT_DOUBLE_EQ(p.geometry.sampling_frequency_hz, 40e6); // absent: the default
  for (const std::string& bad : {std::string("scanner:\n  prot: 1\n"), std::string("scanner:\n  port: 0\n"),
                                 std::string("scanner:\n  samples: 70000\n")}) {
    IgtlScannerParams q;
    try {
      load(io::YamlSection(io::load_yaml(bad, "devices.yaml"), "devices.yaml", "", {"scanner"}), "scanner",
           q);
      ADD_FAILURE() << "accepted: " << bad;
    } catch (const io::ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("devices.yaml"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("scanner."), std::string::npos) << e.what();
    }
  }
}

TEST(IgtlScannerDisconnected, IsAFaultWhileNoServerListens) {
  PlusLikeServer unused; // a free port nobody accepts on after it closes
  const int port = unused.port();
  IgtlScannerParams p = params(port);
  IgtlScanner s(p, [](const std::string&) {});
  s.configure();
  io::RfFrame f = s.frame_template();
  EXPECT_EQ(s.latest(0.0, 0, f), hw::Status::fault); // not activated: disconnected
}

} // namespace
