/**
 * The console's network worker: it owns the WebSocket (so that a busy or
 * frozen page cannot stall the handler stream the session's haptic watchdog
 * listens to), reconnects with back-off, forwards text messages to the page,
 * and hands images on. It does nothing heavy: the 20 ms handler timer must
 * never wait behind image decoding (measured: with the decoding here, a
 * loaded machine stretched the stream's gaps past a 100 ms watchdog), so the
 * page decodes the images it is about to draw.
 *
 * Nothing queues: per image kind only the newest message is kept, and one is
 * posted only once the page took the previous one of that kind (it
 * acknowledges each), so a slow page sees fewer frames, never older ones.
 * Each acknowledgement goes on to the server (`image_ack`), which sends the
 * next image of that kind only then: the socket carries what the page draws.
 *
 * Handler stream (PROTOCOL.md `handler`): generated here, on this worker's
 * own 20 ms timer (HandlerStream, handler.ts): the page posts the operator's
 * input state (keys, pad, gamepad axes, dead-man) on every change and as a
 * heartbeat; the worker integrates the virtual handler from the latest one
 * and sends its pose every tick while streaming is on. Input state older
 * than INPUT_STALE_MS releases the dead-man (the probe holds still) but the
 * stream goes on. The pose goes back to the page for drawing.
 */
/// <reference lib="webworker" />
import { backoffDelay } from './connection';
import { encodeClient, parseImage, type ImageKind } from './protocol';
import { HANDLER_PERIOD_MS, HandlerStream, type HandlerInputState, type HandlerMessage, type PoseLimits } from './handler';

export type ToWorker =
  | { op: 'connect'; url: string }
  | { op: 'send'; text: string }
  | { op: 'input'; input: HandlerInputState }
  | { op: 'limits'; limits: PoseLimits }
  | { op: 'recentre' }
  | { op: 'stream'; on: boolean }
  | { op: 'ack'; kind: ImageKind };

export type FromWorker =
  | { op: 'state'; state: 'connecting' | 'open' | 'closed'; detail: string }
  | { op: 'text'; text: string }
  | { op: 'raw'; kind: ImageKind; buf: ArrayBuffer }
  | { op: 'error'; message: string }
  | { op: 'stats'; received: number; dropped: number; buffered: number }
  | { op: 'pose'; msg: HandlerMessage; fresh: boolean };

const post = (m: FromWorker, transfer: Transferable[] = []) => (self as unknown as Worker).postMessage(m, transfer);

// ------------------------------------------------------------------ socket
let url = '';
let ws: WebSocket | null = null;
let attempt = 0;

function connect(): void {
  post({ op: 'state', state: 'connecting', detail: attempt > 0 ? `attempt ${attempt + 1}` : '' });
  let s: WebSocket;
  try {
    s = new WebSocket(url);
  } catch (e) {
    retry(String(e));
    return;
  }
  s.binaryType = 'arraybuffer';
  ws = s;
  s.onopen = () => post({ op: 'state', state: 'open', detail: '' });
  s.onmessage = (ev: MessageEvent) => {
    if (typeof ev.data === 'string') {
      if (attempt > 0 && ev.data.includes('"hello"')) attempt = 0; // a healthy connection resets the back-off
      post({ op: 'text', text: ev.data });
    } else if (ev.data instanceof ArrayBuffer) onImage(ev.data);
  };
  s.onclose = (ev) => {
    if (ws !== s) return;
    ws = null;
    retry(ev.reason || `closed (${ev.code})`);
  };
}

function retry(why: string): void {
  const d = backoffDelay(attempt++, 500, 8000, 0.2);
  post({ op: 'state', state: 'closed', detail: `${why}; retrying in ${(d / 1000).toFixed(1)} s` });
  setTimeout(connect, d);
}

function sendText(text: string): boolean {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  ws.send(text);
  return true;
}

// ------------------------------------------------------------------ images
const KINDS: readonly ImageKind[] = ['bmode_fan', 'strain_fan', 'strain_map', 'modulus_map'];
const raw = new Map<ImageKind, ArrayBuffer>(); // newest undecoded
const pageHas = new Map<ImageKind, boolean>(KINDS.map((k) => [k, false])); // posted, not yet acknowledged
let received = 0, dropped = 0;
let scheduled = false;

function onImage(buf: ArrayBuffer): void {
  received++;
  let kind: ImageKind;
  try {
    kind = parseImage(buf).header.kind;
  } catch (e) {
    post({ op: 'error', message: `image dropped: ${e instanceof Error ? e.message : String(e)}` });
    return;
  }
  if (raw.has(kind)) dropped++;
  raw.set(kind, buf);
  schedule();
}

function schedule(): void {
  if (scheduled) return;
  scheduled = true;
  setTimeout(() => {
    scheduled = false;
    forwardReady();
  }, 0); // after the socket's pending messages: a burst forwards only its newest
}

function forwardReady(): void {
  for (const kind of KINDS) {
    if (pageHas.get(kind)) continue; // the page has not drawn the last one yet
    const buf = raw.get(kind);
    if (!buf) continue;
    raw.delete(kind);
    pageHas.set(kind, true);
    post({ op: 'raw', kind, buf }, [buf]);
  }
}

// ------------------------------------------------------------------ handler stream
let stream = new HandlerStream({ translation_m: 0.05, rotation_rad: 0.5 });
let streamTimer: ReturnType<typeof setInterval> | null = null;
let lastPosePost = 0;
const POSE_POST_MS = 50; // the page draws the pad at most this often

function handlerTick(): void {
  const now = performance.now();
  const m = stream.tick(now);
  if (ws && ws.bufferedAmount < 65536) sendText(JSON.stringify(m)); // a congested link skips ticks, never queues them
  if (now - lastPosePost >= POSE_POST_MS) {
    lastPosePost = now;
    post({ op: 'pose', msg: m, fresh: stream.fresh(now) });
  }
}

setInterval(() => post({ op: 'stats', received, dropped, buffered: ws?.bufferedAmount ?? 0 }), 1000);

self.onmessage = (ev: MessageEvent<ToWorker>) => {
  const m = ev.data;
  switch (m.op) {
    case 'connect':
      url = m.url;
      connect();
      break;
    case 'send':
      if (!sendText(m.text)) post({ op: 'error', message: 'not connected: message not sent' });
      break;
    case 'input':
      stream.setInput(m.input, performance.now());
      break;
    case 'limits':
      if (streamTimer === null) stream = new HandlerStream(m.limits);
      else stream.handler.limits = m.limits;
      break;
    case 'recentre':
      stream.handler.reset();
      break;
    case 'stream':
      if (m.on && streamTimer === null) {
        stream.restart(performance.now());
        handlerTick();
        streamTimer = setInterval(handlerTick, HANDLER_PERIOD_MS);
      }
      if (!m.on && streamTimer !== null) {
        clearInterval(streamTimer);
        streamTimer = null;
        const last = stream.release();
        sendText(JSON.stringify(last));
        post({ op: 'pose', msg: last, fresh: false });
      }
      break;
    case 'ack':
      pageHas.set(m.kind, false);
      // The server then sends the next image of the kind (PROTOCOL.md
      // `image_ack`): only the images the page draws cross the socket.
      sendText(encodeClient({ type: 'image_ack', kind: m.kind }));
      schedule();
      break;
  }
};
