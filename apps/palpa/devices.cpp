#include "devices.hpp"

#include <functional>
#include <utility>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <yaml-cpp/yaml.h>

#include "palpa/geometry/se3.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/transport/atinetft/sensor.hpp"
#include "palpa/transport/igtl/scanner.hpp"
#include "palpa/transport/ros2/domain.hpp"
#include "palpa/transport/ros2/force_sensor.hpp"
#include "palpa/transport/ros2/haptic.hpp"
#include "palpa/transport/ros2/robot.hpp"
#include "palpa/transport/ros2/scanner.hpp"

namespace palpa::apps {

namespace r2 = transport::ros2;

DeviceSet::DeviceSet() = default;
DeviceSet::~DeviceSet() = default; // the devices before the participant they use (member order)

namespace {

/// What a backend's maker gets: the device's section (without `backend`),
/// the file's folder, the product's setup, the DDS participant on demand.
struct Context {
  const io::YamlSection& section;
  const YAML::Node& node; ///< the section's mapping without `backend`
  std::filesystem::path base_dir;
  const runtime::ProductSetup& product;
  std::function<const r2::Participant&()> participant;
};

/// One backend of a device kind. `make` null: known but refused with `why`.
template <class Device>
struct Backend {
  const char* name = "";
  std::vector<std::string> keys; ///< the backend's own keys (beside `backend`)
  std::unique_ptr<Device> (*make)(const Context&);
  const char* why = "";
};

constexpr const char* kSimRefused =
    "the simulated devices are one coupled world (the scanner images the contact the simulated robot "
    "makes, the sensor measures it) and cannot be mixed with real ones: run it with `palpa sim`, or as a "
    "process of its own with `palpa world` and point ros2/igtl backends here at it";

const std::vector<std::string> kRos2RobotKeys = {
    "joint_states_topic", "joints",          "urdf",
    "base_link",          "tip_link",        "command",
    "velocity_topic",     "twist_topic",     "twist_frame_id",
    "stale_after_s",      "dls_max_damping", "dls_singular_threshold"};
const std::vector<std::string> kRos2ForceKeys = {"topic", "frame_id", "qos", "stale_after_s"};
const std::vector<std::string> kRos2HapticKeys = {"pose_topic",     "buttons_topic", "force_topic",
                                                  "force_frame_id", "force_message", "qos",
                                                  "max_force_N",    "stale_after_s"};
const std::vector<std::string> kAtiNetFtKeys = {
    "host", "port", "counts_per_force", "counts_per_torque", "stale_after_s", "restart_after_s"};
const std::vector<std::string> kRos2ScannerKeys = {"topic",
                                                   "frame_id",
                                                   "qos",
                                                   "lines",
                                                   "samples",
                                                   "convex",
                                                   "transducer_radius_m",
                                                   "scan_line_pitch",
                                                   "transmit_frequency_hz",
                                                   "sampling_frequency_hz",
                                                   "axial_resolution_m"};
const std::vector<std::string> kIgtlKeys = {"host",
                                            "port",
                                            "device_name",
                                            "lines",
                                            "samples",
                                            "convex",
                                            "transducer_radius_m",
                                            "scan_line_pitch",
                                            "transmit_frequency_hz",
                                            "sampling_frequency_hz",
                                            "axial_resolution_m",
                                            "connect_timeout_s",
                                            "reconnect_interval_s",
                                            "receive_timeout_s",
                                            "max_other_message_mb"};

std::unique_ptr<hw::ProbeRobot> make_ros2_robot(const Context& c) {
  r2::Ros2RobotParams p = r2::Ros2RobotParams::from_yaml(c.section, c.base_dir);
  // The tool on the flange is the product's (robot: sensor_offset_m, probe_length_m).
  p.e_M_s = geometry::make_pose(geometry::Matrix3::Identity(),
                                geometry::Vector3(0.0, 0.0, c.product.robot.sensor_offset_m));
  p.s_M_cp = c.product.robot.s_M_cp();
  return std::make_unique<r2::Ros2Robot>(c.participant(), std::move(p));
}

std::unique_ptr<hw::ForceSensor> make_ros2_force(const Context& c) {
  return std::make_unique<r2::Ros2ForceSensor>(c.participant(),
                                               r2::Ros2ForceSensorParams::from_yaml(c.section));
}

std::unique_ptr<hw::ForceSensor> make_atinetft_force(const Context& c) {
  return std::make_unique<transport::atinetft::AtiNetFtSensor>(
      transport::atinetft::AtiNetFtParams::from_yaml(c.section));
}

std::unique_ptr<hw::UltrasoundScanner> make_ros2_scanner(const Context& c) {
  return std::make_unique<r2::Ros2Scanner>(c.participant(), r2::Ros2ScannerParams::from_yaml(c.section));
}

std::unique_ptr<hw::HapticDevice> make_ros2_haptic(const Context& c) {
  return std::make_unique<r2::Ros2Haptic>(c.participant(), r2::Ros2HapticParams::from_yaml(c.section));
}

std::unique_ptr<hw::UltrasoundScanner> make_igtl_scanner(const Context& c) {
  // igtl::load reads a named child mapping of its parent: give it one.
  YAML::Node parent(YAML::NodeType::Map);
  parent[c.section.prefix()] = c.node;
  transport::igtl::IgtlScannerParams p;
  transport::igtl::load(io::YamlSection(parent, c.section.source(), "", {c.section.prefix().c_str()}),
                        c.section.prefix().c_str(), p);
  return std::make_unique<transport::igtl::IgtlScanner>(std::move(p));
}

// The tables: one entry per backend of each device kind ("none": the device is absent).
const std::vector<Backend<hw::ProbeRobot>>& robot_backends() {
  static const std::vector<Backend<hw::ProbeRobot>> t = {
      {"ros2", kRos2RobotKeys, make_ros2_robot},
      {"sim", {}, nullptr, kSimRefused},
  };
  return t;
}
const std::vector<Backend<hw::ForceSensor>>& force_backends() {
  static const std::vector<Backend<hw::ForceSensor>> t = {
      {"ros2", kRos2ForceKeys, make_ros2_force},
      {"atinetft", kAtiNetFtKeys, make_atinetft_force}, // ATI Net F/T over UDP (RDT)
      {"sim", {}, nullptr, kSimRefused},
  };
  return t;
}
const std::vector<Backend<hw::HapticDevice>>& haptic_backends() {
  static const std::vector<Backend<hw::HapticDevice>> t = {
      {"ros2", kRos2HapticKeys, make_ros2_haptic},
      {"none", {}, nullptr},
      {"sim", {}, nullptr, kSimRefused},
  };
  return t;
}
const std::vector<Backend<hw::UltrasoundScanner>>& scanner_backends() {
  static const std::vector<Backend<hw::UltrasoundScanner>> t = {
      {"igtl", kIgtlKeys, make_igtl_scanner},
      {"ros2", kRos2ScannerKeys, make_ros2_scanner}, // sensor_msgs/Image (16SC1)
      {"none", {}, nullptr},
      {"sim", {}, nullptr, kSimRefused},
  };
  return t;
}
const char* kDeviceBackendKey = "backend";

/// The device section `name` of `top`: its backend from `table`, made.
/// Returns null for `none`; throws io::ConfigError naming the key.
template <class Device>
std::unique_ptr<Device> read_device(const io::YamlSection& top, const char* name,
                                    const std::vector<Backend<Device>>& table, const Context& base,
                                    std::string& backend_name) {
  const YAML::Node node = top.child(name);
  std::vector<std::string> names;
  for (const auto& b : table) {
    if (b.make != nullptr || std::string(b.name) == "none") {
      names.push_back(b.name);
    }
  }
  const std::string expected = fmt::format("{}: one of {}", kDeviceBackendKey, fmt::join(names, " | "));
  if (!node || !node.IsMap()) {
    io::config_fail(top.source(), name, node ? io::show(node) : std::string("(absent)"),
                    fmt::format("a mapping with {} and that backend's keys", expected));
  }
  const YAML::Node b = node[kDeviceBackendKey];
  const std::string key = fmt::format("{}.{}", name, kDeviceBackendKey);
  if (!b || !b.IsScalar()) {
    io::config_fail(top.source(), key, b ? io::show(b) : std::string("(absent)"), expected);
  }
  backend_name = b.as<std::string>();
  const Backend<Device>* found = nullptr;
  for (const auto& e : table) {
    found = backend_name == e.name ? &e : found;
  }
  if (found == nullptr) {
    io::config_fail(top.source(), key, backend_name, expected);
  }
  if (found->make == nullptr && backend_name != "none") {
    io::config_fail(top.source(), key, backend_name,
                    fmt::format("{} ({}: {})", expected, backend_name, found->why));
  }
  YAML::Node rest(YAML::NodeType::Map);
  for (const auto& kv : node) {
    if (kv.first.as<std::string>() != kDeviceBackendKey) {
      rest[kv.first.as<std::string>()] = kv.second;
    }
  }
  if (found->make == nullptr) { // none
    (void)io::YamlSection(rest, top.source(), name, std::vector<std::string>{});
    return nullptr;
  }
  const io::YamlSection section(rest, top.source(), name, found->keys);
  const Context c{section, rest, base.base_dir, base.product, base.participant};
  return found->make(c);
}

void read_run(const io::YamlSection& top, runtime::RunSetup& r, std::vector<std::string>& given) {
  const std::initializer_list<const char*> keys{"startup_timeout_s", "frame_rate_hz", "roi_start_depth_m",
                                                "palpation_start_s"};
  const io::YamlSection s = top.section("run", keys);
  for (const char* k : keys) {
    if (s.has(k)) {
      given.emplace_back(k);
    }
  }
  s.real("startup_timeout_s", r.startup_timeout_s, 0.0, runtime::RunSetup::kMaxStartupTimeout_s, true);
  s.real("frame_rate_hz", r.frame_rate_hz, 0.0, 1000.0, true);
  s.real("roi_start_depth_m", r.roi_start_depth_m, 0.0, 0.5);
  if (s.has("palpation_start_s")) {
    double t = 0.0;
    s.real("palpation_start_s", t, 0.0, 1e6);
    r.palpation_start_s = t;
  }
  s.validate(r);
}

} // namespace

runtime::ProductSetup load_product_file(const std::filesystem::path& file) {
  const std::string source = file.string();
  const YAML::Node root = io::load_yaml(io::read_text_file(file, "product file"), source);
  const io::YamlSection top(root, source, "", runtime::product_sections());
  runtime::ProductSetup p;
  runtime::read_product_setup(top, file.parent_path(), p);
  return p;
}

const std::vector<std::string>& device_file_sections() {
  static const std::vector<std::string> k = {"ros2", "run", "robot", "force_sensor", "scanner", "haptic"};
  return k;
}

std::unique_ptr<DeviceSet> load_devices(const std::filesystem::path& file,
                                        const runtime::ProductSetup& product) {
  const std::string source = file.string();
  const YAML::Node root = io::load_yaml(io::read_text_file(file, "devices file"), source);
  const io::YamlSection top(root, source, "", device_file_sections());
  auto set = std::make_unique<DeviceSet>();
  read_run(top, set->run, set->run_keys);
  // The DDS domain: the file's ros2: section, then the ROS 2 environment over it (as a ROS 2 node).
  const io::YamlSection ros2 = top.section(
      "ros2", {"domain_id", "discovery_range", "static_peers", "interface_address", "allow_multicast",
               "max_participant_index", "socket_receive_buffer_mb", "realtime_priority"});
  r2::DomainParams domain = r2::DomainParams::from_yaml(ros2, r2::DomainParams{});
  try {
    domain = r2::DomainParams::from_environment(domain);
  } catch (const std::invalid_argument& e) {
    throw io::ConfigError(fmt::format("{} (the environment, over {}'s ros2: section)", e.what(), source));
  }
  DeviceSet& d = *set;
  d.domain = std::make_unique<r2::DomainParams>(domain);
  const auto participant = [&d, domain]() -> const r2::Participant& {
    if (!d.participant) {
      d.participant = std::make_unique<r2::Participant>(domain);
    }
    return *d.participant;
  };
  const io::YamlSection none(YAML::Node(), source, "", std::vector<std::string>{});
  const Context base{none, YAML::Node(), file.parent_path(), product, participant};
  std::string robot_b, force_b, scanner_b, haptic_b;
  d.robot = read_device(top, "robot", robot_backends(), base, robot_b);
  d.force = read_device(top, "force_sensor", force_backends(), base, force_b);
  d.scanner = read_device(top, "scanner", scanner_backends(), base, scanner_b);
  d.haptic = read_device(top, "haptic", haptic_backends(), base, haptic_b);
  const std::string dds = d.participant ? fmt::format(", DDS domain {}", domain.domain_id) : std::string();
  d.devices.robot = {d.robot.get(), fmt::format("robot ({}{})", robot_b, dds)};
  d.devices.force = {d.force.get(), fmt::format("force_sensor ({}{})", force_b, dds)};
  d.devices.scanner = {d.scanner.get(), fmt::format("scanner ({})", scanner_b)};
  d.devices.haptic = {d.haptic.get(), fmt::format("haptic ({}{})", haptic_b, d.haptic ? dds : std::string())};
  return set;
}

} // namespace palpa::apps
