/**
 * The virtual haptic handler (no device needed): its pose relative to rest,
 * translation t (m) and θu rotation (rad) in the handler base frame
 * (x right, y forward, z up), driven by
 *   - the pad: a drag sets (x, z) directly, the pad spanning ±translation_m;
 *   - keys, as velocities: A/D → x, W/S → y, R/F → z, Q/E → rotation about z;
 *   - a gamepad (standard mapping): left stick → x, y; right stick → z and
 *     rotation about z.
 * Inputs move the pose only while the dead-man is held; the pose is sent in
 * every tick either way (PROTOCOL.md: while `deadman` is false the server
 * holds the last pose). Limits: each translation component within
 * ±translation_m, ‖θu‖ ≤ rotation_rad.
 */
import type { HandlerLimits } from './protocol';

/** The pose limits of the handler (hello.handler_limits without the timeout). */
export type PoseLimits = Pick<HandlerLimits, 'translation_m' | 'rotation_rad'>;

export type Vec3 = [number, number, number];

export interface HandlerMessage {
  type: 'handler';
  deadman: boolean;
  translation_m: Vec3;
  rotation_rad: Vec3;
}

/** Clamp a pose into the handler limits (components of t to ±translation_m; θu scaled down to norm rotation_rad). Non-finite values become 0. */
export function clampHandler(t: readonly number[], r: readonly number[], lim: PoseLimits): { translation_m: Vec3; rotation_rad: Vec3 } {
  const fin = (x: number | undefined) => (x !== undefined && Number.isFinite(x) ? x : 0);
  const T = lim.translation_m;
  const translation_m = [0, 1, 2].map((i) => Math.min(T, Math.max(-T, fin(t[i])))) as Vec3;
  let rotation_rad = [0, 1, 2].map((i) => fin(r[i])) as Vec3;
  const n = Math.hypot(...rotation_rad);
  if (n > lim.rotation_rad) rotation_rad = rotation_rad.map((x) => (x * lim.rotation_rad) / n) as Vec3;
  return { translation_m, rotation_rad };
}

export interface HandlerInput {
  /** lower-case key names currently held ('w', 'a', ...) */
  keys: ReadonlySet<string>;
  /** pad position as a fraction of the limits, x and z in [-1, 1], or null when not dragging */
  pad: { x: number; z: number } | null;
  /** gamepad axes (standard mapping) or null */
  gamepadAxes: readonly number[] | null;
  deadman: boolean;
}

export interface HandlerRates {
  /** key / full-stick translation speed, m/s */
  speed_m_per_s: number;
  /** key / full-stick rotation speed, rad/s */
  spin_rad_per_s: number;
  /** stick dead zone, fraction of full scale */
  deadzone: number;
}

export const DEFAULT_RATES: HandlerRates = { speed_m_per_s: 0.02, spin_rad_per_s: 0.25, deadzone: 0.12 };

export class VirtualHandler {
  translation: Vec3 = [0, 0, 0];
  rotation: Vec3 = [0, 0, 0];
  deadman = false;

  constructor(public limits: PoseLimits, private readonly rates: HandlerRates = DEFAULT_RATES) {}

  reset(): void {
    this.translation = [0, 0, 0];
    this.rotation = [0, 0, 0];
  }

  /** Advance by dt seconds with the current inputs; returns the message to send. */
  step(dt: number, input: HandlerInput): HandlerMessage {
    this.deadman = input.deadman;
    if (input.deadman && dt > 0) {
      const k = input.keys;
      const axis = (pos: string, neg: string) => (k.has(pos) ? 1 : 0) - (k.has(neg) ? 1 : 0);
      const v: Vec3 = [axis('d', 'a'), axis('w', 's'), axis('r', 'f')];
      let wz = axis('q', 'e'); // Q = counter-clockwise seen from above (+z)
      const ax = input.gamepadAxes;
      if (ax) {
        const dz = (x: number | undefined) => (x !== undefined && Math.abs(x) > this.rates.deadzone ? x : 0);
        v[0] += dz(ax[0]);
        v[1] += -dz(ax[1]); // stick up = forward
        v[2] += -dz(ax[3]); // right stick up = up
        wz += -dz(ax[2]);
      }
      const t = this.translation.map((x, i) => x + v[i]! * this.rates.speed_m_per_s * dt) as Vec3;
      const r = [this.rotation[0], this.rotation[1], this.rotation[2] + wz * this.rates.spin_rad_per_s * dt];
      if (input.pad) {
        t[0] = input.pad.x * this.limits.translation_m;
        t[2] = input.pad.z * this.limits.translation_m;
      }
      const c = clampHandler(t, r, this.limits);
      this.translation = c.translation_m;
      this.rotation = c.rotation_rad;
    }
    return { type: 'handler', deadman: this.deadman, translation_m: [...this.translation], rotation_rad: [...this.rotation] };
  }
}

/** Pad pixel (px, py) in a w × h pad → (x, z) fractions in [-1, 1], z up. */
export function padFraction(px: number, py: number, w: number, h: number): { x: number; z: number } {
  const c = (v: number) => Math.min(1, Math.max(-1, v));
  return { x: c((2 * px) / w - 1), z: c(1 - (2 * py) / h) };
}

/** What the page knows of the operator's inputs, posted to the network worker (structured-clone friendly). */
export interface HandlerInputState {
  keys: string[];
  pad: { x: number; z: number } | null;
  gamepadAxes: number[] | null;
  deadman: boolean;
}

/** The page posts its input state on every change and at least this often (a heartbeat), ms. */
export const INPUT_HEARTBEAT_MS = 50;
/** Input state older than this no longer holds the dead-man (the page stopped answering), ms. */
export const INPUT_STALE_MS = 250;
/** The handler stream's period, ms (50 Hz, PROTOCOL.md). */
export const HANDLER_PERIOD_MS = 20;

/**
 * The handler stream as the network worker runs it, on its own timer: the
 * worker integrates the virtual handler from the latest input state the page
 * posted, so a busy page neither stops the stream nor stalls the pose. Input
 * state older than INPUT_STALE_MS releases the dead-man (the probe holds
 * still; the stream goes on, so the session's watchdog stays quiet): a page
 * that stopped answering cannot leave a key or the dead-man held.
 */
export class HandlerStream {
  readonly handler: VirtualHandler;
  private input: HandlerInputState = { keys: [], pad: null, gamepadAxes: null, deadman: false };
  private inputAt = -Infinity;
  private lastTick: number | null = null;

  constructor(limits: PoseLimits, rates: HandlerRates = DEFAULT_RATES, private readonly staleMs = INPUT_STALE_MS) {
    this.handler = new VirtualHandler(limits, rates);
  }

  setInput(s: HandlerInputState, now: number): void {
    this.input = s;
    this.inputAt = now;
  }

  /** Whether the page's last input state is still believed at `now`. */
  fresh(now: number): boolean {
    return now - this.inputAt < this.staleMs;
  }

  /** Restart the integration clock (the stream starts again). */
  restart(now: number): void {
    this.lastTick = now;
  }

  /** One tick at `now` (ms): the message to send. dt is capped at 0.1 s (a stalled timer does not make the pose jump). */
  tick(now: number): HandlerMessage {
    const dt = this.lastTick === null ? 0 : Math.min(0.1, Math.max(0, (now - this.lastTick) / 1000));
    this.lastTick = now;
    const held = this.fresh(now) && this.input.deadman;
    return this.handler.step(dt, {
      keys: new Set(held ? this.input.keys : []),
      pad: held ? this.input.pad : null,
      gamepadAxes: held ? this.input.gamepadAxes : null,
      deadman: held,
    });
  }

  /** The message that ends a stream: the last pose, dead-man released. */
  release(): HandlerMessage {
    this.handler.deadman = false;
    return { type: 'handler', deadman: false, translation_m: [...this.handler.translation], rotation_rad: [...this.handler.rotation] };
  }
}
