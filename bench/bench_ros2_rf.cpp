// RF frames over DDS (issue 14 bar), beside bench_igtl's OpenIGTLink figures:
// 128 x 5120 int16 RF frames at 40 Hz as sensor_msgs/Image "16SC1" from a
// ROS 2 scanner driver's side (the independent Fast DDS peer of the tests,
// hand-written Image type, writing on its own thread) to palpa's
// Ros2Scanner (transport/ros2/scanner.hpp), the consumer polling latest()
// every 0.5 ms as the runtime's loop would; loopback, multicast off, DDS
// domain 209. One iteration = one stream of Args[0] frames; Args[1]: QoS
// 0 = sensor data (best effort, keep last 5: what ROS 2 image drivers
// offer), 1 = reliable (keep last 10); Args[2]: DomainParams::
// realtime_priority of palpa's side (0: off; 70: Cyclone's receive and
// delivery threads SCHED_FIFO 70, the sender's side then FIFO 80 too, as a
// driver's real-time thread would be).
//
// Counters (per stream), as bench_igtl's:
//   frames_sent, frames_lost (sent - taken by the scanner; the bar is 0),
//   consumer_missed (sent - frames latest() returned), faults,
//   first_unseen / last_unseen: the numbers of the first and the last frame
//     latest() never returned (-1: none),
//   first_seen: the number of the first frame latest() returned,
//   frames_lost_in_session: frames after first_seen the scanner never took
//     (frames_lost less the ones before the reliable session started),
//   latency_p50_ms / latency_p99_ms / latency_max_ms: from the header stamp
//     (CLOCK_REALTIME just before the peer's write(), which serialises) to
//     latest() returning the frame;
//   after_send_p50_ms / after_send_p99_ms: from write() returning to latest();
//   sender_cpu_pct: the Fast DDS side's threads (the writing thread and the
//     threads Fast DDS created), receiver_cpu_pct: Cyclone's threads (receive,
//     reassembly, our listener's decode into the frame), in % of one core,
//     from /proc/self/task/*/stat, the sides told apart by thread name.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include "fastdds_peer.hpp"
#include "palpa/transport/ros2/scanner.hpp"

namespace r2 = palpa::transport::ros2;
namespace fd = palpa::test::fastdds;

namespace {

constexpr int kLines = 128;
constexpr int kSamples = 5120;
constexpr double kRateHz = 40.0;
constexpr int kDomain = 209;
constexpr const char* kSenderName = "rf_sender"; // the Fast DDS side's threads

double realtime_s() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double quantile(std::vector<double> v, double q) {
  if (v.empty()) {
    return 0.0;
  }
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

// CPU seconds per thread of this process, keyed by tid, with the thread's name.
struct ThreadCpu {
  std::string name;
  double cpu_s = 0.0;
};
std::map<int, ThreadCpu> thread_cpu() {
  std::map<int, ThreadCpu> out;
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream in(e.path() / "stat");
    std::string line;
    std::getline(in, line);
    const auto open = line.find('(');
    const auto close = line.rfind(')');
    if (open == std::string::npos || close == std::string::npos) {
      continue;
    }
    std::istringstream rest(line.substr(close + 2));
    std::string field;
    unsigned long utime = 0, stime = 0;
    for (int i = 3; i <= 15 && rest >> field; ++i) {
      if (i == 14) {
        utime = std::stoul(field);
      } else if (i == 15) {
        stime = std::stoul(field);
      }
    }
    out[std::stoi(e.path().filename().string())] = {line.substr(open + 1, close - open - 1),
                                                    static_cast<double>(utime + stime) / tick};
  }
  return out;
}
// CPU used since `before` by threads whose name is (or is not) kSenderName.
double side_cpu(const std::map<int, ThreadCpu>& before, const std::map<int, ThreadCpu>& after, bool sender,
                int exclude_tid) {
  double s = 0.0;
  for (const auto& [tid, t] : after) {
    if (tid == exclude_tid || (t.name == kSenderName) != sender) {
      continue;
    }
    const auto b = before.find(tid);
    s += t.cpu_s - (b != before.end() ? b->second.cpu_s : 0.0);
  }
  return s;
}

void BM_Ros2RfStream(benchmark::State& state) {
  const int frames = static_cast<int>(state.range(0));
  const bool reliable = state.range(1) != 0;
  const int rt_priority = static_cast<int>(state.range(2));
  for (auto _ : state) {
    r2::DomainParams dp;
    dp.domain_id = kDomain;
    dp.range = r2::DiscoveryRange::localhost;
    dp.realtime_priority = rt_priority;
    if (const char* uri = std::getenv("CYCLONEDDS_URI"); uri != nullptr) { // NOLINT(concurrency-mt-unsafe)
      dp.cyclonedds_uri = uri;
    }
    char main_name[16] = {};
    pthread_getname_np(pthread_self(), main_name, sizeof main_name);
    const r2::Participant palpa(dp);
    r2::Ros2ScannerParams sp;
    sp.topic = "/us/rf";
    sp.lines = kLines;
    sp.samples = kSamples;
    sp.qos = reliable ? r2::QosProfile::reliable : r2::QosProfile::sensor_data;
    r2::Ros2Scanner scanner(palpa, sp, [](const std::string&) {});
    scanner.configure();
    scanner.activate();
    // The Fast DDS participant's threads inherit the creating thread's name.
    pthread_setname_np(pthread_self(), kSenderName);
    // With real time on, the Fast DDS side's threads inherit FIFO 80 from here.
    sched_param sched{};
    sched.sched_priority = 80;
    const bool sender_fifo =
        rt_priority > 0 && pthread_setschedparam(pthread_self(), SCHED_FIFO, &sched) == 0;
    auto peer = std::make_unique<fd::Peer>(kDomain);
    auto& out = peer->advertise<fd::Image>(
        "rt/us/rf", "sensor_msgs::msg::dds_::Image_",
        reliable ? fd::Reliability::reliable : fd::Reliability::best_effort, reliable ? 10 : 5);
    pthread_setname_np(pthread_self(), main_name);
    if (sender_fifo) {
      sched.sched_priority = 0;
      pthread_setschedparam(pthread_self(), SCHED_OTHER, &sched);
    }
    for (int i = 0; scanner.matched() < 1 || out.matched() < 1; ++i) {
      if (i == 1000) {
        state.SkipWithError("no match between the Fast DDS sender and the scanner");
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500)); // let discovery settle

    fd::Image im;
    im.header.frame_id = "us_probe";
    im.height = kLines;
    im.width = kSamples;
    im.encoding = "16SC1";
    im.step = 2 * kSamples;
    im.data.resize(static_cast<std::size_t>(im.step) * kLines);
    std::mt19937 rng(1);
    std::uniform_int_distribution<int> d(-2000, 2000);
    for (std::size_t k = 0; k < im.data.size(); k += 2) {
      const auto v = static_cast<std::uint16_t>(d(rng));
      im.data[k] = static_cast<std::uint8_t>(v & 0xFFU);
      im.data[k + 1] = static_cast<std::uint8_t>(v >> 8U);
    }
    std::vector<double> sent_s(static_cast<std::size_t>(frames), 0.0), got_s(sent_s);
    std::atomic<bool> done{false};
    double writer_cpu = 0.0; // the writing thread's own (it is gone when /proc is read again)
    const auto cpu0 = thread_cpu();
    const auto t0 = std::chrono::steady_clock::now();
    std::thread sender([&] {
      pthread_setname_np(pthread_self(), kSenderName);
      if (sender_fifo) {
        sched_param fifo{};
        fifo.sched_priority = 80;
        pthread_setschedparam(pthread_self(), SCHED_FIFO, &fifo);
      }
      timespec c0{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
      for (int k = 0; k < frames; ++k) {
        std::this_thread::sleep_until(t0 + std::chrono::duration<double>(k / kRateHz));
        im.data[0] = static_cast<std::uint8_t>(k & 0xFF); // the frame's number, first sample
        im.data[1] = static_cast<std::uint8_t>(k >> 8);
        const double t = realtime_s();
        const double sec = std::floor(t);
        im.header.sec = static_cast<std::int32_t>(sec);
        im.header.nanosec = static_cast<std::uint32_t>((t - sec) * 1e9);
        (void)out.write(im);
        sent_s[static_cast<std::size_t>(k)] = realtime_s();
      }
      timespec c1{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
      writer_cpu =
          static_cast<double>(c1.tv_sec - c0.tv_sec) + 1e-9 * static_cast<double>(c1.tv_nsec - c0.tv_nsec);
      done.store(true);
    });
    palpa::io::RfFrame frame = scanner.frame_template();
    std::vector<double> latency_ms;
    latency_ms.reserve(static_cast<std::size_t>(frames));
    std::uint64_t last = 0;
    const auto deadline = t0 + std::chrono::duration<double>(frames / kRateHz + 2.0);
    while (std::chrono::steady_clock::now() < deadline) {
      if (scanner.latest(0.0, last, frame) == palpa::hw::Status::ok) {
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
    const auto cpu1 = thread_cpu();
    const int main_tid = static_cast<int>(gettid());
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
    // Which frames the consumer never saw: the first one and the last one
    // (-1: none), to tell a frame lost at the stream's start or end from one
    // lost in its middle.
    int first_unseen = -1, last_unseen = -1;
    for (std::size_t k = 0; k < got_s.size(); ++k) {
      if (!(got_s[k] > 0.0)) {
        last_unseen = static_cast<int>(k);
        first_unseen = first_unseen < 0 ? last_unseen : first_unseen;
      }
    }
    // The first frame latest() returned: a reliable session with Cyclone
    // starts at the writer's first heartbeat it processes (README, "RF
    // frames over DDS"), so frames written before it may never arrive;
    // frames_lost_in_session counts only those lost after it.
    const auto seen = std::find_if(got_s.begin(), got_s.end(), [](double t) { return t > 0.0; });
    const int first_seen = seen == got_s.end() ? -1 : static_cast<int>(seen - got_s.begin());
    state.counters["first_unseen"] = first_unseen;
    state.counters["first_seen"] = first_seen;
    state.counters["frames_lost_in_session"] =
        first_seen < 0
            ? static_cast<double>(frames)
            : std::max(0.0, static_cast<double>(frames - first_seen) - static_cast<double>(stats.frames));
    state.counters["last_unseen"] = last_unseen;
    state.counters["after_send_p50_ms"] = quantile(after_send_ms, 0.5);
    state.counters["after_send_p99_ms"] = quantile(after_send_ms, 0.99);
    state.counters["sender_cpu_pct"] = 100.0 * (writer_cpu + side_cpu(cpu0, cpu1, true, main_tid)) / wall;
    state.counters["receiver_cpu_pct"] = 100.0 * side_cpu(cpu0, cpu1, false, main_tid) / wall;
    state.counters["reliable"] = reliable ? 1.0 : 0.0;
    state.counters["realtime"] = palpa.realtime_granted() && sender_fifo ? 1.0 : 0.0;
    peer.reset();
  }
}
BENCHMARK(BM_Ros2RfStream)
    ->Args({200, 0, 0})
    ->Args({200, 1, 0})
    ->Args({200, 0, 70})
    ->Args({200, 1, 70})
    ->Iterations(1)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

} // namespace
