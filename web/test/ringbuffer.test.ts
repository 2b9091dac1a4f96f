import { describe, expect, it } from 'vitest';
import { TimeSeriesRing } from '../src/ringbuffer';

describe('TimeSeriesRing', () => {
  it('rejects bad sizes and rows of the wrong width', () => {
    expect(() => new TimeSeriesRing(0, 1)).toThrow(RangeError);
    expect(() => new TimeSeriesRing(2.5, 1)).toThrow(RangeError);
    expect(() => new TimeSeriesRing(4, 0)).toThrow(RangeError);
    const r = new TimeSeriesRing(4, 2);
    expect(r.columns).toBe(3);
    expect(() => r.push(0, [1])).toThrow(/expected 2 values, got 1/);
    expect(() => r.push(0, [1, 2, 3])).toThrow(RangeError);
    expect(r.size).toBe(0);
  });

  it('is empty at first', () => {
    const r = new TimeSeriesRing(3, 1);
    expect(r.latestTime()).toBeNaN();
    expect(r.window(10)).toEqual([[], []]);
    expect(() => r.row(0)).toThrow(RangeError);
  });

  it('keeps rows oldest first until full', () => {
    const r = new TimeSeriesRing(4, 2);
    r.push(0.1, [1, 10]);
    r.push(0.2, [2, 20]);
    r.push(0.3, [3, 30]);
    expect(r.size).toBe(3);
    expect(r.row(0)).toEqual([0.1, 1, 10]);
    expect(r.row(2)).toEqual([0.3, 3, 30]);
    expect(r.latestTime()).toBe(0.3);
    expect(() => r.row(3)).toThrow(RangeError);
    expect(() => r.row(-1)).toThrow(RangeError);
  });

  it('overwrites the oldest row when full, keeping order across the wrap', () => {
    const r = new TimeSeriesRing(4, 1);
    for (let k = 0; k < 11; k++) r.push(k, [k * k]);
    expect(r.size).toBe(4);
    expect([0, 1, 2, 3].map((k) => r.row(k))).toEqual([[7, 49], [8, 64], [9, 81], [10, 100]]);
    expect(r.window(100)).toEqual([[7, 8, 9, 10], [49, 64, 81, 100]]);
    expect(r.latestTime()).toBe(10);
  });

  it('capacity 1 holds only the newest row', () => {
    const r = new TimeSeriesRing(1, 1);
    r.push(1, [5]);
    r.push(2, [6]);
    expect(r.size).toBe(1);
    expect(r.row(0)).toEqual([2, 6]);
  });

  it('window(w) returns the rows with t ≥ latest − w, as columns (bound included)', () => {
    const r = new TimeSeriesRing(100, 2);
    for (let k = 0; k <= 20; k++) r.push(k * 0.5, [k, -k]); // t = 0 .. 10
    expect(r.window(2)).toEqual([[8, 8.5, 9, 9.5, 10], [16, 17, 18, 19, 20], [-16, -17, -18, -19, -20]]);
    expect(r.window(0)).toEqual([[10], [20], [-20]]);
    expect(r.window(1000)[0]).toHaveLength(21);
    // after a wrap too
    const w = new TimeSeriesRing(5, 1);
    for (let k = 0; k < 13; k++) w.push(k, [k]);
    expect(w.window(2.5)).toEqual([[10, 11, 12], [10, 11, 12]]);
  });

  it('keeps NaN gaps', () => {
    const r = new TimeSeriesRing(3, 2);
    r.push(1, [NaN, 2]);
    const win = r.window(5);
    expect(win[1]![0]).toBeNaN();
    expect(win[2]).toEqual([2]);
  });

  it('a time going backwards (server restart) clears the buffer first; equal times do not', () => {
    const r = new TimeSeriesRing(10, 1);
    for (let k = 1; k <= 5; k++) r.push(100 + k, [k]);
    r.push(105, [55]); // same time: kept
    expect(r.size).toBe(6);
    r.push(0.5, [9]);
    expect(r.size).toBe(1);
    expect(r.row(0)).toEqual([0.5, 9]);
    expect(r.window(10)).toEqual([[0.5], [9]]);
  });

  it('clear empties it', () => {
    const r = new TimeSeriesRing(3, 1);
    r.push(1, [1]);
    r.push(2, [2]);
    r.clear();
    expect(r.size).toBe(0);
    expect(r.latestTime()).toBeNaN();
    r.push(0, [7]);
    expect(r.row(0)).toEqual([0, 7]);
  });
});
