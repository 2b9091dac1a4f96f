/** Messages copied from PROTOCOL.md (the examples there), as plain JSON objects. */
import type { Geometry } from '../src/geometry';

export function helloJson(): Record<string, unknown> {
  return {
    type: 'hello', protocol: 4, client_id: 3, controller_id: null,
    robot: {
      name: 'viper_s850', urdf: '/robot.urdf', joints: ['joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'joint_6'],
      base_link: 'base_link', tip_link: 'flange',
      phantom_top_center_br_m: [0.5, 0.0, 0.1], phantom_size_m: [0.14, 0.1, 0.14],
    },
    probe: { convex: true, lines: 128, samples: 5120, radius_m: 0.0398, pitch_rad: 0.01068, axial_resolution_m: 1.925e-5 },
    fan: { width: 460, height: 420, x_min_m: -0.07, z_min_m: 0.01, pixel_m: 0.0002 },
    strain_grid: { lines: 128, samples: 560, offset: [0, 30.5], spacing: [1, 9] },
    limits: {
      f0_N: [1, 10], delta_f_N: [0, 6], period_s: [0.5, 10],
      lambda_f_per_s: [1, 50], lambda_te_per_s: [0.5, 20], force_ceiling_N: 20,
    },
    params: { f0_N: 5, delta_f_N: 3, period_s: 2, lambda_f_per_s: 20, lambda_te_per_s: 6 },
    handler_limits: { translation_m: 0.05, rotation_rad: 0.5, timeout_s: 0.3 },
    telemetry_rate_hz: 30,
    modulus: null,
  };
}

export function telemetryJson(): Record<string, unknown> {
  return {
    type: 'telemetry', t: 12.345, mode: 'palpation', contact: true,
    f_des: 6.1, f_meas: 6.05, f_true: 6.02, haptic_fz: 0.0,
    fault: '', degraded: '', overruns: 0,
    frame_id: 480, frame_rate_hz: 40.0, rf_latency_s: 0.05,
    tick_us: { median: 35.0, p99: 80.0, max: 120.0 },
    roi: { u: 63.5, v: 1714.0, w_lines: 3.6, h_samples: 260.0, strain: 0.011, k: 410.0 },
    q: [0.0, 0.3, 0.6, 0.0, 0.67, 0.0],
    br_M_cp: [1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, 0.2, 0, 0, 0, 1],
    controller_id: 3, viewers: 2, recording: true, deadman: false,
    params: { f0_N: 5, delta_f_N: 3, period_s: 2, lambda_f_per_s: 20, lambda_te_per_s: 6 },
    handler: { gaps: 1500, gap_ms: { p50: 20, p99: 41, max: 63 } },
  };
}

/** The convex-probe geometry of the PROTOCOL.md hello. */
export function geometry(): Geometry {
  return {
    probe: { convex: true, lines: 128, samples: 5120, radius_m: 0.0398, pitch_rad: 0.01068, axial_resolution_m: 1.925e-5 },
    fan: { width: 460, height: 420, x_min_m: -0.07, z_min_m: 0.01, pixel_m: 0.0002 },
    strain_grid: { lines: 128, samples: 560, offset: [0, 30.5], spacing: [1, 9] },
  };
}
