// Fuzzes the `--fault NAME:START:DURATION[:MAGNITUDE]` parser
// (runtime::parse_fault). The input is the command-line text as it is.
// Checked:
// - the only exception is std::invalid_argument, with a message that starts
//   with "fault '" (it quotes the text);
// - an accepted spec obeys validate_fault's rules (finite start >= 0,
//   duration > 0, a positive magnitude where the type has a unit), and the
//   canonical text NAME:START:DURATION:MAGNITUDE, with the shortest exact
//   numbers, parses back to the same spec.
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "fuzz_support.hpp"
#include "palpa/runtime/faults.hpp"

namespace {

using namespace palpa;
constexpr const char* kName = "fuzz_fault_spec";

std::string shortest(double x) {
  std::array<char, 64> buf{};
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), x);
  return {buf.data(), r.ptr};
}

void check(const std::string& text) {
  runtime::FaultSpec f;
  try {
    f = runtime::parse_fault(text);
  } catch (const std::invalid_argument& e) {
    if (std::string(e.what()).rfind("fault '", 0) != 0) {
      fuzz::finding(kName, std::string("message does not quote the text: ") + e.what());
    }
    fuzz::note(kName, e.what());
    return;
  }
  const bool has_unit = !runtime::magnitude_unit(f.type).empty();
  if (!(std::isfinite(f.start_s) && f.start_s >= 0.0) ||
      !(std::isfinite(f.duration_s) && f.duration_s > 0.0) || !std::isfinite(f.magnitude) ||
      (has_unit && !(f.magnitude > 0.0))) {
    fuzz::finding(kName, "accepted a spec outside validate_fault's rules: " + text);
  }
  const std::string canonical = std::string(runtime::to_string(f.type)) + ":" + shortest(f.start_s) + ":" +
                                shortest(f.duration_s) + ":" + shortest(f.magnitude);
  const runtime::FaultSpec g = runtime::parse_fault(canonical); // must not throw
  if (g.type != f.type || g.start_s != f.start_s || g.duration_s != f.duration_s ||
      g.magnitude != f.magnitude) {
    fuzz::finding(kName, "'" + text + "' and its canonical form '" + canonical + "' parse differently");
  }
  fuzz::note(kName, "accepted: " + canonical);
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::guarded(kName, [&] { check(text); });
  return 0;
}
