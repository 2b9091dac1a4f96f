#pragma once
/// @file
/// The 1 kHz haptic rendering loop of the haptic feedback mode (paper
/// Section III-B.2): the ROI follows the handler (Eq. 18), the ROI strain
/// sets a target stiffness (stiffness.hpp), and a virtual spring along the
/// handler's z axis pushes back, F_z = −k_r Δz for a push Δz < 0 below the
/// reference plane (the handler's z when the mode started), 0 otherwise.
///
/// Per tick, in this order (each term named in renderer.cpp):
///  1. inputs checked: a non-finite handler position is a fault; the force
///     fades out and nothing else is updated;
///  2. ROI moved by Eq. (18); ROI strain and target stiffness from the latest
///     elastogram, unless it is stale (older than `stale_after_s`) or the
///     ROI has no valid strain; with `StiffnessParams::law` = modulus the
///     target comes from the ROI's modulus E_roi on the latest modulus map
///     (weighted like the strain, stiffness.hpp), unless that map is older
///     than `modulus_stale_after_s` or holds no valid modulus in the ROI
///     (both targets are reported whenever their maps allow);
///  3. rendered stiffness: first-order low-pass of the target (time constant
///     `stiffness_time_constant_s`) then a rate limit
///     (`max_stiffness_rate_N_per_m_per_s`): the elastogram changes at frame
///     rate, the loop at 1 kHz, and a step in k must not become a step in F;
///  4. fade gain g ∈ [0, 1], moving toward 1 while the estimate is usable and
///     toward 0 otherwise at 1/`fade_s` per second;
///  5. passivity (Hannaford & Ryu, "Time-domain passivity control of haptic
///     interfaces", IEEE TRA 18(1), 2002): the observer integrates the energy
///     that flowed into the virtual environment, E_obs += −F_prev (z − z_prev)
///     (zero-order hold of the force applied over the last period); when
///     E_obs < 0 the controller adds damping F_pc = −α ż with
///     α = min(α_max, −E_obs / (ż² dt)), dissipating the deficit in one tick;
///  6. the force step per tick is limited to `max_force_step_N` and |F| to
///     `max_force_N` (Virtuose 6D continuous force ≈ 8.5 N); a non-finite
///     value is replaced by 0, so NaN or Inf never reaches the device.
///
/// Construction allocates (the virtual probe's mask); start() and tick()
/// are real-time safe: noexcept, no allocation, no I/O.

#include <cstdint>

#include "palpa/haptics/stiffness.hpp"
#include "palpa/haptics/virtual_probe.hpp"

namespace palpa::haptics {

struct RendererParams {
  double rate_hz = 1000.0;
  double stiffness_time_constant_s = 0.05;
  double max_stiffness_rate_N_per_m_per_s = 10000.0;
  /// Per tick (250 N/s at 1 kHz): stops jumps, yet lets the stiffest spring
  /// follow a fast hand (2500 N/m × 0.1 m/s); a lower bound would slew-limit
  /// the spring itself, and a lagging spring returns more energy than it took.
  double max_force_step_N = 0.25;
  double max_force_N = 8.5;   ///< device saturation
  double stale_after_s = 0.2; ///< no new elastogram for this long: fade out
  double fade_s = 0.25;       ///< duration of a full fade, 1 → 0 or 0 → 1
  /// α_max of the passivity controller (device-dependent: the damping the
  /// device renders stably). 100 N·s/m keeps the observed energy above −1 mJ
  /// after a 4x stiffness step (tests/haptics).
  double max_damping_N_s_per_m = 100.0;
  bool paper_literal_force = false; ///< render |Eq. (14)-(16)| = A E_ref ε̄ against a push instead

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// The latest elastogram as the imaging side publishes it. `confidence`
/// may be null; `reference_strain` is ε_ref, computed with the map by its
/// producer (reference_strain()).
struct Elastogram {
  const io::FloatMap* strain = nullptr;
  const io::FloatMap* confidence = nullptr;
  double reference_strain = 0.0;
  /// When the product took the pair's post frame, on its own clock (the
  /// haptic input's t_s): what the staleness checks measure age from. Not the
  /// frame's own stamp (strain->timestamp_s), which is the scanner's clock,
  /// e.g. Unix time over ROS 2 or OpenIGTLink.
  double timestamp_s = 0.0;
  std::uint64_t frame_id = 0;
  /// The latest Young's modulus map (Pa, NaN = none) on the strain's grid,
  /// or null; when its post frame was taken, on the same clock.
  const io::FloatMap* modulus = nullptr;
  double modulus_timestamp_s = 0.0;
};

struct HapticInput {
  double t_s = 0.0;
  double h_x_m = 0.0; ///< translation of h0_M_h (Eq. 3): in-plane x → ROI lateral
  double h_y_m = 0.0; ///< in-plane y → ROI axial
  double h_z_m = 0.0; ///< along the handler z: negative = pushing
};

enum class HapticStatus : std::uint8_t {
  ok,
  stale_elastogram, ///< none, or older than stale_after_s: fading
  no_valid_strain,  ///< the ROI holds too little valid strain: fading
  invalid_input,    ///< non-finite handler position: fading
};
[[nodiscard]] const char* to_string(HapticStatus s) noexcept;

struct HapticOutput {
  HapticStatus status = HapticStatus::stale_elastogram;
  double fz_N = 0.0;               ///< force to send along the handler z
  double roi_u = 0.0, roi_v = 0.0; ///< ROI centre, RF pixels (scan line, sample)
  double roi_strain = 0.0;         ///< ε̄_roi (last valid)
  double roi_modulus_Pa = 0.0;     ///< E_roi on the modulus map (last valid)
  double k_strain_N_per_m = 0.0;   ///< target of the strain-ratio law (last valid)
  double k_modulus_N_per_m = 0.0;  ///< target of the modulus law (last valid)
  double k_target_N_per_m = 0.0;   ///< the target of the configured law
  double k_rendered_N_per_m = 0.0;
  double fade = 0.0;              ///< g
  double energy_J = 0.0;          ///< E_obs
  double damping_N_s_per_m = 0.0; ///< α applied this tick
};

class HapticRenderer final {
public:
  /// Throws std::invalid_argument on bad parameters.
  HapticRenderer(const RendererParams& rp, const StiffnessParams& sp, const VirtualProbeParams& vp,
                 const GridGeometry& grid, double reference_depth_m);

  /// Enters the haptic mode: ROI centred at (u0, v0) RF pixels, the handler's
  /// current position is the reference (the caller passes h0_M_h relative to
  /// it), stiffness and energy reset, force faded in from 0.
  void start(double u0, double v0) noexcept;

  /// One 1 kHz tick. `latest` may be null (no elastogram yet). Real-time safe.
  [[nodiscard]] const HapticOutput& tick(const HapticInput& in, const Elastogram* latest) noexcept;

  [[nodiscard]] const VirtualProbe& probe() const noexcept { return probe_; }
  [[nodiscard]] VirtualProbe& probe() noexcept { return probe_; }
  [[nodiscard]] const HapticOutput& last() const noexcept { return out_; }

private:
  RendererParams rp_;
  StiffnessParams sp_;
  VirtualProbe probe_;
  double dt_ = 1e-3;
  bool have_k_ = false;
  double k_filtered_ = 0.0;
  double z_prev_ = 0.0;
  double f_prev_ = 0.0;
  HapticOutput out_{};
};

} // namespace palpa::haptics
