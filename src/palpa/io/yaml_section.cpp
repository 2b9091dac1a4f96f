#include "palpa/io/yaml_section.hpp"

#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

namespace palpa::io {

void config_fail(const std::string& source, const std::string& key, const std::string& value,
                 const std::string& allowed) {
  throw ConfigError(fmt::format("{}: key '{}' = {}: expected {}", source, key, value, allowed));
}

std::string show(const YAML::Node& n) {
  if (!n) {
    return "(absent)";
  }
  if (n.IsScalar()) {
    return n.Scalar();
  }
  YAML::Emitter e;
  e << YAML::Flow << n;
  return e.c_str();
}

YAML::Node load_yaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(fmt::format("{}: not valid YAML: {}", source, e.what()));
  }
}

std::string read_text_file(const std::filesystem::path& file, const char* what) {
  std::ifstream in(file);
  if (!in) {
    throw ConfigError(fmt::format("{}: cannot open the {}", file.string(), what));
  }
  std::stringstream buf;
  buf << in.rdbuf();
  return buf.str();
}

YamlSection::YamlSection(const YAML::Node& node, std::string source, std::string prefix,
                         std::initializer_list<const char*> keys)
    : YamlSection(node, std::move(source), std::move(prefix),
                  std::vector<std::string>(keys.begin(), keys.end())) {}

YamlSection::YamlSection(const YAML::Node& node, std::string source, std::string prefix,
                         const std::vector<std::string>& keys)
    : node_(node), source_(std::move(source)), prefix_(std::move(prefix)) {
  check_keys(keys);
}

void YamlSection::check_keys(const std::vector<std::string>& keys) const {
  if (!node_ || node_.IsNull()) {
    return;
  }
  if (!node_.IsMap()) {
    config_fail(source_, prefix_.empty() ? "(top level)" : prefix_, show(node_), "a mapping");
  }
  for (const auto& kv : node_) {
    if (!kv.first.IsScalar()) { // a list or mapping as a key (`{[a, b]: 1}`, `? [a]`): as<string> would throw
      config_fail(source_, prefix_.empty() ? "(top level)" : prefix_, show(kv.first) + ": " + show(kv.second),
                  "keys that are names, not lists or mappings");
    }
    const auto name = kv.first.as<std::string>();
    bool known = false;
    std::string list;
    for (const auto& k : keys) {
      known = known || name == k;
      list += (list.empty() ? "" : ", ") + k;
    }
    if (!known) {
      config_fail(source_, key(name), show(kv.second), "one of the keys: " + list);
    }
  }
}

std::string YamlSection::key(const std::string& name) const {
  return prefix_.empty() ? name : prefix_ + "." + name;
}

YAML::Node YamlSection::child(const char* name) const {
  // Const access: a non-const operator[] would insert the key as null.
  const YAML::Node& n = node_;
  return n && n.IsMap() ? n[name] : YAML::Node(YAML::NodeType::Undefined);
}

YamlSection YamlSection::section(const char* name, std::initializer_list<const char*> keys) const {
  return YamlSection(child(name), source_, key(name), keys);
}

namespace {
std::string range_text(double lo, double hi, bool lo_open) {
  return fmt::format("{}{}, {}]", lo_open ? "(" : "[", lo, hi);
}
bool in_range(double v, double lo, double hi, bool lo_open) {
  return std::isfinite(v) && v <= hi && v >= lo && !(lo_open && v == lo);
}
} // namespace

void YamlSection::real(const char* name, double& out, double lo, double hi, bool lo_open) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  const std::string allowed = "a number in " + range_text(lo, hi, lo_open);
  double v = 0.0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    config_fail(source_, key(name), show(n), allowed);
  }
  if (!in_range(v, lo, hi, lo_open)) {
    config_fail(source_, key(name), show(n), allowed);
  }
  out = v;
}

void YamlSection::integer(const char* name, int& out, int lo, int hi) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  const std::string allowed = fmt::format("an integer in [{}, {}]", lo, hi);
  long long v = 0;
  try {
    v = n.as<long long>();
  } catch (const YAML::Exception&) {
    config_fail(source_, key(name), show(n), allowed);
  }
  if (v < lo || v > hi) {
    config_fail(source_, key(name), show(n), allowed);
  }
  out = static_cast<int>(v);
}

void YamlSection::seed(const char* name, std::uint64_t& out) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  try {
    // yaml-cpp reads "-1" as a huge unsigned: check the sign on the text.
    if (n.IsScalar() && !n.Scalar().empty() && n.Scalar()[0] == '-') {
      throw YAML::Exception(YAML::Mark(), "negative");
    }
    out = n.as<std::uint64_t>();
  } catch (const YAML::Exception&) {
    config_fail(source_, key(name), show(n), "a non-negative integer");
  }
}

void YamlSection::boolean(const char* name, bool& out) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  try {
    out = n.as<bool>();
  } catch (const YAML::Exception&) {
    config_fail(source_, key(name), show(n), "true or false");
  }
}

void YamlSection::text(const char* name, std::string& out) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  if (!n.IsScalar() || n.Scalar().empty()) {
    config_fail(source_, key(name), show(n), "a non-empty string");
  }
  out = n.Scalar();
}

namespace {
/// The numbers of sequence `n` (any length), each in range; fails with `allowed`.
std::vector<double> numbers(const YamlSection& sec, const char* name, const YAML::Node& n,
                            const std::string& allowed, double lo, double hi, bool lo_open) {
  std::vector<double> v;
  for (std::size_t i = 0; i < n.size(); ++i) {
    double x = 0.0;
    try {
      x = n[i].as<double>();
    } catch (const YAML::Exception&) {
      config_fail(sec.source(), sec.key(name), show(n), allowed);
    }
    if (!in_range(x, lo, hi, lo_open)) {
      config_fail(sec.source(), sec.key(name), show(n), allowed);
    }
    v.push_back(x);
  }
  return v;
}
} // namespace

void YamlSection::vec3(const char* name, Eigen::Vector3d& out, double lo, double hi, bool lo_open) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  const std::string allowed = "a list of 3 numbers in " + range_text(lo, hi, lo_open);
  if (!n.IsSequence() || n.size() != 3) {
    config_fail(source_, key(name), show(n), allowed);
  }
  const std::vector<double> v = numbers(*this, name, n, allowed, lo, hi, lo_open);
  out = Eigen::Vector3d(v[0], v[1], v[2]);
}

void YamlSection::reals(const char* name, std::vector<double>& out, std::size_t min_size,
                        std::size_t max_size, double lo, double hi) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  const std::string allowed =
      min_size == max_size
          ? fmt::format("a list of {} numbers in [{}, {}]", min_size, lo, hi)
          : fmt::format("a list of {} to {} numbers in [{}, {}]", min_size, max_size, lo, hi);
  if (!n.IsSequence() || n.size() < min_size || n.size() > max_size) {
    config_fail(source_, key(name), show(n), allowed);
  }
  out = numbers(*this, name, n, allowed, lo, hi, false);
}

void YamlSection::choice(const char* name, int& out, std::initializer_list<const char*> choices) const {
  const YAML::Node n = child(name);
  if (!n) {
    return;
  }
  std::string list;
  int i = 0;
  for (const char* c : choices) {
    if (n.IsScalar() && n.Scalar() == c) {
      out = i;
      return;
    }
    list += (list.empty() ? "" : ", ") + std::string(c);
    ++i;
  }
  config_fail(source_, key(name), show(n), "one of: " + list);
}

} // namespace palpa::io
