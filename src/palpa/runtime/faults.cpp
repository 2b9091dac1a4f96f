#include "palpa/runtime/faults.hpp"

#include <array>
#include <charconv>
#include <cmath>
#include <stdexcept>

namespace palpa::runtime {
namespace {
constexpr std::array<FaultType, 10> kAll = {
    FaultType::force_dropout,  FaultType::force_spike,  FaultType::force_bias_drift, FaultType::force_nan,
    FaultType::haptic_dropout, FaultType::haptic_delay, FaultType::rf_dropout,       FaultType::rf_corrupt,
    FaultType::robot_lag,      FaultType::control_stall};

std::string all_names() {
  std::string s;
  for (const auto t : kAll) {
    s += (s.empty() ? "" : ", ") + std::string(to_string(t));
  }
  return s;
}

double number(const std::string& text, const std::string& part, const std::string& whole) {
  double v = 0.0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || r.ec != std::errc{} || r.ptr != text.data() + text.size() || !std::isfinite(v)) {
    throw std::invalid_argument("fault '" + whole + "': " + part + " '" + text + "' is not a number");
  }
  return v;
}
} // namespace

std::string_view to_string(FaultType t) noexcept {
  switch (t) {
  case FaultType::force_dropout: return "force_dropout";
  case FaultType::force_spike: return "force_spike";
  case FaultType::force_bias_drift: return "force_bias_drift";
  case FaultType::force_nan: return "force_nan";
  case FaultType::haptic_dropout: return "haptic_dropout";
  case FaultType::haptic_delay: return "haptic_delay";
  case FaultType::rf_dropout: return "rf_dropout";
  case FaultType::rf_corrupt: return "rf_corrupt";
  case FaultType::robot_lag: return "robot_lag";
  case FaultType::control_stall: return "control_stall";
  }
  return "unknown";
}

std::string_view magnitude_unit(FaultType t) noexcept {
  switch (t) {
  case FaultType::force_spike: return "N";
  case FaultType::force_bias_drift: return "N/s";
  case FaultType::haptic_delay:
  case FaultType::robot_lag:
  case FaultType::control_stall: return "s";
  default: return "";
  }
}

void validate_fault(const FaultSpec& f, const std::string& where) {
  if (!(std::isfinite(f.start_s) && f.start_s >= 0.0)) {
    throw std::invalid_argument(where + ": start_s = " + std::to_string(f.start_s) +
                                ": expected a time >= 0 s");
  }
  if (!(std::isfinite(f.duration_s) && f.duration_s > 0.0)) {
    throw std::invalid_argument(where + ": duration_s = " + std::to_string(f.duration_s) +
                                ": expected a duration > 0 s");
  }
  const auto unit = magnitude_unit(f.type);
  if (!unit.empty() && !(std::isfinite(f.magnitude) && f.magnitude > 0.0)) {
    throw std::invalid_argument(where + ": " + std::string(to_string(f.type)) + " needs a magnitude > 0 " +
                                std::string(unit) + ", got " + std::to_string(f.magnitude));
  }
  if ((f.type == FaultType::haptic_delay || f.type == FaultType::robot_lag) &&
      f.magnitude > kMaxFaultDelay_s) {
    throw std::invalid_argument(where + ": " + std::string(to_string(f.type)) + " magnitude " +
                                std::to_string(f.magnitude) + " s: expected at most " +
                                std::to_string(kMaxFaultDelay_s) + " s");
  }
}

FaultSpec parse_fault(const std::string& text) {
  std::vector<std::string> parts;
  std::size_t b = 0;
  for (std::size_t i = 0; i <= text.size(); ++i) {
    if (i == text.size() || text[i] == ':') {
      parts.push_back(text.substr(b, i - b));
      b = i + 1;
    }
  }
  if (parts.size() < 3 || parts.size() > 4) {
    throw std::invalid_argument("fault '" + text + "': expected NAME:START:DURATION[:MAGNITUDE]");
  }
  FaultSpec f;
  bool known = false;
  for (const auto t : kAll) {
    if (parts[0] == to_string(t)) {
      f.type = t;
      known = true;
    }
  }
  if (!known) {
    throw std::invalid_argument("fault '" + text + "': unknown name '" + parts[0] + "', expected one of " +
                                all_names());
  }
  f.start_s = number(parts[1], "START", text);
  f.duration_s = number(parts[2], "DURATION", text);
  if (parts.size() == 4) {
    f.magnitude = number(parts[3], "MAGNITUDE", text);
  }
  validate_fault(f, "fault '" + text + "'");
  return f;
}

std::string to_string(FaultMask m) {
  std::string s;
  for (const auto t : kAll) {
    if ((m & bit(t)) != 0) {
      if (!s.empty()) {
        s += '+';
      }
      s += to_string(t);
    }
  }
  return s;
}

FaultMask FaultSchedule::active_mask(double t_s) const noexcept {
  FaultMask m = 0;
  for (const auto& f : faults_) {
    if (t_s >= f.start_s && t_s < f.start_s + f.duration_s) {
      m = static_cast<FaultMask>(m | bit(f.type));
    }
  }
  return m;
}

const FaultSpec* FaultSchedule::active(FaultType type, double t_s) const noexcept {
  for (const auto& f : faults_) {
    if (f.type == type && t_s >= f.start_s && t_s < f.start_s + f.duration_s) {
      return &f;
    }
  }
  return nullptr;
}

} // namespace palpa::runtime
