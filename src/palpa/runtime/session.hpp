#pragma once
/// @file
/// The closed-loop simulated session (`palpa sim`): the paper's whole
/// experiment on the simulated world, nothing mocked between the parts.
///
/// Wiring (DESIGN.md data flow), each part behind its hw interface:
///   SimulatedRobot (URDF + KDL, DLS, actuator lag)  ── hw::ProbeRobot
///   SimulatedForceSensor (contact + gravity + bias + noise) ── hw::ForceSensor
///   SimulatedScanner (RF synthesis of the deformed phantom) ── hw::UltrasoundScanner
///   SimulatedHaptic (Virtuose-like device + scripted hand) ── hw::HapticDevice
///   the world: phantom FEM contact (ContactSolver), re-solved when the
///   imaging section moves; its force feeds the sensor.
/// The product side reads only the interfaces: gravity/bias compensation
/// (calibrated at start-up by least squares over static poses), the fused
/// controller (Eq. 1-11, optional online K), the supervisor, the mode
/// machine, the elastography sequence on every RF frame, the haptic
/// renderer on the published elastogram.
///
/// Clock. One simulated clock; control and haptic ticks at 1 kHz, RF frames
/// at rf.frame_rate_hz. Deterministic lock-step by default: the imaging
/// pipeline runs on two worker threads (RF synthesis of frame k during
/// [t_k, t_k+1), elastography of frame k during [t_k+1, t_k+2)) and the
/// control thread waits for each stage at the frame boundary where its
/// result is due, so the output is the same for the same seed whatever the
/// machine's speed; the elastogram of frame k reaches the haptic loop at
/// t_k + 2/frame_rate (50 ms at 40 Hz, a scanner-plus-processing latency).
/// `realtime` also paces every tick of the timeline against the wall clock (and counts the
/// ticks that start late as overruns for the supervisor).
///
/// Allocation: the control and haptic steps of a tick allocate nothing
/// (rows go to storage reserved for the whole run, events to fixed arrays,
/// all formatted after the loop). The simulated world is not product code:
/// its FEM re-solve, when the probe has moved, allocates a new solution.
///
/// Start-up: gravity/bias calibration (probe in the air, static poses), not
/// logged; the timeline (t = 0 in telemetry) starts after it.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "palpa/runtime/session_config.hpp"

namespace palpa::runtime {

/// `palpa sim --ui`: the session serves the web console (web/PROTOCOL.md),
/// paced in real time, and the scripted operator is off: the session waits in
/// Idle and the person drives it from the browser (commands, the virtual
/// handler in place of the simulated hand and haptic device).
struct ConsoleOptions {
  std::string bind = "127.0.0.1";
  unsigned short port = 8080;        ///< 0: any free port
  std::filesystem::path web_root;    ///< the built front-end (web/dist)
  double default_duration_s = 600.0; ///< without --duration, the session ends after this
  /// The haptic watchdog's timeout for the console's virtual handler, s
  /// (`--handler-timeout`, replaces supervisor.haptic_timeout_s, which is for
  /// a real 1 kHz device): a browser on a loaded machine is not a 1 kHz
  /// device. README "Console" says why this stays safe.
  double handler_timeout_s = kDefaultHandlerTimeout_s;
  static constexpr double kDefaultHandlerTimeout_s = 0.5;
  static constexpr double kMinHandlerTimeout_s = 0.02; ///< one handler period (50 Hz)
  static constexpr double kMaxHandlerTimeout_s = 1.0;
};

struct SessionOptions {
  std::filesystem::path out_dir;           ///< run folder (created)
  std::optional<double> duration_s;        ///< cuts the timeline short
  std::optional<std::uint64_t> seed;       ///< replaces session.seed and rf.seed
  bool realtime = false;                   ///< pace against the wall clock
  bool log_every_tick = false;             ///< 1 kHz telemetry instead of session.log_period_s
  bool figures = true;                     ///< run gnuplot for the PNG figures
  const std::atomic<bool>* stop = nullptr; ///< set asynchronously (SIGINT): controlled stop, folder completed
  std::ostream* progress = nullptr;        ///< one line per simulated 10 s, if set
  std::optional<ConsoleOptions> console;   ///< serve the web console (implies realtime)
  std::function<void(const std::string& url)> on_console_ready; ///< called once it listens
};

struct SessionResult {
  double simulated_s = 0.0;
  double wall_s = 0.0;
  double realtime_factor = 0.0;
  long ticks = 0;
  long telemetry_rows = 0;
  int rf_frames = 0;
  bool interrupted = false;
  std::vector<std::string> files;           ///< written into out_dir
  std::uint64_t console_images_sent = 0;    ///< image messages sent to viewers (all of them)
  std::uint64_t console_telemetry_sent = 0; ///< telemetry messages sent to viewers
};

/// Runs a whole session and writes the run folder: telemetry.csv,
/// summary.json, report.md, haptic_positions.csv, figures and snapshots.
/// Throws (configuration, files) before the loop starts; the loop itself
/// reports faults through the supervisor and the telemetry.
SessionResult run_session(SessionConfig config, const SessionOptions& options);

} // namespace palpa::runtime
