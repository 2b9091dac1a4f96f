import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';
import { fanToRf, mapToRf } from '../src/geometry';
import { RoiDrag, Throttle, canvasToRf, clientToCanvas, insideRoi } from '../src/roi';
import { geometry } from './fixtures';

const g = geometry();

describe('canvas → RF mapping', () => {
  it('clientToCanvas scales the element rect to the canvas size', () => {
    const rect = { left: 10, top: 20, width: 230, height: 210 }; // a 460 × 420 canvas shown at half size
    expect(clientToCanvas(rect, 460, 420, 10, 20)).toEqual({ x: 0, y: 0 });
    expect(clientToCanvas(rect, 460, 420, 125, 125)).toEqual({ x: 230, y: 210 });
    expect(clientToCanvas(rect, 460, 420, 240, 230)).toEqual({ x: 460, y: 420 });
    expect(clientToCanvas({ left: 0, top: 0, width: 256, height: 1120 }, 128, 560, 64, 560)).toEqual({ x: 32, y: 280 });
  });

  it('fan canvas coordinate (ix + ½, iz + ½) is fan pixel (ix, iz)', () => {
    for (const [ix, iz] of [[0, 0], [350, 200], [200, 150], [459, 419]] as const)
      expect(canvasToRf(g, 'fan', ix + 0.5, iz + 0.5)).toEqual(fanToRf(g, ix, iz));
    const c = canvasToRf(g, 'fan', 350.5, 200.5);
    expect(c.u).toBeCloseTo(63.5, 9);
  });

  it('map canvas coordinate (i + ½, j + ½) is offset + (i, j)·spacing', () => {
    expect(canvasToRf(g, 'map', 0.5, 0.5)).toEqual({ u: 0, v: 30.5 });
    expect(canvasToRf(g, 'map', 10.5, 2.5)).toEqual({ u: 10, v: 48.5 });
    expect(canvasToRf(g, 'map', 0, 0)).toEqual(mapToRf(g.strain_grid, -0.5, -0.5)); // the canvas edge is half an element out
  });

  it('a pointer on the half-size strain map lands on the right element', () => {
    const rect = { left: 100, top: 50, width: 64, height: 280 };
    const c = clientToCanvas(rect, 128, 560, 100 + 32.25, 50 + 100.25); // canvas (64.5, 200.5)
    expect(canvasToRf(g, 'map', c.x, c.y)).toEqual({ u: 64, v: 30.5 + 200 * 9 });
  });
});

describe('RoiDrag', () => {
  const roi = { u: 60, v: 1000, w_lines: 4, h_samples: 200 };

  it('insideRoi: |Δu| ≤ w/2 and |Δv| ≤ h/2, edges included', () => {
    expect(insideRoi(roi, { u: 62, v: 1100 })).toBe(true);
    expect(insideRoi(roi, { u: 58, v: 900 })).toBe(true);
    expect(insideRoi(roi, { u: 62.01, v: 1000 })).toBe(false);
    expect(insideRoi(roi, { u: 60, v: 899.9 })).toBe(false);
  });

  it('grabbing inside keeps the grab offset: the ROI follows the pointer without jumping', () => {
    const d = new RoiDrag(g);
    expect(d.start({ u: 61, v: 1050 }, roi)).toEqual({ u: 60, v: 1000 });
    expect(d.move({ u: 71, v: 1150 })).toEqual({ u: 70, v: 1100 });
    expect(d.move({ u: 51, v: 850 })).toEqual({ u: 50, v: 800 });
  });

  it('clicking outside (or with no ROI known) moves the centre to the pointer', () => {
    const d = new RoiDrag(g);
    expect(d.start({ u: 20, v: 3000 }, roi)).toEqual({ u: 20, v: 3000 });
    expect(d.move({ u: 25, v: 3100 })).toEqual({ u: 25, v: 3100 });
    // a new gesture forgets the previous offset
    d.start({ u: 61, v: 1050 }, roi);
    expect(d.start({ u: 30, v: 30 }, null)).toEqual({ u: 30, v: 30 });
  });

  it('clamps the centre into the RF frame, offset included', () => {
    const d = new RoiDrag(g);
    d.start({ u: 61, v: 1050 }, roi); // offset (−1, −50)
    expect(d.move({ u: 500, v: -20 })).toEqual({ u: 127, v: 0 });
    expect(d.move({ u: 0.5, v: 6000 })).toEqual({ u: 0, v: 5119 });
    expect(d.start({ u: -10, v: 9999 }, null)).toEqual({ u: 0, v: 5119 });
  });
});

describe('Throttle', () => {
  let now = 0;
  let sent: string[] = [];
  beforeEach(() => {
    vi.useFakeTimers();
    now = 0;
    sent = [];
  });
  afterEach(() => vi.useRealTimers());
  const make = () => new Throttle<string>(100, (v) => sent.push(v), () => now);
  /** Advance the clock and the timers together. */
  const advance = (ms: number) => {
    now += ms;
    vi.advanceTimersByTime(ms);
  };

  it('sends the first value at once, then at most one per interval, always the newest', () => {
    const t = make();
    t.push('a');
    expect(sent).toEqual(['a']);
    advance(10); t.push('b');
    advance(10); t.push('c');
    advance(10); t.push('d');
    expect(sent).toEqual(['a']);
    advance(69);
    expect(sent).toEqual(['a']);
    advance(1); // 100 ms after 'a'
    expect(sent).toEqual(['a', 'd']);
    advance(500);
    expect(sent).toEqual(['a', 'd']); // nothing is sent twice
  });

  it('flush sends the pending value now (once) and cancels the timer', () => {
    const t = make();
    t.push('a');
    advance(20); t.push('b');
    t.flush();
    expect(sent).toEqual(['a', 'b']);
    t.flush();
    advance(500);
    expect(sent).toEqual(['a', 'b']);
  });

  it('a value pushed after the interval goes out at once', () => {
    const t = make();
    t.push('a');
    advance(150); t.push('b');
    expect(sent).toEqual(['a', 'b']);
  });

  it('keeps the interval when its timer fires late (busy page): an immediate send cancels the stale timer', () => {
    const t = make();
    t.push('a'); // sent at 0
    advance(50); t.push('b'); // pending, timer due at 100
    now = 150; // the page was busy: the clock moved, the timer has not run yet
    t.push('c'); // ≥ 100 ms since 'a': sent at once, 'b' superseded
    expect(sent).toEqual(['a', 'c']);
    now = 160; t.push('d'); // 10 ms after 'c': must wait until 250
    vi.advanceTimersByTime(50); // the stale timer's due time passes
    expect(sent).toEqual(['a', 'c']);
    now = 250;
    vi.advanceTimersByTime(90);
    expect(sent).toEqual(['a', 'c', 'd']);
  });
});
