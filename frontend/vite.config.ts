import { defineConfig } from "vite";

// The backend serves dist/ at "/"; during `npm run dev` API calls are proxied to it.
export default defineConfig({
  build: { outDir: "dist", emptyOutDir: true },
  server: { proxy: { "/api": { target: "http://127.0.0.1:8000", ws: true } } },
});
