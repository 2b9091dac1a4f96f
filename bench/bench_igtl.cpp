// OpenIGTLink RF streaming (issue 14 bar): 128 x 5120 int16 RF frames at
// 40 Hz over loopback from a PLUS-like sender (libOpenIGTLink 1.11:
// igtl::ImageMessage packed by the library, sent with igtl::Socket) to
// IgtlScanner, the consumer polling latest() every 0.5 ms as the runtime's
// loop would. One iteration = one stream of `frames` frames (range(0)).
//
// Counters (per stream):
//   frames_sent, frames_lost (sent - received by the scanner; bar 0),
//   consumer_missed (sent - frames latest() returned),
//   latency_p50_ms / latency_p99_ms / latency_max_ms: from the frame's
//     OpenIGTLink time stamp, taken just before the library packs it (so
//     the library's packing and CRC are included, as a PLUS acquisition
//     time stamp would include them), to latest() returning the frame
//     (CLOCK_REALTIME on both sides, one machine);
//   after_send_p50_ms / after_send_p99_ms: from the library's Send()
//     returning (the whole message in the kernel) to latest() returning it:
//     the receiving side's share (can be < 0 when the receiver is done
//     before the sender's thread runs again);
//   sender_cpu_pct, receiver_cpu_pct: CPU time of the sending thread (pack,
//     CRC, send) and of the scanner's receiver thread (receive, CRC, decode)
//     over the stream, in % of one core.
// Also BM_IgtlServerPublish: the imaging thread's cost of
// IgtlServer::publish() for the paper's frame and strain map.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <ctime>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>

#include "igtl_peer.hpp"
#include "palpa/transport/igtl/scanner.hpp"
#include "palpa/transport/igtl/server.hpp"

namespace {

using namespace palpa;
using namespace palpa::transport::igtl;

constexpr int kLines = 128;
constexpr int kSamples = 5120;
constexpr double kRateHz = 40.0;

double realtime_s() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double quantile(std::vector<double> v, double q) {
  if (v.empty()) {
    return 0.0;
  }
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

void BM_IgtlRfStream(benchmark::State& state) {
  const int frames = static_cast<int>(state.range(0));
  for (auto _ : state) {
    palpa::test::PlusLikeServer plus;
    IgtlScannerParams p;
    p.port = plus.port();
    p.lines = kLines;
    p.samples = kSamples;
    IgtlScanner scanner(p, [](const std::string&) {});
    scanner.configure();
    scanner.activate();
    igtl::Socket::Pointer sock = plus.accept(5.0);
    if (!sock) {
      state.SkipWithError("the scanner did not connect");
      return;
    }
    const auto rf = palpa::test::random_rf(static_cast<std::size_t>(kLines) * kSamples, 1);
    palpa::test::RfImageSpec spec{kLines, kSamples};
    std::atomic<bool> done{false};
    double sender_cpu = 0.0;
    // Per frame number: after Send() returned (sender), when latest() gave it
    // (consumer); combined after the run.
    std::vector<double> sent_s(static_cast<std::size_t>(frames), 0.0), got_s(sent_s);
    const double rx_cpu0 = scanner.receiver_cpu_s();
    const auto t0 = std::chrono::steady_clock::now();
    std::thread sender([&] {
      const double cpu0 = thread_cpu_s();
      auto m = igtl::ImageMessage::New();
      m->SetDimensions(kSamples, kLines, 1);
      m->SetScalarType(igtl::ImageMessage::TYPE_INT16);
      m->SetEndian(igtl::ImageMessage::ENDIAN_LITTLE);
      m->SetDeviceName("Image");
      m->AllocateScalars();
      for (int k = 0; k < frames; ++k) {
        std::this_thread::sleep_until(t0 + std::chrono::duration<double>(k / kRateHz));
        auto* px = static_cast<std::int16_t*>(m->GetScalarPointer());
        std::copy(rf.begin(), rf.end(), px);
        px[0] = static_cast<std::int16_t>(k); // the frame's number
        const double t = realtime_s();
        const double sec = std::floor(t);
        m->SetTimeStamp(static_cast<unsigned>(sec), static_cast<unsigned>((t - sec) * 4294967296.0));
        m->Pack();
        palpa::test::send(sock, m);
        sent_s[static_cast<std::size_t>(k)] = realtime_s();
      }
      sender_cpu = thread_cpu_s() - cpu0;
      done.store(true);
    });
    io::RfFrame frame = scanner.frame_template();
    std::vector<double> latency_ms;
    latency_ms.reserve(static_cast<std::size_t>(frames));
    std::uint64_t last = 0;
    const auto deadline = t0 + std::chrono::duration<double>(frames / kRateHz + 2.0);
    while (std::chrono::steady_clock::now() < deadline) {
      if (scanner.latest(0.0, last, frame) == hw::Status::ok) {
        const double now = realtime_s();
        latency_ms.push_back(1e3 * (now - frame.timestamp_s));
        const auto n = static_cast<std::size_t>(static_cast<std::uint16_t>(frame.data[0]));
        if (n < got_s.size()) {
          got_s[n] = now;
        }
        last = frame.frame_id;
        if (done.load() && static_cast<int>(frame.data[0]) == frames - 1) {
          break;
        }
      }
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
    sender.join();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double rx_cpu = scanner.receiver_cpu_s() - rx_cpu0;
    const auto stats = scanner.stats();
    scanner.deactivate();
    state.counters["frames_sent"] = frames;
    state.counters["frames_lost"] = static_cast<double>(frames) - static_cast<double>(stats.frames);
    state.counters["consumer_missed"] = static_cast<double>(frames) - static_cast<double>(latency_ms.size());
    state.counters["faults"] = static_cast<double>(stats.faults.size());
    state.counters["latency_p50_ms"] = quantile(latency_ms, 0.5);
    state.counters["latency_p99_ms"] = quantile(latency_ms, 0.99);
    state.counters["latency_max_ms"] = quantile(latency_ms, 1.0);
    std::vector<double> after_send_ms;
    for (std::size_t k = 0; k < got_s.size(); ++k) {
      if (got_s[k] > 0.0) {
        after_send_ms.push_back(1e3 * (got_s[k] - sent_s[k]));
      }
    }
    state.counters["after_send_p50_ms"] = quantile(after_send_ms, 0.5);
    state.counters["after_send_p99_ms"] = quantile(after_send_ms, 0.99);
    state.counters["sender_cpu_pct"] = 100.0 * sender_cpu / wall;
    state.counters["receiver_cpu_pct"] = 100.0 * rx_cpu / wall;
  }
}
BENCHMARK(BM_IgtlRfStream)->Arg(200)->Iterations(1)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_IgtlServerPublish(benchmark::State& state) {
  io::RfFrame rf(io::ProbeGeometry{}, kLines, kSamples);
  rf.data = palpa::test::random_rf(rf.size(), 2);
  // The paper run's strain grid: one point per line, every 8 samples.
  io::FloatMap strain(io::ProbeGeometry{}, kLines, kSamples / 8);
  strain.spacing[1] = 8.0;
  IgtlServerParams p;
  p.port = 0;
  IgtlServer server(p, rf, strain);
  const Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  for (auto _ : state) {
    benchmark::DoNotOptimize(server.publish(rf, &strain, M));
  }
}
BENCHMARK(BM_IgtlServerPublish)->Unit(benchmark::kMicrosecond);

} // namespace
