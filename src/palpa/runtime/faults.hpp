#pragma once
/// @file
/// Fault injection schedule (scenario `faults:` list, or `palpa sim --fault
/// NAME:START:DURATION[:MAGNITUDE]`). Each entry is active on
/// [start_s, start_s + duration_s); the magnitude is in the fault's SI unit
/// where it has one (force_spike N, force_bias_drift N/s, haptic_delay s,
/// robot_lag s, control_stall s) and must be absent or is ignored otherwise.
/// Parsing allocates and throws (configure time); active() is real-time
/// safe (a scan over the few entries).
///
/// What each fault does inside the simulated backends (sim/simulated_*.hpp),
/// while it is active, and nothing once its window has passed:
///   force_dropout     the sensor delivers no new sample (the last one ages)
///   force_spike       the reading is M N higher than the truth (compression)
///   force_bias_drift  the reading falls M N/s below the truth from start_s:
///                     the dangerous sign, the controller presses harder
///   force_nan         every reading is NaN
///   haptic_dropout    the haptic device delivers no new sample
///   haptic_delay      the haptic samples arrive M s late (stamped when taken)
///   rf_dropout        the scanner delivers no frame
///   rf_corrupt        every frame is uncorrelated noise (a broken link)
///   robot_lag         robot states and commands both travel M s late
///   control_stall     the control thread is blocked for M s, runs one tick,
///                     is blocked again, ... until the window ends (one stall:
///                     duration M); the world, the robot's own command
///                     watchdog and the logger go on

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace palpa::runtime {

enum class FaultType : std::uint8_t {
  force_dropout,
  force_spike,
  force_bias_drift,
  force_nan,
  haptic_dropout,
  haptic_delay,
  rf_dropout,
  rf_corrupt,
  robot_lag,
  control_stall,
};

[[nodiscard]] std::string_view to_string(FaultType t) noexcept;
/// Whether the type takes a magnitude, and its unit ("" when it has none).
[[nodiscard]] std::string_view magnitude_unit(FaultType t) noexcept;

struct FaultSpec {
  FaultType type = FaultType::force_dropout;
  double start_s = 0.0;
  double duration_s = 0.0;
  double magnitude = 0.0;
};

/// Parses "NAME:START:DURATION[:MAGNITUDE]". Throws std::invalid_argument
/// naming the part at fault and what is allowed.
[[nodiscard]] FaultSpec parse_fault(const std::string& text);

/// Checks one entry's values (also used for YAML entries); `where` prefixes
/// the message (e.g. "scenario.yaml: faults[2]").
void validate_fault(const FaultSpec& f, const std::string& where);

/// Upper bound of the delay-like magnitudes (haptic_delay, robot_lag), s: the
/// simulated links buffer this much history, allocated at configure time.
inline constexpr double kMaxFaultDelay_s = 1.0;

/// The active fault types at one instant, one bit per FaultType.
using FaultMask = std::uint16_t;
[[nodiscard]] constexpr FaultMask bit(FaultType t) noexcept {
  return static_cast<FaultMask>(1U << static_cast<unsigned>(t));
}
/// "force_spike+rf_dropout" (FaultType order), "" for none.
[[nodiscard]] std::string to_string(FaultMask m);

class FaultSchedule {
public:
  FaultSchedule() = default;
  explicit FaultSchedule(std::vector<FaultSpec> faults) : faults_(std::move(faults)) {}

  /// The first entry of `type` active at t, or nullptr. Real-time safe.
  [[nodiscard]] const FaultSpec* active(FaultType type, double t_s) const noexcept;
  /// Every type active at t. Real-time safe.
  [[nodiscard]] FaultMask active_mask(double t_s) const noexcept;
  [[nodiscard]] const std::vector<FaultSpec>& entries() const noexcept { return faults_; }

private:
  std::vector<FaultSpec> faults_;
};

} // namespace palpa::runtime
