/**
 * Image geometry: fan pixels ↔ RF pixels (u = scan line, v = RF sample) ↔
 * strain-map elements, from the hello message (PROTOCOL.md).
 *
 * Fan pixel (ix, iz) lies at x = x_min_m + ix·pixel_m, z = z_min_m + iz·pixel_m
 * (metres from the probe's centre of curvature, z along the probe axis).
 * Convex probe: r = √(x² + z²), θ = atan2(x, z),
 *   u = θ / pitch_rad + (lines − 1)/2,  v = (r − radius_m) / axial_resolution_m.
 * Strain-map element (i, j) is at (u, v) = offset + (i, j)·spacing.
 *
 * Fan and map indices are continuous here: the integer values are the
 * sample positions, so a canvas pixel ix covers fan x ∈ [ix − ½, ix + ½)
 * (canvas coordinate = index + ½).
 */
import type { FanGeometry, ProbeGeometry, StrainGrid } from './protocol';

export interface Geometry {
  probe: ProbeGeometry;
  fan: FanGeometry;
  strain_grid: StrainGrid;
}

export interface UV { u: number; v: number }
export interface XY { x: number; y: number }

/** Fan pixel (ix, iz) → RF pixel (u, v). For a linear probe (convex false) pitch_rad is read as the line pitch in metres and z as depth (an assumption: PROTOCOL.md only gives the convex form). */
export function fanToRf(g: Geometry, ix: number, iz: number): UV {
  const x = g.fan.x_min_m + ix * g.fan.pixel_m;
  const z = g.fan.z_min_m + iz * g.fan.pixel_m;
  const c = (g.probe.lines - 1) / 2;
  if (!g.probe.convex) return { u: x / g.probe.pitch_rad + c, v: z / g.probe.axial_resolution_m };
  const r = Math.hypot(x, z);
  const theta = Math.atan2(x, z);
  return { u: theta / g.probe.pitch_rad + c, v: (r - g.probe.radius_m) / g.probe.axial_resolution_m };
}

/** RF pixel (u, v) → fan pixel (ix, iz); the inverse of fanToRf. */
export function rfToFan(g: Geometry, u: number, v: number): { ix: number; iz: number } {
  const c = (g.probe.lines - 1) / 2;
  let x: number, z: number;
  if (!g.probe.convex) {
    x = (u - c) * g.probe.pitch_rad;
    z = v * g.probe.axial_resolution_m;
  } else {
    const theta = (u - c) * g.probe.pitch_rad;
    const r = g.probe.radius_m + v * g.probe.axial_resolution_m;
    x = r * Math.sin(theta);
    z = r * Math.cos(theta);
  }
  return { ix: (x - g.fan.x_min_m) / g.fan.pixel_m, iz: (z - g.fan.z_min_m) / g.fan.pixel_m };
}

/** Strain-map element (i, j) → RF pixel (u, v). */
export function mapToRf(grid: StrainGrid, i: number, j: number): UV {
  return { u: grid.offset[0] + i * grid.spacing[0], v: grid.offset[1] + j * grid.spacing[1] };
}

/** RF pixel (u, v) → strain-map element (i, j) (continuous). */
export function rfToMap(grid: StrainGrid, u: number, v: number): { i: number; j: number } {
  return { i: (u - grid.offset[0]) / grid.spacing[0], j: (v - grid.offset[1]) / grid.spacing[1] };
}

/** Whether (u, v) lies inside the RF frame (scan lines 0..lines−1, samples 0..samples−1). */
export function insideFrame(p: ProbeGeometry, uv: UV): boolean {
  return uv.u >= 0 && uv.u <= p.lines - 1 && uv.v >= 0 && uv.v <= p.samples - 1;
}

/** Clamp (u, v) into the RF frame. */
export function clampToFrame(p: ProbeGeometry, uv: UV): UV {
  return { u: Math.min(p.lines - 1, Math.max(0, uv.u)), v: Math.min(p.samples - 1, Math.max(0, uv.v)) };
}

export interface RoiBox { u: number; v: number; w_lines: number; h_samples: number }

/**
 * The ROI outline (centre u, v; width w_lines scan lines, height h_samples
 * samples) as a closed polygon in fan *canvas* coordinates (index + ½): the
 * rectangle in (u, v) is a ring sector in the fan, so each edge is sampled.
 */
export function roiOutlineFan(g: Geometry, roi: RoiBox, perEdge = 12): XY[] {
  const u0 = roi.u - roi.w_lines / 2, u1 = roi.u + roi.w_lines / 2;
  const v0 = roi.v - roi.h_samples / 2, v1 = roi.v + roi.h_samples / 2;
  const corners: [number, number][] = [[u0, v0], [u1, v0], [u1, v1], [u0, v1]];
  const out: XY[] = [];
  for (let e = 0; e < 4; e++) {
    const [ua, va] = corners[e]!;
    const [ub, vb] = corners[(e + 1) % 4]!;
    for (let k = 0; k < perEdge; k++) {
      const t = k / perEdge;
      const f = rfToFan(g, ua + t * (ub - ua), va + t * (vb - va));
      out.push({ x: f.ix + 0.5, y: f.iz + 0.5 });
    }
  }
  return out;
}

/** The ROI as a rectangle in strain-map canvas coordinates (index + ½). */
export function roiRectMap(grid: StrainGrid, roi: RoiBox): { x: number; y: number; w: number; h: number } {
  const a = rfToMap(grid, roi.u - roi.w_lines / 2, roi.v - roi.h_samples / 2);
  const b = rfToMap(grid, roi.u + roi.w_lines / 2, roi.v + roi.h_samples / 2);
  return { x: a.i + 0.5, y: a.j + 0.5, w: b.i - a.i, h: b.j - a.j };
}
