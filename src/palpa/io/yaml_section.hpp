#pragma once
/// @file
/// Checked reading of YAML configuration files (yaml-cpp): one mapping at a
/// time, with its dotted key prefix, rejecting unknown keys, every value
/// range-checked. A bad value throws ConfigError naming the file, the key,
/// the value and what is allowed (DESIGN.md, "Errors"); an absent key leaves
/// the caller's default untouched. Configure-time only (allocates, throws).

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <yaml-cpp/yaml.h>

namespace palpa::io {

class ConfigError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

/// Throws ConfigError "<source>: key '<key>' = <value>: expected <allowed>".
[[noreturn]] void config_fail(const std::string& source, const std::string& key, const std::string& value,
                              const std::string& allowed);
/// A node as text for error messages (flow style for collections).
[[nodiscard]] std::string show(const YAML::Node& n);
/// Parses YAML text; throws ConfigError naming `source` on a syntax error.
[[nodiscard]] YAML::Node load_yaml(const std::string& text, const std::string& source);
/// Reads a whole text file; throws ConfigError naming it.
[[nodiscard]] std::string read_text_file(const std::filesystem::path& file, const char* what);

/// One YAML mapping with its dotted key prefix.
class YamlSection {
public:
  /// Throws if `node` is present but not a mapping, or holds a key not in `keys`.
  YamlSection(const YAML::Node& node, std::string source, std::string prefix,
              std::initializer_list<const char*> keys);
  YamlSection(const YAML::Node& node, std::string source, std::string prefix,
              const std::vector<std::string>& keys);

  [[nodiscard]] std::string key(const std::string& name) const;
  /// The child node (undefined if absent; never inserts).
  [[nodiscard]] YAML::Node child(const char* name) const;
  [[nodiscard]] bool has(const char* name) const { return static_cast<bool>(child(name)); }
  [[nodiscard]] const std::string& source() const { return source_; }
  [[nodiscard]] const std::string& prefix() const { return prefix_; }
  /// A sub-section (absent: an empty one).
  [[nodiscard]] YamlSection section(const char* name, std::initializer_list<const char*> keys) const;

  /// A real in [lo, hi] (or (lo, hi] if lo_open).
  void real(const char* name, double& out, double lo, double hi, bool lo_open = false) const;
  void integer(const char* name, int& out, int lo, int hi) const;
  void seed(const char* name, std::uint64_t& out) const;
  void boolean(const char* name, bool& out) const;
  void text(const char* name, std::string& out) const;
  /// A list of 3 reals, each in [lo, hi] (or (lo, hi]).
  void vec3(const char* name, Eigen::Vector3d& out, double lo, double hi, bool lo_open = false) const;
  /// A list of reals of length in [min_size, max_size], each in [lo, hi].
  void reals(const char* name, std::vector<double>& out, std::size_t min_size, std::size_t max_size,
             double lo, double hi) const;
  /// One of `choices`; returns its index (out untouched if absent).
  void choice(const char* name, int& out, std::initializer_list<const char*> choices) const;
  /// A params struct's own check (`p.validate()`, which throws
  /// std::invalid_argument naming its field), as a ConfigError naming this
  /// section's file.
  template <class Params>
  void validate(const Params& p) const {
    try {
      p.validate();
    } catch (const std::invalid_argument& e) {
      throw ConfigError(source_ + ": " + e.what());
    }
  }

private:
  void check_keys(const std::vector<std::string>& keys) const;
  YAML::Node node_;
  std::string source_;
  std::string prefix_;
};

} // namespace palpa::io
