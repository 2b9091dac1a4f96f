/**
 * Image decoding off the main thread: parse a binary image message, turn its
 * bytes into RGBA (grey for B-mode, the colour map for strain) and hand the
 * pixels back (transferred, no copy). The last strain images are kept so
 * that a change of display style is re-coloured without waiting for a frame.
 */
/// <reference lib="webworker" />
import { buildLut, colourise, greyToRgba, type OverlayStyle } from './colormap';
import { parseImage, type ImageHeader, type ImageKind } from './protocol';

export type WorkerIn =
  | { op: 'image'; kind: ImageKind; buf: ArrayBuffer }
  | { op: 'style'; style: OverlayStyle };

export type WorkerOut =
  | { op: 'decoded'; source: 'image' | 'style'; header: ImageHeader; rgba: ArrayBuffer; raw: ArrayBuffer | null }
  | { op: 'error'; source: 'image'; kind: ImageKind; message: string };

let style: OverlayStyle = { lo: -0.02, hi: 0.02, opacity: 0.5 };
const lastStrain = new Map<ImageKind, { header: ImageHeader; pixels: Uint8Array }>();

function decode(header: ImageHeader, pixels: Uint8Array, source: 'image' | 'style'): void {
  const rgba = new Uint8ClampedArray(pixels.length * 4);
  if (header.kind === 'bmode_fan') greyToRgba(pixels, rgba);
  else colourise(pixels, buildLut(header.strain_min!, header.strain_max!, style), rgba);
  const raw = header.kind === 'strain_map' ? pixels.slice().buffer : null; // for the ROI's strain read-out
  (self as unknown as Worker).postMessage({ op: 'decoded', source, header, rgba: rgba.buffer, raw } satisfies WorkerOut, raw ? [rgba.buffer, raw] : [rgba.buffer]);
}

self.onmessage = (ev: MessageEvent<WorkerIn>) => {
  const m = ev.data;
  if (m.op === 'style') {
    style = m.style;
    for (const { header, pixels } of lastStrain.values()) decode(header, pixels, 'style');
    return;
  }
  try {
    const { header, pixels } = parseImage(m.buf);
    if (header.kind !== 'bmode_fan') lastStrain.set(header.kind, { header, pixels });
    decode(header, pixels, 'image');
  } catch (e) {
    (self as unknown as Worker).postMessage({ op: 'error', source: 'image', kind: m.kind, message: e instanceof Error ? e.message : String(e) } satisfies WorkerOut);
  }
};
