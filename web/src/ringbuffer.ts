/**
 * Fixed-capacity time series for the live plots: push (t, y0, y1, ...) rows,
 * read the last `window_s` seconds as column arrays for uPlot. Allocation
 * happens once, in the constructor; the oldest row is overwritten when full.
 */
export class TimeSeriesRing {
  readonly capacity: number;
  readonly columns: number;
  private readonly data: Float64Array[]; // [0] = t, [1..] = series
  private head = 0; // next write index
  private count = 0;

  constructor(capacity: number, series: number) {
    if (!Number.isInteger(capacity) || capacity < 1) throw new RangeError(`TimeSeriesRing: capacity must be a positive integer, got ${capacity}`);
    if (!Number.isInteger(series) || series < 1) throw new RangeError(`TimeSeriesRing: series must be a positive integer, got ${series}`);
    this.capacity = capacity;
    this.columns = series + 1;
    this.data = Array.from({ length: this.columns }, () => new Float64Array(capacity));
  }

  get size(): number {
    return this.count;
  }

  /** Append one row; values.length must equal the number of series (NaN = gap). A time that goes backwards (a server restart) clears the buffer first. */
  push(t: number, values: readonly number[]): void {
    if (values.length !== this.columns - 1) throw new RangeError(`TimeSeriesRing.push: expected ${this.columns - 1} values, got ${values.length}`);
    if (this.count > 0 && t < this.latestTime()) this.clear();
    this.data[0]![this.head] = t;
    for (let c = 1; c < this.columns; c++) this.data[c]![this.head] = values[c - 1]!;
    this.head = (this.head + 1) % this.capacity;
    if (this.count < this.capacity) this.count++;
  }

  clear(): void {
    this.head = 0;
    this.count = 0;
  }

  latestTime(): number {
    return this.count === 0 ? NaN : this.data[0]![(this.head - 1 + this.capacity) % this.capacity]!;
  }

  /** Row k, oldest first (0 ≤ k < size). */
  row(k: number): number[] {
    if (k < 0 || k >= this.count) throw new RangeError(`TimeSeriesRing.row: ${k} outside 0..${this.count - 1}`);
    const idx = (this.head - this.count + k + this.capacity) % this.capacity;
    return this.data.map((col) => col[idx]!);
  }

  /**
   * The rows with t ≥ latest − window_s, oldest first, as columns
   * ([t[], y0[], ...], the layout uPlot takes).
   */
  window(window_s: number): number[][] {
    const out: number[][] = Array.from({ length: this.columns }, () => []);
    if (this.count === 0) return out;
    const tMin = this.latestTime() - window_s;
    const start = this.head - this.count + this.capacity;
    for (let k = 0; k < this.count; k++) {
      const idx = (start + k) % this.capacity;
      if (this.data[0]![idx]! < tMin) continue;
      for (let c = 0; c < this.columns; c++) out[c]!.push(this.data[c]![idx]!);
    }
    return out;
  }
}
