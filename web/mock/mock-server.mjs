#!/usr/bin/env node
// A mock of `palpa sim --ui` for developing the console without the C++
// server: it speaks web/PROTOCOL.md (hello, telemetry at 30 Hz, synthetic
// B-mode/strain images, the mode machine roughly, validation errors, the
// haptic watchdog) and serves web/dist/ and the Viper URDF.
//
//   node mock/mock-server.mjs [--port N] [--bind ADDR] [--dist DIR] [--urdf FILE] [--image-hz N]
//
// Prints `console at http://ADDR:PORT` once listening (as palpa does). Not
// a simulation: forces are a first-order lag on the desired force.
import { createServer } from 'node:http';
import { readFileSync, existsSync, statSync } from 'node:fs';
import { dirname, join, extname, resolve, normalize } from 'node:path';
import { fileURLToPath } from 'node:url';
import { WebSocketServer } from 'ws';

const here = dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(`--${name}`);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : dflt;
};
const port = Number(opt('port', '8090'));
const bind = opt('bind', '127.0.0.1');
const dist = resolve(opt('dist', join(here, '..', 'dist')));
const urdfPath = resolve(opt('urdf', join(here, '..', '..', 'robots', 'viper_s850.urdf')));
const imageHz = Number(opt('image-hz', '20'));

// ------------------------------------------------------------------ geometry (as the hello says)
const probe = { convex: true, lines: 128, samples: 5120, radius_m: 0.0398, pitch_rad: 0.01068, axial_resolution_m: 1.925e-5 };
const fan = { width: 460, height: 420, x_min_m: -0.07, z_min_m: 0.01, pixel_m: 0.0002 };
const grid = { lines: 128, samples: 560, offset: [0, 30.5], spacing: [1, 9] };
const limits = { f0_N: [1, 10], delta_f_N: [0, 6], period_s: [0.5, 10], lambda_f_per_s: [1, 50], lambda_te_per_s: [0.5, 20], force_ceiling_N: 20 };
const handlerLimits = { translation_m: 0.05, rotation_rad: 0.5, timeout_s: 0.3 };
const PARAMS = ['f0_N', 'delta_f_N', 'period_s', 'lambda_f_per_s', 'lambda_te_per_s'];
const phantomTop = [0.5, 0.0, 0.1], phantomSize = [0.14, 0.1, 0.14];
const jointNames = ['joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6'];

// fan pixel → strain-map element (or -1 outside the image)
const fanToMap = new Int32Array(fan.width * fan.height);
for (let iz = 0; iz < fan.height; iz++)
  for (let ix = 0; ix < fan.width; ix++) {
    const x = fan.x_min_m + ix * fan.pixel_m, z = fan.z_min_m + iz * fan.pixel_m;
    const u = Math.atan2(x, z) / probe.pitch_rad + (probe.lines - 1) / 2;
    const v = (Math.hypot(x, z) - probe.radius_m) / probe.axial_resolution_m;
    const i = Math.round((u - grid.offset[0]) / grid.spacing[0]), j = Math.round((v - grid.offset[1]) / grid.spacing[1]);
    fanToMap[iz * fan.width + ix] = i >= 0 && i < grid.lines && j >= 0 && j < grid.samples ? j * grid.lines + i : -1;
  }

// seeded speckle: a few precomputed B-mode frames, cycled
let seed = 12345;
const rand = () => ((seed = (seed * 1103515245 + 12345) >>> 0) / 4294967296);
const inclusion = (i, j) => Math.hypot((i - 70) / 14, (j - 300) / 70) < 1; // a stiff inclusion
const speckle = Array.from({ length: 6 }, () => {
  const b = new Uint8Array(fan.width * fan.height);
  for (let k = 0; k < b.length; k++) {
    const m = fanToMap[k];
    if (m < 0) continue;
    const i = m % grid.lines, j = (m / grid.lines) | 0;
    const depthGain = 1 - 0.5 * (j / grid.samples);
    b[k] = Math.min(255, (rand() * 180 + 30) * depthGain * (inclusion(i, j) ? 1.25 : 1));
  }
  return b;
});

// ------------------------------------------------------------------ session state
const S = {
  t: 0, mode: 'idle', fault: '', degraded: '', f_des: 0, f_meas: 0, haptic_fz: 0,
  params: { f0_N: 5, delta_f_N: 3, period_s: 2, lambda_f_per_s: 20, lambda_te_per_s: 6 },
  palpation_t0: 0, roi: null, recording: false, frame_id: 0,
  controller: null, handler: { deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0] }, handler_t: -1, silence_s: 0,
  gaps: [], handler_wall: -1, // the controller's handler inter-arrival times, ms (telemetry `handler`)
  probeOffset: [0, 0, 0],
};
const contact = () => S.f_meas > 0.5;

function request(name) {
  const from = S.mode;
  const reject = (why) => ({ ok: false, why });
  switch (name) {
    case 'stop':
      if (from === 'safe_stop') return reject('already in the requested mode');
      S.mode = 'safe_stop';
      S.roi = null;
      return { ok: true };
    case 'reset':
      if (from !== 'safe_stop' && !S.degraded) return reject('reset is only accepted in safe stop');
      if (from === 'safe_stop') S.mode = 'idle';
      S.fault = '';
      S.degraded = '';
      return { ok: true };
    case 'start_palpation':
      if (from === 'safe_stop') return reject('in safe stop: only an operator reset leaves it');
      if (from !== 'idle') return reject('already in the requested mode');
      S.mode = 'palpation';
      S.palpation_t0 = S.t;
      return { ok: true };
    case 'teleoperation':
    case 'haptic_feedback':
      if (from === 'safe_stop') return reject('in safe stop: only an operator reset leaves it');
      if (from === 'idle') return reject('palpation has not been started');
      if (from === name) return reject('already in the requested mode');
      if (S.degraded === 'haptic_lost') return reject('the haptic device was lost (its stream fell silent): Reset clears the degraded state');
      if (!contact()) return reject('the probe is not in contact with the tissue');
      S.mode = name;
      S.handler_t = S.t;
      S.silence_s = 0;
      S.roi = name === 'haptic_feedback' ? { u: 63.5, v: 1714, w_lines: 3.6, h_samples: 260, strain: 0.011, k: 410 } : null;
      return { ok: true };
    default:
      return reject(`unknown command "${name}": expected start_palpation, teleoperation, haptic_feedback, stop or reset`);
  }
}

// ------------------------------------------------------------------ server
const MIME = { '.html': 'text/html; charset=utf-8', '.js': 'text/javascript', '.css': 'text/css', '.svg': 'image/svg+xml', '.json': 'application/json', '.png': 'image/png' };
const http = createServer((req, res) => {
  const url = new URL(req.url ?? '/', 'http://x');
  if (url.pathname === '/robot.urdf') {
    res.writeHead(200, { 'content-type': 'application/xml' });
    res.end(readFileSync(urdfPath));
    return;
  }
  const rel = url.pathname === '/' ? 'index.html' : normalize(decodeURIComponent(url.pathname)).replace(/^([/\\])+/, '');
  const file = join(dist, rel);
  if (!file.startsWith(dist) || !existsSync(file) || !statSync(file).isFile()) {
    res.writeHead(404, { 'content-type': 'text/plain' });
    res.end(existsSync(dist) ? 'not found\n' : `not found (no ${dist}: run npm run build)\n`);
    return;
  }
  res.writeHead(200, { 'content-type': MIME[extname(file)] ?? 'application/octet-stream' });
  res.end(readFileSync(file));
});
const wss = new WebSocketServer({ server: http, path: '/ws' });
let nextClient = 1;
const clients = new Set();

const broadcast = (obj) => {
  const s = JSON.stringify(obj);
  for (const c of clients) if (c.ws.readyState === 1) c.ws.send(s);
};
const controlNote = () => broadcast({ type: 'control', controller_id: S.controller, viewers: clients.size });

wss.on('connection', (ws) => {
  // acking: the client acknowledges images (image_ack); unacked: kinds sent and not yet acknowledged
  const me = { id: nextClient++, ws, acking: false, unacked: new Set() };
  clients.add(me);
  ws.send(JSON.stringify({
    type: 'hello', protocol: 4, client_id: me.id, controller_id: S.controller,
    robot: { name: 'viper_s850', urdf: '/robot.urdf', joints: jointNames, base_link: 'base_link', tip_link: 'flange', phantom_top_center_br_m: phantomTop, phantom_size_m: phantomSize },
    probe, fan, strain_grid: grid, limits, params: S.params, handler_limits: handlerLimits, telemetry_rate_hz: 30,
    modulus: { min_kPa: modulusRange[0], max_kPa: modulusRange[1], rate_hz: 2 },
  }));
  controlNote();
  ws.on('message', (data, isBinary) => {
    const reply = (o) => ws.send(JSON.stringify(o));
    if (isBinary) return reply({ type: 'error', id: null, message: 'binary messages are not accepted from clients: send JSON text' });
    let m;
    try {
      m = JSON.parse(data.toString());
    } catch {
      return reply({ type: 'error', id: null, message: 'not JSON: expected a JSON object with a "type"' });
    }
    if (typeof m !== 'object' || m === null || Array.isArray(m)) return reply({ type: 'error', id: null, message: 'expected a JSON object with a "type"' });
    const id = Number.isInteger(m.id) ? m.id : null;
    const err = (message) => reply({ type: 'error', id, message });
    const ack = () => reply({ type: 'ack', id });
    if (m.type === 'image_ack') { // any viewer's own flow control (PROTOCOL.md)
      if (!IMAGE_KINDS.includes(m.kind)) return err(`image_ack.kind: expected one of ${IMAGE_KINDS.join(', ')}`);
      me.acking = true;
      me.unacked.delete(m.kind);
      return undefined;
    }
    if (m.type !== 'handler' && id === null) return err(`"${m.type}" needs an integer "id"`);
    const isStop = m.type === 'command' && m.name === 'stop';
    if (m.type !== 'take_control' && !isStop && S.controller !== me.id)
      return m.type === 'handler' ? undefined : err(`viewer ${me.id} does not hold control (viewer ${S.controller ?? 'nobody'} does): send take_control first`);
    switch (m.type) {
      case 'take_control':
        if (S.controller !== me.id) {
          S.gaps = [];
          S.handler_wall = -1;
        }
        S.controller = me.id;
        ack();
        return controlNote();
      case 'release_control':
        S.controller = null;
        ack();
        return controlNote();
      case 'command': {
        if (typeof m.name !== 'string') return err('command.name: expected a string');
        const r = request(m.name);
        return r.ok ? ack() : reply({ type: 'refused', id, reason: r.why });
      }
      case 'set_params': {
        if (S.mode !== 'idle') return reply({ type: 'refused', id, reason: 'parameters can be changed only in idle (stop, reset, then set them)' });
        if (typeof m.params !== 'object' || m.params === null) return err('set_params.params: expected an object');
        for (const [k, v] of Object.entries(m.params)) {
          if (!PARAMS.includes(k)) return err(`set_params: unknown parameter "${k}" (expected ${PARAMS.join(', ')})`);
          if (typeof v !== 'number' || !Number.isFinite(v) || v < limits[k][0] || v > limits[k][1]) return err(`set_params: ${k} = ${JSON.stringify(v)} outside [${limits[k][0]}, ${limits[k][1]}]`);
        }
        Object.assign(S.params, m.params);
        return ack();
      }
      case 'handler': {
        const t = m.translation_m, r = m.rotation_rad;
        const ok3 = (a) => Array.isArray(a) && a.length === 3 && a.every((x) => typeof x === 'number' && Number.isFinite(x));
        if (typeof m.deadman !== 'boolean' || !ok3(t) || !ok3(r)) return err('handler: expected deadman (bool), translation_m [3], rotation_rad [3]');
        if (t.some((x) => Math.abs(x) > handlerLimits.translation_m + 1e-12)) return err(`handler.translation_m: each component within ±${handlerLimits.translation_m} m`);
        if (Math.hypot(...r) > handlerLimits.rotation_rad + 1e-12) return err(`handler.rotation_rad: norm at most ${handlerLimits.rotation_rad} rad`);
        S.handler = { deadman: m.deadman, translation_m: t, rotation_rad: r };
        const now = performance.now();
        if (S.handler_wall >= 0) S.gaps.push(now - S.handler_wall);
        if (S.gaps.length > 20000) S.gaps.splice(0, 10000);
        S.handler_wall = now;
        S.handler_t = S.t;
        S.silence_s = 0;
        return undefined;
      }
      case 'roi': {
        if (S.mode !== 'haptic_feedback') return reply({ type: 'refused', id, reason: 'the ROI can be moved only in haptic feedback' });
        if (typeof m.u !== 'number' || typeof m.v !== 'number' || !(m.u >= 0 && m.u <= probe.lines - 1 && m.v >= 0 && m.v <= probe.samples - 1))
          return err(`roi: u in [0, ${probe.lines - 1}] and v in [0, ${probe.samples - 1}] expected`);
        S.roi.u = m.u;
        S.roi.v = m.v;
        return ack();
      }
      case 'recording':
        if (typeof m.on !== 'boolean') return err('recording.on: expected true or false');
        S.recording = m.on;
        return ack();
      default:
        return err(`unknown message type ${JSON.stringify(m.type)}`);
    }
  });
  ws.on('close', () => {
    clients.delete(me);
    if (S.controller === me.id) S.controller = null;
    controlNote();
  });
});

// ------------------------------------------------------------------ loops
const t0 = Date.now();
let maxLag = 0;
const physics = setInterval(() => {
  const t = (Date.now() - t0) / 1000, dt = t - S.t;
  maxLag = Math.max(maxLag, dt);
  S.t = t;
  const p = S.params;
  if (S.mode === 'idle' || S.mode === 'safe_stop') S.f_des = 0;
  else {
    const tp = t - S.palpation_t0;
    S.f_des = Math.min(1, tp / 1.5) * p.f0_N + (tp > 2 ? p.delta_f_N * Math.sin((2 * Math.PI * (tp - 2)) / p.period_s) : 0);
  }
  S.f_meas += (S.f_des - S.f_meas) * Math.min(1, dt * 8);
  // The haptic watchdog, as the server's: handler_limits.timeout_s without a handler message. Only time during which
  // this loop itself ran on schedule counts (each tick adds at most 20 ms), so that a stall of the
  // mock's own process on a loaded machine (messages waiting unread) does not count against the page.
  S.silence_s += Math.min(dt, 0.02);
  if ((S.mode === 'teleoperation' || S.mode === 'haptic_feedback') && S.silence_s > handlerLimits.timeout_s) {
    console.log(`mock: haptic watchdog: no handler message for ${((t - S.handler_t) * 1000).toFixed(0)} ms (mock loop's worst gap ${(maxLag * 1000).toFixed(0)} ms), ${S.mode} → palpation`);
    S.mode = 'palpation'; // the haptic watchdog, as the server's
    S.degraded = 'haptic_lost';
    S.roi = null;
  }
  if (S.mode === 'teleoperation' && S.handler.deadman) S.probeOffset = S.handler.translation_m.map((x) => x * 0.5);
  S.haptic_fz = S.mode === 'haptic_feedback' && S.handler.deadman ? -Math.max(0, -S.handler.translation_m[2]) * (S.roi?.k ?? 0) * 0.05 : 0;
}, 5);

function gapStats() {
  const g = [...S.gaps].sort((a, b) => a - b);
  const q = (p) => (g.length ? g[Math.min(g.length - 1, Math.max(0, Math.ceil(p * g.length) - 1))] : 0);
  return { gaps: g.length, gap_ms: { p50: q(0.5), p99: q(0.99), max: g.length ? g[g.length - 1] : 0 } };
}

const telemetry = setInterval(() => {
  const c = contact();
  const q = [0.05 * Math.sin(S.t * 0.3), 0.3, 0.6, 0, 0.67, 0];
  const ind = c ? S.f_meas / 400 : -0.01; // mm-scale indentation
  const pos = [phantomTop[0] + S.probeOffset[0], phantomTop[1] + S.probeOffset[1], phantomTop[2] - ind + S.probeOffset[2]];
  broadcast({
    type: 'telemetry', t: S.t, mode: S.mode, contact: c, f_des: S.f_des, f_meas: S.f_meas + (rand() - 0.5) * 0.05, f_true: S.f_meas,
    haptic_fz: S.haptic_fz, fault: S.fault, degraded: S.degraded, overruns: 0, frame_id: S.frame_id, frame_rate_hz: imageHz,
    rf_latency_s: 0.05, tick_us: { median: 35 + rand() * 3, p99: 80 + rand() * 10, max: 120 },
    roi: S.roi, q, br_M_cp: [1, 0, 0, pos[0], 0, 0, 1, pos[1], 0, -1, 0, pos[2], 0, 0, 0, 1],
    controller_id: S.controller, viewers: clients.size, recording: S.recording, deadman: S.handler.deadman, params: S.params,
    handler: gapStats(),
  });
}, 1000 / 30);

function imageMessage(header, pixels) {
  const json = Buffer.from(JSON.stringify(header));
  const out = Buffer.alloc(4 + json.length + pixels.length);
  out.writeUInt32LE(json.length, 0);
  json.copy(out, 4);
  Buffer.from(pixels.buffer, pixels.byteOffset, pixels.length).copy(out, 4 + json.length);
  return out;
}
const strainMap = new Uint8Array(grid.lines * grid.samples);
// The live modulus map at 2 maps/s: a 40 kPa background, the inclusion 160 kPa
// (log-scale bytes over modulusRange, PROTOCOL.md modulus_map).
const modulusRange = [1, 1000];
const modulusMap = new Uint8Array(grid.lines * grid.samples);
let lastModulus = 0;
const modulusByte = (kPa) => Math.round((254 * Math.log(kPa / modulusRange[0])) / Math.log(modulusRange[1] / modulusRange[0]));
const strainFan = new Uint8Array(fan.width * fan.height);
const IMAGE_KINDS = ['bmode_fan', 'strain_fan', 'strain_map', 'modulus_map'];
const images = setInterval(() => {
  if (clients.size === 0) return;
  const id = ++S.frame_id, t_rf = S.t - 0.05;
  const smin = -0.02, smax = 0.02;
  const amp = S.mode === 'idle' || S.mode === 'safe_stop' ? 0 : Math.max(0.15, Math.min(1, S.f_meas / 8));
  const hasStrain = amp > 0;
  for (let j = 0; j < grid.samples; j++)
    for (let i = 0; i < grid.lines; i++) {
      const e = amp * (inclusion(i, j) ? 0.004 : 0.012) * (1 - 0.3 * (j / grid.samples));
      strainMap[j * grid.lines + i] = !hasStrain || j < 8 ? 255 : Math.round(((e - smin) / (smax - smin)) * 254);
    }
  for (let k = 0; k < strainFan.length; k++) strainFan[k] = fanToMap[k] < 0 ? 255 : strainMap[fanToMap[k]];
  const bmode = imageMessage({ kind: 'bmode_fan', frame_id: id, t_rf, width: fan.width, height: fan.height }, speckle[id % speckle.length]);
  const sfan = imageMessage({ kind: 'strain_fan', frame_id: id, t_rf, width: fan.width, height: fan.height, strain_min: smin, strain_max: smax }, strainFan);
  const smap = imageMessage({ kind: 'strain_map', frame_id: id, t_rf, width: grid.lines, height: grid.samples, strain_min: smin, strain_max: smax }, strainMap);
  let emap = null;
  if (hasStrain && S.t - lastModulus >= 0.5) {
    lastModulus = S.t;
    for (let j = 0; j < grid.samples; j++)
      for (let i = 0; i < grid.lines; i++) modulusMap[j * grid.lines + i] = j < 8 ? 255 : modulusByte(inclusion(i, j) ? 160 : 40);
    emap = imageMessage({ kind: 'modulus_map', frame_id: id, t_rf, width: grid.lines, height: grid.samples, modulus_min_kPa: modulusRange[0], modulus_max_kPa: modulusRange[1] }, modulusMap);
  }
  for (const c of clients) {
    if (c.ws.readyState !== 1 || c.ws.bufferedAmount > 1 << 20) continue; // a slow client misses frames
    for (const [kind, msg] of [['bmode_fan', bmode], ['strain_fan', sfan], ['strain_map', smap], ['modulus_map', emap]]) {
      if (!msg || (c.acking && c.unacked.has(kind))) continue; // the client has not drawn the last one yet
      c.ws.send(msg);
      c.unacked.add(kind);
    }
  }
}, 1000 / imageHz);

http.listen(port, bind, () => {
  const a = http.address();
  console.log(`mock palpa: console at http://${bind}:${a.port}  (serving ${dist})`);
});
const shutdown = () => {
  clearInterval(physics);
  clearInterval(telemetry);
  clearInterval(images);
  for (const c of clients) c.ws.terminate();
  wss.close();
  http.close(() => process.exit(0));
  setTimeout(() => process.exit(0), 500).unref();
};
process.on('SIGINT', shutdown);
process.on('SIGTERM', shutdown);
