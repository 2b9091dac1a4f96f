#!/usr/bin/env node
// End-to-end test of the console in Debian's headless chromium.
//
//   npm run e2e -- --mock                          (the mock server, mock/mock-server.mjs)
//   npm run e2e -- --palpa /path/to/palpa          (`palpa sim --ui --port P --out TMP`)
//   options: --shots DIR (screenshots; default a new temp folder, printed)
//            --chromium PATH (default /usr/bin/chromium)
//            --timeout S (per step, default 30)
//            -- ARGS...  (appended to the server's command line)
//
// Needs `npm run build` first (the server serves web/dist/). Every check is
// made through the server where it can be: a second WebSocket (npm `ws`)
// watches telemetry as a viewer. Exits non-zero with the failing step on any
// failure; the server and the browser are ended in every case.
//
// The flow, at the defaults a user gets (ctest web.e2e passes no --set): the
// page open for --watch seconds (default 60) with no SafeStop and no
// degraded state, then Take control → Start palpation → Teleoperation with
// the virtual handler's dead-man held for 10 s (moving, then still) →
// Haptic feedback with an ROI drag → Stop, each mode held as asked (every
// telemetry message in between is checked), then a refused request shown on
// the page, Reset, Escape. It prints the handler stream's inter-arrival
// p50/p99/max as the server measured it.
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync, existsSync, readdirSync, readFileSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import WebSocket from 'ws';

const here = dirname(fileURLToPath(import.meta.url));
const webDir = resolve(here, '..');

// ------------------------------------------------------------------ arguments
const argv = process.argv.slice(2);
const dd = argv.indexOf('--');
const extra = dd >= 0 ? argv.slice(dd + 1) : [];
const args = dd >= 0 ? argv.slice(0, dd) : argv;
const opt = (name) => {
  const i = args.indexOf(`--${name}`);
  return i >= 0 ? args[i + 1] : undefined;
};
const useMock = args.includes('--mock');
const palpa = opt('palpa');
if (!useMock && !palpa) {
  console.error('usage: npm run e2e -- (--mock | --palpa /path/to/palpa) [--shots DIR] [--chromium PATH] [--timeout S] [-- server args]');
  process.exit(2);
}
const chromiumPath = opt('chromium') ?? '/usr/bin/chromium';
const stepTimeout = Number(opt('timeout') ?? 30) * 1000;
const watchS = Number(opt('watch') ?? 60);
const shots = resolve(opt('shots') ?? mkdtempSync(join(tmpdir(), 'palpa-e2e-shots-')));
mkdirSync(shots, { recursive: true });

// ------------------------------------------------------------------ helpers
class StepFailure extends Error {}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
let passed = 0;
let failed = 0;
let currentStep = 'start';
const step = (name) => {
  currentStep = name;
  console.log(`e2e: … ${name}`);
};
const ok = (what) => {
  passed++;
  console.log(`e2e: ok ${what}`);
};
async function waitFor(pred, what, timeout = stepTimeout, every = 50) {
  const t0 = Date.now();
  let last;
  while (Date.now() - t0 < timeout) {
    try {
      last = await pred();
      if (last) return last;
    } catch (e) {
      if (e instanceof StepFailure) throw e; // a definite failure (e.g. the server exited): no point waiting
      last = e;
    }
    await sleep(every);
  }
  throw new StepFailure(`timed out after ${(timeout / 1000).toFixed(0)} s waiting for ${what}${last instanceof Error ? ` (${last.message})` : ''}`);
}
function freePort() {
  return new Promise((res, rej) => {
    const s = createServer();
    s.once('error', rej);
    s.listen(0, '127.0.0.1', () => {
      const p = s.address().port;
      s.close(() => res(p));
    });
  });
}

let server = null, browser = null, viewer = null, userDir = null, outDir = null;
const serverLog = [];

async function cleanup() {
  try { viewer?.terminate(); } catch { /* gone */ }
  try { await browser?.close(); } catch { /* gone */ }
  if (server && server.exitCode === null && server.signalCode === null) {
    server.kill('SIGINT'); // palpa ends a --ui run cleanly on SIGINT
    const t0 = Date.now();
    while (server.exitCode === null && server.signalCode === null && Date.now() - t0 < 5000) await sleep(50);
    if (server.exitCode === null && server.signalCode === null) server.kill('SIGKILL');
  }
  if (outDir) printRunReport(outDir, failed);
  for (const d of [userDir, process.env.PALPA_E2E_KEEP ? null : outDir]) if (d) rmSync(d, { recursive: true, force: true });
}

// What the session's own report.md (written when palpa ends on SIGINT) says
// about its timing (the missed periods, the ticks its standby thread ran)
// and, after a failure, its faults, before the folder goes.
function printRunReport(dir, failed) {
  const path = join(dir, 'report.md');
  if (!existsSync(path)) {
    console.error(`no ${path}: palpa did not write its report`);
    return;
  }
  const report = readFileSync(path, 'utf8').split('\n');
  const faults = report.findIndex((l) => l.startsWith('## Faults'));
  const lines = report.filter((l) => /Control ticks|control periods missed|Missed control periods|modulus stage:|RF frames/.test(l));
  if (failed && faults >= 0) {
    const end = report.findIndex((l, i) => i > faults && l.startsWith('## '));
    lines.push(...report.slice(faults, end < 0 ? undefined : end).filter((l) => l.trim()));
  }
  (failed ? console.error : console.log)(`the session's report.md:\n  ${lines.join('\n  ')}`);
}
for (const sig of ['SIGINT', 'SIGTERM']) process.on(sig, async () => {
  await cleanup();
  process.exit(130);
});

// ------------------------------------------------------------------ the test
async function main() {
  step('web/dist exists');
  if (!existsSync(join(webDir, 'dist', 'index.html'))) throw new StepFailure(`no ${join(webDir, 'dist', 'index.html')}: run \`npm run build\` in web/ first`);
  if (!existsSync(chromiumPath)) throw new StepFailure(`no chromium at ${chromiumPath}: apt-get install -y chromium`);

  step('server starts');
  const port = await freePort();
  let cmd, cmdArgs;
  if (useMock) {
    cmd = process.execPath;
    cmdArgs = [join(webDir, 'mock', 'mock-server.mjs'), '--port', String(port), ...extra];
  } else {
    outDir = mkdtempSync(join(tmpdir(), 'palpa-e2e-run-'));
    cmd = resolve(palpa);
    cmdArgs = ['sim', '--ui', '--port', String(port), '--out', outDir, ...extra];
  }
  console.log(`e2e: ${cmd} ${cmdArgs.join(' ')}`);
  server = spawn(cmd, cmdArgs, { stdio: ['ignore', 'pipe', 'pipe'], cwd: useMock ? webDir : resolve(webDir, '..') });
  let base = null;
  const onOut = (chunk) => {
    for (const line of chunk.toString().split('\n')) {
      if (!line) continue;
      serverLog.push(line);
      if (serverLog.length > 200) serverLog.shift();
      const m = /console at (http:\/\/[^\s]+)/.exec(line);
      if (m && !base) base = m[1].replace(/\/$/, '');
    }
  };
  server.stdout.on('data', onOut);
  server.stderr.on('data', onOut);
  await waitFor(() => {
    if (server.exitCode !== null) throw new StepFailure(`server exited with ${server.exitCode} before printing "console at http://..."`);
    return base;
  }, 'the server to print "console at http://127.0.0.1:<port>"', Math.max(stepTimeout, 90000));
  ok(`server up at ${base}`);

  step('viewer WebSocket connects');
  const wsUrl = base.replace(/^http/, 'ws') + '/ws';
  let hello = null, tel = null, telCount = 0;
  // Every telemetry message goes past the active checks (held modes, no SafeStop, no haptic_lost).
  const checks = new Set();
  let violation = null;
  const watch = (name, pred) => {
    const c = (t) => {
      if (violation) return;
      const why = pred(t);
      if (why) violation = new StepFailure(`${name}: ${why} (at session t = ${t.t.toFixed(2)} s; handler gaps at the server p50/p99/max ` +
        `${t.handler.gap_ms.p50.toFixed(0)}/${t.handler.gap_ms.p99.toFixed(0)}/${t.handler.gap_ms.max.toFixed(0)} ms over ${t.handler.gaps}; overruns ${t.overruns})`);
    };
    checks.add(c);
    return () => checks.delete(c);
  };
  const throwIfViolated = () => {
    if (violation) throw violation;
  };
  viewer = new WebSocket(wsUrl);
  viewer.binaryType = 'arraybuffer';
  let imagesAcked = false;
  viewer.on('message', (data, isBinary) => {
    if (isBinary) {
      // This viewer draws no images: one acknowledgement of each kind puts it under the
      // server's flow control (PROTOCOL.md image_ack), so it gets one more image of each
      // kind and then none, instead of every set at the RF rate beside the page.
      if (!imagesAcked) {
        imagesAcked = true;
        for (const kind of ['bmode_fan', 'strain_fan', 'strain_map', 'modulus_map']) viewer.send(JSON.stringify({ type: 'image_ack', kind }));
      }
      return;
    }
    const m = JSON.parse(data.toString());
    if (m.type === 'hello') hello = m;
    if (m.type === 'telemetry') {
      tel = m;
      telCount++;
      for (const c of checks) c(m);
    }
  });
  viewer.on('error', () => {});
  await waitFor(() => hello && tel, 'hello and telemetry on the viewer socket');
  ok(`viewer ${hello.client_id} sees telemetry (mode ${tel.mode}), protocol ${hello.protocol}, handler timeout ${(1000 * hello.handler_limits.timeout_s).toFixed(0)} ms`);
  // From here to the Stop: never a SafeStop, never haptic_lost (nothing in this flow causes either).
  // haptics_faded (no new elastogram within supervisor.rf_timeout_s in haptic feedback: the
  // simulated RF is late) has a cause and keeps the mode: counted and reported, not a failure.
  let fadedSeen = 0;
  const unwatchSafety = useMock ? () => {} : watch('no SafeStop and no haptic_lost before Stop', (t) => {
    if (t.degraded === 'haptics_faded') fadedSeen++;
    return t.mode === 'safe_stop' ? `SafeStop, fault "${t.fault}"${t.fault === 'overrun' ? ' (control periods missed in a row in contact or moving; report.md splits them by cause)' : ''}`
      : t.degraded === 'haptic_lost' ? 'degraded "haptic_lost" (the handler stream fell silent for longer than the watchdog)' : null;
  });

  await sleep(1500); // the control tick's statistics with only this (light) viewer connected
  const tickBefore = { ...tel.tick_us };
  step('page loads');
  userDir = mkdtempSync(join(tmpdir(), 'palpa-e2e-chromium-'));
  // a fresh profile (playwright passes it as --user-data-dir)
  browser = await chromium.launchPersistentContext(userDir, {
    executablePath: chromiumPath,
    headless: true,
    viewport: { width: 1500, height: 1250 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync'],
  });
  const page = browser.pages()[0] ?? (await browser.newPage());
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(`console: ${m.text()}`); });
  await page.goto(base + '/', { waitUntil: 'load' });
  await waitFor(() => page.evaluate(() => window.__palpa?.clientId() ?? null), 'the page to receive its hello');
  const pageClient = await page.evaluate(() => window.__palpa.clientId());
  await waitFor(() => page.evaluate(() => window.__palpa.framesDrawn() > 2), 'the page to draw B-mode frames');
  await page.screenshot({ path: join(shots, '01-loaded.png') });
  ok(`page loaded, connected as viewer ${pageClient}`);

  const bmodeHash = () => page.evaluate(() => {
    const c = document.getElementById('bmode');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let h = 2166136261, lit = 0;
    for (let i = 0; i < d.length; i += 4) {
      h = Math.imul(h ^ d[i], 16777619);
      if (d[i] > 0) lit++;
    }
    return { h: h >>> 0, lit };
  });

  step(`the page open for ${watchS} s: no SafeStop, no degraded state`);
  const unwatchIdle = useMock ? () => {} : watch('the page open, nobody driving', (t) => (t.degraded ? `degraded "${t.degraded}"` : null));
  {
    const t0 = Date.now(), o0 = tel.overruns;
    while (Date.now() - t0 < watchS * 1000) {
      await sleep(250);
      throwIfViolated();
      if (server && server.exitCode !== null) throw new StepFailure(`the server exited with ${server.exitCode}`);
    }
    if (tel.mode !== 'idle') throw new StepFailure(`the session left idle by itself: mode ${tel.mode}`);
    ok(`${watchS} s with the page open: mode ${tel.mode}, no SafeStop, no degraded state (missed periods counted: ${tel.overruns - o0})`);
  }

  unwatchIdle();

  step('force plot receives data');
  // New samples must keep arriving (the pushed count grows); the drawn window's count is steady
  // once its 15 s are full, so it only says the plot shows something.
  const p0 = await page.evaluate(() => window.__palpa.forcePushed());
  await waitFor(() => page.evaluate((p) => window.__palpa.forcePushed() > p + 10 && window.__palpa.forcePoints() > 10, p0),
    'force plot: more than 10 new samples and more than 10 points drawn');
  ok(`force plot: ${await page.evaluate((p) => window.__palpa.forcePushed() - p, p0)} new samples, ${await page.evaluate(() => window.__palpa.forcePoints())} points drawn`);

  step('Take control');
  await page.click('#btn-take');
  await waitFor(() => tel.controller_id === pageClient, `telemetry controller_id = ${pageClient}`);
  ok('the server says the page holds control');

  step('Start palpation');
  await waitFor(() => page.isEnabled('#btn-palpation'), 'Start palpation enabled (mode idle)');
  await page.click('#btn-palpation');
  await waitFor(() => tel.mode === 'palpation', 'telemetry mode = palpation');
  ok('mode palpation (server)');
  await waitFor(() => tel.contact && tel.f_meas > 1, 'contact with f_meas > 1 N', Math.max(stepTimeout, 30000));
  ok(`contact, f_meas = ${tel.f_meas.toFixed(2)} N`);

  step('B-mode canvas changes over time');
  const h1 = await bmodeHash();
  if (h1.lit === 0) throw new StepFailure('the B-mode canvas is black');
  await waitFor(async () => (await bmodeHash()).h !== h1.h, 'a different B-mode pixel hash', 10000, 200);
  ok('B-mode pixels change between two moments');
  await page.screenshot({ path: join(shots, '02-palpation.png') });

  step('the Young\'s modulus map: drawn with its kPa legend when the stage is on, hidden when off');
  {
    const on = await page.evaluate(() => window.__palpa.modulusOn());
    const shown = await page.evaluate(() => !document.getElementById('modulus-wrap').hidden && !document.getElementById('modulus-legend').hidden);
    if (shown !== on) throw new StepFailure(`modulus panel ${shown ? 'shown' : 'hidden'} with hello.modulus ${on ? 'set' : 'null'}`);
    if (on) {
      await waitFor(() => page.evaluate(() => window.__palpa.modulusMapsDrawn() > 0), 'a modulus map drawn', Math.max(stepTimeout, 20000));
      const ticks = await page.evaluate(() => Array.from(document.querySelectorAll('#modulus-legend-ticks div')).map((d) => d.textContent));
      if (!ticks.includes('100 kPa')) throw new StepFailure(`modulus legend ticks ${JSON.stringify(ticks)}: no 100 kPa`);
      ok(`modulus map drawn (${await page.evaluate(() => window.__palpa.modulusMapsDrawn())} so far), legend ${ticks.join(', ')}`);
    } else ok('the modulus stage is off: no modulus panel');
  }

  step('measure: frames and latency at the page, the server thread\'s CPU, the control tick');
  {
    // The server's network thread is named palpa-console (Linux /proc).
    const taskCpu = () => {
      if (useMock || !server?.pid) return null;
      try {
        for (const tid of readdirSync(`/proc/${server.pid}/task`)) {
          if (readFileSync(`/proc/${server.pid}/task/${tid}/comm`, 'utf8').trim() !== 'palpa-console') continue;
          const f = readFileSync(`/proc/${server.pid}/task/${tid}/stat`, 'utf8').split(') ')[1].split(' ');
          return (Number(f[11]) + Number(f[12])) / 100; // utime + stime, clock ticks (USER_HZ 100) → s
        }
      } catch { /* not Linux */ }
      return null;
    };
    const fpsS = [], lat = [], tick = [];
    const cpu0 = taskCpu(), t0 = Date.now();
    for (let i = 0; i < 10; i++) {
      await sleep(500);
      fpsS.push(await page.evaluate(() => window.__palpa.fps()));
      lat.push(await page.evaluate(() => window.__palpa.latency()));
      tick.push(tel.tick_us);
    }
    const cpu1 = taskCpu(), wall = (Date.now() - t0) / 1000;
    const med = (a) => { const b = a.filter(Number.isFinite).sort((x, y) => x - y); return b.length ? b[b.length >> 1] : NaN; };
    console.log(`e2e: measured over ${wall.toFixed(1)} s with 2 viewers (the page, this test): page draws ${med(fpsS).toFixed(1)} B-mode frames/s ` +
      `(server RF rate ${tel.frame_rate_hz.toFixed(1)} Hz), RF frame -> display latency median ${(1000 * med(lat)).toFixed(0)} ms, ` +
      `server thread CPU ${cpu0 === null ? 'n/a' : ((100 * (cpu1 - cpu0)) / wall).toFixed(1) + ' %'} of a core, ` +
      `control tick median ${med(tick.map((t) => t.median)).toFixed(1)} us, p99 ${med(tick.map((t) => t.p99)).toFixed(1)} us ` +
      `(before the page connected: median ${tickBefore.median.toFixed(1)} us, p99 ${tickBefore.p99.toFixed(1)} us)`);
    ok('measured');
  }

  const holdMode = (mode) => watch(`mode ${mode} held`, (t) => (t.mode !== mode ? `mode changed to ${t.mode}${t.fault ? ` (fault ${t.fault})` : ''}${t.degraded ? ` (degraded ${t.degraded})` : ''}` : null));
  const pos = (t) => [t.br_M_cp[3], t.br_M_cp[7], t.br_M_cp[11]];

  step('Teleoperation with the virtual handler held for 10 s');
  {
    await waitFor(() => page.isEnabled('#btn-teleop'), 'Teleoperation enabled');
    await page.click('#btn-teleop');
    await waitFor(() => { throwIfViolated(); return tel.mode === 'teleoperation'; }, 'telemetry mode = teleoperation');
    const unhold = holdMode('teleoperation');
    const p0 = pos(tel);
    let moved = 0, deadmanSeen = 0, samples = 0, counting = false;
    const unmeasure = watch('teleoperation measure', (t) => {
      if (counting) {
        samples++;
        if (t.deadman) deadmanSeen++;
      }
      moved = Math.max(moved, Math.hypot(...pos(t).map((x, i) => x - p0[i])));
      return null;
    });
    // The dead-man (Shift) held for 10 s: 1.5 s moving +x (D), 1.5 s back (A), then still.
    await page.mouse.move(5, 5); // keys go to the page, not to an input field
    await page.keyboard.down('Shift');
    const t0 = Date.now();
    setTimeout(() => (counting = true), 300); // the first handler message with the dead-man reaches the session
    await page.keyboard.down('d');
    await sleep(1500);
    await page.keyboard.up('d');
    await page.keyboard.down('a');
    await sleep(1500);
    await page.keyboard.up('a');
    while (Date.now() - t0 < 10000) {
      await sleep(200);
      throwIfViolated();
    }
    counting = false;
    await page.keyboard.up('Shift');
    await sleep(300);
    throwIfViolated();
    unmeasure();
    unhold();
    // (Input the page could not refresh for 250 ms releases the dead-man: a page starved that long shows here.)
    if (deadmanSeen < 0.9 * samples) throw new StepFailure(`the dead-man was held for 10 s but telemetry showed it in only ${deadmanSeen} of ${samples} messages`);
    if (moved < 0.002) throw new StepFailure(`the probe moved only ${(1000 * moved).toFixed(2)} mm while the handler moved 30 mm with the dead-man held`);
    ok(`teleoperation held for 10 s with the dead-man (${deadmanSeen}/${samples} telemetry messages), probe moved up to ${(1000 * moved).toFixed(1)} mm`);
  }
  await page.screenshot({ path: join(shots, '03-teleoperation.png') });

  step('Haptic feedback');
  await waitFor(() => page.isEnabled('#btn-haptic'), 'Haptic feedback enabled');
  // The mode machine refuses haptic feedback while no elastogram is younger
  // than supervisor.rf_timeout_s (there would be nothing live to feel). On a
  // loaded machine the simulated RF can be that late (the world degrades
  // first): that refusal has a cause, is shown on the page, and the person
  // asks again, as this test does (counted and reported, as haptics_faded
  // below). Any other refusal fails the step.
  let refusalsSeen = (await page.evaluate(() => window.__palpa.refusals())).length;
  let noImageRefusals = 0;
  await page.click('#btn-haptic');
  await waitFor(async () => {
    throwIfViolated();
    if (tel.mode === 'haptic_feedback' && tel.roi) return true;
    const refused = await page.evaluate(() => window.__palpa.refusals());
    if (refused.length > refusalsSeen) {
      const last = refused[refused.length - 1];
      refusalsSeen = refused.length;
      if (!/no live elastogram/.test(last.reason) || noImageRefusals >= 10) throw new StepFailure(`${last.what} refused: ${last.reason}${noImageRefusals ? ` (after ${noImageRefusals} refusals for no live elastogram)` : ''}`);
      noImageRefusals++;
      await sleep(500);
      if (await page.isEnabled('#btn-haptic')) await page.click('#btn-haptic');
    }
    return false;
  }, 'telemetry mode = haptic_feedback with a roi', Math.max(stepTimeout, 60000));
  const unholdHaptic = holdMode('haptic_feedback');
  ok(`mode haptic_feedback (server), roi u ${tel.roi.u.toFixed(1)} v ${tel.roi.v.toFixed(0)}` +
     (noImageRefusals ? `; asked ${noImageRefusals + 1} times: refused ${noImageRefusals} times for no live elastogram (the simulated RF late)` : ''));

  step('drag the ROI on the strain map');
  // The page takes a drag only once its own telemetry says haptic feedback
  // (main.ts, pointerdown): the test's socket can see the mode change before
  // the page, busy drawing, has read it.
  await waitFor(() => page.evaluate(() => window.__palpa.mode() === 'haptic_feedback' && window.__palpa.roi() !== null),
    'the page itself to show haptic feedback with its ROI');
  const g = hello.strain_grid, probe = hello.probe;
  const r0 = { ...tel.roi };
  const target = {
    u: Math.min(probe.lines - 1 - r0.w_lines, Math.max(r0.w_lines, r0.u + (r0.u < probe.lines / 2 ? 25 : -25))),
    v: Math.min(probe.samples - 1 - r0.h_samples, Math.max(r0.h_samples, r0.v + (r0.v < probe.samples / 2 ? 600 : -600))),
  };
  // The map's place is read again before every pointer event, as a person
  // aims at the map where it is drawn now (the page may have scrolled or
  // reflowed since the last event).
  const mapBox = () => page.locator('#map-stack').boundingBox();
  const toClient = (box, u, v) => ({
    x: box.x + (((u - g.offset[0]) / g.spacing[0] + 0.5) * box.width) / g.lines,
    y: box.y + (((v - g.offset[1]) / g.spacing[1] + 0.5) * box.height) / g.samples,
  });
  const box0 = await mapBox();
  const a = toClient(box0, r0.u, r0.v);
  await page.mouse.move(a.x, a.y);
  await page.mouse.down();
  let boxN = box0;
  for (let k = 1; k <= 10; k++) {
    boxN = await mapBox();
    const p = toClient(boxN, r0.u + ((target.u - r0.u) * k) / 10, r0.v + ((target.v - r0.v) * k) / 10);
    await page.mouse.move(p.x, p.y);
    await sleep(40);
  }
  await page.mouse.up();
  const drags = await page.evaluate(() => window.__palpa.roiDrags());
  const pageLog = await page.evaluate(() => window.__palpa.logLines(6));
  const where = () => `; the map at (${box0.x.toFixed(0)}, ${box0.y.toFixed(0)}) ${box0.width.toFixed(0)} x ${box0.height.toFixed(0)} px at the press, ` +
    `(${boxN.x.toFixed(0)}, ${boxN.y.toFixed(0)}) ${boxN.width.toFixed(0)} x ${boxN.height.toFixed(0)} px at the release; ` +
    `the page took ${drags.presses} press(es) and sent ${drags.sent} ROI request(s); its log, newest first: ${JSON.stringify(pageLog)}`;
  await waitFor(() => tel.roi && Math.abs(tel.roi.u - target.u) < 1.5 && Math.abs(tel.roi.v - target.v) < 2 * g.spacing[1] + 1,
    `telemetry roi near u ${target.u.toFixed(1)}, v ${target.v.toFixed(0)} (was u ${r0.u.toFixed(1)}, v ${r0.v.toFixed(0)}${where()})`);
  ok(`ROI moved in telemetry: (${r0.u.toFixed(1)}, ${r0.v.toFixed(0)}) → (${tel.roi.u.toFixed(1)}, ${tel.roi.v.toFixed(0)})`);
  await page.screenshot({ path: join(shots, '04-haptic-roi.png') });
  await sleep(2000);
  throwIfViolated();
  unholdHaptic();
  ok('haptic feedback held through the drag and 2 s after');

  step('the handler stream as the server received it');
  {
    const h = tel.handler, lim = 1000 * hello.handler_limits.timeout_s;
    console.log(`e2e: handler stream at the server since Take control: ${h.gaps} gaps, inter-arrival p50 ${h.gap_ms.p50.toFixed(0)} ms, ` +
      `p99 ${h.gap_ms.p99.toFixed(0)} ms, max ${h.gap_ms.max.toFixed(1)} ms (the session's watchdog: ${lim.toFixed(0)} ms)`);
    if (!useMock && h.gaps < 100) throw new StepFailure(`only ${h.gaps} handler gaps measured since Take control: the stream is not running at 50 Hz`);
    ok(`handler stream measured${fadedSeen ? `; haptics faded in ${fadedSeen} telemetry messages (late elastograms: RF synthesis slower than the frame rate)` : ''}`);
  }
  unwatchSafety();

  step('Stop button');
  await page.click('#btn-stop');
  await waitFor(() => tel.mode === 'safe_stop', 'telemetry mode = safe_stop');
  ok('STOP button: safe_stop (server)');
  await page.screenshot({ path: join(shots, '05-safe-stop.png') });

  step('Reset, then Escape key stops');
  await waitFor(() => page.isEnabled('#btn-reset'), 'Reset enabled');
  await page.click('#btn-reset');
  await waitFor(() => tel.mode === 'idle', 'telemetry mode = idle after Reset');
  await page.keyboard.press('Escape');
  await waitFor(() => tel.mode === 'safe_stop', 'telemetry mode = safe_stop after Escape');
  ok('Reset → idle, Escape → safe_stop (server)');

  step('a request the mode machine refuses is shown as refused');
  {
    // A page whose view lags the server's would send it: enable the (rightly disabled) button and press it.
    await page.evaluate(() => {
      const b = document.getElementById('btn-teleop');
      b.disabled = false;
      b.click();
    });
    const reason = await waitFor(() => page.evaluate(() => {
      const el = document.getElementById('refusal');
      return el && !el.hidden ? el.textContent : null;
    }), 'the page to show the refusal');
    if (!/refused: in safe stop: only an operator reset leaves it/.test(reason)) throw new StepFailure(`the refusal shown is "${reason}", expected the mode machine's reason for teleoperation in safe stop`);
    if (tel.mode !== 'safe_stop') throw new StepFailure(`a refused request changed the mode to ${tel.mode}`);
    ok(`shown: "${reason}"`);
  }

  step('no errors in the page');
  if (pageErrors.length) throw new StepFailure(`page errors:\n  ${pageErrors.join('\n  ')}`);
  ok(`no page errors (${telCount} telemetry messages seen by the viewer)`);
}

try {
  await main();
} catch (e) {
  failed = 1;
  console.error(`\nE2E FAILED at "${currentStep}": ${e instanceof StepFailure ? e.message : e?.stack ?? e}`);
  if (serverLog.length) console.error(`last server output:\n  ${serverLog.slice(-15).join('\n  ')}`);
  try {
    const pages = browser?.pages() ?? [];
    if (pages[0]) await pages[0].screenshot({ path: join(shots, 'failure.png') });
  } catch { /* no page */ }
} finally {
  await cleanup();
}
console.log(`e2e: screenshots in ${shots}`);
console.log(`e2e: ${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
