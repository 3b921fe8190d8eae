import { BulkControls } from "../components/bulkControls";
import { api, type Sweep, type SweepMetric, type SweepPoint } from "../api";
import { el, fmt } from "../components/dom";
import { colour, importanceList, parallelCoordinates, svg } from "./sweepViews";

const METRIC_NAMES: Record<SweepMetric, string> = {
  final: "final mean return",
  auc: "mean return over the run (area under the curve per second)",
  time_to_5: "time to within 5% of near-optimal [s]",
};

function settingsOf(sweep: Sweep): string[] {
  return Object.keys(sweep.points[0]?.params ?? {});
}

function betterOf(metric: SweepMetric, a: number, b: number): number {
  return metric === "time_to_5" ? Math.min(a, b) : Math.max(a, b);
}

/** Whether a point's 95% CI overlaps the best point's: the data cannot tell the two apart. */
function tiedWithBest(sweep: Sweep, point: SweepPoint): boolean {
  const best = sweep.points[sweep.ranking[0]]?.score;
  const s = point.score;
  if (!best || best.ci_low === null || best.ci_high === null || s.ci_low === null || s.ci_high === null) return false;
  return s.ci_high >= best.ci_low && s.ci_low <= best.ci_high;
}

/** The metric over two swept settings: one cell per pair of values, showing the best value over the other
 * settings (a grid of more than two dimensions is projected), a colour bar beside it. */
function heatMap(sweep: Sweep, xName: string, yName: string): SVGSVGElement {
  const xs = [...new Set(sweep.points.map((p) => String(p.params[xName])))];
  const ys = [...new Set(sweep.points.map((p) => String(p.params[yName])))];
  const cells = new Map<string, { value: number; point: SweepPoint }>();
  for (const p of sweep.points) {
    if (p.score.value === null) continue;
    const key = `${String(p.params[xName])}|${String(p.params[yName])}`;
    const seen = cells.get(key);
    if (!seen || betterOf(sweep.metric, p.score.value, seen.value) === p.score.value)
      cells.set(key, { value: p.score.value, point: p });
  }
  const values = [...cells.values()].map((c) => c.value);
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const cw = 90;
  const ch = 44;
  const left = 90;
  const top = 20;
  const width = left + xs.length * cw + 170;
  const height = top + ys.length * ch + 50;
  const root = svg("svg", { width, height, viewBox: `0 0 ${width} ${height}`, role: "img", id: "sweep-heatmap" });
  root.append(svg("title", {}, `${METRIC_NAMES[sweep.metric]} against ${xName} and ${yName}`));
  xs.forEach((x, i) => {
    ys.forEach((y, j) => {
      const cell = cells.get(`${x}|${y}`);
      const t = cell === undefined || hi === lo ? 0.5 : (cell.value - lo) / (hi - lo);
      const good = sweep.metric === "time_to_5" ? 1 - t : t;
      const rect = svg("rect", {
        x: left + i * cw,
        y: top + (ys.length - 1 - j) * ch,
        width: cw - 2,
        height: ch - 2,
        fill: cell === undefined ? "#ddd" : colour(good),
        class: "sweep-cell",
        "data-x": x,
        "data-y": y,
        "data-value": cell === undefined ? "" : String(cell.value),
      });
      const score = cell?.point.score;
      const ci =
        score && score.ci_low !== null && score.ci_high !== null
          ? ` [${fmt(score.ci_low, 0)}, ${fmt(score.ci_high, 0)}]`
          : "";
      const best = cell !== undefined && sweep.ranking[0] === cell.point.index;
      const tied = cell !== undefined && !best && tiedWithBest(sweep, cell.point);
      if (cell !== undefined) rect.dataset.mark = best ? "best" : tied ? "tied" : "";
      rect.append(
        svg(
          "title",
          {},
          `${xName} = ${x}, ${yName} = ${y}: ${cell ? `${fmt(cell.value, 1)}${ci}` : "no value yet"}` +
            (best ? " — the best point" : tied ? " — its CI overlaps the best's: not told apart" : ""),
        ),
      );
      const cx = left + i * cw + cw / 2 - 1;
      const cy = top + (ys.length - 1 - j) * ch;
      // dark text on the light (good) end of the scale, white on the dark end
      const ink = good > 0.55 ? "#111" : "#fff";
      root.append(
        rect,
        svg(
          "text",
          { x: cx, y: cy + 17, "text-anchor": "middle", fill: cell ? ink : "#111", "font-size": 12 },
          cell === undefined ? "–" : `${fmt(cell.value, 0)}${best ? " ★" : tied ? " ≈" : ""}`,
        ),
        svg("text", { x: cx, y: cy + 33, "text-anchor": "middle", fill: ink, "font-size": 10 }, ci.trim()),
      );
    });
  });
  xs.forEach((x, i) =>
    root.append(svg("text", { x: left + i * cw + cw / 2, y: top + ys.length * ch + 16, "text-anchor": "middle" }, x)),
  );
  ys.forEach((y, j) =>
    root.append(svg("text", { x: left - 8, y: top + (ys.length - 1 - j) * ch + ch / 2 + 4, "text-anchor": "end" }, y)),
  );
  root.append(
    svg("text", { x: left + (xs.length * cw) / 2, y: height - 8, "text-anchor": "middle", "font-weight": 600 }, xName),
    svg("text", { x: 12, y: top - 6, "font-weight": 600 }, yName),
  );
  // the colour bar: best at the top
  const barX = left + xs.length * cw + 20;
  for (let k = 0; k < 20; k++) {
    root.append(
      svg("rect", {
        x: barX,
        y: top + k * ((ys.length * ch) / 20),
        width: 16,
        height: (ys.length * ch) / 20 + 1,
        fill: colour(1 - k / 19),
      }),
    );
  }
  const best = sweep.metric === "time_to_5" ? lo : hi;
  const worst = sweep.metric === "time_to_5" ? hi : lo;
  root.append(
    svg("text", { x: barX + 22, y: top + 10, "font-size": 12 }, `best ${fmt(best, 1)}`),
    svg("text", { x: barX + 22, y: top + ys.length * ch, "font-size": 12 }, `worst ${fmt(worst, 1)}`),
    svg("text", { x: barX + 22, y: top + (ys.length * ch) / 2, "font-size": 11 }, "★ best, ≈ CI overlaps it"),
  );
  return root;
}

/** The metric against one setting: a dot per point with its 95% CI as a whisker. */
function scatter(sweep: Sweep, xName: string): SVGSVGElement {
  const points = sweep.points.filter((p) => p.score.value !== null);
  const xsNumeric = points.every((p) => typeof p.params[xName] === "number");
  const categories = [...new Set(sweep.points.map((p) => String(p.params[xName])))];
  const xOf = (p: SweepPoint): number =>
    xsNumeric ? Number(p.params[xName]) : categories.indexOf(String(p.params[xName]));
  const xVals = points.map(xOf);
  const yVals = points.flatMap((p) => [
    p.score.value ?? 0,
    p.score.ci_low ?? p.score.value ?? 0,
    p.score.ci_high ?? p.score.value ?? 0,
  ]);
  const [x0, x1] = [Math.min(...xVals), Math.max(...xVals)];
  const [y0, y1] = [Math.min(...yVals), Math.max(...yVals)];
  const w = 520;
  const h = 260;
  const pad = 56;
  const sx = (v: number): number => pad + ((v - x0) / (x1 - x0 || 1)) * (w - 2 * pad);
  const sy = (v: number): number => h - pad + 20 - ((v - y0) / (y1 - y0 || 1)) * (h - 2 * pad);
  const root = svg("svg", { width: w, height: h, viewBox: `0 0 ${w} ${h}`, role: "img", id: "sweep-scatter" });
  root.append(svg("title", {}, `${METRIC_NAMES[sweep.metric]} against ${xName}`));
  root.append(svg("line", { x1: pad, y1: h - pad + 20, x2: w - pad, y2: h - pad + 20, stroke: "#555" }));
  root.append(svg("line", { x1: pad, y1: 20, x2: pad, y2: h - pad + 20, stroke: "#555" }));
  for (const p of points) {
    const x = sx(xOf(p));
    if (p.score.ci_low !== null && p.score.ci_high !== null)
      root.append(svg("line", { x1: x, x2: x, y1: sy(p.score.ci_low), y2: sy(p.score.ci_high), stroke: "#1f5fa8" }));
    const dot = svg("circle", { cx: x, cy: sy(p.score.value ?? 0), r: 4, fill: "#1f5fa8", class: "sweep-dot" });
    dot.append(svg("title", {}, `${xName} = ${String(p.params[xName])}: ${fmt(p.score.value, 1)}`));
    root.append(dot);
  }
  root.append(
    svg("text", { x: pad, y: h - 8 }, `${fmt(x0, 3)}`),
    svg("text", { x: w - pad, y: h - 8, "text-anchor": "end" }, `${fmt(x1, 3)}`),
    svg("text", { x: w / 2, y: h - 8, "text-anchor": "middle", "font-weight": 600 }, xName),
    svg("text", { x: 4, y: 14, "font-size": 12 }, `${fmt(y1, 1)} (top) … ${fmt(y0, 1)} (bottom)`),
  );
  return root;
}

export async function sweepsPage(root: HTMLElement): Promise<() => void> {
  const sweeps = await api.sweeps();
  const body = el("tbody");
  root.append(
    el("h1", {}, "Sweeps"),
    el(
      "p",
      {},
      "Searches over an algorithm's settings, each point an experiment of several runs. ",
      el("a", { href: "#/new-sweep", class: "button", id: "new-sweep" }, "New sweep"),
      " (or ",
      el("code", {}, "erlab sweep"),
      ", or POST /api/sweeps)",
    ),
    el(
      "table",
      { id: "sweeps-table" },
      el(
        "thead",
        {},
        el(
          "tr",
          {},
          ...["sweep", "name", "plant", "algorithm", "points", "runs done", "ranked by", "best"].map((h) =>
            el("th", {}, h),
          ),
        ),
      ),
      body,
    ),
  );
  if (sweeps.length === 0) body.append(el("tr", {}, el("td", { colspan: "8" }, "No sweeps yet.")));
  for (const s of sweeps) {
    const best = s.points[s.ranking[0]];
    body.append(
      el(
        "tr",
        { "data-sweep": String(s.id) },
        el("td", {}, el("a", { href: `#/sweep/${s.id}` }, `#${s.id}`)),
        el("td", {}, s.name),
        el("td", {}, s.plant),
        el("td", {}, s.algorithm),
        el("td", {}, String(s.points.length)),
        el("td", {}, `${s.finished}/${s.sessions}`),
        el("td", {}, s.metric),
        el(
          "td",
          {},
          best && best.score.value !== null
            ? Object.entries(best.params)
                .map(([k, v]) => `${k}=${String(v)}`)
                .join(", ")
            : "–",
        ),
      ),
    );
  }
  return () => undefined;
}

export async function sweepPage(root: HTMLElement, id: number): Promise<() => void> {
  let sweep = await api.sweep(id);
  const names = settingsOf(sweep);
  const metric = el("select", { id: "sweep-metric", "aria-label": "rank by" });
  for (const m of ["final", "auc", "time_to_5"] as SweepMetric[]) {
    if (m === "time_to_5" && sweep.metric !== "time_to_5") {
      const ref = await api.reference(sweep.plant).catch(() => null);
      if (!ref || ref.mean_return === null) continue;
    }
    metric.append(el("option", { value: m }, METRIC_NAMES[m]));
  }
  metric.value = sweep.metric;
  const xPick = el("select", { id: "sweep-x", "aria-label": "horizontal axis" });
  const yPick = el("select", { id: "sweep-y", "aria-label": "vertical axis" });
  names.forEach((n, i) => {
    xPick.append(el("option", { value: n }, n));
    yPick.append(el("option", { value: n }, n));
    if (i === 1) yPick.value = n;
  });
  xPick.value = names[0] ?? "";
  const status = el("p", { id: "sweep-status", role: "status" });
  const chart = el("div", { id: "sweep-chart" });
  const views = el("div", { id: "sweep-views" });
  const body = el("tbody");
  const head = el("tr", {}, ...["rank", ...names, "runs", "value", "95% CI", "experiment"].map((h) => el("th", {}, h)));
  const table = el("table", { id: "sweep-ranking" }, el("thead", {}, head), body);
  root.append(
    el("h1", {}, `Sweep #${id}: ${sweep.name}`),
    el(
      "p",
      {},
      `${sweep.algorithm} on ${sweep.plant} · ${sweep.points.length} points · ${String(sweep.spec.runs)} runs each`,
    ),
    status,
    new BulkControls((action) => api.sweepAction(id, action), `sweep #${id}`).element,
    el(
      "div",
      { class: "toolbar" },
      el("label", {}, "Rank by ", metric),
      el("label", {}, "x ", xPick),
      names.length > 1 ? el("label", {}, "y ", yPick) : "",
    ),
    chart,
    views,
    table,
  );
  const draw = (): void => {
    status.textContent =
      `${sweep.finished}/${sweep.sessions} runs finished` +
      (sweep.reference !== null ? ` · near-optimal ${fmt(sweep.reference, 1)}` : "");
    table.dataset.metric = sweep.metric;
    body.replaceChildren(
      ...sweep.ranking.map((index, rank) => {
        const p = sweep.points[index];
        const s = p.score;
        return el(
          "tr",
          { "data-point": String(index), "data-value": s.value === null ? "" : String(s.value) },
          el("td", {}, String(rank + 1)),
          ...names.map((n) => el("td", {}, String(p.params[n]))),
          el("td", {}, `${s.runs}/${p.sessions}`),
          el("td", {}, fmt(s.value, 1)),
          el("td", {}, s.ci_low === null || s.ci_high === null ? "–" : `[${fmt(s.ci_low, 1)}, ${fmt(s.ci_high, 1)}]`),
          el("td", {}, el("a", { href: `#/experiment/${p.experiment}` }, `#${p.experiment}`)),
        );
      }),
    );
    const measured = sweep.points.some((p) => p.score.value !== null);
    const grid = sweep.spec.method !== "random" && names.length > 1 && xPick.value !== yPick.value;
    chart.replaceChildren(
      !measured
        ? el("p", { class: "empty" }, "No point has finished runs yet.")
        : grid
          ? heatMap(sweep, xPick.value, yPick.value)
          : scatter(sweep, xPick.value),
    );
    views.replaceChildren(...(measured ? [parallelCoordinates(sweep, names), importanceList(sweep)] : []));
  };
  const reload = async (): Promise<void> => {
    sweep = await api.sweep(id, metric.value as SweepMetric);
    draw();
  };
  metric.onchange = () => void reload();
  xPick.onchange = draw;
  yPick.onchange = draw;
  draw();
  const timer = window.setInterval(() => {
    if (sweep.finished < sweep.sessions) void reload();
  }, 2000);
  return () => window.clearInterval(timer);
}
