// Fuzzes the session scenario loader (runtime::load_session_config, which
// also reads the world sections through sim::parse_scenario).
//
// Input: the YAML file's text, then optionally a NUL byte and `--set`
// overrides, one `key.path=value` per line (each through
// runtime::parse_override first). The file is written as scenario.yaml into
// this process's scratch folder. Safety: the loader only resolves
// `robot.urdf` (against the scenario's folder, i.e. the scratch folder) and
// never opens it, and it reads no other file, so a path in the input cannot
// make the harness touch anything outside the scratch folder.
// Checked:
// - the only exceptions are io::ConfigError (and std::invalid_argument, the
//   loader's documented second type), with a non-empty message; a
//   ConfigError from the loader names the scenario file;
// - an accepted configuration passes its own validate() again and has the
//   URDF path set (the loader requires one).
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fuzz_support.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/runtime/session_config.hpp"

namespace {

using namespace palpa;
namespace fs = std::filesystem;
constexpr const char* kName = "fuzz_scenario";

void check(const fs::path& file, std::string_view override_text) {
  std::vector<runtime::Override> overrides;
  std::size_t b = 0;
  while (b < override_text.size()) {
    std::size_t e = override_text.find('\n', b);
    if (e == std::string_view::npos) {
      e = override_text.size();
    }
    const std::string line(override_text.substr(b, e - b));
    b = e + 1;
    try {
      overrides.push_back(runtime::parse_override(line));
    } catch (const io::ConfigError& err) {
      if (std::string(err.what()).rfind("override '", 0) != 0) {
        fuzz::finding(kName, std::string("parse_override message does not quote the text: ") + err.what());
      }
      return; // the CLI stops at the first bad --set
    }
  }
  runtime::SessionConfig c;
  try {
    c = runtime::load_session_config(file, overrides);
  } catch (const io::ConfigError& e) {
    const std::string msg = e.what();
    if (msg.find(file.string()) == std::string::npos && msg.rfind("override '", 0) != 0) {
      fuzz::finding(kName, "ConfigError does not name the file: " + msg);
    }
    fuzz::note(kName, msg);
    return;
  } catch (const std::invalid_argument& e) {
    if (std::string(e.what()).empty()) {
      fuzz::finding(kName, "std::invalid_argument with an empty message");
    }
    fuzz::note(kName, e.what());
    return;
  }
  if (c.product.robot.urdf.empty()) {
    fuzz::finding(kName, "accepted a configuration without robot.urdf");
  }
  try {
    c.validate();
  } catch (const io::ConfigError& e) {
    fuzz::finding(kName, std::string("an accepted configuration fails validate(): ") + e.what());
  }
  fuzz::note(kName, "accepted");
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const fs::path& dir = fuzz::scratch_dir(kName);
  // (no structured binding: clang 14 cannot capture one in a lambda)
  const auto parts = fuzz::split_at_nul(data, size);
  const std::string_view yaml = parts.first;
  const std::string_view overrides = parts.second;
  const fs::path file = dir / "scenario.yaml";
  fuzz::write_file(file, yaml);
  fuzz::guarded(kName, [&] { check(file, overrides); });
  return 0;
}
