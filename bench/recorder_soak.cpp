// Soak test of the streaming telemetry recorder (runtime::TelemetryRecorder):
// pushes the rows of a long session as fast as the writer takes them and
// prints the process RSS (VmRSS, /proc/self/status) at the start, along the
// way and at the end. Not a Google Benchmark: a memory measurement.
//
//   recorder_soak [--hours H] [--rate-hz R] [--out FILE]
//
// Defaults: 2 h of 1 kHz rows (7.2 million) to /dev/null. The producer does
// not pace itself: a push that finds the ring full is retried after 100 us
// (counted as "full"), so the run ends with every row written and as fast as
// the formatting allows; the recorder's own drop counter stays 0.
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include <fmt/format.h>

#include "palpa/runtime/recorder.hpp"

namespace {
long rss_kb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      return std::stol(line.substr(6));
    }
  }
  return -1;
}
} // namespace

int main(int argc, char** argv) {
  double hours = 2.0, rate_hz = 1000.0;
  std::string out = "/dev/null";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    if (k == "--hours") {
      hours = std::stod(argv[i + 1]);
    } else if (k == "--rate-hz") {
      rate_hz = std::stod(argv[i + 1]);
    } else if (k == "--out") {
      out = argv[i + 1];
    } else {
      std::cerr << "recorder_soak: unknown option " << k << " (--hours, --rate-hz, --out)\n";
      return 2;
    }
  }
  const auto rows = static_cast<long>(hours * 3600.0 * rate_hz);
  const auto t0 = std::chrono::steady_clock::now();
  const long rss0 = rss_kb();
  long full = 0;
  long peak = rss0;
  {
    palpa::runtime::TelemetryRecorder rec{std::filesystem::path(out)};
    const long rss_open = rss_kb();
    std::cout << fmt::format("recorder_soak: {} rows ({} h at {} Hz) -> {}; RSS start {} kB, recorder open "
                             "{} kB (ring {} rows)\n",
                             rows, hours, rate_hz, out, rss0, rss_open, rec.capacity())
              << std::flush;
    palpa::runtime::SessionTelemetry row;
    row.fault = "";
    row.degraded = "";
    for (long i = 0; i < rows; ++i) {
      const double t = static_cast<double>(i) / rate_hz;
      row.control.t_s = t;
      row.control.mode = palpa::runtime::Mode::palpation;
      row.control.f_des_N = 5.0 + 0.5 * static_cast<double>(i % 100) * 0.01;
      row.control.f_meas_N = row.control.f_des_N + 1e-3 * static_cast<double>(i % 7);
      row.control.probe_pose = {0.1, -0.2, 0.05 + 1e-6 * static_cast<double>(i % 1000), 1, 0, 0, 0};
      row.haptic_on = (i / 1000) % 2 == 0;
      row.frame_id = static_cast<std::uint64_t>(i / 25);
      row.overruns = i / 100000;
      while (!rec.push(row)) {
        ++full;
        std::this_thread::sleep_for(std::chrono::microseconds(100));
      }
      if (i % (rows / 8 + 1) == 0) {
        const long r = rss_kb();
        peak = std::max(peak, r);
        std::cout << fmt::format("  row {:>9}  t = {:7.1f} s  RSS {} kB\n", i, t, r) << std::flush;
      }
    }
    rec.close();
    peak = std::max(peak, rss_kb());
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cout << fmt::format(
        "recorder_soak: written {} rows, dropped {} (recorder count; pushes retried on a "
        "full ring: {}), {:.1f} s wall\n",
        rec.written(), rec.dropped() - full, full, wall);
  }
  std::cout << fmt::format("recorder_soak: RSS end {} kB (start {} kB, peak {} kB)\n", rss_kb(), rss0, peak);
  return 0;
}
