import { describe, expect, it } from 'vitest';
import {
  clampToFrame, fanToRf, insideFrame, mapToRf, rfToFan, rfToMap, roiOutlineFan, roiRectMap, type Geometry,
} from '../src/geometry';
import { geometry } from './fixtures';

const g = geometry();
const { probe, fan, strain_grid: grid } = g;

/** PROTOCOL.md's closed form, written out independently of the module. */
function closedForm(ix: number, iz: number): { u: number; v: number } {
  const x = fan.x_min_m + ix * fan.pixel_m;
  const z = fan.z_min_m + iz * fan.pixel_m;
  const r = Math.sqrt(x * x + z * z);
  const theta = Math.atan2(x, z);
  return { u: theta / probe.pitch_rad + (probe.lines - 1) / 2, v: (r - probe.radius_m) / probe.axial_resolution_m };
}

describe('fan pixel ↔ RF (u, v), convex probe', () => {
  it('a pixel on the probe axis (x = 0) is on the centre line u = 63.5', () => {
    // ix = 350: x = −0.07 + 350·0.0002 = 0; iz = 200: z = 0.05, r = 0.05
    const p = fanToRf(g, 350, 200);
    expect(p.u).toBeCloseTo(63.5, 9);
    expect(p.v).toBeCloseTo((0.05 - 0.0398) / 1.925e-5, 6); // 529.87…
    expect(p.v).toBeCloseTo(529.8701, 3);
  });

  it('a 3-4-5 point: x = −0.03, z = 0.04 (ix = 200, iz = 150) has r = 0.05, θ = −atan(3/4)', () => {
    const p = fanToRf(g, 200, 150);
    expect(p.u).toBeCloseTo(63.5 - Math.atan(0.75) / 0.01068, 9); // 3.2471…
    expect(p.u).toBeCloseTo(3.2471, 3);
    expect(p.v).toBeCloseTo(529.8701, 3);
    // mirror image about the axis: ix = 500 gives x = +0.03
    const q = fanToRf(g, 500, 150);
    expect(q.u - 63.5).toBeCloseTo(63.5 - p.u, 9);
    expect(q.v).toBeCloseTo(p.v, 9);
  });

  it('the first RF sample (v = 0) lies on the circle r = radius_m', () => {
    for (const u of [0, 31.7, 63.5, 127]) {
      const f = rfToFan(g, u, 0);
      const x = fan.x_min_m + f.ix * fan.pixel_m, z = fan.z_min_m + f.iz * fan.pixel_m;
      expect(Math.hypot(x, z)).toBeCloseTo(probe.radius_m, 12);
      expect(Math.atan2(x, z)).toBeCloseTo((u - 63.5) * probe.pitch_rad, 12);
    }
  });

  it('matches the closed form over the whole fan grid', () => {
    for (let ix = 0; ix < fan.width; ix += 23)
      for (let iz = 0; iz < fan.height; iz += 19) {
        const a = fanToRf(g, ix, iz), b = closedForm(ix, iz);
        expect(a.u).toBeCloseTo(b.u, 9);
        expect(a.v).toBeCloseTo(b.v, 6);
      }
  });

  it('round trips fan → RF → fan and RF → fan → RF over many points', () => {
    let n = 0;
    for (let ix = -20.25; ix < fan.width + 20; ix += 7.5)
      for (let iz = 0.5; iz < fan.height; iz += 6.25) {
        const uv = fanToRf(g, ix, iz);
        const back = rfToFan(g, uv.u, uv.v);
        expect(Math.abs(back.ix - ix)).toBeLessThan(1e-7);
        expect(Math.abs(back.iz - iz)).toBeLessThan(1e-7);
        n++;
      }
    for (let u = 0; u <= 127; u += 3.1)
      for (let v = 0; v <= 5119; v += 97.3) {
        const f = rfToFan(g, u, v);
        const back = fanToRf(g, f.ix, f.iz);
        expect(Math.abs(back.u - u)).toBeLessThan(1e-7);
        expect(Math.abs(back.v - v)).toBeLessThan(1e-6);
        n++;
      }
    expect(n).toBeGreaterThan(3000);
  });

  it('linear probe (documented assumption): u along x, v along z, and the two maps invert each other', () => {
    const lin: Geometry = { ...g, probe: { ...probe, convex: false, pitch_rad: 3e-4 } };
    const p = fanToRf(lin, 350, 200); // x = 0, z = 0.05
    expect(p.u).toBeCloseTo(63.5, 9);
    expect(p.v).toBeCloseTo(0.05 / 1.925e-5, 6);
    for (const [u, v] of [[0, 0], [10.5, 300], [127, 5119]] as const) {
      const f = rfToFan(lin, u, v);
      const b = fanToRf(lin, f.ix, f.iz);
      expect(b.u).toBeCloseTo(u, 9);
      expect(b.v).toBeCloseTo(v, 6);
    }
  });
});

describe('strain map element ↔ RF (u, v)', () => {
  it('is offset + (i, j)·spacing', () => {
    expect(mapToRf(grid, 0, 0)).toEqual({ u: 0, v: 30.5 });
    expect(mapToRf(grid, 10, 2)).toEqual({ u: 10, v: 48.5 });
    expect(mapToRf(grid, 127, 559)).toEqual({ u: 127, v: 30.5 + 559 * 9 }); // 5061.5
    const odd = { lines: 10, samples: 20, offset: [2.5, 4] as [number, number], spacing: [3, 0.5] as [number, number] };
    expect(mapToRf(odd, 2, 6)).toEqual({ u: 8.5, v: 7 });
    expect(rfToMap(odd, 8.5, 7)).toEqual({ i: 2, j: 6 });
  });

  it('rfToMap inverts mapToRf (continuous indices)', () => {
    for (let i = 0; i < 128; i += 9.5)
      for (let j = 0; j < 560; j += 37.25) {
        const uv = mapToRf(grid, i, j);
        const b = rfToMap(grid, uv.u, uv.v);
        expect(b.i).toBeCloseTo(i, 12);
        expect(b.j).toBeCloseTo(j, 10);
      }
    expect(rfToMap(grid, 63.5, 1714)).toEqual({ i: 63.5, j: (1714 - 30.5) / 9 });
  });

  it('every strain-map element lies inside the RF frame', () => {
    for (const [i, j] of [[0, 0], [127, 0], [0, 559], [127, 559]] as const) expect(insideFrame(probe, mapToRf(grid, i, j))).toBe(true);
  });
});

describe('frame bounds', () => {
  it('insideFrame: lines 0..lines−1 and samples 0..samples−1, bounds included', () => {
    expect(insideFrame(probe, { u: 0, v: 0 })).toBe(true);
    expect(insideFrame(probe, { u: 127, v: 5119 })).toBe(true);
    expect(insideFrame(probe, { u: 127.01, v: 10 })).toBe(false);
    expect(insideFrame(probe, { u: -0.01, v: 10 })).toBe(false);
    expect(insideFrame(probe, { u: 5, v: 5119.5 })).toBe(false);
    expect(insideFrame(probe, { u: 5, v: -1 })).toBe(false);
  });
  it('clampToFrame clamps each coordinate separately and leaves inside points alone', () => {
    expect(clampToFrame(probe, { u: -3, v: 6000 })).toEqual({ u: 0, v: 5119 });
    expect(clampToFrame(probe, { u: 200, v: -5 })).toEqual({ u: 127, v: 0 });
    expect(clampToFrame(probe, { u: 12.5, v: 300.25 })).toEqual({ u: 12.5, v: 300.25 });
  });
});

describe('ROI outline and rectangle', () => {
  const roi = { u: 63.5, v: 1714, w_lines: 3.6, h_samples: 260 };

  it('the fan outline is a closed ring sector: 4 · perEdge points, each on the (u, v) rectangle boundary', () => {
    const per = 8;
    const pts = roiOutlineFan(g, roi, per);
    expect(pts).toHaveLength(4 * per);
    const u0 = 61.7, u1 = 65.3, v0 = 1584, v1 = 1844;
    pts.forEach((p, k) => {
      const uv = fanToRf(g, p.x - 0.5, p.y - 0.5); // canvas = index + ½
      const edge = Math.floor(k / per), t = (k % per) / per;
      const expected = [
        { u: u0 + t * (u1 - u0), v: v0 },
        { u: u1, v: v0 + t * (v1 - v0) },
        { u: u1 + t * (u0 - u1), v: v1 },
        { u: u0, v: v1 + t * (v0 - v1) },
      ][edge]!;
      expect(uv.u).toBeCloseTo(expected.u, 7);
      expect(uv.v).toBeCloseTo(expected.v, 5);
    });
    // the first point is the (u0, v0) corner, in canvas coordinates
    const c = rfToFan(g, u0, v0);
    expect(pts[0]!.x).toBeCloseTo(c.ix + 0.5, 9);
    expect(pts[0]!.y).toBeCloseTo(c.iz + 0.5, 9);
  });

  it('default outline has 12 points per edge', () => {
    expect(roiOutlineFan(g, roi)).toHaveLength(48);
  });

  it('the strain-map rectangle is the ROI in map canvas coordinates', () => {
    const r = roiRectMap(grid, roi);
    expect(r.x).toBeCloseTo(61.7 + 0.5, 12);
    expect(r.y).toBeCloseTo((1584 - 30.5) / 9 + 0.5, 12); // 173.11…
    expect(r.w).toBeCloseTo(3.6, 12);
    expect(r.h).toBeCloseTo(260 / 9, 12);
  });
});
