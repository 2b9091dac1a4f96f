#pragma once
// The devices YAML of `palpa run --devices FILE` (README "palpa run"): which
// backend drives each of the product's devices, and that backend's section.
//
//   ros2:          the DDS domain (transport/ros2/domain.hpp DomainParams keys);
//                  the ROS 2 environment variables (ROS_DOMAIN_ID, ...) override it
//   run:           startup_timeout_s, frame_rate_hz, roi_start_depth_m,
//                  palpation_start_s (runtime/product_session.hpp RunSetup)
//   robot:         backend: ros2                 + Ros2RobotParams keys
//   force_sensor:  backend: ros2 | atinetft      + Ros2ForceSensorParams / AtiNetFtParams keys
//   scanner:       backend: igtl | ros2 | none   + IgtlScannerParams / Ros2ScannerParams keys
//   haptic:        backend: ros2 | none          + Ros2HapticParams keys
//
// Every device section is required and names its backend. `sim` is refused
// for every device (the simulated devices are one coupled world: `palpa sim`,
// or `palpa world` as a separate process with ros2/igtl backends here);
// each device kind has one table of backends (devices.cpp): wiring a new
// one is its table entry. Example files, one per real setup, in
// config/devices/ (README "Real setups"); tests/apps/test_devices_files.cpp
// loads every one of them.
// Errors are io::ConfigError naming the file and the key.
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "palpa/hw/interfaces.hpp"
#include "palpa/runtime/product_session.hpp"
#include "palpa/runtime/product_setup.hpp"

namespace palpa::transport::ros2 {
class Participant;
struct DomainParams;
} // namespace palpa::transport::ros2

namespace palpa::apps {

/// The backends made from a devices file (owned) and the product session's view of them.
struct DeviceSet {
  DeviceSet();
  DeviceSet(const DeviceSet&) = delete;
  DeviceSet& operator=(const DeviceSet&) = delete;
  DeviceSet(DeviceSet&&) = delete;
  DeviceSet& operator=(DeviceSet&&) = delete;
  ~DeviceSet();

  std::unique_ptr<transport::ros2::Participant> participant; ///< made when a device is ros2
  std::unique_ptr<hw::ProbeRobot> robot;
  std::unique_ptr<hw::ForceSensor> force;
  std::unique_ptr<hw::HapticDevice> haptic;       ///< null: none
  std::unique_ptr<hw::UltrasoundScanner> scanner; ///< null: none
  runtime::RunDevices devices;                    ///< non-owning, with the names for the report
  runtime::RunSetup run;                          ///< the file's run: section
  std::vector<std::string> run_keys;              ///< the keys that section gives (the rest are defaults)
  std::unique_ptr<transport::ros2::DomainParams>
      domain; ///< the file's ros2: section, the environment over it
};

/// `palpa run --scenario FILE`: the product sections of a scenario only
/// (runtime::product_sections()); a world section (phantom, faults, ...) is
/// refused, it has nothing to say to real devices. Relative paths (robot.urdf)
/// are resolved against the file's folder. Throws io::ConfigError naming the
/// file and the key.
runtime::ProductSetup load_product_file(const std::filesystem::path& file);

/// Reads `file` and makes its backends (not yet configured). The tool
/// mounting (flange → sensor → probe) comes from `product`'s robot section.
/// Throws io::ConfigError naming the file and the key.
std::unique_ptr<DeviceSet> load_devices(const std::filesystem::path& file,
                                        const runtime::ProductSetup& product);

/// The top-level keys of a devices file.
[[nodiscard]] const std::vector<std::string>& device_file_sections();

} // namespace palpa::apps
