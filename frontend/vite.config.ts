import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { dirname, resolve } from "node:path";
import { defineConfig, type Plugin } from "vite";

// Swagger UI and ReDoc, from the versions package-lock.json pins, served by the lab itself at /vendor/...
// (they loaded from a CDN with no integrity hash, and showed nothing offline).
// ReDoc's sidebar shows Redocly's logo from their CDN, unconditionally: the copy points it nowhere (the
// image then hides itself), so the page asks nothing of another host. A ReDoc without that URL fails the build.
const OFFLINE_EDITS: Record<string, [string, string]> = {
  "redoc/redoc.standalone.js": ["https://cdn.redoc.ly/redoc/logo-mini.svg", ""],
};
const API_DOCS_ASSETS: Record<string, string> = {
  "swagger-ui/swagger-ui-bundle.js": "swagger-ui-dist/swagger-ui-bundle.js",
  "swagger-ui/swagger-ui.css": "swagger-ui-dist/swagger-ui.css",
  "swagger-ui/favicon-32x32.png": "swagger-ui-dist/favicon-32x32.png",
  "redoc/redoc.standalone.js": "redoc/bundles/redoc.standalone.js",
};

function apiDocsAssets(): Plugin {
  return {
    name: "erlab-api-docs-assets",
    apply: "build",
    closeBundle() {
      for (const [target, source] of Object.entries(API_DOCS_ASSETS)) {
        const out = resolve("dist/vendor", target);
        mkdirSync(dirname(out), { recursive: true });
        const edit = OFFLINE_EDITS[target];
        if (edit === undefined) {
          copyFileSync(resolve("node_modules", source), out);
          continue;
        }
        const [found, replacement] = edit;
        const text = readFileSync(resolve("node_modules", source), "utf8");
        const parts = text.split(found);
        if (parts.length !== 2)
          throw new Error(`${source}: expected ${found} once, found it ${parts.length - 1} times`);
        writeFileSync(out, parts.join(replacement));
      }
    },
  };
}

// The backend serves dist/ at "/"; during `npm run dev` API calls are proxied to it.
export default defineConfig({
  build: { outDir: "dist", emptyOutDir: true },
  plugins: [apiDocsAssets()],
  server: { proxy: { "/api": { target: "http://127.0.0.1:8000", ws: true } } },
});
