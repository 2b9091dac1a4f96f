/**
 * Connection helpers: the console's WebSocket address (same origin, `/ws`)
 * and the reconnect back-off (0.5 s doubling to 8 s, reset once a
 * connection delivered its hello). The socket itself lives in net.worker.ts.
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

