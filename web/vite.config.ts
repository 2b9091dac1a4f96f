import { defineConfig } from 'vitest/config';

// Development: `npm run mock` (port 8090) then `npm run dev`; the dev server
// forwards the console's WebSocket and the URDF to the mock (or to a running
// `palpa sim --ui --port 8090`).
const backend = process.env.PALPA_BACKEND ?? 'http://127.0.0.1:8090';

export default defineConfig({
  base: './', // relative asset paths: dist/ is served from `/` by palpa
  build: { outDir: 'dist', emptyOutDir: true, target: 'es2022', chunkSizeWarningLimit: 1200 },
  worker: { format: 'es' },
  server: {
    proxy: {
      '/ws': { target: backend.replace(/^http/, 'ws'), ws: true },
      '/robot.urdf': backend,
    },
  },
  test: { include: ['test/**/*.test.ts'], environment: 'node' },
});
