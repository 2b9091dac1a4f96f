import { describe, expect, it } from 'vitest';
import {
  MAX_IMAGE_HEADER_BYTES, ProtocolError, encodeClient, encodeImage, parseImage, parseServerText, validateParams,
  type ClientMessage, type Hello, type ImageHeader, type Limits, type Telemetry,
} from '../src/protocol';
import { helloJson, telemetryJson } from './fixtures';

const text = (o: unknown) => JSON.stringify(o);

/** parseServerText must throw a ProtocolError whose message matches `re`. */
function rejects(msg: string, re: RegExp): void {
  let err: unknown;
  try {
    parseServerText(msg);
  } catch (e) {
    err = e;
  }
  expect(err).toBeInstanceOf(ProtocolError);
  expect((err as Error).message).toMatch(re);
}

describe('parseServerText: hello', () => {
  it('decodes the PROTOCOL.md example field by field', () => {
    const h = parseServerText(text(helloJson())) as Hello;
    expect(h.type).toBe('hello');
    expect(h.protocol).toBe(4);
    expect(h.handler_limits.timeout_s).toBe(0.3);
    expect(h.client_id).toBe(3);
    expect(h.controller_id).toBeNull();
    expect(h.robot.joints).toHaveLength(6);
    expect(h.robot.tip_link).toBe('flange');
    expect(h.robot.phantom_top_center_br_m).toEqual([0.5, 0, 0.1]);
    expect(h.probe).toEqual({ convex: true, lines: 128, samples: 5120, radius_m: 0.0398, pitch_rad: 0.01068, axial_resolution_m: 1.925e-5 });
    expect(h.fan).toEqual({ width: 460, height: 420, x_min_m: -0.07, z_min_m: 0.01, pixel_m: 0.0002 });
    expect(h.strain_grid).toEqual({ lines: 128, samples: 560, offset: [0, 30.5], spacing: [1, 9] });
    expect(h.limits.f0_N).toEqual([1, 10]);
    expect(h.limits.lambda_te_per_s).toEqual([0.5, 20]);
    expect(h.limits.force_ceiling_N).toBe(20);
    expect(h.params).toEqual({ f0_N: 5, delta_f_N: 3, period_s: 2, lambda_f_per_s: 20, lambda_te_per_s: 6 });
    expect(h.handler_limits).toEqual({ translation_m: 0.05, rotation_rad: 0.5, timeout_s: 0.3 });
    expect(h.telemetry_rate_hz).toBe(30);
    expect(h.modulus).toBeNull(); // the modulus stage off
  });

  it('reads hello.modulus (the stage on) and checks its range', () => {
    const h = parseServerText(text({ ...helloJson(), modulus: { min_kPa: 1, max_kPa: 1000, rate_hz: 2 } })) as Hello;
    expect(h.modulus).toEqual({ min_kPa: 1, max_kPa: 1000, rate_hz: 2 });
    const absent = helloJson();
    delete absent.modulus;
    expect((parseServerText(text(absent)) as Hello).modulus).toBeNull();
    rejects(text({ ...helloJson(), modulus: { min_kPa: 0, max_kPa: 1000, rate_hz: 2 } }), /hello\.modulus: expected 0 < min_kPa < max_kPa/);
    rejects(text({ ...helloJson(), modulus: { min_kPa: 5, max_kPa: 1000 } }), /hello\.modulus\.rate_hz/);
    rejects(text({ ...helloJson(), modulus: 'on' }), /hello\.modulus: expected an object/);
  });

  it('drops unknown extra fields (forward compatible) and keeps an integer controller_id', () => {
    const o = { ...helloJson(), controller_id: 7, extra: 'ignored' };
    const h = parseServerText(text(o)) as Hello;
    expect(h.controller_id).toBe(7);
    expect('extra' in h).toBe(false);
  });

  it('rejects another protocol version', () => {
    rejects(text({ ...helloJson(), protocol: 3 }), /protocol 4, the server 3/);
  });

  const broken: Array<[string, (o: Record<string, any>) => void, RegExp]> = [
    ['missing robot', (o) => delete o.robot, /hello\.robot: expected an object/],
    ['joint names not strings', (o) => (o.robot.joints = ['j1', 2]), /hello\.robot\.joints/],
    ['phantom size of 2 numbers', (o) => (o.robot.phantom_size_m = [0.1, 0.1]), /phantom_size_m: expected 3 numbers, got 2/],
    ['zero pitch', (o) => (o.probe.pitch_rad = 0), /pitch_rad and axial_resolution_m must be > 0/],
    ['negative axial resolution', (o) => (o.probe.axial_resolution_m = -1e-5), /must be > 0/],
    ['non-integer lines', (o) => (o.probe.lines = 127.5), /hello\.probe\.lines: expected an integer/],
    ['zero lines', (o) => (o.probe.lines = 0), /hello\.probe\.lines: expected an integer ≥ 1/],
    ['convex as a string', (o) => (o.probe.convex = 'yes'), /hello\.probe\.convex: expected true or false/],
    ['zero fan pixel', (o) => (o.fan.pixel_m = 0), /hello\.fan\.pixel_m: must be > 0/],
    ['fan width as a string', (o) => (o.fan.width = '460'), /hello\.fan\.width: expected a finite number/],
    ['strain grid offset of 3', (o) => (o.strain_grid.offset = [0, 1, 2]), /hello\.strain_grid\.offset: expected 2 numbers/],
    ['limit range with min > max', (o) => (o.limits.period_s = [10, 0.5]), /hello\.limits\.period_s: expected \[min, max\]/],
    ['missing limit', (o) => delete o.limits.delta_f_N, /hello\.limits\.delta_f_N/],
    ['missing force ceiling', (o) => delete o.limits.force_ceiling_N, /hello\.limits\.force_ceiling_N/],
    ['missing param', (o) => delete o.params.lambda_f_per_s, /hello\.params\.lambda_f_per_s/],
    ['negative client_id', (o) => (o.client_id = -1), /hello\.client_id: expected an integer ≥ 0/],
    ['non-integer controller_id', (o) => (o.controller_id = 1.5), /hello\.controller_id/],
    ['handler_limits missing', (o) => delete o.handler_limits, /hello\.handler_limits: expected an object/],
    ['telemetry rate as a string', (o) => (o.telemetry_rate_hz = '30'), /hello\.telemetry_rate_hz/],
  ];
  it.each(broken)('rejects a hello with %s', (_name, mutate, re) => {
    const o = helloJson() as Record<string, any>;
    mutate(o);
    rejects(text(o), re);
  });
});

describe('parseServerText: telemetry', () => {
  it('decodes the PROTOCOL.md example', () => {
    const t = parseServerText(text(telemetryJson())) as Telemetry;
    expect(t.type).toBe('telemetry');
    expect(t.t).toBe(12.345);
    expect(t.mode).toBe('palpation');
    expect(t.contact).toBe(true);
    expect([t.f_des, t.f_meas, t.f_true]).toEqual([6.1, 6.05, 6.02]);
    expect(t.tick_us).toEqual({ median: 35, p99: 80, max: 120 });
    expect(t.roi).toEqual({ u: 63.5, v: 1714, w_lines: 3.6, h_samples: 260, strain: 0.011, k: 410 });
    expect(t.q).toEqual([0, 0.3, 0.6, 0, 0.67, 0]);
    expect(t.br_M_cp).toHaveLength(16);
    expect(t.br_M_cp[3]).toBe(0.5);
    expect(t.controller_id).toBe(3);
    expect(t.viewers).toBe(2);
    expect(t.recording).toBe(true);
    expect(t.deadman).toBe(false);
    expect(t.params.period_s).toBe(2);
    expect(t.handler).toEqual({ gaps: 1500, gap_ms: { p50: 20, p99: 41, max: 63 } });
  });

  it('accepts every mode of PROTOCOL.md, a null roi and null optional numbers', () => {
    for (const mode of ['idle', 'palpation', 'teleoperation', 'haptic_feedback', 'safe_stop']) {
      const t = parseServerText(text({ ...telemetryJson(), mode, roi: null, f_true: null, rf_latency_s: null, controller_id: null })) as Telemetry;
      expect(t.mode).toBe(mode);
      expect(t.roi).toBeNull();
      expect(t.f_true).toBeNull();
      expect(t.rf_latency_s).toBeNull();
      expect(t.controller_id).toBeNull();
    }
    const noRoi = telemetryJson();
    delete noRoi.roi;
    expect((parseServerText(text(noRoi)) as Telemetry).roi).toBeNull();
  });

  const broken: Array<[string, (o: Record<string, any>) => void, RegExp]> = [
    ['an unknown mode', (o) => (o.mode = 'dancing'), /telemetry\.mode: unknown mode "dancing"/],
    ['a 15-number br_M_cp', (o) => (o.br_M_cp = o.br_M_cp.slice(1)), /br_M_cp: expected 16 numbers, got 15/],
    ['a string in q', (o) => (o.q = [0, '1']), /telemetry\.q: expected an array of finite numbers/],
    ['contact as 1', (o) => (o.contact = 1), /telemetry\.contact: expected true or false/],
    ['a roi missing k', (o) => delete o.roi.k, /telemetry\.roi\.k/],
    ['a roi that is an array', (o) => (o.roi = [1, 2]), /telemetry\.roi: expected an object/],
    ['missing tick_us', (o) => delete o.tick_us, /telemetry\.tick_us: expected an object/],
    ['negative overruns', (o) => (o.overruns = -1), /telemetry\.overruns/],
    ['fractional frame_id', (o) => (o.frame_id = 1.5), /telemetry\.frame_id/],
    ['fault as null', (o) => (o.fault = null), /telemetry\.fault: expected a string/],
    ['missing params', (o) => delete o.params, /telemetry\.params: expected an object/],
    ['missing handler statistics', (o) => delete o.handler, /telemetry\.handler: expected an object/],
    ['a handler p99 as a string', (o) => (o.handler.gap_ms.p99 = '41'), /telemetry\.handler\.gap_ms\.p99: expected a finite number/],
  ];
  it.each(broken)('rejects telemetry with %s', (_name, mutate, re) => {
    const o = telemetryJson() as Record<string, any>;
    mutate(o);
    rejects(text(o), re);
  });

  it('rejects a non-finite number (JSON 1e999 parses to Infinity)', () => {
    rejects(text(telemetryJson()).replace('"f_des":6.1', '"f_des":1e999'), /telemetry\.f_des: expected a finite number/);
  });
});

describe('parseServerText: replies and framing of text messages', () => {
  it('decodes ack, error, refused and control', () => {
    expect(parseServerText('{"type":"ack","id":7}')).toEqual({ type: 'ack', id: 7 });
    expect(parseServerText('{"type":"refused","id":9,"reason":"the probe is not in contact with the tissue"}')).toEqual({
      type: 'refused', id: 9, reason: 'the probe is not in contact with the tissue',
    });
    expect(parseServerText('{"type":"error","id":7,"message":"f0_N outside [1, 10]"}')).toEqual({ type: 'error', id: 7, message: 'f0_N outside [1, 10]' });
    expect(parseServerText('{"type":"error","id":null,"message":"not JSON"}')).toEqual({ type: 'error', id: null, message: 'not JSON' });
    expect(parseServerText('{"type":"error","message":"no id"}')).toEqual({ type: 'error', id: null, message: 'no id' });
    expect(parseServerText('{"type":"control","controller_id":3,"viewers":2}')).toEqual({ type: 'control', controller_id: 3, viewers: 2 });
    expect(parseServerText('{"type":"control","controller_id":null,"viewers":0}')).toEqual({ type: 'control', controller_id: null, viewers: 0 });
  });

  it('rejects malformed replies', () => {
    rejects('{"type":"ack"}', /ack\.id: expected a finite number/);
    rejects('{"type":"ack","id":1.5}', /ack\.id: expected an integer/);
    rejects('{"type":"ack","id":"7"}', /ack\.id/);
    rejects('{"type":"error","id":7}', /error\.message: expected a string/);
    rejects('{"type":"refused","id":7,"message":"x"}', /refused\.reason: expected a string/);
    rejects('{"type":"control","controller_id":3}', /control\.viewers/);
  });

  it('rejects what is not a typed JSON object', () => {
    rejects('not json at all', /^not JSON: not json at all/);
    rejects('', /not JSON/);
    rejects('[1,2]', /expected a JSON object with a "type"/);
    rejects('null', /expected a JSON object/);
    rejects('"hello"', /expected a JSON object/);
    rejects('{"id":7}', /unknown message type undefined/);
    rejects('{"type":"bye"}', /unknown message type "bye"/);
    rejects('{"type":7}', /unknown message type 7/);
  });
});

// ---------------------------------------------------------------- images

/** Hand-built image message: u32 LE length, header bytes, pixels. */
function frame(headerText: string, pixels: Uint8Array | number[]): ArrayBuffer {
  const h = new TextEncoder().encode(headerText);
  const px = pixels instanceof Uint8Array ? pixels : Uint8Array.from(pixels);
  const buf = new ArrayBuffer(4 + h.length + px.length);
  const u8 = new Uint8Array(buf);
  u8[0] = h.length & 0xff;
  u8[1] = (h.length >>> 8) & 0xff;
  u8[2] = (h.length >>> 16) & 0xff;
  u8[3] = (h.length >>> 24) & 0xff;
  u8.set(h, 4);
  u8.set(px, 4 + h.length);
  return buf;
}

function imageRejects(buf: ArrayBuffer, re: RegExp): void {
  expect(() => parseImage(buf)).toThrow(ProtocolError);
  expect(() => parseImage(buf)).toThrow(re);
}

describe('parseImage', () => {
  const strainMap = { kind: 'strain_map', frame_id: 478, t_rf: 12.25, width: 3, height: 2, strain_min: -0.02, strain_max: 0.02 };

  it('decodes a hand-built strain_map message; pixels are a view at 4 + N', () => {
    const buf = frame(JSON.stringify(strainMap), [0, 127, 254, 255, 1, 2]);
    const m = parseImage(buf);
    expect(m.header).toEqual(strainMap);
    expect(Array.from(m.pixels)).toEqual([0, 127, 254, 255, 1, 2]);
    expect(m.pixels.buffer).toBe(buf); // no copy
    expect(m.pixels.byteOffset).toBe(4 + JSON.stringify(strainMap).length);
    // byte (i, j) at j·width + i: (i = 0, j = 1) is the 4th byte
    expect(m.pixels[1 * m.header.width + 0]).toBe(255);
  });

  it('reads the header length little-endian (a 300-byte header: bytes 2C 01 00 00)', () => {
    const json = JSON.stringify({ kind: 'bmode_fan', frame_id: 480, t_rf: 12.3, width: 2, height: 2 });
    const padded = json + ' '.repeat(300 - json.length); // JSON allows trailing white space
    const buf = frame(padded, [10, 20, 30, 40]);
    expect(Array.from(new Uint8Array(buf, 0, 4))).toEqual([0x2c, 0x01, 0, 0]);
    const m = parseImage(buf);
    expect(m.header).toEqual({ kind: 'bmode_fan', frame_id: 480, t_rf: 12.3, width: 2, height: 2 });
    expect(m.header.strain_min).toBeUndefined();
    expect(Array.from(m.pixels)).toEqual([10, 20, 30, 40]);
  });

  it('counts the header length in UTF-8 bytes, not characters', () => {
    const json = JSON.stringify({ kind: 'bmode_fan', frame_id: 1, t_rf: 0, width: 1, height: 1, note: 'élastographie ε' });
    const bytes = new TextEncoder().encode(json).length;
    expect(bytes).toBeGreaterThan(json.length);
    const buf = frame(json, [99]);
    expect(new DataView(buf).getUint32(0, true)).toBe(bytes);
    expect(Array.from(parseImage(buf).pixels)).toEqual([99]);
  });

  it('requires strain_min < strain_max for strain images only', () => {
    const { strain_min: _a, strain_max: _b, ...noRange } = strainMap;
    imageRejects(frame(JSON.stringify(noRange), new Uint8Array(6)), /image\.strain_min/);
    imageRejects(frame(JSON.stringify({ ...strainMap, kind: 'strain_fan', strain_max: -0.02 }), new Uint8Array(6)), /strain_max must be > strain_min/);
    expect(parseImage(frame(JSON.stringify({ ...noRange, kind: 'bmode_fan' }), new Uint8Array(6))).header.kind).toBe('bmode_fan');
  });

  it('decodes a modulus_map with its kPa range, which it requires (0 < min < max)', () => {
    const mm = { kind: 'modulus_map', frame_id: 478, t_rf: 12.25, width: 3, height: 2, modulus_min_kPa: 1, modulus_max_kPa: 1000 };
    const m = parseImage(frame(JSON.stringify(mm), [0, 127, 254, 255, 1, 2]));
    expect(m.header).toEqual(mm);
    expect(m.header.strain_min).toBeUndefined();
    const { modulus_min_kPa: _a, ...noMin } = mm;
    imageRejects(frame(JSON.stringify(noMin), new Uint8Array(6)), /image\.modulus_min_kPa/);
    imageRejects(frame(JSON.stringify({ ...mm, modulus_min_kPa: 0 }), new Uint8Array(6)), /0 < modulus_min_kPa < modulus_max_kPa/);
    imageRejects(frame(JSON.stringify({ ...mm, modulus_max_kPa: 0.5 }), new Uint8Array(6)), /0 < modulus_min_kPa < modulus_max_kPa/);
    // a strain range does not stand in for the kPa range
    imageRejects(frame(JSON.stringify({ ...noMin, strain_min: -0.02, strain_max: 0.02 }), new Uint8Array(6)), /image\.modulus_min_kPa/);
  });

  it('rejects truncated and oversized messages', () => {
    imageRejects(new ArrayBuffer(0), /0 bytes, shorter than the 4-byte header length/);
    imageRejects(new ArrayBuffer(3), /3 bytes/);
    const good = frame(JSON.stringify(strainMap), new Uint8Array(6));
    imageRejects(good.slice(0, good.byteLength - 1), /needs 6 pixel bytes, got 5/);
    imageRejects(frame(JSON.stringify(strainMap), new Uint8Array(7)), /needs 6 pixel bytes, got 7/);
    imageRejects(good.slice(0, 10), /runs past the message/); // header cut
  });

  it('rejects bad header lengths and bad headers', () => {
    const zero = new ArrayBuffer(8);
    imageRejects(zero, /header length 0 outside/);
    const huge = new ArrayBuffer(8);
    new DataView(huge).setUint32(0, MAX_IMAGE_HEADER_BYTES + 1, true);
    imageRejects(huge, /header length 4097 outside 1\.\.4096/);
    // big-endian length (a classic framing bug) is far too large
    const be = frame(JSON.stringify(strainMap), new Uint8Array(6));
    const n = new DataView(be).getUint32(0, true);
    new DataView(be).setUint32(0, n, false);
    imageRejects(be, /outside 1\.\.4096/);

    imageRejects(frame('{"kind": bmode', [0]), /header is not UTF-8 JSON/);
    const badUtf8 = frame('{"kind":"xx"}', []);
    new Uint8Array(badUtf8)[13] = 0xff; // the first x: a lenient decoder would give valid JSON {"kind":"\uFFFDx"}
    imageRejects(badUtf8, /not UTF-8 JSON/);
    imageRejects(frame('[1,2,3]', []), /image header: expected an object/);
    imageRejects(frame(JSON.stringify({ ...strainMap, kind: 'doppler' }), new Uint8Array(6)), /image\.kind: unknown kind "doppler"/);
    imageRejects(frame(JSON.stringify({ ...strainMap, width: 0 }), []), /image\.width: expected an integer ≥ 1/);
    imageRejects(frame(JSON.stringify({ ...strainMap, frame_id: 1.5 }), new Uint8Array(6)), /image\.frame_id/);
    imageRejects(frame(JSON.stringify({ ...strainMap, t_rf: 'now' }), new Uint8Array(6)), /image\.t_rf/);
  });

  it('encodeImage produces the same bytes as the hand-built framing, and parseImage inverts it', () => {
    const header: ImageHeader = { kind: 'strain_fan', frame_id: 478, t_rf: 12.25, width: 4, height: 3, strain_min: -0.02, strain_max: 0.02 };
    const px = Uint8Array.from({ length: 12 }, (_, i) => (i * 23) % 256);
    const enc = new Uint8Array(encodeImage(header, px));
    expect(enc).toEqual(new Uint8Array(frame(JSON.stringify(header), px)));
    const m = parseImage(enc.buffer);
    expect(m.header).toEqual(header);
    expect(Array.from(m.pixels)).toEqual(Array.from(px));
  });
});

// ---------------------------------------------------------------- client → server

describe('encodeClient', () => {
  const messages: ClientMessage[] = [
    { type: 'take_control', id: 1 },
    { type: 'release_control', id: 2 },
    { type: 'command', id: 3, name: 'start_palpation' },
    { type: 'command', id: 4, name: 'stop' },
    { type: 'set_params', id: 5, params: { f0_N: 4, period_s: 1.5 } },
    { type: 'handler', deadman: true, translation_m: [0.01, -0.02, 0], rotation_rad: [0, 0, 0.1] },
    { type: 'roi', id: 6, u: 63.5, v: 1714 },
    { type: 'recording', id: 7, on: false },
  ];
  it.each(messages.map((m) => [m.type, m] as const))('encodes %s as a JSON object that decodes back to itself', (_t, m) => {
    const s = encodeClient(m);
    expect(typeof s).toBe('string');
    expect(JSON.parse(s)).toEqual(m);
  });

  it('writes the exact wire form of PROTOCOL.md', () => {
    expect(encodeClient({ type: 'command', id: 7, name: 'haptic_feedback' })).toBe('{"type":"command","id":7,"name":"haptic_feedback"}');
    expect(JSON.parse(encodeClient({ type: 'handler', deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0] }))).toEqual({
      type: 'handler', deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0],
    });
  });
});

describe('validateParams against hello.limits', () => {
  const limits = (parseServerText(text(helloJson())) as Hello).limits;

  it('accepts values inside the limits, bounds included', () => {
    expect(validateParams({ f0_N: 5, delta_f_N: 3 }, limits)).toEqual({ ok: true, errors: {} });
    expect(validateParams({ f0_N: 1, delta_f_N: 0, period_s: 10, lambda_f_per_s: 50, lambda_te_per_s: 0.5 }, limits).ok).toBe(true);
    expect(validateParams({}, limits).ok).toBe(true);
  });

  it('names each value outside its range', () => {
    const c = validateParams({ f0_N: 0.99, period_s: 10.01, lambda_te_per_s: 6 }, limits);
    expect(c.ok).toBe(false);
    expect(Object.keys(c.errors).sort()).toEqual(['f0_N', 'period_s']);
    expect(c.errors.f0_N).toBe('f0_N = 0.99 is outside [1, 10]');
    expect(c.errors.period_s).toBe('period_s = 10.01 is outside [0.5, 10]');
  });

  it('rejects non-numbers and non-finite values', () => {
    const c = validateParams({ f0_N: NaN, delta_f_N: Infinity, period_s: '2' as unknown as number, lambda_f_per_s: null }, limits);
    expect(c.ok).toBe(false);
    expect(c.errors.f0_N).toMatch(/expected a number in \[1, 10\]/);
    expect(c.errors.delta_f_N).toMatch(/expected a number in \[0, 6\]/);
    expect(c.errors.period_s).toMatch(/expected a number/);
    expect(c.errors.lambda_f_per_s).toMatch(/expected a number/);
  });

  it('rejects unknown parameter names', () => {
    const c = validateParams({ gain: 3 } as Record<string, unknown>, limits);
    expect(c.ok).toBe(false);
    expect((c.errors as Record<string, string>).gain).toBe('unknown parameter gain');
  });

  it('keeps the peak force F0 + ΔF under the ceiling (equality allowed)', () => {
    const low: Limits = { ...limits, force_ceiling_N: 12 };
    expect(validateParams({ f0_N: 8, delta_f_N: 4 }, low).ok).toBe(true);
    const c = validateParams({ f0_N: 8, delta_f_N: 4.5 }, low);
    expect(c.ok).toBe(false);
    expect(c.errors.delta_f_N).toBe('F0 + ΔF = 12.5 N exceeds the force ceiling 12 N');
    expect(c.errors.f0_N).toBeUndefined();
  });
});
