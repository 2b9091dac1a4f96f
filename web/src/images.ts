/**
 * The image path: binary messages → decode worker → newest RGBA per kind,
 * drawn on the next animation frame. Nothing queues: per image kind at most
 * one message is in the worker and one waits (a newer one replaces it, the
 * older is dropped and counted); a decoded image waiting to be drawn is
 * likewise replaced by a newer one.
 */
import type { OverlayStyle } from './colormap';
import { parseImage, type ImageHeader, type ImageKind } from './protocol';
import type { WorkerIn, WorkerOut } from './decode.worker';

export interface DecodedImage {
  header: ImageHeader;
  rgba: Uint8ClampedArray;
  raw: Uint8Array | null;
}

/** A newest-only slot. */
export class LatestSlot<T> {
  private value: T | null = null;
  dropped = 0;
  put(v: T): void {
    if (this.value !== null) this.dropped++;
    this.value = v;
  }
  take(): T | null {
    const v = this.value;
    this.value = null;
    return v;
  }
  get full(): boolean {
    return this.value !== null;
  }
}

const KINDS: readonly ImageKind[] = ['bmode_fan', 'strain_fan', 'strain_map'];

export class ImagePipeline {
  private readonly worker: Worker;
  private readonly inFlight = new Map<ImageKind, boolean>();
  private readonly waiting = new Map<ImageKind, LatestSlot<ArrayBuffer>>(KINDS.map((k) => [k, new LatestSlot<ArrayBuffer>()]));
  readonly ready = new Map<ImageKind, LatestSlot<DecodedImage>>(KINDS.map((k) => [k, new LatestSlot<DecodedImage>()]));
  received = 0;
  onError: (message: string) => void = () => {};

  constructor() {
    this.worker = new Worker(new URL('./decode.worker.ts', import.meta.url), { type: 'module' });
    this.worker.onmessage = (ev: MessageEvent<WorkerOut>) => {
      const m = ev.data;
      let kind: ImageKind;
      if (m.op === 'error') {
        this.onError(m.message);
        kind = m.kind;
      } else {
        kind = m.header.kind;
        this.ready.get(kind)!.put({ header: m.header, rgba: new Uint8ClampedArray(m.rgba), raw: m.raw ? new Uint8Array(m.raw) : null });
      }
      if (m.source === 'image') {
        this.inFlight.set(kind, false);
        const next = this.waiting.get(kind)!.take();
        if (next) this.post(kind, next);
      }
    };
  }

  private post(kind: ImageKind, buf: ArrayBuffer): void {
    this.inFlight.set(kind, true);
    this.worker.postMessage({ op: 'image', kind, buf } satisfies WorkerIn, [buf]);
  }

  /** A binary message arrived: its header is checked here (cheap), the pixels are converted in the worker. */
  push(buf: ArrayBuffer): void {
    this.received++;
    let kind: ImageKind;
    try {
      kind = parseImage(buf).header.kind;
    } catch (e) {
      this.onError(e instanceof Error ? e.message : String(e));
      return;
    }
    if (this.inFlight.get(kind)) this.waiting.get(kind)!.put(buf);
    else this.post(kind, buf);
  }

  /** Re-colour the kept strain images with a new display style. */
  setStyle(style: OverlayStyle): void {
    this.worker.postMessage({ op: 'style', style } satisfies WorkerIn);
  }

  get dropped(): number {
    let d = 0;
    for (const s of this.waiting.values()) d += s.dropped;
    for (const s of this.ready.values()) d += s.dropped;
    return d;
  }
}
