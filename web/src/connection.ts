/**
 * The console's WebSocket to `ws://<host>/ws`, reconnecting with exponential
 * back-off (0.5 s doubling to 8 s, reset once a connection delivered its
 * hello). Text frames go to onText, binary ones (ArrayBuffer) to onBinary.
 */
export type ConnState = 'connecting' | 'open' | 'closed';

/** Delay before reconnect attempt n (0-based): base·2ⁿ capped at max, ±jitter. */
export function backoffDelay(attempt: number, baseMs = 500, maxMs = 8000, jitter = 0, rand: () => number = Math.random): number {
  const d = Math.min(maxMs, baseMs * 2 ** Math.max(0, attempt));
  return d * (1 + jitter * (2 * rand() - 1));
}

export function consoleSocketUrl(loc: { protocol: string; host: string }): string {
  return `${loc.protocol === 'https:' ? 'wss:' : 'ws:'}//${loc.host}/ws`;
}

export interface ConnectionHandlers {
  onText(text: string): void;
  onBinary(buf: ArrayBuffer): void;
  onState(state: ConnState, detail: string): void;
}

export class Connection {
  private ws: WebSocket | null = null;
  private attempt = 0;
  private timer: ReturnType<typeof setTimeout> | null = null;
  private stopped = false;
  state: ConnState = 'closed';

  constructor(private readonly url: string, private readonly h: ConnectionHandlers) {}

  start(): void {
    this.stopped = false;
    this.open();
  }

  stop(): void {
    this.stopped = true;
    if (this.timer) clearTimeout(this.timer);
    this.ws?.close();
  }

  /** The server delivered its hello: the next drop starts the back-off from the beginning. */
  markHealthy(): void {
    this.attempt = 0;
  }

  /** Send one text message; false when the socket is not open (nothing is queued). */
  send(text: string): boolean {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
    this.ws.send(text);
    return true;
  }

  /** Bytes queued in the socket (a slow link): the handler stream skips ticks while it grows. */
  get buffered(): number {
    return this.ws?.bufferedAmount ?? 0;
  }

  private setState(s: ConnState, detail: string): void {
    this.state = s;
    this.h.onState(s, detail);
  }

  private open(): void {
    this.setState('connecting', this.attempt > 0 ? `attempt ${this.attempt + 1}` : '');
    let ws: WebSocket;
    try {
      ws = new WebSocket(this.url);
    } catch (e) {
      this.scheduleReconnect(String(e));
      return;
    }
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => this.setState('open', '');
    ws.onmessage = (ev: MessageEvent) => {
      if (typeof ev.data === 'string') this.h.onText(ev.data);
      else if (ev.data instanceof ArrayBuffer) this.h.onBinary(ev.data);
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.scheduleReconnect(ev.reason || `closed (${ev.code})`);
    };
    ws.onerror = () => {
      /* onclose follows */
    };
  }

  private scheduleReconnect(why: string): void {
    if (this.stopped) {
      this.setState('closed', why);
      return;
    }
    const d = backoffDelay(this.attempt++, 500, 8000, 0.2);
    this.setState('closed', `${why}; retrying in ${(d / 1000).toFixed(1)} s`);
    this.timer = setTimeout(() => this.open(), d);
  }
}
