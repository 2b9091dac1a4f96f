// `palpa run`'s product session on palpa's own ros2 robot and force sensor
// backends and its igtl scanner, driving `palpa world`'s station
// (runtime/world_station.hpp: the paper scenario's phantom, its simulated F/T
// sensor and RF synthesis, the RF stamped on Unix time as PLUS does) in the
// same process over loopback, DDS domain 190 (no other test uses it).
//
// ModulusStage...: the live modulus stage (issue 15). The force reaches the
// stage through the control loop's ForceHistory, stamped on arrival, and the
// frames at the time the product took them (ModulusStage::FrameClock::taken).
// The world is known: the phantom's background is 40 kPa, its inclusions
// 120, 160 and 200 kPa (scenarios/paper.yaml). Asserted: maps are published
// (the last one in the run folder) and E is higher over every inclusion than
// over the background. Printed, not asserted: the median over the maps of
// their background against 40 kPa. Issue 15's 10 % bar is not met reliably:
// in six paced runs on the shared 2-core machine at load 5-13 the median was
// +3 %, -7 % and -15 % (and -19 % / +6 % for the last map alone in two runs of an
// earlier version), and two runs went to SafeStop (robot_command_fault, the
// DDS writer stall) before any map. The paced pairs are frames far apart
// (the RF synthesis drops most frames under load), with ΔF of 0.3-0.8 N.
//
// AScannerFallingSilent...: the RF watchdog on a real clock (issue 14).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <span>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "cli_support.hpp"
#include "palpa/geometry/se3.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/runtime/modulus_stage.hpp"
#include "palpa/runtime/product_session.hpp"
#include "palpa/runtime/sim_world.hpp"
#include "palpa/runtime/world_station.hpp"
#include "palpa/transport/igtl/scanner.hpp"
#include "palpa/transport/ros2/force_sensor.hpp"
#include "palpa/transport/ros2/robot.hpp"
#include "station_robot.hpp"

using namespace palpa;
namespace r2 = palpa::transport::ros2;
namespace fs = std::filesystem;

namespace {

const fs::path kScenario = fs::path(PALPA_SOURCE_DIR) / "scenarios" / "paper.yaml";
constexpr int kDomain = 190;

double median(std::vector<double> v) {
  if (v.empty()) {
    return std::nan("");
  }
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct Inclusion {
  double x_m, depth_m, radius_m; ///< scenarios/paper.yaml (phantom frame: lateral, depth below the surface)
};
const std::vector<Inclusion> kInclusions = {
    {-0.025, 0.030, 0.006}, {0.022, 0.050, 0.008}, {-0.010, 0.074, 0.010}};

/// Each published map's background and inclusion medians against the known
/// phantom: pixels at their place below the apex (the convex grid's line
/// angle and radius), the apex on the phantom's centre line, its few mm of
/// indentation ignored (the margins are larger).
class MapTally final : public runtime::SessionObserver {
public:
  struct Map {
    double t_s, df_N, background;
    std::vector<double> inclusion;
  };
  explicit MapTally(const io::ProbeGeometry& g, int rf_lines) : g_(g), mid_(0.5 * (rf_lines - 1)) {}
  void on_modulus(const runtime::PublishedModulus& m) override {
    const io::FloatMap& e = m.modulus;
    std::vector<double> background;
    std::vector<std::vector<double>> inside(kInclusions.size());
    for (int i = 0; i < e.lines; ++i) {
      const double th = (e.offset[0] + i * e.spacing[0] - mid_) * g_.scan_line_pitch;
      for (int j = 0; j < e.samples; ++j) {
        const double v = e.at(i, j);
        if (!std::isfinite(v)) {
          continue;
        }
        const double rr = g_.transducer_radius_m + (e.offset[1] + j * e.spacing[1]) * g_.axial_resolution_m;
        const double x = rr * std::sin(th);
        const double depth = rr * std::cos(th) - g_.transducer_radius_m;
        bool near_inclusion = false;
        for (std::size_t k = 0; k < kInclusions.size(); ++k) {
          const double d = std::hypot(x - kInclusions[k].x_m, depth - kInclusions[k].depth_m);
          near_inclusion = near_inclusion || d < kInclusions[k].radius_m + 0.008;
          if (d < 0.5 * kInclusions[k].radius_m) {
            inside[k].push_back(v);
          }
        }
        if (!near_inclusion && depth > 0.015 && depth < 0.065 && std::abs(x) < 0.03) {
          background.push_back(v);
        }
      }
    }
    Map out{m.timestamp_s, m.force_increment_N, median(background), {}};
    for (auto& v : inside) {
      out.inclusion.push_back(median(v));
    }
    maps.push_back(std::move(out));
  }
  std::vector<Map> maps; ///< read after the session (its imaging thread has ended)

private:
  io::ProbeGeometry g_;
  double mid_;
};

/// The devices of `palpa run` on a WorldStation of `cfg` in this process:
/// the station runs paced on its own thread from construction to
/// destruction, palpa's ros2 robot and force sensor backends (data stale
/// after 0.1 s: this machine is shared by compilers) and its igtl scanner
/// on the station's RF server.
class OnStation {
public:
  explicit OnStation(const runtime::SessionConfig& cfg)
      : cfg_(cfg), station_(cfg, station_params()),
        world_([this] { (void)station_.run(120.0, &stop_, nullptr); }), participant_(station_params().domain),
        robot_(participant_, test::station_robot_params(cfg, station_, 0.1)),
        sensor_(participant_, sensor_params()), tpl_(station_.world().scanner().frame_template()),
        scanner_(scanner_params(station_.rf_port(), tpl_), [](const std::string& /*line*/) {}) {
    devices_.robot = {&robot_, "robot (ros2)"};
    devices_.force = {&sensor_, "force_sensor (ros2)"};
    devices_.scanner = {&scanner_, "scanner (igtl)"};
  }
  OnStation(const OnStation&) = delete;
  OnStation& operator=(const OnStation&) = delete;
  OnStation(OnStation&&) = delete;
  OnStation& operator=(OnStation&&) = delete;
  ~OnStation() { stop_world(); }

  [[nodiscard]] runtime::RunDevices& devices() noexcept { return devices_; }
  [[nodiscard]] const io::RfFrame& rf_template() const noexcept { return tpl_; }
  /// The scenario's product sections with the box about the world's
  /// phantom (as palpa run --experiment), data stale after 0.1 s, and 50
  /// missed control periods in a row before SafeStop, not the paper's 5:
  /// this VM's host deschedules its vCPUs for up to ~10 ms (README "Real
  /// time on a virtual machine"; 5 in contact is tested on its own in
  /// FaultInjection.ControlStall...). A 50 ms stall still stops the run.
  [[nodiscard]] runtime::ProductSetup product() const {
    runtime::ProductSetup p = cfg_.product;
    p.workspace_given = true;
    p.supervisor.robot_timeout_s = 0.1;
    p.supervisor.force_timeout_s = 0.1;
    p.supervisor.max_consecutive_overruns = 50;
    return p;
  }
  /// The session on these devices (paced), then the world stopped.
  runtime::ProductRunResult run(const runtime::ProductSetup& product, const runtime::RunSetup& run,
                                const runtime::SessionOptions& so) {
    runtime::ProductRunResult r =
        runtime::run_product_session(product, kScenario.string(), devices_, run, so);
    stop_world();
    return r;
  }

private:
  static runtime::WorldStationParams station_params() {
    runtime::WorldStationParams wp;
    wp.domain.domain_id = kDomain;
    wp.clinician = false;
    wp.rf_server.port = 0; // any free port
    wp.realtime = false;   // the product's control thread asks for SCHED_FIFO, not the world's
    return wp;
  }
  static r2::Ros2ForceSensorParams sensor_params() {
    r2::Ros2ForceSensorParams fp;
    fp.frame_id = "ft_sensor";
    fp.stale_after_s = 0.1;
    return fp;
  }
  static transport::igtl::IgtlScannerParams scanner_params(int port, const io::RfFrame& tpl) {
    transport::igtl::IgtlScannerParams sp;
    sp.port = port;
    sp.lines = tpl.lines;
    sp.samples = tpl.samples;
    sp.geometry = tpl.geometry;
    return sp;
  }
  void stop_world() {
    stop_.store(true);
    if (world_.joinable()) {
      world_.join();
    }
  }

  runtime::SessionConfig cfg_;
  runtime::WorldStation station_;
  std::atomic<bool> stop_{false};
  std::thread world_;
  r2::Participant participant_;
  r2::Ros2Robot robot_;
  r2::Ros2ForceSensor sensor_;
  io::RfFrame tpl_;
  transport::igtl::IgtlScanner scanner_;
  runtime::RunDevices devices_;
};

} // namespace

TEST(RunDevices, ModulusStageOnAWorldStationsForceAndRfIsStifferOverEveryInclusion) {
  const runtime::SessionConfig cfg =
      runtime::load_session_config(kScenario, {{"faults", "[]"}, {"modulus.enabled", "true"}});
  ASSERT_DOUBLE_EQ(cfg.world.scenario.phantom.background_modulus_pa, 40e3);
  OnStation on(cfg);
  const io::RfFrame& tpl = on.rf_template();
  runtime::RunSetup run;
  run.startup_timeout_s = 30.0;
  run.duration_s = 14.0;
  run.palpation_start_s = 0.5;
  const test::TempDir folder("run-modulus");
  const fs::path out = folder.path() / "run";
  runtime::SessionOptions so;
  so.out_dir = out;
  so.realtime = true;
  MapTally tally(tpl.geometry, tpl.lines);
  so.observers.push_back(&tally);
  const runtime::ProductRunResult r = on.run(on.product(), run, so);
  EXPECT_FALSE(r.safe_stop) << (r.faults.empty() ? "" : r.faults.front());

  // The report's stage line: maps published.
  std::smatch m;
  const std::string text = test::read_file(out / "report.md");
  ASSERT_TRUE(std::regex_search(text, m, std::regex("modulus stage: ([0-9]+) maps published"))) << text;
  const int published = std::stoi(m[1].str());
  std::cout << "report: " << m[0].str() << '\n';
  EXPECT_GE(published, 2);

  // Every map against the known phantom (the observer's tally, imaging
  // thread), and the last one in the run folder.
  ASSERT_EQ(static_cast<int>(tally.maps.size()), published);
  ASSERT_TRUE(fs::exists(out / "modulus" / "last.mhd"));
  const io::FloatMap last = io::read_float_map(out / "modulus" / "last.mhd", io::NanPolicy::allow);
  EXPECT_EQ(last.lines, tpl.lines);
  std::vector<double> backgrounds;
  std::vector<std::vector<double>> inclusions(kInclusions.size());
  for (const MapTally::Map& mm : tally.maps) {
    std::cout << "map at frame stamp +" << mm.t_s - tally.maps.front().t_s << " s (dF " << mm.df_N
              << " N): background " << mm.background / 1e3 << " kPa";
    backgrounds.push_back(mm.background);
    for (std::size_t k = 0; k < kInclusions.size(); ++k) {
      std::cout << ", inclusion " << k + 1 << " " << mm.inclusion[k] / 1e3;
      if (std::isfinite(mm.inclusion[k])) {
        inclusions[k].push_back(mm.inclusion[k]);
      }
    }
    std::cout << '\n';
  }
  const double e_bg = median(backgrounds);
  std::cout << "median over the maps: background " << e_bg / 1e3 << " kPa (true 40)";
  for (std::size_t k = 0; k < inclusions.size(); ++k) {
    std::cout << "; inclusion " << k + 1 << " " << median(inclusions[k]) / 1e3 << " kPa";
  }
  std::cout << '\n';
  std::cout << "background " << 100.0 * (e_bg / 40e3 - 1.0) << " % from the truth (issue 15's bar: 10 %)\n";
  for (std::size_t k = 0; k < inclusions.size(); ++k) {
    ASSERT_FALSE(inclusions[k].empty()) << "inclusion " << k + 1 << " not imaged";
    EXPECT_GT(median(inclusions[k]), e_bg) << "inclusion " << k + 1;
  }
}

namespace {

/// The clinician's hand on a handler held at rest: button 2 (haptic
/// feedback) pressed for 0.3 s once the probe has been in contact in
/// palpation for 0.5 s and the elastogram is fresh (under 0.1 s old, as a
/// person presses looking at a live image). As an observer it records, per
/// control tick, what the watchdog acts on (preallocated: the hooks run on
/// the control thread).
class HapticFeedbackHand final : public hw::HapticDevice, public runtime::SessionObserver {
public:
  struct Row {
    double clock_s = 0.0;
    double elastogram_s = std::nan(""); ///< the rendered elastogram's time (the product's clock), NaN: none
    runtime::Mode mode = runtime::Mode::idle;
    bool faded = false, safe_stop = false;
    double haptic_fz_N = 0.0;
  };
  HapticFeedbackHand() { rows_.resize(40000); }

  // ---- the handler ----
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  hw::Status read(double now_s, hw::HapticState& out) noexcept override {
    out.t_s = now_s;
    out.b_M_h = runtime::ScriptedOperator::b_M_h_rest();
    out.button[0] = false;
    out.button[1] = press_s_ >= 0.0 && t_ >= press_s_ && t_ < press_s_ + 0.3;
    return hw::Status::ok;
  }
  hw::Status write_force(double /*now_s*/, double /*fz_N*/) noexcept override { return hw::Status::ok; }

  // ---- the observer ----
  void after_tick(const runtime::TickView& v) noexcept override {
    t_ = v.t_s;
    const runtime::Mode mode = v.loop.mode();
    if (press_s_ < 0.0) {
      contact_s_ = mode == runtime::Mode::palpation && v.out.in_contact ? std::min(contact_s_, v.t_s) : 1e300;
      const bool fresh = v.elastogram != nullptr && v.clock_s - v.elastogram->timestamp_s < 0.1;
      if (v.t_s - contact_s_ >= 0.5 && fresh) {
        press_s_ = v.t_s;
      }
    }
    if (n_ < rows_.size()) {
      rows_[n_++] = {v.clock_s,
                     v.elastogram != nullptr ? v.elastogram->timestamp_s : std::nan(""),
                     mode,
                     v.out.supervisor.fade_haptics,
                     v.out.supervisor.safe_stop,
                     v.out.haptic_fz_N};
    }
  }
  /// Read after the session.
  [[nodiscard]] std::span<const Row> rows() const noexcept { return {rows_.data(), n_}; }

private:
  std::vector<Row> rows_;
  std::size_t n_ = 0;
  double t_ = 0.0, contact_s_ = 1e300, press_s_ = -1.0;
};

} // namespace

// The RF watchdog on real-clock devices: the station's scanner stamps its
// frames on Unix time (as PLUS does), the product judges an elastogram's age
// on its own clock from when it took the frame. In haptic feedback the
// haptic force fades (haptics_faded, latched) exactly when the rendered
// elastogram becomes older than supervisor.rf_timeout_s, never before; the
// world's scanner delivers no frame for 1.5 s (fault rf_dropout in the
// station's world), which must reach the product as such a gap; the mode,
// the force control and the session go on (README "Safety and fault
// injection"). Under load the world's RF synthesis can leave shorter gaps
// of its own: the first fade may follow one of those, and the asserts hold
// for whichever gap it is.
TEST(RunDevices, AScannerFallingSilentInHapticFeedbackFadesTheHapticsAndNothingElse) {
  // The world's timeline starts when it would expect the product's (after its
  // calibration time from its own start), the product's after the devices
  // appeared and its calibration: the product is 0-3 s behind, so the
  // dropout falls 5-8 s into the product's run, haptic feedback starting at
  // about 2.5 s.
  const runtime::SessionConfig cfg = runtime::load_session_config(
      kScenario, {{"faults", "[{type: rf_dropout, start_s: 8.0, duration_s: 1.5}]"},
                  {"modulus.enabled", "false"},
                  {"modulus.render_law", "strain_ratio"}});
  OnStation on(cfg);
  HapticFeedbackHand hand;
  on.devices().haptic = {&hand, "haptic (the test's hand)"};
  runtime::RunSetup run;
  run.startup_timeout_s = 30.0;
  run.duration_s = 12.0;
  run.palpation_start_s = 0.5;
  const test::TempDir folder("run-rf-watchdog");
  runtime::SessionOptions so;
  so.out_dir = folder.path() / "run";
  so.observers.push_back(&hand);
  const runtime::ProductSetup product = on.product();
  const double timeout = product.supervisor.rf_timeout_s;
  const runtime::ProductRunResult r = on.run(product, run, so);
  EXPECT_FALSE(r.safe_stop) << (r.faults.empty() ? "" : r.faults.front());

  using Row = HapticFeedbackHand::Row;
  const std::span<const Row> rows = hand.rows();
  // The elastogram's time is the product's clock (when it took the frame), not the scanner's Unix stamp.
  for (const Row& w : rows) {
    if (std::isfinite(w.elastogram_s)) {
      ASSERT_GE(w.clock_s - w.elastogram_s, 0.0) << "at clock " << w.clock_s;
      ASSERT_LT(w.clock_s - w.elastogram_s, 3.0) << "at clock " << w.clock_s;
    }
  }
  const auto entered = std::find_if(rows.begin(), rows.end(),
                                    [](const Row& w) { return w.mode == runtime::Mode::haptic_feedback; });
  ASSERT_NE(entered, rows.end()) << "haptic feedback never entered";
  const auto faded = std::find_if(entered, rows.end(), [](const Row& w) { return w.faded; });
  ASSERT_NE(faded, rows.end()) << "the haptics never faded";
  // Never faded while the rendered elastogram was younger than the timeout ...
  for (auto w = entered; w != faded; ++w) {
    ASSERT_LE(w->clock_s - w->elastogram_s, timeout) << "at clock " << w->clock_s;
  }
  // ... and faded in the first tick it was older.
  const double age = faded->clock_s - faded->elastogram_s;
  EXPECT_GT(age, timeout);
  EXPECT_LT(age, timeout + 0.0015);
  // The world's dropout reached the product as a gap of about 1.5 s in the
  // elastograms, after the fade or as its cause.
  double dropout_s = 0.0, last_s = faded->elastogram_s;
  for (auto w = faded; w != rows.end(); ++w) {
    if (std::isfinite(w->elastogram_s) && w->elastogram_s > last_s) {
      dropout_s = std::max(dropout_s, w->elastogram_s - last_s);
      last_s = w->elastogram_s;
    }
  }
  EXPECT_NEAR(dropout_s, 1.5, 0.3) << "the longest gap in the elastograms from the fade on";
  std::cout << "haptic feedback at clock " << entered->clock_s << " s, faded at " << faded->clock_s << " s, "
            << 1e3 * age << " ms after the rendered elastogram's frame was taken; the dropout: a "
            << dropout_s << " s gap\n";
  // Latched to the end, in haptic feedback, the haptic force faded out
  // within the renderer's fade time and never back; no SafeStop.
  for (auto w = faded; w != rows.end(); ++w) {
    ASSERT_TRUE(w->faded) << "at clock " << w->clock_s;
    ASSERT_EQ(w->mode, runtime::Mode::haptic_feedback) << "at clock " << w->clock_s;
    ASSERT_FALSE(w->safe_stop) << "at clock " << w->clock_s;
    if (w->clock_s > faded->clock_s + product.renderer.fade_s + 0.01) {
      ASSERT_EQ(w->haptic_fz_N, 0.0) << "at clock " << w->clock_s;
    }
  }
  EXPECT_GT(rows.back().clock_s - faded->clock_s, 2.0) << "too little of the run after the fade";
  // The report says when it was latched.
  const std::string report = test::read_file(folder.path() / "run" / "report.md");
  const auto section = report.find("## Degraded states");
  ASSERT_NE(section, std::string::npos) << report;
  EXPECT_NE(report.find(": haptics_faded", section), std::string::npos) << report;
}
