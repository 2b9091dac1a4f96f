#pragma once
/// @file
/// Safety supervisor between the controller and the robot (DESIGN.md data
/// flow). Every control tick it checks the inputs' freshness and validity and
/// the contact force, latches a fault into SafeStop, and otherwise shapes the
/// commanded probe twist: virtual fixtures (workspace box, maximum tilt of
/// the probe axis from the surface normal), then velocity and acceleration
/// limits that preserve the twist's direction.
///
/// Reactions (all within the tick that sees the cause):
///  - force above the ceiling: SafeStop, retract along −y_cp at
///    `retract_speed_m_per_s` until the force falls under `release_force_N`,
///    then hold still;
///  - indentation deeper than `max_indentation_m` below the first contact
///    (along the surface normal): SafeStop, retract along −y_cp back to the
///    contact depth, then hold. This bounds what the patient feels whatever
///    the force sensor says (a sensor that under-reads makes the force loop
///    press harder: its own reading cannot catch that). The contact depth is
///    taken once per engagement, when the force first exceeds
///    `contact_force_N`, and kept until reset(): re-taking it whenever the
///    force falls would follow a drifting sensor down;
///  - a device that reports hw::Status::fault, whatever its stamp: the force
///    sensor (`force_fault`), the robot's state read (`robot_fault`) or its
///    command write (`robot_command_fault`): SafeStop, hold still;
///  - force data stale (older than `force_timeout_s`) or non-finite, robot
///    state stale (older than `robot_timeout_s`), a non-finite command or
///    pose, `max_consecutive_overruns` missed periods in a row that matter
///    (below), an operator stop: SafeStop, hold still (zero twist);
///  - missed control periods, by cause (OverrunCause, counted in
///    `overruns_by_cause`): a period missed while the probe is in contact
///    (force above `contact_force_N`) or while the robot is commanded to move
///    (the last twist sent or the new command faster than
///    `still_linear_speed_m_per_s` / `still_angular_speed_rad_per_s`)
///    matters: it counts towards `max_consecutive_overruns` (a stalled
///    control thread, e.g. the `control_stall` fault during palpation, gives
///    SafeStop as before). A period missed with the robot still and out of
///    contact is scheduling jitter: nothing moves and nothing touches the
///    patient (the robot's command watchdog holds the arm whatever the
///    product does), so it is counted as `idle` and does not stop the
///    session, unless `idle_overruns_stop` restores the strict policy;
///  - haptic data stale (older than `haptic_timeout_s`) or the haptic device
///    reporting hw::Status::fault while teleoperation
///    or haptic feedback uses the device: degraded, `haptic_lost`: the
///    teleoperation stops, palpation holds F0, the haptic force fades;
///  - during haptic feedback, no new elastogram for `rf_timeout_s`: degraded,
///    `fade_haptics`.
/// SafeStop and the degraded states are latched: they are left only by
/// reset() (the operator's), SafeStop only once the force is back under the
/// ceiling. Joint limits are enforced by the robot backend, which knows the
/// kinematics.
///
/// configure-time: the constructor validates (throws std::invalid_argument);
/// step() is real-time safe (noexcept, fixed-size, no allocation).

#include <array>
#include <cstddef>
#include <cstdint>

#include "palpa/geometry/se3.hpp"
#include "palpa/hw/device.hpp"

namespace palpa::runtime {

enum class Fault : std::uint8_t {
  none,
  force_ceiling,
  force_stale,
  force_invalid,
  command_invalid,
  pose_invalid,
  overrun,
  operator_stop,
  robot_stale,
  indentation_limit,
  force_fault,         ///< the force sensor reported Status::fault
  robot_fault,         ///< the robot's state read reported Status::fault
  robot_command_fault, ///< the robot's command write reported Status::fault
};
[[nodiscard]] const char* to_string(Fault f) noexcept;

/// Why a missed control period was counted (SupervisorOutput::overruns_by_cause).
enum class OverrunCause : std::uint8_t {
  in_contact, ///< force above contact_force_N: matters
  moving,     ///< out of contact, robot commanded to move: matters
  idle,       ///< robot still, out of contact: scheduling jitter, no SafeStop
};
inline constexpr std::size_t kOverrunCauseCount = 3;
[[nodiscard]] const char* to_string(OverrunCause c) noexcept;

struct SupervisorParams {
  double rate_hz = 1000.0;
  double force_ceiling_N = 20.0;
  double release_force_N = 0.5;
  double retract_speed_m_per_s = 0.01;
  double max_linear_speed_m_per_s = 0.05;
  double max_angular_speed_rad_per_s = 0.5;
  double max_linear_acceleration_m_per_s2 = 1.0;
  double max_angular_acceleration_rad_per_s2 = 10.0;
  geometry::Vector3 workspace_min_br = geometry::Vector3(-0.3, -0.3, -0.1); ///< probe origin box, m
  geometry::Vector3 workspace_max_br = geometry::Vector3(0.3, 0.3, 0.3);
  geometry::Vector3 surface_normal_br = geometry::Vector3(0.0, 0.0, -1.0); ///< into the tissue
  double max_tilt_rad = 0.6;       ///< angle between y_cp and the inward surface normal
  double max_indentation_m = 0.02; ///< below the first contact, along the surface normal
  double contact_force_N = 1.0;    ///< the first reading above this sets the contact depth
  double force_timeout_s = 0.005;
  double robot_timeout_s = 0.005;
  double haptic_timeout_s = 0.1;
  double rf_timeout_s = 0.2;
  /// Missed periods in a row that matter -> SafeStop (overrun). 20 ms: on
  /// this project's 2-core VM the host stalls a SCHED_FIFO thread for 5-13
  /// ms at times (README "Real time on a virtual machine"), and 5 stopped
  /// the console's e2e at its defaults in CI. 20 ms of the last twist at the
  /// 0.05 m/s speed limit is 1 mm (about 1 N on the paper's phantom), and
  /// the robot's own command watchdog holds the arm before that (10 ms in
  /// the simulated one); a stalled thread (control_stall 50 ms) still stops.
  int max_consecutive_overruns = 20;
  double still_linear_speed_m_per_s = 1e-4; ///< at or under this (and the angular bound) the robot is still
  double still_angular_speed_rad_per_s = 1e-3;
  bool idle_overruns_stop = false; ///< true: idle missed periods count towards SafeStop too (strict)

  void validate() const;
};

struct SupervisorInput {
  double t_s = 0.0;
  double f_meas_N = 0.0;       ///< s_f, along y_cp, positive in compression
  double force_stamp_s = 0.0;  ///< time of the force sample
  double robot_stamp_s = 0.0;  ///< time of the robot state br_M_cp
  double haptic_stamp_s = 0.0; ///< time of the last haptic sample
  double rf_stamp_s = 0.0;     ///< RF frame time of the elastogram the haptic loop renders
  bool teleoperation_active = false;
  bool haptics_active = false;
  int missed_periods = 0;      ///< control periods missed since the previous tick (0: on time)
  bool stop_requested = false; ///< operator stop
  geometry::Matrix4 br_M_cp = geometry::Matrix4::Identity();
  geometry::Vector6 v_cmd = geometry::Vector6::Zero(); ///< the controller's v_p, in F_cp
  /// The devices' cyclic statuses of this tick (robot_write: the previous
  /// tick's command). Only `fault` is acted on here: stale data are judged by
  /// their stamps, invalid force data arrive as a non-finite force.
  hw::Status force_status = hw::Status::ok;
  hw::Status robot_status = hw::Status::ok;
  hw::Status robot_write_status = hw::Status::ok;
  hw::Status haptic_status = hw::Status::ok; ///< read or force write of the haptic device
};

struct SupervisorOutput {
  geometry::Vector6 v_cp = geometry::Vector6::Zero(); ///< the twist to send to the robot
  bool safe_stop = false;
  Fault fault = Fault::none;    ///< latched cause while in SafeStop
  bool haptic_lost = false;     ///< degraded, latched: haptic data stale while in use
  bool fade_haptics = false;    ///< degraded, latched: haptic_lost, or no new elastogram in haptic feedback
  double indentation_m = 0.0;   ///< below the contact depth (0 before the first contact)
  bool limited = false;         ///< a fixture or limit changed the command this tick
  int consecutive_overruns = 0; ///< missed periods that matter, in a row
  long total_overruns = 0;      ///< every missed period, whatever the cause
  std::array<long, kOverrunCauseCount> overruns_by_cause{}; ///< indexed by OverrunCause
};

/// The latched degraded state's name (telemetry `degraded`): "haptic_lost",
/// "haptics_faded" or "" (static strings).
[[nodiscard]] const char* degraded_name(const SupervisorOutput& o) noexcept;

class Supervisor final {
public:
  explicit Supervisor(const SupervisorParams& p);

  /// One control tick. Real-time safe.
  [[nodiscard]] const SupervisorOutput& step(const SupervisorInput& in) noexcept;

  /// Operator reset: clears the degraded latches, and leaves SafeStop if the
  /// force is under the ceiling (forgetting the contact depth). Returns
  /// false, changing nothing, when the force forbids it.
  bool reset(double f_meas_N) noexcept;

  [[nodiscard]] const SupervisorOutput& last() const noexcept { return out_; }

  /// An elastogram stamped `rf_stamp_s` is live at `t_s` (at most
  /// rf_timeout_s old): haptic feedback on an older one fades (step()), and
  /// is not entered (ControlLoop, Refusal::no_elastogram).
  [[nodiscard]] bool rf_live(double t_s, double rf_stamp_s) const noexcept {
    return t_s - rf_stamp_s <= p_.rf_timeout_s;
  }

private:
  void enter(Fault f) noexcept;
  [[nodiscard]] OverrunCause overrun_cause(const SupervisorInput& in, bool force_finite) const noexcept;
  geometry::Vector6 shape(const SupervisorInput& in) noexcept;

  SupervisorParams p_;
  double dt_ = 1e-3;
  SupervisorOutput out_{};
  geometry::Vector6 v_prev_ = geometry::Vector6::Zero();
  bool retracting_ = false;            ///< force ceiling: back out until the force is released
  bool retracting_to_contact_ = false; ///< indentation limit: back out to the contact depth
  bool have_contact_ = false;
  double contact_depth_m_ = 0.0; ///< n · p at the first contact
};

} // namespace palpa::runtime
