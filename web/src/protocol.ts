/**
 * palpa console protocol v4 (web/PROTOCOL.md): message types, validation of
 * what the server sends, encoding of what the client sends.
 *
 * Every decoder checks type and shape and throws a ProtocolError that names
 * the field and what was expected; the caller shows it and drops the message
 * (a malformed message never reaches the views).
 */

export const PROTOCOL_VERSION = 4;

export class ProtocolError extends Error {
  override name = 'ProtocolError';
}

export type Mode = 'idle' | 'palpation' | 'teleoperation' | 'haptic_feedback' | 'safe_stop';
export const MODES: readonly Mode[] = ['idle', 'palpation', 'teleoperation', 'haptic_feedback', 'safe_stop'];

export type ParamName = 'f0_N' | 'delta_f_N' | 'period_s' | 'lambda_f_per_s' | 'lambda_te_per_s';
export const PARAM_NAMES: readonly ParamName[] = ['f0_N', 'delta_f_N', 'period_s', 'lambda_f_per_s', 'lambda_te_per_s'];
export type Params = Record<ParamName, number>;
export type Limits = Record<ParamName, [number, number]> & { force_ceiling_N: number };

export interface RobotInfo {
  name: string;
  urdf: string;
  joints: string[];
  base_link: string;
  tip_link: string;
  phantom_top_center_br_m: [number, number, number];
  phantom_size_m: [number, number, number];
}

export interface ProbeGeometry {
  convex: boolean;
  lines: number;
  samples: number;
  radius_m: number;
  pitch_rad: number;
  axial_resolution_m: number;
}

export interface FanGeometry {
  width: number;
  height: number;
  x_min_m: number;
  z_min_m: number;
  pixel_m: number;
}

export interface StrainGrid {
  lines: number;
  samples: number;
  offset: [number, number];
  spacing: [number, number];
}

export interface HandlerLimits {
  translation_m: number;
  rotation_rad: number;
  /** the session's haptic watchdog for this handler, s (no handler message for this long: haptic_lost) */
  timeout_s: number;
}

/** The handler stream's inter-arrival times at the server since this controller took control, ms. */
export interface HandlerStats {
  gaps: number;
  gap_ms: { p50: number; p99: number; max: number };
}

/** The live Young's modulus stage (null in hello when it is off: no modulus_map images then). */
export interface ModulusInfo {
  /** the wire range of modulus_map bytes (log scale), kPa */
  min_kPa: number;
  max_kPa: number;
  /** maps per second the stage is fed at */
  rate_hz: number;
}

export interface Hello {
  type: 'hello';
  protocol: number;
  client_id: number;
  controller_id: number | null;
  robot: RobotInfo;
  probe: ProbeGeometry;
  fan: FanGeometry;
  strain_grid: StrainGrid;
  limits: Limits;
  params: Params;
  handler_limits: HandlerLimits;
  telemetry_rate_hz: number;
  modulus: ModulusInfo | null;
}

export interface Roi {
  u: number;
  v: number;
  w_lines: number;
  h_samples: number;
  strain: number;
  k: number;
}

export interface Telemetry {
  type: 'telemetry';
  t: number;
  mode: Mode;
  contact: boolean;
  f_des: number;
  f_meas: number;
  f_true: number | null;
  haptic_fz: number;
  fault: string;
  degraded: string;
  overruns: number;
  frame_id: number;
  frame_rate_hz: number;
  rf_latency_s: number | null;
  tick_us: { median: number; p99: number; max: number };
  roi: Roi | null;
  q: number[];
  br_M_cp: number[]; // 16, row-major
  controller_id: number | null;
  viewers: number;
  recording: boolean;
  deadman: boolean;
  params: Params;
  handler: HandlerStats;
}

export interface Ack { type: 'ack'; id: number }
export interface ErrorReply { type: 'error'; id: number | null; message: string }
/** A valid request the session refused in its current state (nothing changed); `reason` is the mode machine's. */
export interface Refused { type: 'refused'; id: number | null; reason: string }
export interface ControlNote { type: 'control'; controller_id: number | null; viewers: number }

export type ServerText = Hello | Telemetry | Ack | ErrorReply | Refused | ControlNote;

export type ImageKind = 'bmode_fan' | 'strain_fan' | 'strain_map' | 'modulus_map';
export interface ImageHeader {
  kind: ImageKind;
  frame_id: number;
  t_rf: number;
  width: number;
  height: number;
  strain_min?: number;
  strain_max?: number;
  /** modulus_map: the log-scale byte range, kPa */
  modulus_min_kPa?: number;
  modulus_max_kPa?: number;
}
export interface ImageMessage {
  header: ImageHeader;
  /** width × height bytes, row-major (a view into the message buffer). */
  pixels: Uint8Array;
}

// ---------------------------------------------------------------- checks

type Obj = Record<string, unknown>;

function isObj(x: unknown): x is Obj {
  return typeof x === 'object' && x !== null && !Array.isArray(x);
}
function obj(x: unknown, where: string): Obj {
  if (!isObj(x)) throw new ProtocolError(`${where}: expected an object`);
  return x;
}
function num(o: Obj, k: string, where: string): number {
  const v = o[k];
  if (typeof v !== 'number' || !Number.isFinite(v)) throw new ProtocolError(`${where}.${k}: expected a finite number, got ${JSON.stringify(v)}`);
  return v;
}
function numOrNull(o: Obj, k: string, where: string): number | null {
  if (o[k] === null || o[k] === undefined) return null;
  return num(o, k, where);
}
function int(o: Obj, k: string, where: string, min = 0): number {
  const v = num(o, k, where);
  if (!Number.isInteger(v) || v < min) throw new ProtocolError(`${where}.${k}: expected an integer ≥ ${min}, got ${v}`);
  return v;
}
function intOrNull(o: Obj, k: string, where: string): number | null {
  if (o[k] === null || o[k] === undefined) return null;
  return int(o, k, where);
}
function bool(o: Obj, k: string, where: string): boolean {
  const v = o[k];
  if (typeof v !== 'boolean') throw new ProtocolError(`${where}.${k}: expected true or false, got ${JSON.stringify(v)}`);
  return v;
}
function str(o: Obj, k: string, where: string): string {
  const v = o[k];
  if (typeof v !== 'string') throw new ProtocolError(`${where}.${k}: expected a string, got ${JSON.stringify(v)}`);
  return v;
}
function nums(o: Obj, k: string, where: string, len?: number): number[] {
  const v = o[k];
  if (!Array.isArray(v) || !v.every((e) => typeof e === 'number' && Number.isFinite(e)))
    throw new ProtocolError(`${where}.${k}: expected an array of finite numbers`);
  if (len !== undefined && v.length !== len) throw new ProtocolError(`${where}.${k}: expected ${len} numbers, got ${v.length}`);
  return v as number[];
}
function range(o: Obj, k: string, where: string): [number, number] {
  const r = nums(o, k, where, 2) as [number, number];
  if (!(r[0] <= r[1])) throw new ProtocolError(`${where}.${k}: expected [min, max] with min ≤ max`);
  return r;
}

function parseParams(x: unknown, where: string): Params {
  const o = obj(x, where);
  const p = {} as Params;
  for (const k of PARAM_NAMES) p[k] = num(o, k, where);
  return p;
}

export function parseHello(o: Obj): Hello {
  const w = 'hello';
  const protocol = int(o, 'protocol', w);
  if (protocol !== PROTOCOL_VERSION) throw new ProtocolError(`hello.protocol: this console speaks protocol ${PROTOCOL_VERSION}, the server ${protocol}`);
  const r = obj(o.robot, 'hello.robot');
  const joints = r.joints;
  if (!Array.isArray(joints) || !joints.every((j) => typeof j === 'string')) throw new ProtocolError('hello.robot.joints: expected an array of joint names');
  const robot: RobotInfo = {
    name: str(r, 'name', 'hello.robot'),
    urdf: str(r, 'urdf', 'hello.robot'),
    joints: joints as string[],
    base_link: str(r, 'base_link', 'hello.robot'),
    tip_link: str(r, 'tip_link', 'hello.robot'),
    phantom_top_center_br_m: nums(r, 'phantom_top_center_br_m', 'hello.robot', 3) as [number, number, number],
    phantom_size_m: nums(r, 'phantom_size_m', 'hello.robot', 3) as [number, number, number],
  };
  const p = obj(o.probe, 'hello.probe');
  const probe: ProbeGeometry = {
    convex: bool(p, 'convex', 'hello.probe'),
    lines: int(p, 'lines', 'hello.probe', 1),
    samples: int(p, 'samples', 'hello.probe', 1),
    radius_m: num(p, 'radius_m', 'hello.probe'),
    pitch_rad: num(p, 'pitch_rad', 'hello.probe'),
    axial_resolution_m: num(p, 'axial_resolution_m', 'hello.probe'),
  };
  if (!(probe.axial_resolution_m > 0) || !(probe.pitch_rad > 0)) throw new ProtocolError('hello.probe: pitch_rad and axial_resolution_m must be > 0');
  const f = obj(o.fan, 'hello.fan');
  const fan: FanGeometry = {
    width: int(f, 'width', 'hello.fan', 1),
    height: int(f, 'height', 'hello.fan', 1),
    x_min_m: num(f, 'x_min_m', 'hello.fan'),
    z_min_m: num(f, 'z_min_m', 'hello.fan'),
    pixel_m: num(f, 'pixel_m', 'hello.fan'),
  };
  if (!(fan.pixel_m > 0)) throw new ProtocolError('hello.fan.pixel_m: must be > 0');
  const g = obj(o.strain_grid, 'hello.strain_grid');
  const strain_grid: StrainGrid = {
    lines: int(g, 'lines', 'hello.strain_grid', 1),
    samples: int(g, 'samples', 'hello.strain_grid', 1),
    offset: nums(g, 'offset', 'hello.strain_grid', 2) as [number, number],
    spacing: nums(g, 'spacing', 'hello.strain_grid', 2) as [number, number],
  };
  const l = obj(o.limits, 'hello.limits');
  const limits = { force_ceiling_N: num(l, 'force_ceiling_N', 'hello.limits') } as Limits;
  for (const k of PARAM_NAMES) limits[k] = range(l, k, 'hello.limits');
  const h = obj(o.handler_limits, 'hello.handler_limits');
  return {
    type: 'hello',
    protocol,
    client_id: int(o, 'client_id', w),
    controller_id: intOrNull(o, 'controller_id', w),
    robot,
    probe,
    fan,
    strain_grid,
    limits,
    params: parseParams(o.params, 'hello.params'),
    handler_limits: {
      translation_m: num(h, 'translation_m', 'hello.handler_limits'),
      rotation_rad: num(h, 'rotation_rad', 'hello.handler_limits'),
      timeout_s: num(h, 'timeout_s', 'hello.handler_limits'),
    },
    telemetry_rate_hz: num(o, 'telemetry_rate_hz', w),
    modulus: parseModulusInfo(o.modulus),
  };
}

function parseModulusInfo(x: unknown): ModulusInfo | null {
  if (x === null || x === undefined) return null;
  const w = 'hello.modulus';
  const m = obj(x, w);
  const info = { min_kPa: num(m, 'min_kPa', w), max_kPa: num(m, 'max_kPa', w), rate_hz: num(m, 'rate_hz', w) };
  if (!(info.min_kPa > 0 && info.max_kPa > info.min_kPa)) throw new ProtocolError(`${w}: expected 0 < min_kPa < max_kPa, got ${info.min_kPa}, ${info.max_kPa}`);
  return info;
}

export function parseTelemetry(o: Obj): Telemetry {
  const w = 'telemetry';
  const mode = str(o, 'mode', w);
  if (!(MODES as readonly string[]).includes(mode)) throw new ProtocolError(`telemetry.mode: unknown mode "${mode}" (expected one of ${MODES.join(', ')})`);
  const tick = obj(o.tick_us, 'telemetry.tick_us');
  let roi: Roi | null = null;
  if (o.roi !== null && o.roi !== undefined) {
    const r = obj(o.roi, 'telemetry.roi');
    roi = {
      u: num(r, 'u', 'telemetry.roi'),
      v: num(r, 'v', 'telemetry.roi'),
      w_lines: num(r, 'w_lines', 'telemetry.roi'),
      h_samples: num(r, 'h_samples', 'telemetry.roi'),
      strain: num(r, 'strain', 'telemetry.roi'),
      k: num(r, 'k', 'telemetry.roi'),
    };
  }
  const hs = obj(o.handler, 'telemetry.handler');
  const gm = obj(hs.gap_ms, 'telemetry.handler.gap_ms');
  const handler: HandlerStats = {
    gaps: int(hs, 'gaps', 'telemetry.handler'),
    gap_ms: { p50: num(gm, 'p50', 'telemetry.handler.gap_ms'), p99: num(gm, 'p99', 'telemetry.handler.gap_ms'), max: num(gm, 'max', 'telemetry.handler.gap_ms') },
  };
  return {
    type: 'telemetry',
    t: num(o, 't', w),
    mode: mode as Mode,
    contact: bool(o, 'contact', w),
    f_des: num(o, 'f_des', w),
    f_meas: num(o, 'f_meas', w),
    f_true: numOrNull(o, 'f_true', w),
    haptic_fz: num(o, 'haptic_fz', w),
    fault: str(o, 'fault', w),
    degraded: str(o, 'degraded', w),
    overruns: int(o, 'overruns', w),
    frame_id: int(o, 'frame_id', w),
    frame_rate_hz: num(o, 'frame_rate_hz', w),
    rf_latency_s: numOrNull(o, 'rf_latency_s', w),
    tick_us: { median: num(tick, 'median', 'telemetry.tick_us'), p99: num(tick, 'p99', 'telemetry.tick_us'), max: num(tick, 'max', 'telemetry.tick_us') },
    roi,
    q: nums(o, 'q', w),
    br_M_cp: nums(o, 'br_M_cp', w, 16),
    controller_id: intOrNull(o, 'controller_id', w),
    viewers: int(o, 'viewers', w),
    recording: bool(o, 'recording', w),
    deadman: bool(o, 'deadman', w),
    params: parseParams(o.params, 'telemetry.params'),
    handler,
  };
}

/** Decode one text message from the server; throws ProtocolError when it is not valid protocol. */
export function parseServerText(text: string): ServerText {
  let o: unknown;
  try {
    o = JSON.parse(text);
  } catch {
    throw new ProtocolError(`not JSON: ${text.slice(0, 60)}`);
  }
  if (!isObj(o)) throw new ProtocolError('expected a JSON object with a "type"');
  const type = o.type;
  switch (type) {
    case 'hello':
      return parseHello(o);
    case 'telemetry':
      return parseTelemetry(o);
    case 'ack':
      return { type, id: int(o, 'id', 'ack') };
    case 'error':
      return { type, id: intOrNull(o, 'id', 'error'), message: str(o, 'message', 'error') };
    case 'refused':
      return { type, id: intOrNull(o, 'id', 'refused'), reason: str(o, 'reason', 'refused') };
    case 'control':
      return { type, controller_id: intOrNull(o, 'controller_id', 'control'), viewers: int(o, 'viewers', 'control') };
    default:
      throw new ProtocolError(`unknown message type ${JSON.stringify(type)}`);
  }
}

const IMAGE_KINDS: readonly ImageKind[] = ['bmode_fan', 'strain_fan', 'strain_map', 'modulus_map'];
/** Largest header we accept (a header is ~120 bytes; anything huge is corrupt). */
export const MAX_IMAGE_HEADER_BYTES = 4096;

/**
 * Decode one binary image message: u32 LE header length N, N bytes of UTF-8
 * JSON header, then width × height bytes. The pixels are a view (no copy).
 */
export function parseImage(buf: ArrayBuffer): ImageMessage {
  if (buf.byteLength < 4) throw new ProtocolError(`image: ${buf.byteLength} bytes, shorter than the 4-byte header length`);
  const n = new DataView(buf).getUint32(0, true);
  if (n === 0 || n > MAX_IMAGE_HEADER_BYTES) throw new ProtocolError(`image: header length ${n} outside 1..${MAX_IMAGE_HEADER_BYTES}`);
  if (4 + n > buf.byteLength) throw new ProtocolError(`image: header length ${n} runs past the message (${buf.byteLength} bytes)`);
  let o: unknown;
  try {
    o = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(new Uint8Array(buf, 4, n)));
  } catch {
    throw new ProtocolError('image: header is not UTF-8 JSON');
  }
  const h = obj(o, 'image header');
  const kind = str(h, 'kind', 'image');
  if (!(IMAGE_KINDS as readonly string[]).includes(kind)) throw new ProtocolError(`image.kind: unknown kind "${kind}"`);
  const header: ImageHeader = {
    kind: kind as ImageKind,
    frame_id: int(h, 'frame_id', 'image'),
    t_rf: num(h, 't_rf', 'image'),
    width: int(h, 'width', 'image', 1),
    height: int(h, 'height', 'image', 1),
  };
  if (kind === 'modulus_map') {
    header.modulus_min_kPa = num(h, 'modulus_min_kPa', 'image');
    header.modulus_max_kPa = num(h, 'modulus_max_kPa', 'image');
    if (!(header.modulus_min_kPa > 0 && header.modulus_max_kPa > header.modulus_min_kPa))
      throw new ProtocolError('image: expected 0 < modulus_min_kPa < modulus_max_kPa');
  } else if (kind !== 'bmode_fan') {
    header.strain_min = num(h, 'strain_min', 'image');
    header.strain_max = num(h, 'strain_max', 'image');
    if (!(header.strain_max > header.strain_min)) throw new ProtocolError('image: strain_max must be > strain_min');
  }
  const expected = header.width * header.height;
  const got = buf.byteLength - 4 - n;
  if (got !== expected) throw new ProtocolError(`image: ${kind} ${header.width}×${header.height} needs ${expected} pixel bytes, got ${got}`);
  return { header, pixels: new Uint8Array(buf, 4 + n, expected) };
}

/** Build a binary image message (used by tests and the mock server's twin). */
export function encodeImage(header: ImageHeader, pixels: Uint8Array): ArrayBuffer {
  const json = new TextEncoder().encode(JSON.stringify(header));
  const out = new Uint8Array(4 + json.length + pixels.length);
  new DataView(out.buffer).setUint32(0, json.length, true);
  out.set(json, 4);
  out.set(pixels, 4 + json.length);
  return out.buffer;
}

// ---------------------------------------------------------------- client → server

export type CommandName = 'start_palpation' | 'teleoperation' | 'haptic_feedback' | 'stop' | 'reset';

export type ClientMessage =
  | { type: 'take_control'; id: number }
  | { type: 'release_control'; id: number }
  | { type: 'command'; id: number; name: CommandName }
  | { type: 'set_params'; id: number; params: Partial<Params> }
  | { type: 'handler'; deadman: boolean; translation_m: [number, number, number]; rotation_rad: [number, number, number] }
  | { type: 'roi'; id: number; u: number; v: number }
  | { type: 'recording'; id: number; on: boolean }
  | { type: 'image_ack'; kind: ImageKind };

/** Distributive Omit, so that each member of a union keeps its own fields. */
export type WithoutId<T> = T extends unknown ? Omit<T, 'id'> : never;

export function encodeClient(m: ClientMessage): string {
  return JSON.stringify(m);
}

export interface ParamCheck {
  ok: boolean;
  /** per parameter, what is wrong (absent when the value is fine) */
  errors: Partial<Record<ParamName, string>>;
}

/**
 * Client-side check of set_params against hello.limits (the server checks
 * again): each value finite and inside [min, max].
 */
export function validateParams(params: Partial<Record<ParamName, unknown>>, limits: Limits): ParamCheck {
  const errors: Partial<Record<ParamName, string>> = {};
  for (const [k, v] of Object.entries(params)) {
    if (!(PARAM_NAMES as readonly string[]).includes(k)) {
      errors[k as ParamName] = `unknown parameter ${k}`;
      continue;
    }
    const name = k as ParamName;
    const [lo, hi] = limits[name];
    if (typeof v !== 'number' || !Number.isFinite(v)) errors[name] = `${name}: expected a number in [${lo}, ${hi}]`;
    else if (v < lo || v > hi) errors[name] = `${name} = ${v} is outside [${lo}, ${hi}]`;
  }
  // The peak desired force F0 + ΔF must stay under the force ceiling.
  const f0 = params.f0_N, df = params.delta_f_N;
  if (typeof f0 === 'number' && typeof df === 'number' && !errors.f0_N && !errors.delta_f_N && f0 + df > limits.force_ceiling_N)
    errors.delta_f_N = `F0 + ΔF = ${f0 + df} N exceeds the force ceiling ${limits.force_ceiling_N} N`;
  return { ok: Object.keys(errors).length === 0, errors };
}
