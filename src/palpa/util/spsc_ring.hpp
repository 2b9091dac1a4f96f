#pragma once
/// @file
/// Bounded single-producer single-consumer ring of trivially copyable values
/// (STYLE.md convention 6): one thread pushes, one other thread pops, no
/// lock. The storage is allocated once by the constructor (configure time);
/// try_push() and try_pop() are real-time safe: noexcept, no allocation, no
/// system call, wait-free. A push into a full ring fails and changes nothing
/// (the caller counts it): the producer never waits for the consumer.
///
/// The indices are free-running 64-bit counters (they never wrap in
/// practice); slot = index & (capacity - 1). The producer publishes a slot
/// with a release store of `head_`, the consumer frees it with a release
/// store of `tail_`; each side reads the other's index with acquire.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace palpa::util {

template <class T>
class SpscRing final {
  static_assert(std::is_trivially_copyable_v<T>, "SpscRing holds plain data (copied by value)");

public:
  /// `capacity` values fit at once; it must be a power of two >= 2. Allocates.
  explicit SpscRing(std::size_t capacity) : capacity_(capacity), mask_(capacity - 1) {
    if (capacity < 2 || (capacity & (capacity - 1)) != 0) {
      throw std::invalid_argument("SpscRing: capacity " + std::to_string(capacity) +
                                  " must be a power of two >= 2");
    }
    slots_ = std::make_unique<T[]>(capacity);
  }
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;
  SpscRing(SpscRing&&) = delete;
  SpscRing& operator=(SpscRing&&) = delete;
  ~SpscRing() = default;

  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }

  /// Producer only. False (and no change) when the ring is full.
  [[nodiscard]] bool try_push(const T& v) noexcept {
    const std::uint64_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_cache_ >= capacity_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head - tail_cache_ >= capacity_) {
        return false;
      }
    }
    slots_[head & mask_] = v;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  /// Consumer only. False when the ring is empty.
  [[nodiscard]] bool try_pop(T& out) noexcept {
    const std::uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_cache_) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail == head_cache_) {
        return false;
      }
    }
    out = slots_[tail & mask_];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  /// Values queued now (either thread; a snapshot).
  [[nodiscard]] std::size_t size() const noexcept {
    return static_cast<std::size_t>(head_.load(std::memory_order_acquire) -
                                    tail_.load(std::memory_order_acquire));
  }

private:
  // The two sides' indices on separate cache lines (no false sharing).
  static constexpr std::size_t kLine = 64;
  std::size_t capacity_;
  std::size_t mask_;
  std::unique_ptr<T[]> slots_;
  alignas(kLine) std::atomic<std::uint64_t> head_{0}; ///< next slot to write (producer)
  std::uint64_t tail_cache_ = 0;                      ///< producer's last view of tail_
  alignas(kLine) std::atomic<std::uint64_t> tail_{0}; ///< next slot to read (consumer)
  std::uint64_t head_cache_ = 0;                      ///< consumer's last view of head_
};

} // namespace palpa::util
