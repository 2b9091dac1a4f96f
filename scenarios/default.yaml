# Default simulated session (issue 3): the paper's 4DC7-3/40 convex probe on a
# 140 x 100 x 140 mm phantom (25 kPa) with three stiff inclusions, one hypoechoic.
# Phantom frame: origin at the top-surface centre, y down (depth), x/z horizontal.
phantom:
  size_m: [0.14, 0.10, 0.14]
  background_modulus_pa: 25000
  poisson_ratio: 0.495
  inclusions:
    - {center_m: [-0.025, 0.030, 0.0], semi_axes_m: [0.006, 0.006, 0.006], modulus_pa: 75000}
    - {center_m: [0.020, 0.050, 0.0], semi_axes_m: [0.008, 0.008, 0.008], modulus_pa: 100000,
       amplitude_ratio: 0.5}
    - {center_m: [-0.010, 0.070, 0.0], semi_axes_m: [0.010, 0.010, 0.010], modulus_pa: 125000}
probe:
  lines: 128
  line_pitch_rad: 0.01068
  radius_m: 0.0398
  samples: 7680
  sampling_frequency_hz: 40.0e6
  sound_speed_m_per_s: 1540
  elevation_contact_width_m: 0.012
pose: {lateral_m: 0.0, elevation_m: 0.0, yaw_rad: 0.0}
fem:
  element_size_m: 0.0025
  modulus_subsamples: 3
  resolve_lateral_threshold_m: 0.001
  resolve_angle_threshold_rad: 0.01
rf:
  center_frequency_hz: 4.5e6
  fractional_bandwidth: 0.6
  lateral_fwhm_m: 0.0015
  elevation_fwhm_m: 0.004
  attenuation_db_per_cm_per_mhz: 0.5
  noise_enabled: true
  snr_db: 30
  snr_reference_depth_m: 0.05
  scatterers_per_cell: 10
  lateral_margin_m: 0.005
  signal_rms_counts: 1500
  frame_rate_hz: 40
  seed: 20261213
palpation:
  mean_indentation_m: 0.004
  amplitude_m: 0.002
  period_s: 2.0
