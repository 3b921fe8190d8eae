import uPlot from "uplot";
import type { CurvePoint } from "../api";
import { ChartToolbar, ema, returnScale } from "./chartView";
import { color } from "./charts";
import { el } from "./dom";
import { chartExports, csvText } from "./exports";

/** What a curve can be drawn against: interaction time (the paper's), trajectories, samples, the learner's
 * updates, or the session's compute (wall) seconds. */
export type CurveX = "interaction_time" | "l" | "samples" | "updates" | "wall";
const X_LABELS: Record<CurveX, string> = {
  interaction_time: "interaction time [s]",
  l: "trajectories",
  samples: "samples",
  updates: "updates",
  wall: "compute (wall) [s]",
};

interface Run {
  label: string;
  points: CurvePoint[];
}

/** Learning curves (one run's, or several overlaid: the compare view), average return over X0 against the
 * x the user picks, with the near-optimal line, smoothing, a symmetric-log return axis, a log x, a zoom that
 * survives new points, and PNG and CSV downloads. The chart takes its box's width and follows it. */
export class CurveChart {
  private plot: uPlot;
  private readonly runs: Run[];
  private x: CurveX = "interaction_time";
  private logX = false;
  private zoom: [number, number] | null = null;
  private drawing = false;
  private reference: number | null = null;
  private readonly ts: number | null;
  private readonly yLabel: string;
  private readonly box = el("div", { class: "chart-box" });
  private readonly toolbar: ChartToolbar;
  private readonly resize: ResizeObserver;

  /** ``referenceLabel`` names what the near-optimal line is measured from (none: no line); ``name``
   * prefixes the controls' ids; ``ts`` (the plant's sampling period) turns interaction time into samples;
   * ``labels`` names each run (one: a session's own curve); ``yLabel`` the values (a learner's series). */
  constructor(
    private readonly target: HTMLElement,
    private readonly title: string,
    private readonly referenceLabel: string | null = "near-optimal",
    {
      name = "curve",
      ts = null,
      labels = ["average return"],
      yLabel = "average return",
    }: { name?: string; ts?: number | null; labels?: string[]; yLabel?: string } = {},
  ) {
    this.runs = labels.map((label) => ({ label, points: [] }));
    this.ts = ts;
    this.yLabel = yLabel;
    this.toolbar = new ChartToolbar(name, () => this.rebuild(false));
    const xPick = el("select", { id: `${name}-x`, "aria-label": "horizontal axis" });
    for (const [value, label] of Object.entries(X_LABELS)) {
      if (value === "samples" && ts === null) continue;
      xPick.append(el("option", { value }, label));
    }
    xPick.onchange = () => ((this.x = xPick.value as CurveX), this.rebuild(true));
    const logX = el("input", { type: "checkbox", id: `${name}-log-x` });
    logX.onchange = () => ((this.logX = logX.checked), this.rebuild(true));
    this.toolbar.element.append(
      el("label", {}, "x ", xPick),
      el("label", { class: "check" }, logX, " log x"),
      chartExports(
        name,
        title,
        () => this.plot,
        () => this.csv(),
      ),
    );
    target.append(this.toolbar.element, this.box);
    this.plot = this.build();
    this.resize = new ResizeObserver(() => {
      const width = Math.max(320, target.clientWidth);
      if (Math.abs(width - this.plot.width) > 2) this.plot.setSize({ width, height: 300 });
    });
    this.resize.observe(target);
  }

  /** A new axis or new options: the plot made anew (another x: the old zoom means nothing on it). */
  private rebuild(newAxis: boolean): void {
    if (newAxis) this.zoom = null;
    this.plot.destroy();
    this.plot = this.build();
    this.redraw();
  }

  private build(): uPlot {
    const { smoothing, log } = this.toolbar.options;
    const smooth = smoothing > 0;
    this.box.dataset.yScale = log ? "symlog" : "linear"; // uPlot draws axis labels on its canvas
    const series: uPlot.Series[] = [{ label: X_LABELS[this.x] }];
    this.runs.forEach((run, i) => {
      const c = color(i);
      const many = this.runs.length > 1;
      series.push({
        label: smooth ? `${run.label} (raw)` : run.label,
        stroke: smooth ? `${c}55` : c,
        width: smooth ? 1 : 2,
        spanGaps: many,
        points: { show: !many, size: smooth ? 3 : 4 },
      });
      if (smooth)
        series.push({
          label: many ? `${run.label} (EMA ${String(smoothing)})` : `smoothed (EMA ${String(smoothing)})`,
          stroke: c,
          width: 2.5,
          spanGaps: many,
        });
    });
    if (this.referenceLabel !== null)
      series.push({ label: this.referenceLabel, stroke: "#888", dash: [6, 4], width: 1, points: { show: false } });
    this.box.dataset.x = this.x;
    this.box.dataset.xLog = String(this.logX);
    return new uPlot(
      {
        title: this.title,
        width: Math.max(320, this.target.clientWidth || 640),
        height: 300,
        // a log x has no place for the evaluation before any learning (x = 0): asinh, linear near 0
        scales: {
          x: { time: false, ...(this.logX ? { distr: 4, asinh: 1 } : {}) },
          y: returnScale(this.toolbar.options),
        },
        axes: [
          { label: X_LABELS[this.x] + (this.logX ? " (log)" : "") },
          { label: log ? `${this.yLabel} (symlog)` : this.yLabel, size: 70 },
        ],
        series,
        hooks: {
          // the user's zoom is what they drag across (and a double click undoes); any other change of the x
          // scale (new points, a resize) is put back to it while it holds
          setSelect: [
            (u) => {
              if (u.select.width <= 0) return;
              this.zoom = [u.posToVal(u.select.left, "x"), u.posToVal(u.select.left + u.select.width, "x")];
            },
          ],
          ready: [
            (u) => {
              u.over.addEventListener("dblclick", () => {
                this.zoom = null;
              });
            },
          ],
          setScale: [
            (u, key) => {
              if (key !== "x") return;
              const { min, max } = u.scales.x;
              if (min === undefined || max === undefined || min === null || max === null) return;
              const zoom = this.zoom;
              if (zoom && !this.drawing && (Math.abs(min - zoom[0]) > 1e-9 || Math.abs(max - zoom[1]) > 1e-9)) {
                this.drawing = true;
                u.setScale("x", { min: zoom[0], max: zoom[1] });
                this.drawing = false;
                return;
              }
              this.box.dataset.xMin = String(min);
              this.box.dataset.xMax = String(max);
              this.box.dataset.zoomed = String(zoom !== null);
            },
          ],
        },
      },
      series.map(() => []) as unknown as uPlot.AlignedData, // no points yet: redraw() gives them
      this.box,
    );
  }

  close(): void {
    this.resize.disconnect();
    this.plot.destroy();
  }

  setReference(value: number | null): void {
    this.reference = value;
    this.redraw();
  }

  /** New points of run ``run`` (a live evaluation, or the curve so far). */
  add(points: CurvePoint[], run = 0): void {
    this.runs[run].points.push(...points);
    this.redraw();
  }

  get length(): number {
    return this.runs[0].points.length;
  }

  /** A point's x on the picked axis (null: not known for it, e.g. updates of a point stored before they were). */
  private xOf(p: CurvePoint): number | null {
    switch (this.x) {
      case "l":
        return p.l;
      case "samples":
        return this.ts === null ? null : Math.round(p.interaction_time / this.ts);
      case "updates":
        return p.updates ?? null;
      case "wall":
        return p.wall ?? null;
      default:
        return p.interaction_time;
    }
  }

  private redraw(): void {
    const { smoothing } = this.toolbar.options;
    // every run on one x axis: the union of their xs, each run null where it has no point
    const xs = [
      ...new Set(this.runs.flatMap((r) => r.points.map((p) => this.xOf(p)).filter((x): x is number => x !== null))),
    ].sort((a, b) => a - b);
    const data: (number | null)[][] = [xs];
    for (const run of this.runs) {
      const at = new Map<number, number>();
      for (const p of run.points) {
        const x = this.xOf(p);
        if (x !== null) at.set(x, p.return);
      }
      const values = xs.map((x) => at.get(x) ?? null);
      data.push(values);
      if (smoothing > 0) data.push(ema(values, smoothing));
    }
    if (this.referenceLabel !== null) data.push(xs.map(() => this.reference ?? null));
    // a zoom survives new points: the scales are kept while the user looks at a part of the curve
    this.plot.setData(data as uPlot.AlignedData, this.zoom === null);
    this.box.dataset.points = String(this.runs.reduce((n, r) => n + r.points.length, 0));
    this.target.dataset.series = String(this.runs.length);
  }

  /** Every point of every run with every x it has. */
  private csv(): string {
    const rows = this.runs.flatMap((run) =>
      run.points.map((p) => [
        run.label,
        p.l,
        p.interaction_time,
        this.ts === null ? null : Math.round(p.interaction_time / this.ts),
        p.updates,
        p.wall,
        p.return,
      ]),
    );
    return csvText(["run", "l", "interaction_time", "samples", "updates", "wall", "return"], rows);
  }
}
