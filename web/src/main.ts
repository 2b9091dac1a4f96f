/**
 * palpa console: wires the socket, the image pipeline, the plots, the 3D
 * view, the controls and the virtual handler to the page (index.html).
 */
import './style.css';
import {
  buildLut, buildModulusLut, colourAt, colourise, DEFAULT_MODULUS_STYLE, greyToRgba, legendTicks, modulusLegendTicks, type OverlayStyle,
} from './colormap';
import { consoleSocketUrl, type ConnState } from './connection';
import { roiOutlineFan, roiRectMap, type Geometry, type RoiBox, type UV } from './geometry';
import { INPUT_HEARTBEAT_MS, padFraction, type HandlerInputState, type HandlerMessage } from './handler';
import { commandAllowed, MODE_LABEL } from './modes';
import { LivePlot } from './plots';
import {
  encodeClient, parseImage, parseServerText, PARAM_NAMES, ProtocolError, validateParams,
  type ClientMessage, type CommandName, type Hello, type ImageHeader, type ImageKind as ImageKind2, type ParamName, type Telemetry, type WithoutId,
} from './protocol';
import { canvasToRf, clientToCanvas, RoiDrag, Throttle, type ImageKind } from './roi';
import { parseUrdf, chain } from './urdf';
import type { FromWorker, ToWorker } from './net.worker';
import { RobotView } from './view3d';

const $ = <T extends HTMLElement = HTMLElement>(id: string): T => {
  const e = document.getElementById(id);
  if (!e) throw new Error(`index.html has no #${id}`);
  return e as T;
};

// ------------------------------------------------------------------ state
let hello: Hello | null = null;
let geom: Geometry | null = null;
let tel: Telemetry | null = null;
let connState: ConnState = 'closed';
let connDetail = '';
let nextId = 1;
const pending = new Map<number, string>();
let style: OverlayStyle = { lo: -0.02, hi: 0.02, opacity: 0.5 };
let styleTouched = false;
let lastMap: DecodedImage | null = null;
let localRoi: (UV & { until: number }) | null = null;
const fps = { frames: 0, total: 0, since: performance.now(), value: 0, latency: NaN };
let telArrival = 0; // performance.now() when the last telemetry came

interface DecodedImage { header: ImageHeader; image: ImageData }
/** Newest decoded image per kind, waiting for the next animation frame (the worker sends the next one only after it is drawn). */
const ready = new Map<ImageKind2, DecodedImage>();
const lastRaw = new Map<ImageKind2, ArrayBuffer>(); // the newest strain images, re-coloured on a style change
/**
 * One RGBA buffer per image kind, reused: a kind has one decoded image at a
 * time (the newest replaces the one waiting in `ready`), and putImageData
 * copies it. A fresh 0.8 MB array per frame cost 3.0 ms in Chromium (page
 * faults and zeroing; the conversion itself 0.3 ms).
 */
const rgbaOf = new Map<ImageKind2, ImageData>();
/** Grey or colour map → RGBA, on the page's thread (the network worker stays free for the handler stream). */
function decodeImage(buf: ArrayBuffer): DecodedImage {
  const { header, pixels } = parseImage(buf);
  let image = rgbaOf.get(header.kind);
  if (!image || image.width !== header.width || image.height !== header.height) {
    image = new ImageData(header.width, header.height);
    rgbaOf.set(header.kind, image);
  }
  const rgba = image.data;
  if (header.kind === 'bmode_fan') greyToRgba(pixels, rgba);
  else if (header.kind === 'modulus_map') colourise(pixels, buildModulusLut(header.modulus_min_kPa!, header.modulus_max_kPa!, DEFAULT_MODULUS_STYLE), rgba);
  else colourise(pixels, buildLut(header.strain_min!, header.strain_max!, style), rgba);
  return { header, image };
}
function recolour(): void {
  for (const [k, b] of lastRaw) if (k !== 'modulus_map' && !ready.has(k)) ready.set(k, decodeImage(b));
}
let modulusDrawn = 0;
const netStats = { received: 0, dropped: 0, buffered: 0 };

// The socket, the image decoding and the handler stream live in a worker (net.worker.ts).
const net = new Worker(new URL('./net.worker.ts', import.meta.url), { type: 'module' });
const toNet = (m: ToWorker) => net.postMessage(m);
net.onmessage = (ev: MessageEvent<FromWorker>) => {
  const m = ev.data;
  switch (m.op) {
    case 'state':
      connState = m.state;
      connDetail = m.detail;
      if (m.state !== 'open') {
        hello = null;
        tel = null;
        stopHandlerStream();
      }
      statusDirty = true;
      break;
    case 'text':
      onText(m.text);
      break;
    case 'raw':
      if (m.kind !== 'bmode_fan') lastRaw.set(m.kind, m.buf);
      try {
        ready.set(m.kind, decodeImage(m.buf));
      } catch (e) {
        log('err', `image dropped: ${e instanceof Error ? e.message : String(e)}`);
        toNet({ op: 'ack', kind: m.kind });
      }
      break;
    case 'error':
      log('err', m.message);
      break;
    case 'stats':
      Object.assign(netStats, m);
      break;
    case 'pose':
      pose = m.msg;
      poseFresh = m.fresh;
      drawHandler();
      break;
  }
};

const forcePlot = new LivePlot($('plot-force'), [
  { label: 'F desired', stroke: '#f2b33d', dash: [6, 4] },
  { label: 'F measured', stroke: '#3fa7ff' },
  { label: 'F true', stroke: '#3ccf7a' },
], 'N');
const hapticPlot = new LivePlot($('plot-haptic'), [{ label: 'haptic Fz', stroke: '#e06cff' }], 'N');
// ?view3d=0 leaves the 3D view out (a slow machine without a GPU: software WebGL is costly)
const want3d = new URLSearchParams(location.search).get('view3d') !== '0';
const robotView = want3d ? new RobotView($('view3d')) : null;
/** The virtual handler's pose as the network worker last sent it (the worker integrates it: handler.ts HandlerStream). */
let pose: HandlerMessage = { type: 'handler', deadman: false, translation_m: [0, 0, 0], rotation_rad: [0, 0, 0] };
let poseFresh = true;
let handlerLimits = { translation_m: 0.05, rotation_rad: 0.5, timeout_s: 0.1 };
/** Refusals the session sent (newest last, at most 20), for the page and the end-to-end test. */
const refusals: { what: string; reason: string; at: number }[] = [];

// Read-only hooks for the end-to-end test (and for a curious operator's devtools).
(window as unknown as { __palpa: object }).__palpa = {
  forcePoints: () => forcePlot.points,
  forcePushed: () => forcePlot.pushed,
  hapticPoints: () => hapticPlot.points,
  framesDrawn: () => fps.total,
  fps: () => fps.value,
  latency: () => fps.latency,
  imagesReceived: () => netStats.received,
  imagesDropped: () => netStats.dropped,
  mode: () => tel?.mode ?? null,
  clientId: () => hello?.client_id ?? null,
  geometry: () => geom,
  roi: () => tel?.roi ?? null,
  roiDrags: () => ({ presses: roiPresses, sent: roiSent }),
  logLines: (n: number) => [...$('log').children].slice(0, n).map((e) => e.textContent ?? ''),
  modulusOn: () => hello?.modulus != null,
  modulusMapsDrawn: () => modulusDrawn,
  refusals: () => refusals.map((r) => ({ what: r.what, reason: r.reason })),
  handlerGaps: () => tel?.handler ?? null,
};

// ------------------------------------------------------------------ messages
function log(kind: 'err' | 'ok' | 'info' | 'refused', text: string): void {
  const el = $('log');
  const line = document.createElement('div');
  line.className = kind;
  line.textContent = `${new Date().toLocaleTimeString()}  ${text}`;
  el.prepend(line);
  while (el.childElementCount > 60) el.lastElementChild?.remove();
}

function send(m: ClientMessage): boolean {
  if (connState !== 'open') {
    log('err', `not connected: ${m.type} not sent`);
    return false;
  }
  toNet({ op: 'send', text: encodeClient(m) });
  return true;
}

/** Send a command with a fresh id; `what` describes it in the log when the reply comes. */
function sendCmd(m: WithoutId<Exclude<ClientMessage, { type: 'handler' }>>, what: string): void {
  const id = nextId++;
  if (m.type === 'command') $('refusal').hidden = true; // a new request: the last refusal no longer applies
  pending.set(id, what);
  if (!send({ ...m, id } as ClientMessage)) pending.delete(id);
}

function onText(text: string): void {
  let m;
  try {
    m = parseServerText(text);
  } catch (e) {
    log('err', e instanceof ProtocolError ? `bad message from server: ${e.message}` : String(e));
    return;
  }
  switch (m.type) {
    case 'hello':
      onHello(m);
      break;
    case 'telemetry':
      onTelemetry(m);
      break;
    case 'ack': {
      const what = pending.get(m.id);
      pending.delete(m.id);
      if (what) log('ok', `${what}: accepted`);
      break;
    }
    case 'error': {
      const what = m.id !== null ? pending.get(m.id) : undefined;
      if (m.id !== null) pending.delete(m.id);
      log('err', `${what ?? 'server'}: ${m.message}`);
      if (what?.startsWith('set parameters')) showParamsMsg(`server refused: ${m.message}`, false);
      break;
    }
    case 'refused': {
      // The session refused a valid request in its state (nothing changed): say so where the buttons are.
      const what = (m.id !== null ? pending.get(m.id) : undefined) ?? 'request';
      if (m.id !== null) pending.delete(m.id);
      log('refused', `${what}: REFUSED — ${m.reason}`);
      refusals.push({ what, reason: m.reason, at: performance.now() });
      if (refusals.length > 20) refusals.shift();
      const el = $('refusal');
      el.textContent = `${what} refused: ${m.reason}`;
      el.hidden = false;
      if (what.startsWith('set parameters')) showParamsMsg(`refused: ${m.reason}`, false);
      break;
    }
    case 'control':
      if (tel) {
        tel.controller_id = m.controller_id;
        tel.viewers = m.viewers;
      }
      if (hello && m.controller_id !== hello.client_id && handlerTimer !== null) log('info', 'control was taken by another viewer');
      syncControl(m.controller_id);
      break;
  }
}

function onHello(h: Hello): void {
  hello = h;
  geom = { probe: h.probe, fan: h.fan, strain_grid: h.strain_grid };
  handlerLimits = h.handler_limits;
  toNet({ op: 'limits', limits: { translation_m: h.handler_limits.translation_m, rotation_rad: h.handler_limits.rotation_rad } });
  log('info', `connected as viewer ${h.client_id} (${h.robot.name})`);
  for (const [id, w, ht] of [['bmode', h.fan.width, h.fan.height], ['overlay', h.fan.width, h.fan.height], ['strain-map', h.strain_grid.lines, h.strain_grid.samples]] as const) {
    const c = $<HTMLCanvasElement>(id);
    if (c.width !== w || c.height !== ht) {
      c.width = w;
      c.height = ht;
    }
  }
  $('fan-roi').setAttribute('viewBox', `0 0 ${h.fan.width} ${h.fan.height}`);
  $('map-roi').setAttribute('viewBox', `0 0 ${h.strain_grid.lines} ${h.strain_grid.samples}`);
  ($('fan-stack').style as CSSStyleDeclaration).aspectRatio = `${h.fan.width} / ${h.fan.height}`;
  ($('map-stack').style as CSSStyleDeclaration).aspectRatio = `${h.strain_grid.lines} / ${h.strain_grid.samples}`;
  // The modulus map (and its kPa legend) only with the stage on.
  $('modulus-wrap').hidden = h.modulus === null;
  $('modulus-legend').hidden = h.modulus === null;
  const mc = $<HTMLCanvasElement>('modulus-map');
  if (mc.width !== h.strain_grid.lines || mc.height !== h.strain_grid.samples) {
    mc.width = h.strain_grid.lines;
    mc.height = h.strain_grid.samples;
  }
  ($('modulus-stack').style as CSSStyleDeclaration).aspectRatio = `${h.strain_grid.lines} / ${h.strain_grid.samples}`;
  $('robot-name').textContent = h.robot.name;
  setupParams(h);
  robotView?.setPhantom(h.robot.phantom_top_center_br_m, h.robot.phantom_size_m);
  void loadRobot(h);
  syncControl(h.controller_id);
}

async function loadRobot(h: Hello): Promise<void> {
  try {
    const res = await fetch(h.robot.urdf);
    if (!res.ok) throw new Error(`GET ${h.robot.urdf}: HTTP ${res.status}`);
    const model = parseUrdf(await res.text());
    robotView?.setRobot(chain(model, h.robot.base_link, h.robot.tip_link), h.robot.joints);
    if (tel) robotView?.setJoints(tel.q);
  } catch (e) {
    log('err', `3D view: ${e instanceof Error ? e.message : String(e)}`);
  }
}

function onTelemetry(t: Telemetry): void {
  const prevMode = tel?.mode;
  tel = t;
  telArrival = performance.now();
  forcePlot.push(t.t, [t.f_des, t.f_meas, t.f_true ?? NaN]);
  hapticPlot.push(t.t, [t.haptic_fz]);
  robotView?.setJoints(t.q);
  robotView?.setProbe(t.br_M_cp);
  if (prevMode !== t.mode && prevMode !== undefined) log('info', `mode: ${MODE_LABEL[prevMode]} → ${MODE_LABEL[t.mode]}${t.fault ? ` (${t.fault})` : ''}`);
  if (document.activeElement?.closest('#params') == null) fillParams(t.params);
  syncControl(t.controller_id);
  statusDirty = true;
}

// ------------------------------------------------------------------ status bar
let statusDirty = true;
function stat(id: string, text: string, cls: '' | 'ok' | 'warn' | 'bad' = ''): void {
  const el = $(id);
  el.className = `stat ${cls}`;
  const b = el.querySelector('b')!;
  if (b.textContent !== text) b.textContent = text;
}

function holdsControl(): boolean {
  return hello !== null && tel !== null ? tel.controller_id === hello.client_id : hello !== null && hello.controller_id === hello.client_id;
}

function renderStatus(): void {
  statusDirty = false;
  stat('st-conn', connState === 'open' ? (hello ? 'connected' : 'handshake') : connState === 'connecting' ? 'connecting…' : 'DISCONNECTED', connState === 'open' ? 'ok' : connState === 'connecting' ? 'warn' : 'bad');
  $('st-conn').title = connDetail;
  const alarm = $('alarm');
  if (!tel || !hello) {
    alarm.hidden = connState === 'open';
    alarm.className = 'alarm';
    alarm.textContent = connState === 'open' ? '' : `Server not reachable${connDetail ? ` — ${connDetail}` : ''}`;
    updateButtons();
    return;
  }
  stat('st-mode', MODE_LABEL[tel.mode], tel.mode === 'safe_stop' ? 'bad' : tel.mode === 'idle' ? '' : 'ok');
  stat('st-contact', tel.contact ? `yes · ${tel.f_meas.toFixed(1)} N` : 'no', tel.contact ? 'ok' : '');
  stat('st-fps', `${tel.frame_rate_hz.toFixed(0)} Hz · page ${fps.value.toFixed(0)}`);
  stat('st-tick', `${tel.tick_us.median.toFixed(0)} / ${tel.tick_us.p99.toFixed(0)} µs`, tel.tick_us.p99 > 1000 ? 'bad' : tel.tick_us.p99 > 500 ? 'warn' : '');
  stat('st-overruns', String(tel.overruns), tel.overruns > 0 ? 'warn' : '');
  stat('st-latency', Number.isFinite(fps.latency) ? `${(fps.latency * 1000).toFixed(0)} ms` : '—');
  const me = holdsControl();
  stat('st-control', tel.controller_id === null ? `nobody · ${tel.viewers} viewing` : me ? `you · ${tel.viewers} viewing` : `viewer ${tel.controller_id} · ${tel.viewers} viewing`, me ? 'ok' : '');
  stat('st-rec', tel.recording ? '● REC' : 'off', tel.recording ? 'bad' : '');
  // The handler stream as the server receives it (this controller's), against the session's watchdog.
  const g = tel.handler.gap_ms, lim = handlerLimits.timeout_s * 1000;
  stat('st-handler', me && tel.handler.gaps > 0 ? `${g.p99.toFixed(0)} / ${g.max.toFixed(0)} ms` : '—', !me || tel.handler.gaps === 0 ? '' : g.max >= lim ? 'bad' : g.max >= 0.5 * lim ? 'warn' : 'ok');
  $('st-handler').title = `handler stream inter-arrival at the server: p50 ${g.p50.toFixed(0)} ms, p99 ${g.p99.toFixed(0)} ms, max ${g.max.toFixed(0)} ms over ${tel.handler.gaps} gaps; the session's watchdog trips at ${lim.toFixed(0)} ms`;
  const rec = $<HTMLInputElement>('rec');
  if (document.activeElement !== rec) rec.checked = tel.recording;
  if (tel.fault || tel.mode === 'safe_stop') {
    alarm.hidden = false;
    alarm.className = 'alarm';
    alarm.textContent = `SAFE STOP${tel.fault ? ` — fault: ${tel.fault}` : ' — operator stop'}${tel.degraded ? ` · degraded: ${tel.degraded}` : ''} · Reset to return to Idle`;
  } else if (tel.degraded) {
    alarm.hidden = false;
    alarm.className = 'alarm degraded';
    alarm.textContent = `DEGRADED: ${tel.degraded.replace(/_/g, ' ')}`;
  } else {
    alarm.hidden = true;
  }
  // haptic gauge
  const fz = tel.haptic_fz, full = 10;
  const fill = $('gauge-fill');
  const frac = Math.min(1, Math.abs(fz) / full) / 2;
  fill.style.height = `${frac * 100}%`;
  fill.style.bottom = fz >= 0 ? '50%' : `${50 - frac * 100}%`;
  $('gauge-value').textContent = `${fz.toFixed(2)} N`;
  const roi = tel.roi;
  $('roi-readout').textContent = roi ? `ROI u ${roi.u.toFixed(1)} · v ${roi.v.toFixed(0)} · ε ${(roi.strain * 100).toFixed(2)} % · k ${roi.k.toFixed(0)} N/m` : '';
  updateButtons();
}

function updateButtons(): void {
  const me = holdsControl() && connState === 'open';
  const mode = tel?.mode ?? 'idle';
  const contact = tel?.contact ?? false;
  const degraded = tel?.degraded ?? '';
  $<HTMLButtonElement>('btn-take').disabled = !hello || me;
  $<HTMLButtonElement>('btn-release').disabled = !me;
  for (const b of document.querySelectorAll<HTMLButtonElement>('button[data-cmd]')) {
    const cmd = b.dataset.cmd as CommandName;
    b.disabled = !me || !tel || !commandAllowed(cmd, mode, contact, degraded);
    b.classList.toggle('active', (cmd === 'start_palpation' && mode === 'palpation') || cmd === mode);
  }
  $<HTMLButtonElement>('btn-apply').disabled = !me || mode !== 'idle';
  $<HTMLInputElement>('rec').disabled = !me;
  $<HTMLButtonElement>('btn-deadman').disabled = !me;
  const drag = me && mode === 'haptic_feedback';
  $('fan-stack').classList.toggle('draggable', drag);
  $('map-stack').classList.toggle('draggable', drag);
}

// ------------------------------------------------------------------ control
let handlerTimer: ReturnType<typeof setInterval> | null = null;

function syncControl(controller: number | null): void {
  const me = hello !== null && controller === hello.client_id && connState === 'open';
  if (me && handlerTimer === null) startHandlerStream();
  if (!me && handlerTimer !== null) stopHandlerStream();
  statusDirty = true;
}

$('btn-take').onclick = () => sendCmd({ type: 'take_control' }, 'take control');
$('btn-release').onclick = () => sendCmd({ type: 'release_control' }, 'release control');
for (const b of document.querySelectorAll<HTMLButtonElement>('button[data-cmd]')) {
  b.onclick = () => {
    sendCmd({ type: 'command', name: b.dataset.cmd as CommandName }, b.textContent ?? b.dataset.cmd!);
    b.blur();
  };
}

function stopNow(source: string): void {
  // Any viewer may stop (PROTOCOL.md); sent even when this page thinks it is already stopped.
  sendCmd({ type: 'command', name: 'stop' }, `STOP (${source})`);
}
$('btn-stop').onclick = (e) => {
  stopNow('button');
  (e.currentTarget as HTMLElement).blur();
};
$<HTMLInputElement>('rec').onchange = (e) => {
  const on = (e.target as HTMLInputElement).checked;
  sendCmd({ type: 'recording', on }, on ? 'recording on' : 'recording off');
};

// parameters
function setupParams(h: Hello): void {
  const form = $<HTMLFormElement>('params');
  for (const k of PARAM_NAMES) {
    const inp = form.elements.namedItem(k) as HTMLInputElement;
    const [lo, hi] = h.limits[k];
    inp.min = String(lo);
    inp.max = String(hi);
    inp.title = `${lo} … ${hi}`;
  }
  fillParams(h.params);
}
function fillParams(p: Record<ParamName, number>): void {
  const form = $<HTMLFormElement>('params');
  for (const k of PARAM_NAMES) {
    const inp = form.elements.namedItem(k) as HTMLInputElement;
    if (!inp.classList.contains('edited')) inp.value = String(p[k]);
  }
}
function showParamsMsg(text: string, ok: boolean): void {
  const m = $('params-msg');
  m.textContent = text;
  m.className = ok ? 'msg ok' : 'msg';
}
$('params').addEventListener('input', (e) => {
  const inp = e.target as HTMLInputElement;
  inp.classList.add('edited');
  if (!hello) return;
  const v = inp.value === '' ? NaN : Number(inp.value);
  const r = validateParams({ [inp.name]: v }, hello.limits);
  inp.classList.toggle('invalid', !r.ok);
  showParamsMsg(r.ok ? '' : Object.values(r.errors).join('; '), true);
  if (!r.ok) showParamsMsg(Object.values(r.errors).join('; '), false);
});
$('params').addEventListener('submit', (e) => {
  e.preventDefault();
  if (!hello) return;
  const form = $<HTMLFormElement>('params');
  const params: Partial<Record<ParamName, number>> = {};
  for (const k of PARAM_NAMES) {
    const inp = form.elements.namedItem(k) as HTMLInputElement;
    params[k] = inp.value === '' ? NaN : Number(inp.value);
  }
  const r = validateParams(params, hello.limits);
  for (const k of PARAM_NAMES) (form.elements.namedItem(k) as HTMLInputElement).classList.toggle('invalid', Boolean(r.errors[k]));
  if (!r.ok) {
    showParamsMsg(`not sent: ${Object.values(r.errors).join('; ')}`, false);
    return;
  }
  for (const k of PARAM_NAMES) (form.elements.namedItem(k) as HTMLInputElement).classList.remove('edited');
  showParamsMsg('sent', true);
  sendCmd({ type: 'set_params', params }, 'set parameters');
});

// ------------------------------------------------------------------ virtual handler
const keys = new Set<string>();
let shiftHeld = false, buttonHeld = false, padHeld = false;
let pad: { x: number; z: number } | null = null;

function gamepadState(): { axes: readonly number[] | null; deadman: boolean } {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  const gp = Array.from(pads).find((g) => g && g.connected);
  if (!gp) return { axes: null, deadman: false };
  const held = [4, 5, 6, 7].some((i) => (gp.buttons[i]?.value ?? 0) > 0.5);
  return { axes: gp.axes, deadman: held };
}

/** The operator's inputs now, for the network worker (which integrates the handler on its own timer). */
function inputState(): HandlerInputState {
  const gp = gamepadState();
  return {
    keys: [...keys],
    pad: padHeld ? pad : null,
    gamepadAxes: gp.axes ? [...gp.axes] : null,
    deadman: shiftHeld || buttonHeld || padHeld || gp.deadman,
  };
}
function postInput(): void {
  if (handlerTimer !== null) toNet({ op: 'input', input: inputState() });
}
function inputTick(): void {
  $('gamepad-state').textContent = navigator.getGamepads && Array.from(navigator.getGamepads()).some((g) => g && g.connected) ? 'gamepad: L1/R1 = dead-man' : 'no gamepad';
  postInput(); // the heartbeat (and the gamepad, which only the page can poll)
}
function startHandlerStream(): void {
  handlerTimer = setInterval(inputTick, INPUT_HEARTBEAT_MS);
  inputTick();
  toNet({ op: 'stream', on: true }); // 50 Hz from the worker (PROTOCOL.md)
  log('info', `you hold control: handler stream on (50 Hz; the session's watchdog trips after ${(handlerLimits.timeout_s * 1000).toFixed(0)} ms of silence)`);
}
function stopHandlerStream(): void {
  if (handlerTimer === null) return;
  clearInterval(handlerTimer);
  handlerTimer = null;
  shiftHeld = buttonHeld = padHeld = false;
  toNet({ op: 'stream', on: false }); // the worker sends a last message with the dead-man released
}
function drawHandler(): void {
  const L = handlerLimits.translation_m;
  const dot = $('pad-dot');
  dot.style.left = `${50 + (pose.translation_m[0] / L) * 50}%`;
  dot.style.top = `${50 - (pose.translation_m[2] / L) * 50}%`;
  const t = pose.translation_m.map((x) => (x * 1000).toFixed(1).padStart(6)).join(' ');
  $('handler-readout').textContent = `t [mm] ${t}\nrz ${(pose.rotation_rad[2] * 180 / Math.PI).toFixed(1)}°  ${pose.deadman ? 'ENABLED' : poseFresh ? 'released' : 'released (page not answering)'}`;
  $('pad').classList.toggle('held', pose.deadman);
  $('btn-deadman').classList.toggle('held', pose.deadman);
}

const padEl = $('pad');
padEl.addEventListener('pointerdown', (e) => {
  if (handlerTimer === null) return;
  padEl.setPointerCapture(e.pointerId);
  padHeld = true;
  const r = padEl.getBoundingClientRect();
  pad = padFraction(e.clientX - r.left, e.clientY - r.top, r.width, r.height);
  postInput();
});
padEl.addEventListener('pointermove', (e) => {
  if (!padHeld) return;
  const r = padEl.getBoundingClientRect();
  pad = padFraction(e.clientX - r.left, e.clientY - r.top, r.width, r.height);
  postInput();
});
const padUp = () => {
  padHeld = false;
  pad = null;
  postInput();
};
padEl.addEventListener('pointerup', padUp);
padEl.addEventListener('pointercancel', padUp);
const dm = $('btn-deadman');
dm.addEventListener('pointerdown', (e) => {
  dm.setPointerCapture(e.pointerId);
  buttonHeld = true;
  postInput();
});
const dmUp = () => {
  buttonHeld = false;
  postInput();
};
dm.addEventListener('pointerup', dmUp);
dm.addEventListener('pointercancel', dmUp);
$('btn-recentre').onclick = () => toNet({ op: 'recentre' });

const HANDLER_KEYS = new Set(['w', 'a', 's', 'd', 'r', 'f', 'q', 'e']);
window.addEventListener('keydown', (e) => {
  const inField = e.target instanceof HTMLInputElement && e.target.type !== 'checkbox' && e.target.type !== 'range';
  if (e.key === 'Escape' || (e.key === ' ' && !inField)) {
    e.preventDefault();
    if (!e.repeat) stopNow(e.key === ' ' ? 'Space' : 'Escape');
    return;
  }
  if (e.key === 'Shift') shiftHeld = true;
  const k = e.key.toLowerCase();
  if (!inField && HANDLER_KEYS.has(k)) keys.add(k);
  if (!e.repeat) postInput();
});
window.addEventListener('keyup', (e) => {
  if (e.key === 'Shift') shiftHeld = false;
  keys.delete(e.key.toLowerCase());
  postInput();
});
window.addEventListener('blur', () => {
  // losing focus releases everything: a dead-man must never stick
  shiftHeld = buttonHeld = padHeld = false;
  keys.clear();
  postInput();
});

// ------------------------------------------------------------------ ROI drag
let roiSent = 0; // ROI requests the drags sent (the e2e test's diagnostics)
let roiPresses = 0; // pointer presses a drag started from
function setupRoiDrag(stackId: string, kind: ImageKind, canvasId: string): void {
  const el = $(stackId);
  let drag: RoiDrag | null = null;
  const throttle = new Throttle<UV>(33, (p) => {
    roiSent++;
    sendCmd({ type: 'roi', u: p.u, v: p.v }, 'move ROI');
  });
  const at = (e: PointerEvent): UV | null => {
    if (!geom) return null;
    const c = $<HTMLCanvasElement>(canvasId);
    const p = clientToCanvas(el.getBoundingClientRect(), c.width, c.height, e.clientX, e.clientY);
    return canvasToRf(geom, kind, p.x, p.y);
  };
  el.addEventListener('pointerdown', (e) => {
    if (!geom || !holdsControl() || tel?.mode !== 'haptic_feedback') return;
    const p = at(e);
    if (!p) return;
    el.setPointerCapture(e.pointerId);
    roiPresses++;
    drag = new RoiDrag(geom);
    const c = drag.start(p, tel.roi);
    localRoi = { ...c, until: performance.now() + 500 };
    throttle.push(c);
  });
  el.addEventListener('pointermove', (e) => {
    if (!drag) return;
    const p = at(e);
    if (!p) return;
    const c = drag.move(p);
    localRoi = { ...c, until: performance.now() + 500 };
    throttle.push(c);
  });
  const end = () => {
    if (!drag) return;
    drag = null;
    throttle.flush();
  };
  el.addEventListener('pointerup', end);
  el.addEventListener('pointercancel', end);
}
setupRoiDrag('fan-stack', 'fan', 'bmode');
setupRoiDrag('map-stack', 'map', 'strain-map');

/** The ROI outlines' markup as last set: the SVGs are rewritten only when it changes (a rewrite costs a style and layout pass). */
const roiMarkup = { fan: '', map: '' };
function drawRoi(): void {
  const shapes: { box: RoiBox; cls: string }[] = [];
  if (tel?.roi) shapes.push({ box: tel.roi, cls: 'roi' });
  if (localRoi && performance.now() < localRoi.until && tel?.roi) shapes.push({ box: { ...tel.roi, u: localRoi.u, v: localRoi.v }, cls: 'roi local' });
  let fan = '', map = '';
  if (geom && shapes.length > 0) {
    const g = geom;
    fan = shapes.map((s) => `<polygon class="${s.cls}" points="${roiOutlineFan(g, s.box).map((p) => `${p.x.toFixed(1)},${p.y.toFixed(1)}`).join(' ')}"/>`).join('');
    map = shapes.map((s) => {
      const r = roiRectMap(g.strain_grid, s.box);
      return `<rect class="${s.cls}" x="${r.x.toFixed(2)}" y="${r.y.toFixed(2)}" width="${r.w.toFixed(2)}" height="${r.h.toFixed(2)}"/>`;
    }).join('');
  }
  if (fan !== roiMarkup.fan) $('fan-roi').innerHTML = roiMarkup.fan = fan;
  if (map !== roiMarkup.map) $('map-roi').innerHTML = roiMarkup.map = map;
}

// ------------------------------------------------------------------ overlay style + legend
function drawLegend(): void {
  const bar = $<HTMLCanvasElement>('legend-bar');
  const ctx = bar.getContext('2d')!;
  const img = ctx.createImageData(bar.width, bar.height);
  for (let y = 0; y < bar.height; y++) {
    const [r, g, b] = colourAt(1 - y / (bar.height - 1));
    for (let x = 0; x < bar.width; x++) img.data.set([r, g, b, 255], (y * bar.width + x) * 4);
  }
  ctx.putImageData(img, 0, 0);
  $('legend-ticks').innerHTML = legendTicks(style.lo, style.hi).map((t) => `<div style="top:${((1 - t.pos) * 100).toFixed(2)}%">${t.label}</div>`).join('');
  $('overlay').style.opacity = '1';
}
function readStyle(): void {
  const lo = Number($<HTMLInputElement>('range-lo').value) / 100;
  const hi = Number($<HTMLInputElement>('range-hi').value) / 100;
  const opacity = Number($<HTMLInputElement>('opacity').value);
  const ok = Number.isFinite(lo) && Number.isFinite(hi) && hi > lo;
  $('range-lo').classList.toggle('invalid', !ok);
  $('range-hi').classList.toggle('invalid', !ok);
  if (!ok) return;
  style = { lo, hi, opacity };
  recolour();
  drawLegend();
}
for (const id of ['range-lo', 'range-hi', 'opacity']) $(id).addEventListener('input', () => {
  styleTouched = true;
  readStyle();
});
$('range-auto').onclick = () => {
  styleTouched = false;
  const h = lastMap?.header;
  if (h?.strain_min !== undefined && h.strain_max !== undefined) setRange(h.strain_min, h.strain_max);
};
function setRange(lo: number, hi: number): void {
  $<HTMLInputElement>('range-lo').value = (lo * 100).toFixed(2);
  $<HTMLInputElement>('range-hi').value = (hi * 100).toFixed(2);
  readStyle();
}
drawLegend();

/** The modulus legend: the bar on the display's log scale in kPa (stiff = dark, at the top). */
function drawModulusLegend(): void {
  const bar = $<HTMLCanvasElement>('modulus-legend-bar');
  const ctx = bar.getContext('2d')!;
  const img = ctx.createImageData(bar.width, bar.height);
  for (let y = 0; y < bar.height; y++) {
    const [r, g, b] = colourAt(y / (bar.height - 1)); // position 1 − y/(h−1) on the scale: colour 1 − position
    for (let x = 0; x < bar.width; x++) img.data.set([r, g, b, 255], (y * bar.width + x) * 4);
  }
  ctx.putImageData(img, 0, 0);
  $('modulus-legend-ticks').innerHTML = modulusLegendTicks(DEFAULT_MODULUS_STYLE).map((t) => `<div style="top:${((1 - t.pos) * 100).toFixed(2)}%">${t.label}</div>`).join('');
}
drawModulusLegend();

// ------------------------------------------------------------------ frame loop
function blit(canvasId: string, img: DecodedImage): void {
  const c = $<HTMLCanvasElement>(canvasId);
  if (c.width !== img.header.width || c.height !== img.header.height) {
    c.width = img.header.width;
    c.height = img.header.height;
  }
  c.getContext('2d')!.putImageData(img.image, 0, 0);
}

let lastSlow = 0;
function frame(now: number): void {
  const take = (k: ImageKind2): DecodedImage | null => {
    const v = ready.get(k) ?? null;
    if (v) {
      ready.delete(k);
      toNet({ op: 'ack', kind: k }); // the worker may send the next one
    }
    return v;
  };
  const b = take('bmode_fan');
  if (b) {
    blit('bmode', b);
    fps.frames++;
    fps.total++;
    // RF frame time → its display, in session time: the session's clock now is the last telemetry's t plus the time since it came
    if (tel) fps.latency = tel.t + (now - telArrival) / 1000 - b.header.t_rf;
  }
  const s = take('strain_fan');
  if (s) blit('overlay', s);
  const m = take('strain_map');
  if (m) {
    blit('strain-map', m);
    lastMap = m;
    if (!styleTouched && m.header.strain_min !== undefined && m.header.strain_max !== undefined &&
      (Math.abs(m.header.strain_min - style.lo) > 1e-9 || Math.abs(m.header.strain_max - style.hi) > 1e-9)) setRange(m.header.strain_min, m.header.strain_max);
    $('img-info').textContent = `frame ${m.header.frame_id} · t_rf ${m.header.t_rf.toFixed(2)} s`;
  }
  const e = take('modulus_map');
  if (e) {
    blit('modulus-map', e);
    modulusDrawn++;
    $('modulus-info').textContent = `frame ${e.header.frame_id} · t_rf ${e.header.t_rf.toFixed(2)} s`;
  }
  if (now - fps.since > 1000) {
    fps.value = (fps.frames * 1000) / (now - fps.since);
    fps.frames = 0;
    fps.since = now;
    statusDirty = true;
  }
  if (now - lastSlow > 100) {
    // The plots, the status bar and the 3D view at 10 Hz, all in the same
    // animation frame: every frame that changes anything costs Chromium a
    // paint, a commit and, without a GPU, a software composite of the page,
    // whatever changed (status at the 30 Hz telemetry and the 3D view at
    // 15 Hz, each in its own frames, made 37 composites/s beside 14 images/s
    // here). 10 Hz is plenty for text and for an arm moving a few cm/s.
    lastSlow = now;
    forcePlot.redraw();
    hapticPlot.redraw();
    if (statusDirty) renderStatus();
    robotView?.render();
  }
  drawRoi();
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
toNet({ op: 'connect', url: consoleSocketUrl(location) });
