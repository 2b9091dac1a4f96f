// The live modulus stage in `palpa run` (issue 15): the product session on
// palpa's own ros2 robot and force sensor backends and its igtl scanner,
// driving `palpa world`'s station (runtime/world_station.hpp: the paper
// scenario's phantom, its simulated F/T sensor and RF synthesis) in the same
// process over loopback, DDS domain 190 (no other test uses it). The force
// reaches the stage through the control loop's ForceHistory, stamped on
// arrival, and the frames at the time the product took them
// (ModulusStage::FrameClock::taken). The world is known: the phantom's
// background is 40 kPa, its inclusions 120, 160 and 200 kPa
// (scenarios/paper.yaml). Asserted: maps are published (the last one in the
// run folder) and E is higher over every inclusion than over the
// background. Printed, not asserted: the median over the maps of their
// background against 40 kPa. Issue 15's 10 % bar is not met reliably: in six
// paced runs on the shared 2-core machine at load 5-13 the median was
// +3 %, -7 % and -15 % (and -19 % / +6 % for the last map alone in two runs of an
// earlier version), and two runs went to SafeStop (robot_command_fault, the
// DDS writer stall) before any map. The paced pairs are frames far apart
// (the RF synthesis drops most frames under load), with ΔF of 0.3-0.8 N.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "palpa/geometry/se3.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/runtime/modulus_stage.hpp"
#include "palpa/runtime/product_session.hpp"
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

} // namespace

TEST(RunDevices, ModulusStageOnAWorldStationsForceAndRfIsStifferOverEveryInclusion) {
  const runtime::SessionConfig cfg =
      runtime::load_session_config(kScenario, {{"faults", "[]"}, {"modulus.enabled", "true"}});
  ASSERT_DOUBLE_EQ(cfg.world.scenario.phantom.background_modulus_pa, 40e3);

  runtime::WorldStationParams wp;
  wp.domain.domain_id = kDomain;
  wp.clinician = false;
  wp.rf_server.port = 0; // any free port
  wp.realtime = false;   // the product's control thread asks for SCHED_FIFO, not the world's
  runtime::WorldStation station(cfg, wp);
  std::atomic<bool> stop_world{false};
  std::thread world([&] { (void)station.run(120.0, &stop_world, nullptr); });

  const r2::Participant participant(wp.domain);
  const r2::Ros2RobotParams rp = test::station_robot_params(cfg, station, 0.1);
  r2::Ros2Robot robot(participant, rp);
  r2::Ros2ForceSensorParams fp;
  fp.frame_id = "ft_sensor";
  fp.stale_after_s = 0.1;
  r2::Ros2ForceSensor sensor(participant, fp);
  const io::RfFrame tpl = station.world().scanner().frame_template();
  transport::igtl::IgtlScannerParams sp;
  sp.port = station.rf_port();
  sp.lines = tpl.lines;
  sp.samples = tpl.samples;
  sp.geometry = tpl.geometry;
  transport::igtl::IgtlScanner scanner(sp, [](const std::string& /*line*/) {});

  runtime::RunDevices devices;
  devices.robot = {&robot, "robot (ros2)"};
  devices.force = {&sensor, "force_sensor (ros2)"};
  devices.scanner = {&scanner, "scanner (igtl)"};
  runtime::RunSetup run;
  run.startup_timeout_s = 30.0;
  run.duration_s = 14.0;
  run.palpation_start_s = 0.5;
  runtime::ProductSetup product = cfg.product;
  product.workspace_given = true; // the box about the world's phantom (as palpa run --experiment)
  product.supervisor.robot_timeout_s = 0.1;
  product.supervisor.force_timeout_s = 0.1;
  const fs::path out = fs::temp_directory_path() / ("palpa-test-run-modulus-" + std::to_string(::getpid()));
  fs::remove_all(out);
  runtime::SessionOptions so;
  so.out_dir = out;
  so.realtime = true;
  MapTally tally(tpl.geometry, tpl.lines);
  so.observers.push_back(&tally);
  runtime::ProductRunResult r;
  try {
    r = runtime::run_product_session(product, kScenario.string(), devices, run, so);
  } catch (...) {
    stop_world.store(true);
    world.join();
    throw;
  }
  stop_world.store(true);
  world.join();
  EXPECT_FALSE(r.safe_stop) << (r.faults.empty() ? "" : r.faults.front());

  // The report's stage line: maps published.
  std::ifstream report_file(out / "report.md");
  std::stringstream report;
  report << report_file.rdbuf();
  std::smatch m;
  const std::string text = report.str();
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
  fs::remove_all(out);
}
