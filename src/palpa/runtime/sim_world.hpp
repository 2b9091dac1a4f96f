#pragma once
/// @file
/// The simulated world as one provider of the product's hw interfaces
/// (`palpa sim`): the robot (URDF + KDL, DLS, actuator lag), the force sensor
/// (contact + gravity + bias + noise), the haptic device with the scripted
/// hand, the scanner (RF synthesis of the deformed phantom on its own
/// thread), the phantom's FEM contact (re-solved when the imaging section
/// moves), the injected faults, the scripted operator and the truth the
/// elastograms are scored against. The product loop (control_loop.hpp) and
/// the imaging pipeline (imaging.hpp) see none of this but the interfaces.
///
/// Not product code: the FEM re-solve, when the probe has moved, allocates a
/// new solution.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "palpa/runtime/control_loop.hpp"
#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/imaging.hpp"
#include "palpa/runtime/session_config.hpp"
#include "palpa/runtime/stage_worker.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/scanner.hpp"

namespace palpa::runtime {

/// The scenario's operator: teleoperation motions of the handler, then the
/// haptic square path with a steady push (sim::OperatorScript).
class ScriptedOperator final : public sim::OperatorScript {
public:
  ScriptedOperator(const OperatorTimeline& t, double t0_s);
  /// The handler's rest pose in the device base.
  static geometry::Matrix4 b_M_h_rest();
  [[nodiscard]] geometry::Matrix4 b_M_target(double clock_s) const noexcept override;
  [[nodiscard]] bool button(int index, double clock_s) const noexcept override;
  /// Path position and repetition at timeline time t (−1, −1 outside).
  void path_state(double t, int& index, int& repetition) const noexcept;

private:
  [[nodiscard]] double push_progress(double t) const noexcept;
  [[nodiscard]] geometry::Vector3 path_offset(double t) const noexcept;

  OperatorTimeline t_;
  double t0_;
  geometry::Matrix4 end_of_teleop_;
};

/// The scenario's timeline as the control loop's operator: start palpation
/// at palpation_start_s, the simulated handler's buttons (not believed while
/// the haptic device is lost), the scheduled reset presses.
class ScriptedOperatorPort final : public OperatorPort {
public:
  explicit ScriptedOperatorPort(const OperatorTimeline& t);
  void on_tick(ControlLoop& loop, const TickOutput& sensed) noexcept override;

private:
  double palpation_start_s_;
  std::vector<double> resets_;
  std::size_t next_reset_ = 0;
  bool palpation_requested_ = false;
};

/// The parts of each RF frame split over the RF stage's thread and a helper
/// thread (rf.threads = 2), for both steps of RfSimulator (splat_part, then
/// finish_part): the caller does part 0 and offers part 1 to the helper;
/// whoever claims part 1 first does it. When the other core is busy (the
/// helper not scheduled by the time part 0 is done) the caller does part 1
/// itself and never waits for the helper; when it is free the frame takes
/// about half the time. The same frame either way (the parts are fixed).
class RfPartSplit final : public sim::RfPartRunner {
public:
  RfPartSplit();
  RfPartSplit(const RfPartSplit&) = delete;
  RfPartSplit& operator=(const RfPartSplit&) = delete;
  RfPartSplit(RfPartSplit&&) = delete;
  RfPartSplit& operator=(RfPartSplit&&) = delete;
  ~RfPartSplit() override;
  void run(sim::RfSimulator& sim, io::RfFrame& out) noexcept override;
  /// Steps whose part 1 the helper did (the rest the caller did).
  [[nodiscard]] long helped_steps() const noexcept { return helped_.load(); }
  /// The helper thread's nice value from its next step on (StageWorker::set_nice).
  void set_nice(int nice);

private:
  void loop();
  void step(bool finish) noexcept;
  static void part1(sim::RfSimulator& sim, io::RfFrame& out, bool finish) noexcept;
  std::mutex m_;
  std::condition_variable cv_;
  std::uint64_t gen_ = 0;      ///< step offered (under m_)
  std::uint64_t finished_ = 0; ///< step the helper finished (under m_)
  bool quit_ = false;
  std::optional<int> nice_;         ///< a nice value for the helper not yet applied (under m_)
  sim::RfSimulator* sim_ = nullptr; ///< the step's frame (under m_)
  io::RfFrame* out_ = nullptr;
  bool finish_ = false;
  std::atomic<std::uint64_t> claimed_{0}; ///< last step whose part 1 someone claimed
  std::atomic<long> helped_{0};
  std::thread helper_; ///< last: its thread starts once the rest is built
};

/// The world's truth of one RF frame.
struct FrameTruth {
  double t_s = 0.0;
  sim::ScannerFault fault{}; ///< injected for this frame
  double indentation_m = 0.0;
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  std::shared_ptr<const sim::ContactSolution> solution;
};

class SimWorld final {
public:
  /// Loads the URDF, solves the start pose (throws io::ConfigError naming
  /// the key when unreachable), configures and activates the devices and
  /// solves the contact at the start pose.
  explicit SimWorld(const SessionConfig& cfg);
  SimWorld(const SimWorld&) = delete;
  SimWorld& operator=(const SimWorld&) = delete;
  SimWorld(SimWorld&&) = delete;
  SimWorld& operator=(SimWorld&&) = delete;
  ~SimWorld() = default;

  [[nodiscard]] sim::SimulatedRobot& robot() noexcept { return *robot_; }
  [[nodiscard]] sim::SimulatedForceSensor& force() noexcept { return *sensor_; }
  [[nodiscard]] sim::SimulatedHaptic& haptic() noexcept { return *haptic_; }
  [[nodiscard]] sim::SimulatedScanner& scanner() noexcept { return *scanner_; }
  [[nodiscard]] const kinematics::RobotKinematics& kinematics() const noexcept { return *kin_; }
  [[nodiscard]] const ScriptedOperator& script() const noexcept { return *op_; }
  [[nodiscard]] const geometry::Matrix4& s_M_cp() const noexcept { return s_M_cp_; }
  [[nodiscard]] const geometry::Matrix4& br_M_cp_start() const noexcept { return br_M_cp_start_; }
  /// Session clock at timeline t = 0 (after the calibration).
  [[nodiscard]] double clock0() const noexcept { return clock0_; }
  [[nodiscard]] long calibration_ticks() const noexcept { return cal_ticks_; }

  /// Start-up gravity/bias calibration, probe in the air: static poses, each
  /// reached by a pose servo on the start pose and averaged
  /// (control/gravity_compensation.hpp). Not logged.
  [[nodiscard]] control::GravityCalibration calibrate();

  /// Faults of the schedule active at timeline time t, into the devices.
  void inject(double t) noexcept;
  /// One tick of physics on the true pose; the sensor samples the contact.
  /// `move_hand`: the simulated hand moves the haptic device (off when the
  /// console's handler replaces it). Returns the true contact force.
  double advance(double clock_s, bool move_hand) noexcept;
  /// True when the robot's command watchdog holds the arm.
  [[nodiscard]] bool command_timed_out() const noexcept { return robot_->command_timed_out(); }

  // ---- RF synthesis (the scanner's own thread) ---------------------------
  [[nodiscard]] bool rf_pending() const noexcept { return rf_pending_; }
  [[nodiscard]] bool rf_busy() { return rf_stage_.busy(); }
  /// The RF synthesis threads' nice value from the next frame on (paced
  /// runs: session.world_rf_nice, so that the product's stages win the cores).
  void set_rf_nice(int nice);
  /// 0, or the errno of the RF thread's last nice change (after rf_collect()).
  [[nodiscard]] int rf_nice_error() const { return rf_stage_.nice_error(); }
  /// Collects the finished frame (blocks until the RF stage is idle).
  void rf_collect();
  /// Starts the frame due at `frame_clock_s`, probe at its true pose now.
  void rf_start(double frame_clock_s);
  /// The truth of the frame the scanner holds now (the last one collected).
  [[nodiscard]] const FrameTruth& last_frame() const noexcept { return rf_job_; }
  /// The phantom's frame in the robot base (the world's set-up).
  [[nodiscard]] const geometry::Matrix4& br_M_ph() const noexcept { return br_M_ph_; }
  [[nodiscard]] int rf_frames() const noexcept { return rf_frames_; }
  [[nodiscard]] double rf_ms_per_frame() const noexcept {
    return rf_frames_ > 0 ? rf_ms_sum_ / rf_frames_ : 0.0;
  }
  [[nodiscard]] int solves() const noexcept { return solves_; }
  [[nodiscard]] const FaultSchedule& faults() const noexcept { return faults_; }
  /// The contact solution at the start pose (sizes the truth workspace).
  [[nodiscard]] const sim::ContactSolution& start_solution() const noexcept { return *start_solution_; }

private:
  [[nodiscard]] std::shared_ptr<const sim::ContactSolution> solve(const Eigen::Isometry3d& ph_M_cp);
  void rf_work();

  const SessionConfig& cfg_;
  FaultSchedule faults_;
  double dt_;
  geometry::Matrix4 s_M_cp_, e_M_s_, br_M_ph_, ph_M_br_, br_M_cp_start_;
  Eigen::Isometry3d ph_M_cp_start_ = Eigen::Isometry3d::Identity();
  std::unique_ptr<kinematics::RobotKinematics> kin_;
  std::unique_ptr<sim::SimulatedRobot> robot_;
  std::unique_ptr<sim::SimulatedForceSensor> sensor_;
  long cal_ticks_ = 0;
  double clock0_ = 0.0;
  std::unique_ptr<ScriptedOperator> op_;
  std::unique_ptr<sim::SimulatedHaptic> haptic_;
  std::unique_ptr<sim::SimulatedScanner> scanner_;
  sim::ContactSolver solver_;
  std::shared_ptr<const sim::ContactSolution> solution_; ///< the world's contact (control thread)
  std::shared_ptr<const sim::ContactSolution> start_solution_;
  int solves_ = 0;
  // RF stage: rf_job_ and rf_solution_ are the stage's between rf_start() and rf_collect().
  FrameTruth rf_job_;
  std::shared_ptr<const sim::ContactSolution> rf_solution_;
  bool rf_produced_ = false, rf_pending_ = false;
  int rf_frames_ = 0;
  double rf_ms_sum_ = 0.0;
  std::unique_ptr<RfPartSplit> rf_split_; ///< rf.threads = 2
  StageWorker rf_stage_;                  ///< last: its thread starts once the rest is built
};

/// Running means of the elastogram quality against the world's truth, on
/// the imaging thread (an ImagingObserver). taken() records the truth of each
/// frame the imaging pipeline takes, on the control thread while it is idle.
class TruthScorer final : public ImagingObserver {
public:
  TruthScorer(const SessionConfig& cfg, const io::RfFrame& frame_template,
              const io::FloatMap& strain_template, const sim::ContactSolution& start);
  void taken(std::uint64_t push_index, const FrameTruth& f) { ring_[push_index % ring_.size()] = f; }
  void on_frame(const ImagingFrame& f) override;

  double snre_sum = 0.0, cnr_sum = 0.0, bias_sum = 0.0, rmse_sum = 0.0;
  double truth_snre_sum = 0.0, truth_cnr_sum = 0.0; ///< the truth's own figures (issue 13)
  /// Σ (estimate - truth)² and Σ truth² over every compared point of every
  /// scored pair: the run's normalised RMS error is sqrt of their ratio
  /// (pooled, not a mean of per-pair ratios, which a pair with almost no
  /// true strain, at a turn of the palpation, would dominate).
  double error_sq_sum = 0.0, truth_sq_sum = 0.0;
  int n = 0, n_cnr = 0, n_truth_snre = 0, n_truth_cnr = 0;

private:
  const SessionConfig& cfg_;
  std::vector<FrameTruth> ring_;
  sim::StrainWorkspace ws_;
  io::FloatMap truth_;
  std::vector<std::int16_t> regions_; ///< elasto/metrics.hpp labels of truth_'s elements
  double margin_m_;                   ///< the estimator kernel's axial reach
};

} // namespace palpa::runtime
