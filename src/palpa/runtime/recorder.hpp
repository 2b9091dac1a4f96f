#pragma once
/// @file
/// Streaming telemetry recorder: the control thread pushes SessionTelemetry
/// rows into a bounded SPSC ring (util::SpscRing); a writer thread of the
/// recorder pops them, formats them with write_session_row() (the one CSV
/// form, telemetry.hpp) and writes them as they come. Memory is the ring's,
/// fixed at construction, whatever the duration.
///
/// push() is real-time safe: noexcept, no allocation, no lock, no system
/// call, never waits. A row that does not fit (the writer has fallen
/// `queue_rows` rows behind: a stalled disk) is dropped and counted
/// (dropped()); the rows that are written keep their order.
///
/// The constructor allocates, writes the header line and starts the writer
/// (configure time: may throw). close() drains the ring, joins the writer,
/// flushes, and throws std::runtime_error naming the file if a write
/// failed. The destructor closes without throwing.

#include <atomic>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <memory>
#include <ostream>
#include <string>
#include <thread>

#include "palpa/runtime/telemetry.hpp"
#include "palpa/util/spsc_ring.hpp"

namespace palpa::runtime {

struct RecorderParams {
  std::size_t queue_rows = 16384; ///< ring capacity, rows (a power of two); 16 s at 1 kHz logging
  double idle_sleep_s = 0.002;    ///< writer's pause when the ring is empty, s
  double flush_period_s = 0.5;    ///< the file is flushed at least this often while rows come, s

  void validate() const; ///< throws std::invalid_argument naming the key
};

class TelemetryRecorder final {
public:
  /// Records into `os` (the caller's; it must outlive the recorder). `name`
  /// names the destination in errors.
  TelemetryRecorder(std::ostream& os, std::string name, const RecorderParams& p = {});
  /// Creates (truncates) and owns `file`.
  explicit TelemetryRecorder(const std::filesystem::path& file, const RecorderParams& p = {});
  TelemetryRecorder(const TelemetryRecorder&) = delete;
  TelemetryRecorder& operator=(const TelemetryRecorder&) = delete;
  TelemetryRecorder(TelemetryRecorder&&) = delete;
  TelemetryRecorder& operator=(TelemetryRecorder&&) = delete;
  ~TelemetryRecorder();

  /// Producer (one thread). Queues a copy of `row`; false, counting it in
  /// dropped(), when the ring is full. Real-time safe.
  bool push(const SessionTelemetry& row) noexcept;

  /// Producer, for a loop that runs on no clock (a lock-step simulation):
  /// waits (sleeps 50 us at a time, counted in waits()) until the row fits,
  /// so that nothing is dropped. Not real-time safe. False only after close().
  bool push_or_wait(const SessionTelemetry& row) noexcept;
  /// Times push_or_wait() found the ring full and waited.
  [[nodiscard]] long waits() const noexcept { return waits_.load(std::memory_order_relaxed); }

  /// Drains, stops the writer, flushes. Idempotent; push() after close() drops.
  void close();

  [[nodiscard]] long pushed() const noexcept { return pushed_.load(std::memory_order_relaxed); }
  [[nodiscard]] long dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  /// Rows written so far (by the writer thread).
  [[nodiscard]] long written() const noexcept { return written_.load(std::memory_order_relaxed); }
  /// The most rows that waited in the ring at once.
  [[nodiscard]] std::size_t high_water_rows() const noexcept {
    return high_water_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::size_t capacity() const noexcept { return ring_.capacity(); }
  [[nodiscard]] const std::string& name() const noexcept { return name_; }

private:
  void start();
  void writer_loop() noexcept;

  RecorderParams p_;
  std::unique_ptr<std::ofstream> owned_;
  std::ostream* os_;
  std::string name_;
  util::SpscRing<SessionTelemetry> ring_;
  std::atomic<bool> quit_{false};
  std::atomic<bool> closed_{false};
  std::atomic<bool> write_failed_{false};
  std::atomic<long> pushed_{0};
  std::atomic<long> dropped_{0};
  std::atomic<long> written_{0};
  std::atomic<long> waits_{0};
  std::atomic<std::size_t> high_water_{0};
  std::thread writer_;
};

} // namespace palpa::runtime
