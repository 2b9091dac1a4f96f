// Issue 15's bar in the paper run: the haptic spring rendered from the live
// modulus map. A shortened paper scenario (the same phantom, probe,
// palpation, imaging and modulus stage; no teleoperation motions) whose
// haptic phase is driven by a hand that holds the handler 1 cm below its
// reference plane (the same push everywhere) and moves it in the plane so
// that Eq. (18) takes the ROI over background at 2 cm and at 6 cm below the
// apex and over each inclusion, 1.5 s each. The bar: the force
// rendered with the modulus law over background agrees within 15 % at both
// depths and is higher over every inclusion; both are asserted. The
// strain-ratio law's target at the same ROIs is printed beside (the depth
// bias the issue is about). The run folder's modulus/ maps and truths and
// the report's lines are checked too.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/geometry/se3.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/runtime/control_loop.hpp"
#include "palpa/runtime/modulus_stage.hpp"
#include "palpa/runtime/session.hpp"
#include "palpa/runtime/sim_world.hpp"

using namespace palpa;
namespace fs = std::filesystem;

namespace {

const fs::path kScenario = fs::path(PALPA_SOURCE_DIR) / "scenarios" / "paper.yaml";

constexpr double kHaptic0 = 7.0; ///< the push is complete (haptic_path.start_s)
constexpr double kHold = 1.5;    ///< per ROI
constexpr double kAverage = 0.7; ///< the force is averaged over the end of each hold

struct Target {
  const char* name;
  double x_m, y_m; ///< lateral, and depth below the phantom's surface (undeformed)
  bool below_apex; ///< y_m is below the indented apex (the image's depth) instead
};

// Background at 2 cm and 6 cm below the apex (the image's depths; lateral
// 8 mm: >= 12 mm from every inclusion's edge), then each inclusion's centre
// (scenarios/paper.yaml), at its undeformed position.
const std::vector<Target>& targets() {
  static const std::vector<Target> t = {{"background 2 cm", 0.008, 0.020, true},
                                        {"background 6 cm", 0.008, 0.060, true},
                                        {"inclusion 1 (120 kPa)", -0.025, 0.030, false},
                                        {"inclusion 2 (160 kPa)", 0.022, 0.050, false},
                                        {"inclusion 3 (200 kPa)", -0.010, 0.074, false}};
  return t;
}

struct Measured {
  double f_sum = 0.0, k_sum = 0.0, k_strain_sum = 0.0, e_sum = 0.0;
  int n = 0;
};

/// The operator: the scenario's timeline for palpation and the buttons, and
/// a hand that holds the haptic handler 1 cm below its reference plane
/// during the haptic phase (the same push at every ROI, whatever the force)
/// while moving it in the plane so that Eq. (18) puts the ROI on each target
/// in turn.
class RoiTour final : public runtime::SessionObserver, public runtime::OperatorPort, public hw::HapticDevice {
public:
  explicit RoiTour(const runtime::SessionConfig& cfg)
      : scripted_(cfg.world.timeline), timeline_(cfg.world.timeline), probe_(cfg.world.scenario.probe),
        mid_(0.5 * (probe_.lines - 1)),
        dr_(probe_.sound_speed_m_per_s / (2.0 * probe_.sampling_frequency_hz)), u0_(mid_),
        v0_(cfg.world.timeline.haptic_path.roi_start_depth_m / dr_), measured_(targets().size()) {}
  runtime::OperatorPort* operator_port() noexcept override { return this; }
  hw::HapticDevice* haptic_device() noexcept override { return this; }

  // ---- the handler (hw::HapticDevice) ----
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  hw::Status read(double now_s, hw::HapticState& out) noexcept override {
    const auto& tl = timeline_;
    out.t_s = now_s;
    out.button[0] = t_ >= tl.teleoperation_button_s && t_ < tl.teleoperation_button_s + tl.button_hold_s;
    out.button[1] = t_ >= tl.haptic_button_s && t_ < tl.haptic_button_s + tl.button_hold_s;
    const double push = t_ >= tl.haptic_button_s + tl.button_hold_s ? -kPush : 0.0;
    out.b_M_h = runtime::ScriptedOperator::b_M_h_rest() *
                geometry::make_pose(geometry::Matrix3::Identity(), geometry::Vector3(dx_, dy_, push));
    return hw::Status::ok;
  }
  hw::Status write_force(double /*now_s*/, double /*fz_N*/) noexcept override { return hw::Status::ok; }

  // ---- the operator ----
  void on_tick(runtime::ControlLoop& loop, const runtime::TickOutput& sensed) noexcept override {
    scripted_.on_tick(loop, sensed);
    t_ = loop.tick_time();
    const haptics::HapticRenderer& r = loop.renderer();
    const double k_f = std::floor((t_ - kHaptic0) / kHold);
    if (loop.mode() != runtime::Mode::haptic_feedback || t_ < kHaptic0 ||
        k_f >= static_cast<double>(targets().size())) {
      return;
    }
    const auto k = static_cast<std::size_t>(k_f);
    if (k != current_) {
      current_ = k;
      // The target in RF pixels: the indented apex d below the surface, the
      // centre of curvature R above it; then Δh = S⁻¹ (target − start).
      const double d = sensed.supervisor.indentation_m;
      const Target& g = targets()[k];
      const double y = (g.below_apex ? g.y_m : g.y_m - d) + probe_.radius_m;
      const double u = mid_ + std::atan2(g.x_m, y) / probe_.line_pitch_rad;
      const double v = (std::hypot(g.x_m, y) - probe_.radius_m) / dr_;
      dx_ = (u - u0_) / r.probe().s_x();
      dy_ = (v - v0_) / r.probe().s_y();
    }
  }
  void after_tick(const runtime::TickView& v) noexcept override {
    if (current_ >= targets().size() || !v.out.haptic_on) {
      return;
    }
    const double end = kHaptic0 + kHold * static_cast<double>(current_ + 1);
    if (v.t_s >= end - kAverage && v.t_s < end) {
      const haptics::HapticOutput& h = v.loop.renderer().last();
      Measured& m = measured_[current_];
      m.f_sum += v.out.haptic_fz_N;
      m.k_sum += h.k_rendered_N_per_m;
      m.k_strain_sum += h.k_strain_N_per_m;
      m.e_sum += h.roi_modulus_Pa;
      ++m.n;
    }
  }
  [[nodiscard]] const std::vector<Measured>& measured() const { return measured_; }

  // ---- the modulus maps as an observer sees them (the console's feed) ----
  void on_configured(const runtime::SessionView& v) override {
    stage_on_ = v.modulus;
    grid_ = v.strain_template.size();
  }
  void on_modulus(const runtime::PublishedModulus& m) override {
    ++maps_seen_;
    sizes_ok_ = sizes_ok_ && m.valid && m.modulus.size() == grid_;
    stamps_increase_ = stamps_increase_ && m.timestamp_s > last_stamp_;
    last_stamp_ = m.timestamp_s;
  }
  [[nodiscard]] bool stage_on() const { return stage_on_; }
  [[nodiscard]] int maps_seen() const { return maps_seen_; }
  [[nodiscard]] bool maps_ok() const { return sizes_ok_ && stamps_increase_; }

private:
  static constexpr double kPush = 0.01; ///< m below the reference plane
  runtime::ScriptedOperatorPort scripted_;
  runtime::OperatorTimeline timeline_;
  sim::ProbeParams probe_;
  double mid_, dr_;
  double u0_, v0_; ///< the ROI's start (the session's: central line, roi_start_depth_m), Δh = 0
  double t_ = 0.0, dx_ = 0.0, dy_ = 0.0;
  std::size_t current_ = static_cast<std::size_t>(-1);
  std::vector<Measured> measured_;
  bool stage_on_ = false;
  std::size_t grid_ = 0;
  int maps_seen_ = 0;
  bool sizes_ok_ = true, stamps_increase_ = true;
  double last_stamp_ = -1e300;
};

/// Counts what an observer is told about the modulus stage (the console's
/// feed, apps/palpa/console_observer.cpp).
class ModulusWatcher final : public runtime::SessionObserver {
public:
  void on_configured(const runtime::SessionView& v) override { stage_on = v.modulus; }
  void on_modulus(const runtime::PublishedModulus& /*m*/) override { ++maps; }
  bool stage_on = true;
  int maps = 0;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

} // namespace

TEST(SessionModulus, ModulusLawRisesOverEveryInclusionAndCutsTheStrainRatiosDepthBias) {
  const double duration = kHaptic0 + kHold * static_cast<double>(targets().size());
  const runtime::SessionConfig cfg =
      runtime::load_session_config(kScenario, {{"operator.teleoperation_button_s", "3.0"},
                                               {"operator.handler_segments", "[]"},
                                               {"operator.haptic_button_s", "6.0"},
                                               {"operator.haptic_path.start_s", "7.0"},
                                               {"snapshots", "[5.0, 12.0]"},
                                               {"session.duration_s", std::to_string(duration)},
                                               {"modulus.enabled", "true"},
                                               {"modulus.render_law", "modulus"}});
  ASSERT_TRUE(cfg.product.modulus.enabled);
  ASSERT_EQ(cfg.product.modulus.render_law, haptics::RenderLaw::modulus);
  const fs::path dir = fs::temp_directory_path() / ("palpa-session-modulus-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  runtime::SessionOptions o;
  o.out_dir = dir;
  o.figures = false;
  RoiTour tour(cfg);
  o.observers = {&tour};
  (void)runtime::run_session(cfg, o);

  const auto& m = tour.measured();
  std::vector<double> f(m.size()), k(m.size()), ks(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) {
    ASSERT_GT(m[i].n, 0) << targets()[i].name;
    f[i] = m[i].f_sum / m[i].n;
    k[i] = m[i].k_sum / m[i].n;
    ks[i] = m[i].k_strain_sum / m[i].n;
    std::cout << "  " << targets()[i].name << ": F = " << f[i] << " N, k = " << k[i]
              << " N/m, E_roi = " << 1e-3 * m[i].e_sum / m[i].n << " kPa; strain-ratio law k = " << ks[i]
              << " N/m\n";
  }
  const double bg_ratio = f[1] / f[0];
  std::cout << "  background 6 cm / 2 cm: modulus law F " << bg_ratio << ", k " << k[1] / k[0]
            << "; strain-ratio law k " << ks[1] / ks[0] << "\n";
  // The bar: |F(6 cm) / F(2 cm) − 1| <= 15 % (same push), where the
  // strain-ratio law gives more than twice the force at 6 cm.
  const double strain_ratio = ks[1] / ks[0];
  EXPECT_LT(std::abs(bg_ratio - 1.0), 0.15);
  EXPECT_GT(strain_ratio, 1.5); // the depth bias the kPa law removes is there
  for (std::size_t i = 2; i < m.size(); ++i) {
    EXPECT_GT(f[i], std::max(f[0], f[1])) << targets()[i].name;
  }

  // modulus/: the snapshots' maps in Pa beside their truth, on the strain grid.
  int maps = 0;
  for (const auto& e : fs::directory_iterator(dir / "modulus")) {
    const std::string name = e.path().filename().string();
    if (e.path().extension() != ".mhd" || name.find("_truth") != std::string::npos) {
      continue;
    }
    ++maps;
    const fs::path truth = e.path().parent_path() / (e.path().stem().string() + "_truth.mhd");
    ASSERT_TRUE(fs::exists(truth)) << truth;
    const io::FloatMap est = io::read_float_map(e.path(), io::NanPolicy::allow);
    const io::FloatMap tru = io::read_float_map(truth, io::NanPolicy::allow);
    EXPECT_EQ(est.lines, tru.lines);
    EXPECT_EQ(est.samples, tru.samples);
    EXPECT_EQ(est.offset[1], tru.offset[1]);
    EXPECT_EQ(est.spacing[1], tru.spacing[1]);
    double tmax = 0.0;
    for (const float v : tru.data) {
      tmax = std::isfinite(v) ? std::max(tmax, static_cast<double>(v)) : tmax;
    }
    EXPECT_EQ(tmax, 200e3) << name; // the stiffest inclusion is imaged
  }
  EXPECT_EQ(maps, 2);
  const std::string report = slurp(dir / "report.md");
  EXPECT_NE(report.find("modulus stage:"), std::string::npos);
  // Observers (the console) were told the stage is on and saw every
  // published map, in order, on the strain grid.
  EXPECT_TRUE(tour.stage_on());
  EXPECT_TRUE(tour.maps_ok());
  {
    const std::string key = "modulus stage: ";
    const std::size_t at = report.find(key);
    ASSERT_NE(at, std::string::npos);
    EXPECT_EQ(tour.maps_seen(), std::stoi(report.substr(at + key.size(), 8))) << report.substr(at, 80);
    EXPECT_GT(tour.maps_seen(), 5);
  }
  EXPECT_NE(report.find("modulus vs truth"), std::string::npos);
  // modulus/maps.csv: a row per published map, the forces the stage took
  // from the force history at the frames' stamps beside the frames' true
  // contact forces (the world's model at their indentations): the same to
  // well within the 0.1 N a pair needs (sensor noise 0.03 N per sample,
  // meaned over 20), and its background against the truth.
  {
    std::istringstream csv(slurp(dir / "modulus" / "maps.csv"));
    std::string line;
    ASSERT_TRUE(std::getline(csv, line));
    const auto split = [](const std::string& l) {
      std::vector<std::string> v;
      std::istringstream in(l);
      for (std::string c; std::getline(in, c, ',');) {
        v.push_back(c);
      }
      return v;
    };
    const std::vector<std::string> head = split(line);
    const auto col = [&head](const char* name) {
      return static_cast<std::size_t>(std::find(head.begin(), head.end(), name) - head.begin());
    };
    const std::size_t f_pre = col("force_pre_N"), f_pre_true = col("force_pre_true_N");
    const std::size_t df = col("force_increment_N"), df_true = col("force_increment_true_N");
    const std::size_t bg = col("background_est_pa"), bg_true = col("background_true_pa");
    ASSERT_LT(std::max({f_pre, f_pre_true, df, df_true, bg, bg_true}), head.size()) << line;
    EXPECT_NE(std::find(head.begin(), head.end(), "inclusion3_true_pa"), head.end());
    EXPECT_EQ(head.back(), "inclusion3_interior_pixels");
    int rows = 0;
    while (std::getline(csv, line)) {
      const std::vector<std::string> r = split(line);
      ASSERT_EQ(r.size(), head.size()) << line;
      EXPECT_NEAR(std::stod(r[f_pre]), std::stod(r[f_pre_true]), 0.05) << line;
      EXPECT_NEAR(std::stod(r[df]), std::stod(r[df_true]), 0.05) << line;
      EXPECT_EQ(std::stod(r[bg_true]), 40e3) << line;
      ++rows;
    }
    EXPECT_EQ(rows, tour.maps_seen());
  }
  // The loop's forces and frame stamps are right: the same pairs
  // reconstructed from their true strain (the simulator's FEM, another mesh)
  // with the forces the stage took give the background within 10 %.
  const std::string key = "from its true strain: background ";
  int checked = 0;
  for (std::size_t at = report.find(key); at != std::string::npos; at = report.find(key, at + 1)) {
    const double e_kpa = std::stod(report.substr(at + key.size(), 12));
    EXPECT_NEAR(e_kpa, 40.0, 4.0) << report.substr(at, 120);
    ++checked;
  }
  EXPECT_EQ(checked, 2);
  // Per phase: every map of the phase against the truth; the palpation's
  // and the haptic phase's background within the 10 %.
  for (const char* phase : {"palpation", "haptic_feedback"}) {
    const std::string head = std::string("modulus vs truth per phase, ") + phase + " (";
    const std::size_t at = report.find(head);
    ASSERT_NE(at, std::string::npos) << phase;
    const std::string line = report.substr(at, report.find('\n', at) - at);
    std::cout << "  " << line << "\n";
    const std::size_t pct = line.find(" %)");
    ASSERT_NE(pct, std::string::npos) << line;
    const std::size_t from = line.rfind(", ", pct) + 2;
    EXPECT_LT(std::abs(std::stod(line.substr(from, pct - from))), 10.0) << line;
  }
  fs::remove_all(dir);
}

// With the stage off (paper.yaml's default) an observer is told so and never
// sees a modulus map: the console then sends hello.modulus null and no
// modulus_map image (PROTOCOL.md).
TEST(SessionModulus, WithTheStageOffObserversAreToldSoAndSeeNoMap) {
  const runtime::SessionConfig cfg =
      runtime::load_session_config(kScenario, {{"session.duration_s", "2.0"},
                                               {"snapshots", "[]"},
                                               {"modulus.enabled", "false"},
                                               {"modulus.render_law", "strain_ratio"}});
  const fs::path dir =
      fs::temp_directory_path() / ("palpa-session-modulus-off-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  runtime::SessionOptions o;
  o.out_dir = dir;
  o.figures = false;
  ModulusWatcher w;
  o.observers = {&w};
  (void)runtime::run_session(cfg, o);
  EXPECT_FALSE(w.stage_on);
  EXPECT_EQ(w.maps, 0);
  EXPECT_FALSE(fs::exists(dir / "modulus"));
  fs::remove_all(dir);
}
