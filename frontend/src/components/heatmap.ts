import type { PolicyMap } from "../api";

/** The greedy policy over two state dimensions (paper Fig. 13): black = most negative action, white = most
 * positive, the visited states marked; or max-Q in a blue scale. */
export function drawPolicy(
  canvas: HTMLCanvasElement,
  map: PolicyMap,
  mode: "action" | "q",
  visited: number[][] = [],
): void {
  const ctx = canvas.getContext("2d");
  if (!ctx) return;
  const n = map.x.length;
  const m = map.y.length;
  const w = canvas.width;
  const h = canvas.height;
  const grid = mode === "action" ? map.action : map.q_max;
  const flat = grid.flat();
  const lo = Math.min(...flat);
  const hi = Math.max(...flat);
  const span = hi - lo || 1;
  const cw = w / n;
  const ch = h / m;
  for (let i = 0; i < n; i++) {
    for (let j = 0; j < m; j++) {
      const v = (grid[i][j] - lo) / span;
      if (mode === "action") {
        const g = Math.round(255 * v);
        ctx.fillStyle = `rgb(${g},${g},${g})`;
      } else {
        ctx.fillStyle = `rgb(${Math.round(30 + 200 * v)},${Math.round(60 + 150 * v)},${Math.round(120 + 120 * v)})`;
      }
      // x along the canvas' width, y upwards
      ctx.fillRect(i * cw, h - (j + 1) * ch, Math.ceil(cw), Math.ceil(ch));
    }
  }
  if (visited.length > 0) {
    const [x0, x1] = [map.x[0], map.x[n - 1]];
    const [y0, y1] = [map.y[0], map.y[m - 1]];
    ctx.strokeStyle = "#e07b00";
    ctx.lineWidth = 1;
    for (const p of visited) {
      const px = ((p[map.dims[0]] - x0) / (x1 - x0)) * w;
      const py = h - ((p[map.dims[1]] - y0) / (y1 - y0)) * h;
      ctx.beginPath();
      ctx.arc(px, py, 2.5, 0, 2 * Math.PI);
      ctx.stroke();
    }
  }
  canvas.dataset.l = String(map.l);
  canvas.dataset.signature = String(flat.reduce((a, b, k) => a + b * ((k % 7) + 1), 0));
}
