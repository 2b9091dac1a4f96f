/**
 * ROI dragging in haptic feedback: a pointer on the fan or on the strain map
 * → RF pixel (u, v), the ROI centre sent in a `roi` message.
 *
 * Grabbing inside the ROI keeps the grab offset (the ROI does not jump under
 * the pointer); clicking outside it moves the centre to the pointer. The
 * result is clamped into the RF frame (the server refuses a ROI outside it).
 */
import { clampToFrame, fanToRf, mapToRf, type Geometry, type RoiBox, type UV } from './geometry';

export type ImageKind = 'fan' | 'map';

export interface ElementRect { left: number; top: number; width: number; height: number }

/**
 * A pointer at client (cx, cy) over an element showing a canvas of
 * canvasW × canvasH pixels (scaled to fill `rect`) → canvas coordinates.
 */
export function clientToCanvas(rect: ElementRect, canvasW: number, canvasH: number, cx: number, cy: number): { x: number; y: number } {
  return { x: ((cx - rect.left) * canvasW) / rect.width, y: ((cy - rect.top) * canvasH) / rect.height };
}

/** Canvas coordinates on one of the images → RF pixel (u, v) (canvas coordinate = index + ½). */
export function canvasToRf(g: Geometry, kind: ImageKind, x: number, y: number): UV {
  return kind === 'fan' ? fanToRf(g, x - 0.5, y - 0.5) : mapToRf(g.strain_grid, x - 0.5, y - 0.5);
}

export function insideRoi(roi: RoiBox, p: UV): boolean {
  return Math.abs(p.u - roi.u) <= roi.w_lines / 2 && Math.abs(p.v - roi.v) <= roi.h_samples / 2;
}

/** One drag gesture. */
export class RoiDrag {
  private offset: UV = { u: 0, v: 0 };

  constructor(private readonly g: Geometry) {}

  /** Pointer down at RF pixel p with the current ROI (null if unknown): returns the new centre. */
  start(p: UV, roi: RoiBox | null): UV {
    this.offset = roi && insideRoi(roi, p) ? { u: roi.u - p.u, v: roi.v - p.v } : { u: 0, v: 0 };
    return this.move(p);
  }

  /** Pointer moved to RF pixel p: returns the new centre, clamped into the frame. */
  move(p: UV): UV {
    return clampToFrame(this.g.probe, { u: p.u + this.offset.u, v: p.v + this.offset.v });
  }
}

/** Sends at most one message per `intervalMs`, always the newest, and flushes the last one. */
export class Throttle<T> {
  private last = -Infinity;
  private pending: T | null = null;
  private timer: ReturnType<typeof setTimeout> | null = null;

  constructor(private readonly intervalMs: number, private readonly send: (v: T) => void, private readonly now: () => number = () => performance.now()) {}

  push(v: T): void {
    const t = this.now();
    if (t - this.last >= this.intervalMs) {
      // A timer still armed here fired late (busy page); left armed it would
      // send the next value less than intervalMs after this one.
      if (this.timer !== null) clearTimeout(this.timer);
      this.timer = null;
      this.last = t;
      this.pending = null;
      this.send(v);
      return;
    }
    this.pending = v;
    if (this.timer === null) this.timer = setTimeout(() => this.flush(), this.intervalMs - (t - this.last));
  }

  flush(): void {
    if (this.timer !== null) clearTimeout(this.timer);
    this.timer = null;
    if (this.pending !== null) {
      const v = this.pending;
      this.pending = null;
      this.last = this.now();
      this.send(v);
    }
  }
}
