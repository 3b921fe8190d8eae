import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { ema, returnScale, type ViewOptions } from "./chartView";
import { el } from "./dom";
import { chartExports } from "./exports";

const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"];

export function color(i: number): string {
  return PALETTE[i % PALETTE.length];
}

/** The plot drawn into each box. A plot holds listeners on the window (resize, scroll, the display's pixel
 * ratio) until it is destroyed: a box redrawn twice a second without destroying the plot it replaces leaked
 * ~1 160 listeners and 6 000 DOM nodes a minute (issue 29, point 2). */
const plots = new Map<HTMLElement, uPlot>();

/** Destroy the plot in ``target`` (if any) and empty it, before a new one is drawn there. */
function clear(target: HTMLElement): void {
  plots.get(target)?.destroy();
  plots.delete(target);
  target.replaceChildren();
}

function keep(target: HTMLElement, plot: uPlot): uPlot {
  plots.set(target, plot);
  return plot;
}

/** The x range the user zoomed each box to (dragging across it; a double click zooms out again): a box
 * redrawn with new points keeps it. */
const zooms = new Map<HTMLElement, [number, number]>();

/** uPlot hooks that remember a zoom of ``target`` and say the x range in ``target.dataset`` (xMin, xMax). */
function zoomMemory(target: HTMLElement, xs: () => number[]): uPlot.Hooks.Arrays {
  return {
    setScale: [
      (u, key) => {
        if (key !== "x") return;
        const { min, max } = u.scales.x;
        if (min === undefined || max === undefined || min === null || max === null) return;
        target.dataset.xMin = String(min);
        target.dataset.xMax = String(max);
        const all = xs();
        const whole = all.length === 0 || (min <= all[0] && max >= all[all.length - 1]);
        if (whole) zooms.delete(target);
        else zooms.set(target, [min, max]);
      },
    ],
  };
}

/** Put a zoom remembered before the plot was drawn back on it. */
function restoreZoom(plot: uPlot, zoom: [number, number] | undefined): void {
  if (zoom) plot.setScale("x", { min: zoom[0], max: zoom[1] });
}

/** Destroy the plots whose boxes have left the page (called when the route changes). */
export function destroyDetachedPlots(): void {
  for (const [target, plot] of plots) {
    if (!target.isConnected) {
      plot.destroy();
      plots.delete(target);
    }
  }
}

/** A line of a panel: its values and unit; lines of one unit share an axis. */
export interface PanelLine {
  label: string;
  values: number[];
  unit: string;
}

/** Series over time in one panel (a trajectory's states, or its actions, or its rewards), an axis per unit:
 * the first unit's on the left, a second one's on the right (issue 19, point 8: θ, θ̇, u and r on one axis
 * flattened the states). The panel takes its box's width. */
export function lineChart(
  target: HTMLElement,
  title: string,
  t: number[],
  lines: PanelLine[],
  {
    xLabel = "t [s]",
    height = 170,
    colourOffset = 0,
  }: { xLabel?: string; height?: number; colourOffset?: number } = {},
): uPlot {
  clear(target);
  const units = Array.from(new Set(lines.map((l) => l.unit)));
  const scaleOf = (unit: string) => `unit-${String(units.indexOf(unit))}`;
  const axes: uPlot.Axis[] = [{ label: xLabel }];
  units.slice(0, 2).forEach((unit, i) =>
    axes.push({
      scale: scaleOf(unit),
      label: unit,
      size: 60,
      // four or five nice ticks whatever the panel's height: uPlot's 30 px spacing on a 170 px panel
      // labelled only 0 (±3 V and ±0.3 Nm unreadable without hovering, issue 29, point 3)
      splits: (_u: uPlot, _axis: number, min: number, max: number) => niceTicks(min, max),
      values: (_u: uPlot, splits: number[]) => tickLabels(splits),
      side: i === 0 ? 3 : 1,
      grid: { show: i === 0 },
    }),
  );
  target.dataset.axes = units.slice(0, 2).join(","); // uPlot draws axis labels on its canvas
  const scales: uPlot.Scales = { x: { time: false } };
  for (const unit of units) scales[scaleOf(unit)] = {};
  const plot = new uPlot(
    {
      title,
      width: Math.max(320, target.clientWidth || 640),
      height,
      scales,
      axes,
      series: [
        { label: xLabel },
        ...lines.map((l, i) => ({
          label: l.unit ? `${l.label} [${l.unit}]` : l.label,
          stroke: color(i + colourOffset),
          width: 1.5,
          scale: scaleOf(l.unit),
        })),
      ],
      hooks: {
        // how many ticks each value axis labels (drawn on the canvas: said here for the tests)
        draw: [
          (u) => {
            const ticks = u.axes.slice(1).map((a) => (a as { _splits?: number[] })._splits?.length ?? 0);
            target.dataset.yTicks = ticks.join(",");
          },
        ],
      },
    },
    [t, ...lines.map((l) => l.values)] as uPlot.AlignedData,
    target,
  );
  target.append(chartExports(`${target.id || "panel"}-export`, title, () => plots.get(target)));
  return keep(target, plot);
}

/** Ticks at the finest step of 1, 2, 2.5 or 5 × 10^k that puts at most six between ``min`` and ``max``
 * (so at least three: the next finer step would have put more than six). */
export function niceTicks(min: number, max: number): number[] {
  if (!Number.isFinite(min) || !Number.isFinite(max) || max <= min) return [min];
  const count = (step: number) => Math.floor(max / step + 1e-9) - Math.ceil(min / step - 1e-9) + 1;
  const steps = (k: number) => [1, 2, 2.5, 5].map((m) => m * 10 ** k);
  let k = Math.floor(Math.log10(max - min)) - 2;
  let step = steps(k).find((s) => count(s) <= 6);
  while (step === undefined) step = steps(++k).find((s) => count(s) <= 6);
  const ticks: number[] = [];
  for (let n = Math.ceil(min / step - 1e-9); n * step <= max + step * 1e-9; n++) ticks.push(n === 0 ? 0 : n * step);
  return ticks;
}

/** Tick labels with the decimals their step needs (0.25 steps read 0.25, not 0). */
function tickLabels(ticks: number[]): string[] {
  const step = ticks.length > 1 ? Math.abs(ticks[1] - ticks[0]) : 1;
  const decimals = Math.max(
    0,
    Math.min(6, Math.ceil(-Math.log10(step) + 1e-9) + (String(step).includes("25") ? 1 : 0)),
  );
  return ticks.map((v) => v.toFixed(decimals));
}

export interface BandSeries {
  label: string;
  runs?: { time: number[]; values: number[] }[];
  time: number[];
  mean: number[];
  min: number[];
  max: number[];
  ciLow: number[];
  ciHigh: number[];
}

/** The series of one algorithm in a band chart, by role; indices into the plot's series. */
interface BandGroup {
  label: string;
  colour: string;
  mean: number[]; // the mean, and its faint raw line when smoothed
  ci: number[];
  minMax: number[];
  runs: number[];
}

/** The paper's Fig. 4 form: mean (thick), min/max (thin) and a shaded 95% CI band per algorithm, each run
 * faint if asked for; smoothing and a symmetric-log axis from ``options``. The legend is the lab's own
 * (issue 19, point 7): one entry per algorithm with its CI band, min/max and runs grouped under it, each a
 * toggle; a hover line reads the means and CIs at the cursor. The chart takes its box's width. */
export function bandChart(
  target: HTMLElement,
  bands: BandSeries[],
  reference: number | null,
  options: ViewOptions = { smoothing: 0, log: false },
): uPlot {
  const zoom = zooms.get(target); // the new plot's first scale (all the data) would forget it
  clear(target);
  const smooth = (values: (number | null)[]) => ema(values, options.smoothing);
  const xs = Array.from(new Set(bands.flatMap((b) => b.time))).sort((a, b) => a - b);
  const align = (time: number[], values: number[]) =>
    xs.map((x) => {
      const i = time.indexOf(x);
      return i >= 0 ? values[i] : null;
    });
  const series: uPlot.Series[] = [{ label: "interaction time [s]" }];
  const data: (number | null)[][] = [xs];
  const uBands: uPlot.Band[] = [];
  const groups: BandGroup[] = [];
  const add = (s: uPlot.Series, values: (number | null)[]): number => {
    series.push(s);
    data.push(values);
    return series.length - 1;
  };
  bands.forEach((b, i) => {
    const c = color(i);
    const group: BandGroup = { label: b.label, colour: c, mean: [], ci: [], minMax: [], runs: [] };
    group.mean.push(add({ label: `${b.label} mean`, stroke: c, width: 2.5 }, smooth(align(b.time, b.mean))));
    if (options.smoothing > 0)
      group.mean.push(add({ label: `${b.label} mean (raw)`, stroke: `${c}55`, width: 1 }, align(b.time, b.mean)));
    group.minMax.push(
      add({ label: `${b.label} min`, stroke: c, width: 0.8, dash: [2, 3] }, smooth(align(b.time, b.min))),
      add({ label: `${b.label} max`, stroke: c, width: 0.8, dash: [2, 3] }, smooth(align(b.time, b.max))),
    );
    const high = add({ label: `${b.label} CI high`, stroke: "transparent", width: 0 }, smooth(align(b.time, b.ciHigh)));
    const low = add({ label: `${b.label} CI low`, stroke: "transparent", width: 0 }, smooth(align(b.time, b.ciLow)));
    group.ci.push(high, low);
    uBands.push({ series: [high, low], fill: `${c}33` });
    for (const [r, run] of (b.runs ?? []).entries())
      group.runs.push(
        add(
          { label: `${b.label} run ${String(r + 1)}`, stroke: `${c}88`, width: 0.6 },
          smooth(align(run.time, run.values)),
        ),
      );
    groups.push(group);
  });
  const referenceIndex =
    reference === null
      ? null
      : add(
          { label: "near-optimal (simulator, the paper's X0)", stroke: "#888", dash: [6, 4], width: 1 },
          xs.map(() => reference),
        );
  const readout = el("p", { class: "caption hover-readout", id: "band-readout" }, "hover the chart to read the means");
  const legend = el("ul", { class: "chart-legend", id: "band-legend" });
  const box = el("div", {});
  target.append(legend, box, readout);
  const plot = new uPlot(
    {
      width: Math.max(360, target.clientWidth || 760),
      height: 360,
      legend: { show: false },
      scales: { x: { time: false }, y: returnScale(options) },
      axes: [
        { label: "interaction time [s]" },
        { label: options.log ? "average return (symlog)" : "average return", size: 70 },
      ],
      series,
      bands: uBands,
      hooks: {
        ...zoomMemory(target, () => xs),
        setCursor: [
          (u) => {
            const idx = u.cursor.idx;
            if (idx === null || idx === undefined) return;
            const parts = groups.map((g) => {
              const mean = data[g.mean[0]][idx];
              const [hi, lo] = [data[g.ci[0]][idx], data[g.ci[1]][idx]];
              return mean === null
                ? `${g.label} –`
                : `${g.label} ${mean.toFixed(1)} [${lo?.toFixed(1) ?? "–"}, ${hi?.toFixed(1) ?? "–"}]`;
            });
            readout.textContent = `at ${String(xs[idx])} s: ${parts.join(" · ")}`;
          },
        ],
      },
    },
    data as uPlot.AlignedData,
    box,
  );
  restoreZoom(plot, zoom);
  readout.after(
    chartExports(`${target.id || "bands"}-export`, target.dataset.title ?? "learning curves", () => plots.get(target)),
  );
  legend.replaceChildren(...groups.map((g) => legendEntry(plot, g)));
  if (referenceIndex !== null)
    legend.append(el("li", {}, el("span", { class: "swatch dashed" }), "near-optimal (simulator, the paper's X0)"));
  return keep(target, plot);
}

/** One algorithm's legend entry: its mean as a toggle, with the CI band, min/max and runs as toggles under it. */
/** Legend toggles the user turned off, by id: a chart redrawn with new points keeps them off. */
const hidden = new Set<string>();

function legendEntry(plot: uPlot, group: BandGroup): HTMLElement {
  const toggle = (text: string, indices: number[], id: string): HTMLElement => {
    const box = el("input", { type: "checkbox", id });
    box.checked = !hidden.has(id);
    if (!box.checked) for (const i of indices) plot.setSeries(i, { show: false });
    box.onchange = () => {
      if (box.checked) hidden.delete(id);
      else hidden.add(id);
      for (const i of indices) plot.setSeries(i, { show: box.checked });
    };
    return el("label", {}, box, ` ${text}`);
  };
  const slug = group.label.replace(/[^a-z0-9]+/gi, "-");
  const parts = el("ul", {});
  parts.append(
    el("li", {}, toggle("95% CI", group.ci, `legend-${slug}-ci`)),
    el("li", {}, toggle("min / max", group.minMax, `legend-${slug}-minmax`)),
  );
  if (group.runs.length > 0)
    parts.append(el("li", {}, toggle(`runs (${String(group.runs.length)})`, group.runs, `legend-${slug}-runs`)));
  const swatch = el("span", { class: "swatch" });
  swatch.style.background = group.colour;
  return el(
    "li",
    { "data-algorithm": group.label },
    swatch,
    toggle(`${group.label} mean`, group.mean, `legend-${slug}-mean`),
    parts,
  );
}
