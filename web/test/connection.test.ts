import { describe, expect, it } from 'vitest';
import { backoffDelay, consoleSocketUrl } from '../src/connection';

describe('backoffDelay', () => {
  it('doubles from 0.5 s and caps at 8 s', () => {
    expect([0, 1, 2, 3, 4, 5, 6, 10].map((n) => backoffDelay(n))).toEqual([500, 1000, 2000, 4000, 8000, 8000, 8000, 8000]);
  });
  it('stays capped (and finite) for very large attempt counts; negative counts as 0', () => {
    expect(backoffDelay(1100)).toBe(8000); // 2^1100 overflows to Infinity, still capped
    expect(backoffDelay(-3)).toBe(500);
  });
  it('never decreases with the attempt number', () => {
    let prev = 0;
    for (let n = 0; n < 40; n++) {
      const d = backoffDelay(n);
      expect(d).toBeGreaterThanOrEqual(prev);
      prev = d;
    }
  });
  it('honours custom base and cap', () => {
    expect([0, 1, 2, 3, 4].map((n) => backoffDelay(n, 100, 700))).toEqual([100, 200, 400, 700, 700]);
  });
  it('jitter spreads the delay over d·(1 ± jitter), uniformly in rand', () => {
    expect(backoffDelay(2, 500, 8000, 0.2, () => 0)).toBeCloseTo(1600, 9);
    expect(backoffDelay(2, 500, 8000, 0.2, () => 0.5)).toBeCloseTo(2000, 9);
    expect(backoffDelay(2, 500, 8000, 0.2, () => 1)).toBeCloseTo(2400, 9);
    expect(backoffDelay(9, 500, 8000, 0.25, () => 0.75)).toBeCloseTo(8000 * 1.125, 9);
    // without jitter, rand is irrelevant
    expect(backoffDelay(3, 500, 8000, 0, () => 0.123)).toBe(4000);
  });
});

describe('consoleSocketUrl', () => {
  it('is same-origin /ws, wss behind https', () => {
    expect(consoleSocketUrl({ protocol: 'http:', host: '127.0.0.1:8090' })).toBe('ws://127.0.0.1:8090/ws');
    expect(consoleSocketUrl({ protocol: 'https:', host: 'palpa.local' })).toBe('wss://palpa.local/ws');
  });
});
