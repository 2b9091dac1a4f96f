// Fuzzes the console's client message parser (console::parse_client_message,
// web/PROTOCOL.md): every text a browser could send. Checked:
// - the only exception is console::ProtocolError, with a non-empty message;
// - an accepted message obeys the limits it was parsed against (parameters
//   inside their ranges, handler translation per component and rotation norm
//   inside the handler limits, ROI inside the frame), and the commands that
//   carry an id have one.
#include <cmath>
#include <cstdint>
#include <string>

#include "fuzz_support.hpp"
#include "palpa/console/protocol.hpp"

namespace {

using namespace palpa;
constexpr const char* kName = "fuzz_console_message";

void check(const std::string& text) {
  const console::ProtocolLimits lim{};
  console::ClientMessage m;
  try {
    m = console::parse_client_message(text, lim);
  } catch (const console::ProtocolError& e) {
    if (std::string(e.what()).empty()) {
      fuzz::finding(kName, "a ProtocolError without a message");
    }
    fuzz::note(kName, e.what());
    return;
  }
  using T = console::ClientMessage::Type;
  if ((m.type == T::command || m.type == T::set_params || m.type == T::roi || m.type == T::recording) &&
      !m.id) {
    fuzz::finding(kName, "a command accepted without an id: " + text);
  }
  for (std::size_t i = 0; i < console::kParamCount; ++i) {
    if (const auto& v = m.params[i]; v && !(*v >= lim.params[i].lo && *v <= lim.params[i].hi)) {
      fuzz::finding(kName, "a parameter outside its range accepted: " + text);
    }
  }
  if (m.type == T::handler) {
    double n2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double t = m.handler.translation_m[static_cast<std::size_t>(k)];
      const double r = m.handler.rotation_rad[static_cast<std::size_t>(k)];
      if (!(std::abs(t) <= lim.handler_translation_m) || !std::isfinite(r)) {
        fuzz::finding(kName, "a handler pose outside the limits accepted: " + text);
      }
      n2 += r * r;
    }
    if (std::sqrt(n2) > lim.handler_rotation_rad) {
      fuzz::finding(kName, "a handler rotation above its norm limit accepted: " + text);
    }
  }
  if (m.type == T::roi && !(m.u >= 0.0 && m.u <= lim.lines - 1.0 && m.v >= 0.0 && m.v <= lim.samples - 1.0)) {
    fuzz::finding(kName, "an ROI outside the frame accepted: " + text);
  }
  fuzz::note(kName, "accepted");
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::guarded(kName, [&] { check(text); });
  return 0;
}
