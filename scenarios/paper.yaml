# The paper's experiment (Section IV), the default scenario of `palpa sim`.
# Units are SI; every key is optional and range-checked. Three groups of sections:
#   the simulated world: phantom, probe, pose, fem, rf (src/palpa/sim/scenario.hpp),
#     placement, arm, sensor, hand, operator, faults (src/palpa/runtime/session_config.hpp);
#   the product, the same on real devices: robot, calibration, control, supervisor,
#     realtime, haptics, elasto, recorder, console (src/palpa/runtime/product_setup.hpp);
#   the run: session, snapshots.
#
# Timeline (t = 0 after the start-up gravity/bias calibration):
#   0 s       palpation engaged, probe 5 mm above the phantom: approach and contact
#   2.5 s     Eq. (1) oscillation starts, F0 = 5 N, dF = 3 N, T = 2 s (IV-A, Fig. 6a)
#   13 s      handler button 1: teleoperation; translations along x and z, rotations
#             about z (Fig. 5), with rests between the motions, until 52 s
#   52 s      handler button 2: haptic feedback; the user pushes 1 cm down, then the
#             ROI follows a square path, 110 positions at 40 per second, 50 times
#             (IV-B, Fig. 8-9), until 190.5 s

# ---- the simulated world ----
# Phantom (ABDFAN-like): soft background, three stiff "cysts", one hypoechoic.
# Frame: origin at the top-surface centre, y down (depth), x lateral, z elevation.
phantom:
  size_m: [0.14, 0.10, 0.14]
  background_modulus_pa: 40000
  poisson_ratio: 0.495
  inclusions:
    - {center_m: [-0.025, 0.030, 0.0], semi_axes_m: [0.006, 0.006, 0.006], modulus_pa: 120000}
    - {center_m: [0.022, 0.050, 0.0], semi_axes_m: [0.008, 0.008, 0.008], modulus_pa: 160000,
       amplitude_ratio: 0.5}
    - {center_m: [-0.010, 0.074, 0.0], semi_axes_m: [0.010, 0.010, 0.010], modulus_pa: 200000}
probe:                      # 4DC7-3/40 convex probe, 2-D mode
  lines: 128
  line_pitch_rad: 0.01068
  radius_m: 0.0398
  samples: 5120            # imaging depth 98.6 mm: the phantom's 10 cm (7680 samples would image the table)
  sampling_frequency_hz: 40.0e6
  sound_speed_m_per_s: 1540
  elevation_contact_width_m: 0.02
pose: {lateral_m: 0.0, elevation_m: 0.0, yaw_rad: 0.0}
fem:
  element_size_m: 0.0025
  resolve_lateral_threshold_m: 0.001
  resolve_angle_threshold_rad: 0.01
rf:
  center_frequency_hz: 4.5e6
  fractional_bandwidth: 0.6
  snr_db: 30
  lateral_margin_m: 0.006        # scatterers beyond the initial sector, for lateral probe motion
  frame_rate_hz: 40
  seed: 20261213

placement:                  # the phantom in front of the robot on the table
  phantom_top_center_br_m: [0.50, 0.0, 0.10]
  start_height_m: 0.005

arm: {actuator_time_constant_s: 0.01, command_timeout_s: 0.01}   # the simulated arm

sensor:                     # ATI Gamma-like, with the probe and its holder: the true load
  mass_kg: 0.62
  com_s_m: [0.002, -0.003, 0.065]
  force_bias_N: [0.8, -0.5, 1.2]
  torque_bias_Nm: [0.02, -0.01, 0.015]
  force_noise_N: 0.03
  torque_noise_Nm: 0.002

hand:                       # the simulated hand on a Virtuose 6D-like device
  mass_kg: 0.6
  stiffness_N_per_m: 300
  damping_N_s_per_m: 19
  max_force_N: 8.5

# ---- the run ----
session:
  duration_s: 190.5
  seed: 1
  score_every_frames: 8     # SNRe/CNR against the simulator's truth on every 8th frame
  world_rf_nice: 10         # paced runs: the world's RF synthesis threads at nice 10, the product's stages at 0 (the world degrades first)

# ---- the product ----
robot:                      # Viper s850 (kinematics) and the tool on its flange
  urdf: ../robots/viper_s850.urdf
  q_seed: [0.0, 0.3, 0.6, 0.0, 0.67, 0.0]   # elbow up, flange facing down
  sensor_offset_m: 0.03
  probe_length_m: 0.15

calibration: {tilt_rad: 0.35, move_s: 0.4, settle_s: 0.15, average_s: 0.1}

control:
  f0_N: 5.0
  delta_f_N: 3.0
  period_s: 2.0             # see the README: elastography strain per frame vs force-loop lag
  ramp_s: 1.0
  oscillation_delay_s: 2.5
  lambda_f_per_s: 20.0
  contact_stiffness_N_per_m: 1000   # the phantom's slope dF/dd between 5 and 8 N (FEM: ~1000 N/m)
  lambda_te_per_s: 6.0      # ln(20)/6 = 0.5 s to 5 %: the paper's ~0.5 s convergence
  contact_threshold_N: 1.0
  online_stiffness: {enabled: false, lag_samples: 50, forgetting: 0.999, min_N_per_m: 200, max_N_per_m: 20000}

supervisor:
  force_ceiling_N: 20.0
  max_linear_speed_m_per_s: 0.05
  max_angular_speed_rad_per_s: 0.5
  max_tilt_rad: 0.6
  max_indentation_m: 0.014   # below the first contact (1 N): the phantom gives ~15 N there

haptics:                    # the renderer (Eq. 14-18, DESIGN.md "Decisions")
  max_force_N: 8.5
  k_reference_N_per_m: 300
  k_min_N_per_m: 50
  k_max_N_per_m: 2500
  roi_width_m: 0.005
  roi_height_m: 0.005
  motion_scale: 1.0

elasto:
  method: plain             # plain NCC in the loop (README: "Elastography estimators")
  window_length_m: 0.002
  window_overlap: 0.8
  strain_kernel_length_m: 0.003
  min_correlation: 0.75
  pairing: band
  band_min_strain: 0.004
  band_max_strain: 0.012
  history_frames: 16

# Live Young's modulus (issue 15; src/palpa/runtime/modulus_setup.hpp). Off by default:
# paced 30 s runs with it on reached 1.52-1.59 maps/s at rate_hz 2 (the cap; 106-131 ms wall per
# map, ~50 ms of it CPU) and 2.24 maps/s at rate_hz 4 on the shared 2-core machine (load 11-13),
# short of 2 maps/s with 30 % margin (2.6) beside a console session (README "Quantitative
# elastography"); rate_hz caps it (at most rate_hz maps/s).
# On: --set modulus.enabled=true --set modulus.render_law=modulus
modulus:
  enabled: true             # reconstruction on its own thread; modulus/ maps beside their truth in the run folder
  rate_hz: 4.0              # one pair reconstructed per 0.25 s of frames (lock-step: also the map's latency)
  render_law: modulus       # haptic spring k = k_per_kPa * E_roi[kPa]; strain_ratio: the paper's strain ratio (DESIGN.md)
  k_per_kPa: 6.25           # N/m per kPa: 8-400 kPa onto the device's 50-2500 N/m (40 kPa background: 250 N/m)
  stale_after_s: 2.0        # an older modulus map is not rendered (the force fades)
  average_s: 2.0            # the map rendered: mean of the reconstructions of the last 2 s (one palpation cycle)
  min_force_increment_N: 0.1   # pairs whose force changed less are skipped (sensor noise 0.03 N per sample)
  force_window_s: 0.01        # the force at a frame: line through the samples within +-10 ms of its stamp
  elevation_contact_width_m: 0.02   # the transducer's footprint in elevation (E is proportional to 1/w)
  warm_start: true          # a map starts from the previous one (3 iterations, 2 contact solves, instead of 7 and 6) ...
  cold_start_every: 8       # ... but every 8th map, which starts cold (mechanics/modulus.hpp "Warm start")

recorder: {log_period_s: 0.01}   # telemetry.csv row period (--log-every-tick: 1 kHz)
console: {handler_timeout_s: 0.5} # --ui: the virtual handler's watchdog (README "The web console")

# ---- the simulated world: the scripted operator (palpa sim --ui: the person at the console) ----
operator:
  palpation_start_s: 0.0
  teleoperation_button_s: 13.0
  handler_segments:         # handler frame: x -> probe lateral, z -> elevation, about z -> in-plane tilt
    - {start_s: 15.0, end_s: 17.0, translation_m: [0.015, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, 0.0]}
    - {start_s: 19.0, end_s: 20.5, translation_m: [0.0, 0.0, 0.003], rotation_tu_rad: [0.0, 0.0, 0.0]}
    - {start_s: 22.5, end_s: 25.0, translation_m: [0.0, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, 0.15]}
    - {start_s: 27.0, end_s: 30.0, translation_m: [-0.030, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, 0.0]}
    - {start_s: 32.0, end_s: 34.5, translation_m: [0.0, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, -0.15]}
    - {start_s: 36.5, end_s: 38.0, translation_m: [0.0, 0.0, -0.003], rotation_tu_rad: [0.0, 0.0, 0.0]}
    - {start_s: 40.0, end_s: 42.0, translation_m: [0.015, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, 0.0]}
    - {start_s: 44.0, end_s: 46.0, translation_m: [0.008, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, 0.08]}
    - {start_s: 47.5, end_s: 49.5, translation_m: [-0.008, 0.0, 0.0], rotation_tu_rad: [0.0, 0.0, -0.08]}
  haptic_button_s: 52.0
  haptic_path:
    start_s: 53.0
    side_m: 0.02            # handler metres = image metres (motion_scale 1)
    positions: 110
    positions_per_s: 40
    repetitions: 50
    push_depth_m: 0.01
    push_ramp_s: 0.5
    roi_start_depth_m: 0.033 # top-left corner: central line, 33 mm below the apex (the right edge crosses the 160 kPa inclusion at its centre, ~43 mm below the indenting apex)

  resets_s: []              # operator reset presses (leave SafeStop to Idle, clear degraded states)

# ---- the run ----
snapshots: [4.0, 11.0, 18.0, 26.0, 50.0, 53.2, 53.8, 54.4, 55.0, 55.6, 120.0, 189.0]

# ---- the simulated world: faults ----
# Fault injection (README "Safety and fault injection"); also `palpa sim --fault NAME:START:DURATION[:MAG]`.
# e.g. - {type: force_spike, start_s: 20.0, duration_s: 0.02, magnitude: 30.0}
faults: []
