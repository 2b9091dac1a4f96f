#pragma once
/// @file
/// Single-writer single-reader triple buffer (latest value, DESIGN.md
/// "Three loops ... lock-free single-writer buffers"; STYLE.md convention 6).
/// The writer fills `write_buffer()` at leisure and `publish()`es it; the
/// reader's `read()` returns the most recently published slot. Neither side
/// ever waits for the other: one atomic exchange each, no lock, no
/// allocation. The three slots are constructed up front, so a reader never
/// frees memory either. Method: the classic three-slot exchange of the
/// "middle" index with a freshness bit (e.g. Herlihy & Shavit, The Art of
/// Multiprocessor Programming, and the folly/JUCE "latest value" pattern).

#include <array>
#include <atomic>
#include <cstdint>

namespace palpa::util {

template <class T>
class TripleBuffer {
public:
  TripleBuffer() = default;
  /// All three slots start as copies of `init` (e.g. a preallocated frame).
  explicit TripleBuffer(const T& init) : slots_{init, init, init} {}
  TripleBuffer(const TripleBuffer&) = delete;
  TripleBuffer& operator=(const TripleBuffer&) = delete;
  TripleBuffer(TripleBuffer&&) = delete;
  TripleBuffer& operator=(TripleBuffer&&) = delete;
  ~TripleBuffer() = default;

  /// Writer side. The slot the writer owns; its old content is stale.
  [[nodiscard]] T& write_buffer() noexcept { return slots_[back_]; }
  /// Writer side. Makes the write buffer the latest value; wait-free.
  void publish() noexcept {
    const std::uint8_t prev =
        middle_.exchange(static_cast<std::uint8_t>(back_ | fresh_bit), std::memory_order_acq_rel);
    back_ = static_cast<std::uint8_t>(prev & index_mask);
  }
  /// Reader side. The latest published value (or the initial one); wait-free.
  /// The reference stays valid until the next read() from this reader.
  [[nodiscard]] const T& read() noexcept {
    if ((middle_.load(std::memory_order_relaxed) & fresh_bit) != 0) {
      const std::uint8_t prev = middle_.exchange(front_, std::memory_order_acq_rel);
      front_ = static_cast<std::uint8_t>(prev & index_mask);
    }
    return slots_[front_];
  }
  /// Reader side. True if a value newer than the last read() is waiting.
  [[nodiscard]] bool has_new() const noexcept {
    return (middle_.load(std::memory_order_acquire) & fresh_bit) != 0;
  }

private:
  static constexpr std::uint8_t index_mask = 0x3;
  static constexpr std::uint8_t fresh_bit = 0x4;
  static_assert(std::atomic<std::uint8_t>::is_always_lock_free);

  std::array<T, 3> slots_{};
  std::atomic<std::uint8_t> middle_{1};
  std::uint8_t back_ = 0;  // writer-owned
  std::uint8_t front_ = 2; // reader-owned
};

} // namespace palpa::util
