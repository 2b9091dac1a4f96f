#include "palpa/runtime/recorder.hpp"
#include "palpa/util/require.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace palpa::runtime {

void RecorderParams::validate() const {
  const ParamCheck require("recorder");
  require(queue_rows >= 2 && (queue_rows & (queue_rows - 1)) == 0, "queue_rows",
          static_cast<double>(queue_rows), "a power of two >= 2");
  require(std::isfinite(idle_sleep_s) && idle_sleep_s > 0.0 && idle_sleep_s <= 0.1, "idle_sleep_s",
          idle_sleep_s, "a pause in (0, 0.1] s");
  require(std::isfinite(flush_period_s) && flush_period_s > 0.0, "flush_period_s", flush_period_s, "> 0 s");
}

namespace {
const RecorderParams& validated(const RecorderParams& p) {
  p.validate();
  return p;
}
} // namespace

TelemetryRecorder::TelemetryRecorder(std::ostream& os, std::string name, const RecorderParams& p)
    : p_(validated(p)), os_(&os), name_(std::move(name)), ring_(p.queue_rows) {
  start();
}

TelemetryRecorder::TelemetryRecorder(const std::filesystem::path& file, const RecorderParams& p)
    : p_(validated(p)), owned_(std::make_unique<std::ofstream>(file, std::ios::binary | std::ios::trunc)),
      os_(owned_.get()), name_(file.string()), ring_(p.queue_rows) {
  if (!*owned_) {
    throw std::runtime_error("cannot create '" + name_ + "'");
  }
  start();
}

void TelemetryRecorder::start() {
  write_session_header(*os_);
  *os_ << '\n';
  if (!*os_) {
    throw std::runtime_error("cannot write '" + name_ + "'");
  }
  writer_ = std::thread([this] { writer_loop(); });
}

TelemetryRecorder::~TelemetryRecorder() {
  try {
    close();
  } catch (...) { // NOLINT(bugprone-empty-catch): a destructor does not throw; close() reports
  }
}

bool TelemetryRecorder::push(const SessionTelemetry& row) noexcept {
  pushed_.fetch_add(1, std::memory_order_relaxed);
  if (closed_.load(std::memory_order_relaxed) || !ring_.try_push(row)) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  const std::size_t queued = ring_.size();
  if (queued > high_water_.load(std::memory_order_relaxed)) {
    high_water_.store(queued, std::memory_order_relaxed); // the producer is the only writer
  }
  return true;
}

bool TelemetryRecorder::push_or_wait(const SessionTelemetry& row) noexcept {
  pushed_.fetch_add(1, std::memory_order_relaxed);
  while (!closed_.load(std::memory_order_relaxed)) {
    if (ring_.try_push(row)) {
      const std::size_t queued = ring_.size();
      if (queued > high_water_.load(std::memory_order_relaxed)) {
        high_water_.store(queued, std::memory_order_relaxed);
      }
      return true;
    }
    waits_.fetch_add(1, std::memory_order_relaxed);
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void TelemetryRecorder::writer_loop() noexcept {
  using Clock = std::chrono::steady_clock;
  const auto idle = std::chrono::duration<double>(p_.idle_sleep_s);
  const auto flush_every = std::chrono::duration<double>(p_.flush_period_s);
  auto last_flush = Clock::now();
  bool unflushed = false;
  SessionTelemetry row;
  for (;;) {
    // Read quit_ before draining: a row pushed before close() is in the ring
    // by the time quit_ is seen (close() stores it after the last push).
    const bool quitting = quit_.load(std::memory_order_acquire);
    bool any = false;
    while (ring_.try_pop(row)) {
      any = true;
      if (!write_failed_.load(std::memory_order_relaxed)) {
        write_session_row(*os_, row);
        os_->put('\n');
        if (!*os_) {
          write_failed_.store(true, std::memory_order_relaxed);
        } else {
          written_.fetch_add(1, std::memory_order_relaxed);
        }
      }
    }
    unflushed = unflushed || any;
    if (unflushed && Clock::now() - last_flush >= flush_every) {
      os_->flush();
      last_flush = Clock::now();
      unflushed = false;
    }
    if (quitting) {
      break;
    }
    if (!any) {
      std::this_thread::sleep_for(idle);
    }
  }
  os_->flush();
  if (!*os_) {
    write_failed_.store(true, std::memory_order_relaxed);
  }
}

void TelemetryRecorder::close() {
  if (closed_.exchange(true)) {
    return;
  }
  quit_.store(true, std::memory_order_release);
  if (writer_.joinable()) {
    writer_.join();
  }
  if (owned_) {
    owned_->close();
    if (!*owned_) {
      write_failed_.store(true, std::memory_order_relaxed);
    }
  }
  if (write_failed_.load(std::memory_order_relaxed)) {
    throw std::runtime_error("cannot write '" + name_ + "'");
  }
}

} // namespace palpa::runtime
