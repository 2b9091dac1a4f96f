/**
 * The console's network worker: it owns the WebSocket (so that a busy or
 * frozen page cannot stall the handler stream the server's 100 ms haptic
 * watchdog listens to), reconnects with back-off, forwards text messages to
 * the page, and hands images on. It does nothing heavy: the 20 ms handler
 * timer must never wait behind image decoding (measured: with the decoding
 * here, a loaded machine stretched the stream's gaps past the server's 100 ms
 * watchdog), so the page decodes the images it is about to draw.
 *
 * Nothing queues: per image kind only the newest message is kept, and one is
 * posted only once the page took the previous one of that kind (it
 * acknowledges each), so a slow page sees fewer frames, never older ones.
 *
 * Handler stream (PROTOCOL.md `handler`): the page posts its virtual
 * handler's pose whenever it computes one; the worker sends the latest pose
 * every 20 ms (50 Hz) while streaming is on. The dead-man is passed on as
 * held only while the page's last update is under STALE_MS old: a page that
 * stops answering releases the dead-man (the probe holds still) but keeps the
 * stream alive.
 */
/// <reference lib="webworker" />
import { backoffDelay } from './connection';
import { parseImage, type ImageKind } from './protocol';
import type { HandlerMessage } from './handler';

export const HANDLER_PERIOD_MS = 20;
export const STALE_MS = 150;

export type ToWorker =
  | { op: 'connect'; url: string }
  | { op: 'send'; text: string }
  | { op: 'handler'; msg: HandlerMessage }
  | { op: 'stream'; on: boolean }
  | { op: 'ack'; kind: ImageKind };

export type FromWorker =
  | { op: 'state'; state: 'connecting' | 'open' | 'closed'; detail: string }
  | { op: 'text'; text: string }
  | { op: 'raw'; kind: ImageKind; buf: ArrayBuffer }
  | { op: 'error'; message: string }
  | { op: 'stats'; received: number; dropped: number; buffered: number };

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
const KINDS: readonly ImageKind[] = ['bmode_fan', 'strain_fan', 'strain_map'];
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
let handler: HandlerMessage | null = null;
let handlerAt = 0;
let streamTimer: ReturnType<typeof setInterval> | null = null;

function handlerTick(): void {
  if (!handler) return;
  const fresh = performance.now() - handlerAt < STALE_MS;
  const m: HandlerMessage = fresh ? handler : { ...handler, deadman: false };
  if (ws && ws.bufferedAmount < 65536) sendText(JSON.stringify(m)); // a congested link skips ticks, never queues them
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
    case 'handler':
      handler = m.msg;
      handlerAt = performance.now();
      break;
    case 'stream':
      if (m.on && streamTimer === null) streamTimer = setInterval(handlerTick, HANDLER_PERIOD_MS);
      if (!m.on && streamTimer !== null) {
        clearInterval(streamTimer);
        streamTimer = null;
        if (handler) sendText(JSON.stringify({ ...handler, deadman: false }));
      }
      break;
    case 'ack':
      pageHas.set(m.kind, false);
      schedule();
      break;
  }
};
