// palpa world: the simulated world as a station of its own (robot, F/T
// sensor, RF scanner; haptic device with the scripted hand) that publishes
// what real drivers publish (runtime/world_station.hpp). Thin wiring.
#include <atomic>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "commands.hpp"
#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/world_station.hpp"

namespace palpa::apps {

namespace {

std::atomic<bool> g_stop{false};

extern "C" void on_world_signal(int /*sig*/) {
  g_stop.store(true);
}

} // namespace

void add_world(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "world", "The simulated world as a separate station publishing what real drivers publish: the robot "
               "(/joint_states, joint velocity or twist commands), the F/T sensor (WrenchStamped), the RF "
               "scanner (a PLUS-like OpenIGTLink server) and the haptic device with the scripted hand");
  struct Options {
    std::string scenario;
    std::string only;
    std::optional<double> duration;
    int igtl_port = 18944;
    std::string igtl_bind = "127.0.0.1";
    double joint_state_rate_hz = 1000.0;
    bool no_rf = false;
    bool no_realtime = false;
    std::vector<std::string> sets;
    std::vector<std::string> faults;
  };
  auto opt = std::make_shared<Options>();
  sub->add_option("--scenario", opt->scenario, "Scenario file (YAML); default scenarios/paper.yaml");
  sub->add_option("--only", opt->only,
                  "Run one station only: patient (robot, F/T sensor, scanner) or "
                  "clinician (haptic device and hand); default both")
      ->check(CLI::IsMember({"patient", "clinician"}));
  sub->add_option("--duration", opt->duration,
                  "Seconds of world clock to run (default: the calibration plus the scenario's timeline)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--igtl-port", opt->igtl_port,
                  "RF server's OpenIGTLink port (default 18944, PLUS's; 0 = any)")
      ->check(CLI::Range(0, 65535));
  sub->add_option("--igtl-bind", opt->igtl_bind, "RF server's address (default 127.0.0.1, loopback only)");
  sub->add_option("--joint-state-rate", opt->joint_state_rate_hz,
                  "/joint_states rate, Hz: the physics rate divided by a whole number (default 1000, as "
                  "franka's driver; 500 as ur_robot_driver)")
      ->check(CLI::Range(10.0, 1000.0));
  sub->add_flag("--no-rf", opt->no_rf, "No RF synthesis and no RF server (robot and sensor only)");
  sub->add_flag("--no-realtime", opt->no_realtime, "Do not ask for SCHED_FIFO for the physics thread");
  sub->add_option("--set", opt->sets, "Override a scenario key, KEY.PATH=YAML (repeatable)");
  sub->add_option("--fault", opt->faults, "Inject a fault, NAME:START:DURATION[:MAGNITUDE] (repeatable)");
  commands.add(sub, [opt] {
    runtime::SessionConfig cfg = load_scenario(opt->scenario, opt->sets, opt->faults);
    runtime::WorldStationParams wp;
    wp.patient = opt->only.empty() || opt->only == "patient";
    wp.clinician = opt->only.empty() || opt->only == "clinician";
    wp.domain = transport::ros2::DomainParams::from_environment(wp.domain);
    const double rate = cfg.product.controller.palpation.rate_hz;
    const double period = rate / opt->joint_state_rate_hz;
    if (std::abs(period - std::round(period)) > 1e-9 || period < 1.0) {
      throw std::invalid_argument(fmt::format("--joint-state-rate {} Hz: expected the physics rate {} Hz "
                                              "divided by a whole number",
                                              opt->joint_state_rate_hz, rate));
    }
    wp.joint_state_period_ticks = static_cast<int>(std::lround(period));
    wp.rf = !opt->no_rf;
    wp.rf_server.bind_address = opt->igtl_bind;
    wp.rf_server.port = opt->igtl_port;
    wp.realtime = !opt->no_realtime;
    runtime::WorldStation station(cfg, wp);
    const double duration = opt->duration.value_or(station.world().clock0() + cfg.duration_s);
    const std::string who = wp.patient && wp.clinician ? "patient and clinician"
                            : wp.patient               ? "patient"
                                                       : "clinician";
    std::cout << fmt::format(
        "world: {} -> {} station(s), ROS_DOMAIN_ID {}{}, {} s of world clock; timeline "
        "starts at {:.2f} s\n",
        cfg.source.string(), who, wp.domain.domain_id,
        station.dds_realtime_priority() > 0
            ? fmt::format(" (DDS threads SCHED_FIFO {})", station.dds_realtime_priority())
            : std::string(),
        duration, station.world().clock0());
    if (wp.patient) {
      std::string joints;
      for (const auto& n : station.joint_names()) {
        joints += (joints.empty() ? "" : ",") + n;
      }
      std::cout << fmt::format("world: /joint_states at {:.0f} Hz, joints [{}]",
                               rate / wp.joint_state_period_ticks, joints);
      if (station.rf_port() != 0) {
        std::cout << fmt::format("; RF on OpenIGTLink {}:{} (IMAGE '{}')", wp.rf_server.bind_address,
                                 station.rf_port(), wp.rf_server.device_name);
      }
      std::cout << '\n';
    }
    std::cout << "world: ready\n" << std::flush;
    std::signal(SIGINT, on_world_signal);
    std::signal(SIGTERM, on_world_signal);
    const runtime::WorldStationResult r = station.run(duration, &g_stop, &std::cout);
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    std::cout << fmt::format(
        "world: {:.1f} s in {:.1f} s wall, {} missed periods ({} ticks run by the standby thread); published "
        "{} joint states, "
        "{} wrenches, {} handler poses, {} RF frames ({} boundaries skipped, {:.1f} ms per frame), {} "
        "dropped; "
        "received {} velocity, {} twist ({} bad), {} force commands; watchdog held the "
        "arm {} ticks{}\n",
        r.simulated_s, r.wall_s, r.missed_periods, r.standby_ticks, r.joint_states, r.wrenches, r.poses,
        r.rf_frames, r.rf_skipped, r.rf_ms_per_frame, r.publish_dropped, r.velocity_commands,
        r.twist_commands, r.bad_commands, r.force_commands, r.watchdog_ticks,
        r.interrupted ? ", interrupted" : "");
    std::vector<hw::WriterStats> writers;
    station.writer_stats(writers);
    for (const hw::WriterStats& w : writers) {
      std::cout << fmt::format(
          "world: publisher {}: {} written, {} dropped, {} superseded, {} write errors; longest "
          "write {:.0f} us ({:.0f} us on the CPU), longest wait in the queue {:.0f} us, {} writes "
          "over 1 ms{}\n",
          w.name, w.written, w.dropped, w.superseded, w.write_errors, w.max_write_us, w.max_write_cpu_us,
          w.max_queue_us, w.slow_writes, w.realtime ? "" : " (writer thread not SCHED_FIFO)");
    }
    return r.interrupted ? 130 : 0;
  });
}

} // namespace palpa::apps
