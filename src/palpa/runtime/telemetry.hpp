#pragma once
/// @file
/// Control telemetry rows and their CSV form (DESIGN.md "Data formats": one
/// row per logged tick, header row, SI units). The column names are shared
/// by `palpa control-demo` and the closed-loop simulation:
///
///   t, mode, f_des, f_meas, v_f_y, vte_0..vte_5, vp_0..vp_5, ete_0..ete_5,
///   px, py, pz, qw, qx, qy, qz      br_M_cp (m, unit quaternion, qw ≥ 0)
///   hx, hy, hz, hqw, hqx, hqy, hqz  h0_M_h  (Eq. 3)
///
/// Twists are (v_x, v_y, v_z, ω_x, ω_y, ω_z) in the probe frame F_cp;
/// `vte_*` is ṽ_te (Eq. 10), the teleoperation part actually applied, so
/// that vp = v_f + vte holds column by column (Eq. 11).

#include <array>
#include <cstdint>
#include <ostream>
#include <string_view>

#include "palpa/control/controller.hpp"

namespace palpa::runtime {

/// Operating mode as logged (the mode machine's states).
enum class Mode { idle, palpation, teleoperation, haptic_feedback, safe_stop };

[[nodiscard]] std::string_view to_string(Mode m) noexcept;

struct ControlTelemetry {
  double t_s = 0.0;
  Mode mode = Mode::idle;
  double f_des_N = 0.0;
  double f_meas_N = 0.0;
  double v_f_y = 0.0;
  std::array<double, 6> vte{};
  std::array<double, 6> vp{};
  std::array<double, 6> ete{};
  std::array<double, 7> probe_pose{}; ///< px py pz qw qx qy qz of br_M_cp
  std::array<double, 7> h0_M_h{};     ///< hx hy hz hqw hqx hqy hqz

  /// Fills the row from one controller output and the probe pose it was computed at.
  static ControlTelemetry from(double t_s, Mode mode, double f_meas_N, const geometry::Matrix4& br_M_cp,
                               const control::ControllerOutput& out) noexcept;
};

/// Writes the header line (no trailing columns).
void write_control_header(std::ostream& os);
/// Writes one row (no newline), values with 9 significant digits.
void write_control_row(std::ostream& os, const ControlTelemetry& row);

inline constexpr std::size_t kControlColumnCount = 37;
/// The column names in order, for readers and tests.
[[nodiscard]] const std::array<std::string_view, kControlColumnCount>& control_columns() noexcept;

/// A row of the closed-loop simulation (`palpa sim`): the control columns,
/// then
///   roi_u, roi_v      ROI centre, RF pixels (scan line, sample); empty outside haptic feedback
///   strain_roi        ε̄_roi of the last valid elastogram (dimensionless); empty outside haptic feedback
///   k_rendered        rendered stiffness, N/m; empty outside haptic feedback
///   haptic_fz         force sent to the haptic device along the handler z, N
///   frame_id          id of the newest elastogram published to the haptic loop (0: none yet)
///   path_index        haptic square-path position 0..positions-1; empty outside the repetitions
///   repetition        repetition 0..repetitions-1; empty outside the repetitions
///   f_true            the simulated world's true contact force along the probe axis, N
///   k_est             K in Eq. (2) this tick, N/m (the online estimate when it runs)
///   fault             the supervisor's latched fault (SafeStop cause); empty when none
///   degraded          latched degraded state: haptic_lost (teleoperation stopped,
///                     palpation holding F0, haptic force off) or haptics_faded
///                     (no new elastogram); empty when none
///   injected          simulated faults active this tick ("force_spike+rf_dropout"); empty when none
///   overruns          control periods missed so far (stalls, late ticks)
///   indentation       the supervisor's probe depth below the first contact, m (0 before it)
/// Plain data: filled in the 1 kHz loop without allocation, formatted later.
struct SessionTelemetry {
  ControlTelemetry control{};
  bool haptic_on = false;
  double roi_u = 0.0, roi_v = 0.0, strain_roi = 0.0, k_rendered = 0.0;
  double haptic_fz = 0.0;
  std::uint64_t frame_id = 0;
  int path_index = -1; ///< < 0: empty
  int repetition = -1;
  double f_true = 0.0;
  double k_est = 0.0;
  const char* fault = "";     ///< a static string (runtime::to_string(Fault)), "" = none
  const char* degraded = "";  ///< a static string, "" = none
  std::uint16_t injected = 0; ///< runtime::FaultMask
  long overruns = 0;
  double indentation_m = 0.0;
};

inline constexpr std::size_t kSessionColumnCount = kControlColumnCount + 15;
[[nodiscard]] const std::array<std::string_view, kSessionColumnCount>& session_columns() noexcept;
void write_session_header(std::ostream& os);
/// One row (no newline).
void write_session_row(std::ostream& os, const SessionTelemetry& row);

} // namespace palpa::runtime
