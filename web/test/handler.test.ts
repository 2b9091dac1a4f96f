import { describe, expect, it } from 'vitest';
import { DEFAULT_RATES, HandlerStream, VirtualHandler, clampHandler, padFraction, type HandlerInput, type HandlerInputState } from '../src/handler';
import { encodeClient } from '../src/protocol';

const LIM = { translation_m: 0.05, rotation_rad: 0.5 };
const input = (over: Partial<HandlerInput> = {}): HandlerInput => ({ keys: new Set(), pad: null, gamepadAxes: null, deadman: true, ...over });
const keys = (...k: string[]) => new Set(k);
const close3 = (v: readonly number[], w: readonly number[], digits = 12) => {
  expect(v).toHaveLength(3);
  v.forEach((x, i) => expect(x).toBeCloseTo(w[i]!, digits));
};

describe('clampHandler', () => {
  it('clamps each translation component separately to ±translation_m (no scaling of the others)', () => {
    const c = clampHandler([0.1, -0.2, 0.01], [0, 0, 0], LIM);
    expect(c.translation_m).toEqual([0.05, -0.05, 0.01]);
    expect(clampHandler([0.05, -0.05, 0], [0, 0, 0], LIM).translation_m).toEqual([0.05, -0.05, 0]);
  });

  it('scales θu down to norm rotation_rad, keeping its direction; within the limit it is untouched', () => {
    expect(clampHandler([0, 0, 0], [0.3, 0.4, 0], LIM).rotation_rad).toEqual([0.3, 0.4, 0]); // norm 0.5 exactly
    const c = clampHandler([0, 0, 0], [0.6, 0.8, 0], LIM).rotation_rad; // norm 1
    close3(c, [0.3, 0.4, 0], 15);
    const big = clampHandler([0, 0, 0], [-2, 1, 2], LIM).rotation_rad; // norm 3
    expect(Math.hypot(...big)).toBeCloseTo(0.5, 15);
    close3(big, [-2 / 6, 1 / 6, 2 / 6], 15);
    // per-component clamping would have given a different vector here
    expect(clampHandler([0, 0, 0], [0.45, 0.45, 0], LIM).rotation_rad[0]).toBeCloseTo(0.5 / Math.SQRT2, 15);
  });

  it('turns non-finite or missing values into 0', () => {
    const c = clampHandler([NaN, Infinity], [NaN, -Infinity, 0.1], LIM);
    expect(c.translation_m).toEqual([0, 0, 0]);
    expect(c.rotation_rad).toEqual([0, 0, 0.1]);
  });
});

describe('VirtualHandler', () => {
  it('message shape: exactly type, deadman, translation_m[3], rotation_rad[3]', () => {
    const h = new VirtualHandler(LIM);
    const m = h.step(0.02, input({ deadman: false }));
    expect(Object.keys(m).sort()).toEqual(['deadman', 'rotation_rad', 'translation_m', 'type']);
    expect(m).toEqual({ type: 'handler', deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0] });
    expect(JSON.parse(encodeClient(m))).toEqual(m);
  });

  it('keys are velocities at speed_m_per_s / spin_rad_per_s while the dead-man is held', () => {
    expect(DEFAULT_RATES).toEqual({ speed_m_per_s: 0.02, spin_rad_per_s: 0.25, deadzone: 0.12 });
    const h = new VirtualHandler(LIM);
    close3(h.step(1, input({ keys: keys('d') })).translation_m, [0.02, 0, 0]);
    close3(h.step(0.5, input({ keys: keys('w', 'r') })).translation_m, [0.02, 0.01, 0.01]);
    close3(h.step(0.5, input({ keys: keys('a', 's', 'f') })).translation_m, [0.01, 0, 0]);
    close3(h.step(1, input({ keys: keys('a', 'd') })).translation_m, [0.01, 0, 0]); // opposite keys cancel
    close3(h.step(1, input({ keys: keys('q') })).rotation_rad, [0, 0, 0.25]); // Q: + about z
    close3(h.step(0.4, input({ keys: keys('e') })).rotation_rad, [0, 0, 0.15]);
  });

  it('holding a key saturates at the limits', () => {
    const h = new VirtualHandler(LIM);
    for (let k = 0; k < 500; k++) h.step(0.02, input({ keys: keys('d', 's', 'q') })); // 10 s
    const m = h.step(0.02, input({ keys: keys('d', 's', 'q') }));
    expect(m.translation_m).toEqual([0.05, -0.05, 0]);
    close3(m.rotation_rad, [0, 0, 0.5]);
    // and comes back from the limit at once
    close3(h.step(1, input({ keys: keys('a') })).translation_m, [0.03, -0.05, 0]);
  });

  it('dead-man released: inputs do not move it, the last pose is held and sent with deadman false', () => {
    const h = new VirtualHandler(LIM);
    h.step(1, input({ keys: keys('d', 'q') }));
    const held = h.step(5, input({ keys: keys('d', 'w', 'q'), pad: { x: -1, z: -1 }, gamepadAxes: [1, 1, 1, 1], deadman: false }));
    expect(held.deadman).toBe(false);
    close3(held.translation_m, [0.02, 0, 0]);
    close3(held.rotation_rad, [0, 0, 0.25]);
    expect(h.deadman).toBe(false);
    // pressed again: it moves on from the held pose (no jump)
    const m = h.step(1, input({ keys: keys('w') }));
    expect(m.deadman).toBe(true);
    close3(m.translation_m, [0.02, 0.02, 0]);
  });

  it('dt ≤ 0 does not move it', () => {
    const h = new VirtualHandler(LIM);
    expect(h.step(0, input({ keys: keys('d') })).translation_m).toEqual([0, 0, 0]);
    expect(h.step(-1, input({ keys: keys('d') })).translation_m).toEqual([0, 0, 0]);
  });

  it('the pad sets x and z as fractions of translation_m; y still follows the keys', () => {
    const h = new VirtualHandler(LIM);
    const m = h.step(1, input({ pad: { x: 0.5, z: -1 }, keys: keys('w', 'd') }));
    close3(m.translation_m, [0.025, 0.02, -0.05]);
  });

  it('gamepad: left stick x/y (up = forward), right stick z (up = up) and spin, with a dead zone', () => {
    const h = new VirtualHandler(LIM);
    // axes: [left x, left y, right x, right y]; stick up is negative
    const m = h.step(1, input({ gamepadAxes: [0.5, -1, 0.05, -0.5] }));
    close3(m.translation_m, [0.01, 0.02, 0.01]);
    close3(m.rotation_rad, [0, 0, 0]); // 0.05 is inside the 0.12 dead zone
    const n = h.step(1, input({ gamepadAxes: [0.1, 0.1, -0.8, 0.1] }));
    close3(n.translation_m, [0.01, 0.02, 0.01]); // all in the dead zone but the spin
    close3(n.rotation_rad, [0, 0, 0.2]);
  });

  it('returns copies: editing a sent message does not move the handler; reset goes back to rest', () => {
    const h = new VirtualHandler(LIM);
    const m = h.step(1, input({ keys: keys('d') }));
    m.translation_m[0] = 1;
    m.rotation_rad[2] = 1;
    close3(h.step(0, input()).translation_m, [0.02, 0, 0]);
    expect(h.rotation).toEqual([0, 0, 0]);
    h.reset();
    expect(h.step(0, input({ deadman: false }))).toEqual({ type: 'handler', deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0] });
  });
});

describe('padFraction', () => {
  it('maps the pad to [-1, 1]², z up, clamped', () => {
    expect(padFraction(100, 50, 200, 100)).toEqual({ x: 0, z: 0 });
    expect(padFraction(0, 0, 200, 100)).toEqual({ x: -1, z: 1 });
    expect(padFraction(200, 100, 200, 100)).toEqual({ x: 1, z: -1 });
    expect(padFraction(150, 75, 200, 100)).toEqual({ x: 0.5, z: -0.5 });
    expect(padFraction(-50, 400, 200, 100)).toEqual({ x: -1, z: -1 });
  });
});

describe('HandlerStream (the network worker\'s own handler timer)', () => {
  const state = (over: Partial<HandlerInputState> = {}): HandlerInputState => ({ keys: [], pad: null, gamepadAxes: null, deadman: true, ...over });

  it('integrates the latest input on its own ticks: the page need not post for the pose to move', () => {
    const s = new HandlerStream(LIM, DEFAULT_RATES, 250);
    s.restart(0);
    s.setInput(state({ keys: ['d'] }), 0);
    let m = s.tick(0);
    for (let t = 20; t <= 200; t += 20) m = s.tick(t); // 10 ticks, no new input: 0.2 s at 0.02 m/s
    expect(m.deadman).toBe(true);
    expect(m.translation_m[0]).toBeCloseTo(0.2 * DEFAULT_RATES.speed_m_per_s, 12);
  });

  it('releases the dead-man once the input is older than the stale limit, keeps streaming and holds the pose', () => {
    const s = new HandlerStream(LIM, DEFAULT_RATES, 250);
    s.restart(0);
    s.setInput(state({ keys: ['d'] }), 0);
    const atStale = s.tick(240).translation_m[0];
    expect(s.tick(240 + 5).deadman).toBe(true); // 245 ms: still believed
    const m = s.tick(260); // 260 ms since the last input: the page stopped answering
    expect(m.deadman).toBe(false);
    expect(s.fresh(260)).toBe(false);
    for (let t = 280; t < 1000; t += 20) expect(s.tick(t).translation_m[0]).toBeCloseTo(m.translation_m[0], 15);
    expect(m.translation_m[0]).toBeGreaterThan(atStale - 1e-12); // no jump back
    s.setInput(state({ keys: [] }), 1000); // the page answers again
    expect(s.tick(1020).deadman).toBe(true);
  });

  it('caps a stalled timer\'s step at 0.1 s (no jump when the worker was not scheduled)', () => {
    const s = new HandlerStream(LIM, DEFAULT_RATES, 10_000);
    s.restart(0);
    s.setInput(state({ keys: ['w'] }), 0);
    s.tick(0);
    const m = s.tick(2000); // 2 s late
    expect(m.translation_m[1]).toBeCloseTo(0.1 * DEFAULT_RATES.speed_m_per_s, 12);
  });

  it('a dead-man released in the input stops the motion at once; release() ends the stream with the last pose', () => {
    const s = new HandlerStream(LIM, DEFAULT_RATES, 250);
    s.restart(0);
    s.setInput(state({ keys: ['r'] }), 0);
    s.tick(100);
    s.setInput(state({ keys: ['r'], deadman: false }), 100);
    const held = s.tick(200);
    expect(held.deadman).toBe(false);
    expect(s.tick(300).translation_m).toEqual(held.translation_m);
    const last = s.release();
    expect(last).toEqual({ type: 'handler', deadman: false, translation_m: held.translation_m, rotation_rad: held.rotation_rad });
  });
});
