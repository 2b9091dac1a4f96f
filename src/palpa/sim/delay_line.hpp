#pragma once
/// @file
/// A fixed-capacity history of timestamped values, for the simulated links
/// that deliver data late (fault injection: haptic_delay, robot_lag). push()
/// and at_or_before() are real-time safe; the storage is allocated once.

#include <cstddef>
#include <vector>

namespace palpa::sim {

template <class T>
class DelayLine {
public:
  explicit DelayLine(std::size_t capacity = 0) : items_(capacity) {}

  void clear() noexcept { count_ = 0; }
  /// Appends a value taken at t_s (times must not decrease); the oldest is
  /// dropped when full.
  void push(double t_s, const T& value) noexcept {
    if (items_.empty()) {
      return;
    }
    items_[head_] = {t_s, value};
    head_ = (head_ + 1) % items_.size();
    count_ = count_ < items_.size() ? count_ + 1 : count_;
  }
  /// The newest value taken at or before t_s; nullptr if there is none (too
  /// old for the capacity, or nothing pushed yet).
  [[nodiscard]] const T* at_or_before(double t_s) const noexcept {
    for (std::size_t i = 0; i < count_; ++i) {
      const Item& it = items_[(head_ + items_.size() - 1 - i) % items_.size()];
      if (it.t_s <= t_s) {
        return &it.value;
      }
    }
    return nullptr;
  }
  [[nodiscard]] std::size_t size() const noexcept { return count_; }
  [[nodiscard]] std::size_t capacity() const noexcept { return items_.size(); }

private:
  struct Item {
    double t_s = 0.0;
    T value{};
  };
  std::vector<Item> items_;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
};

} // namespace palpa::sim
