import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"];

export function color(i: number): string {
  return PALETTE[i % PALETTE.length];
}

/** A live learning curve: average return over X0 against interaction seconds, with the reference line. */
export class CurveChart {
  private readonly plot: uPlot;
  private xs: number[] = [];
  private ys: number[] = [];
  private reference: number | null = null;

  private readonly resize: ResizeObserver;

  /** ``referenceLabel`` names what the near-optimal line is measured from (issue 19, point 8). The chart
   * takes its box's width and follows it (point 7). */
  constructor(
    target: HTMLElement,
    title: string,
    private readonly referenceLabel: string | null = "near-optimal",
  ) {
    this.plot = new uPlot(
      {
        title,
        width: Math.max(320, target.clientWidth || 640),
        height: 300,
        scales: { x: { time: false } },
        axes: [{ label: "interaction time [s]" }, { label: "average return", size: 70 }],
        series: [
          { label: "interaction time [s]" },
          { label: "average return", stroke: color(0), width: 2, points: { show: true, size: 4 } },
          ...(referenceLabel === null
            ? []
            : [{ label: referenceLabel, stroke: "#888", dash: [6, 4], width: 1, points: { show: false } }]),
        ],
      },
      referenceLabel === null ? [[], []] : [[], [], []],
      target,
    );
    this.resize = new ResizeObserver(() => {
      const width = Math.max(320, target.clientWidth);
      if (Math.abs(width - this.plot.width) > 2) this.plot.setSize({ width, height: 300 });
    });
    this.resize.observe(target);
  }

  close(): void {
    this.resize.disconnect();
  }

  setReference(value: number | null): void {
    this.reference = value;
    this.redraw();
  }

  add(points: { interaction_time: number; return: number }[]): void {
    for (const p of points) {
      this.xs.push(p.interaction_time);
      this.ys.push(p.return);
    }
    this.redraw();
  }

  get length(): number {
    return this.xs.length;
  }

  private redraw(): void {
    if (this.referenceLabel === null) {
      this.plot.setData([this.xs, this.ys]);
      return;
    }
    const ref = this.xs.map(() => this.reference ?? null);
    this.plot.setData([this.xs, this.ys, ref] as uPlot.AlignedData);
  }
}

/** Series over time, one line each (a trajectory's states, actions, rewards). */
export function lineChart(
  target: HTMLElement,
  title: string,
  t: number[],
  series: { label: string; values: number[] }[],
  { width = 640, xLabel = "t [s]" }: { width?: number; xLabel?: string } = {},
): uPlot {
  target.replaceChildren();
  return new uPlot(
    {
      title,
      width,
      height: 180,
      scales: { x: { time: false } },
      axes: [{ label: xLabel }, { size: 60 }],
      series: [{}, ...series.map((s, i) => ({ label: s.label, stroke: color(i), width: 1.5 }))],
    },
    [t, ...series.map((s) => s.values)] as uPlot.AlignedData,
    target,
  );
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

/** The paper's Fig. 4 form: mean (thick), min/max (thin) and a shaded 95% CI band per algorithm. */
export function bandChart(target: HTMLElement, bands: BandSeries[], reference: number | null, width = 760): uPlot {
  target.replaceChildren();
  const xs = Array.from(new Set(bands.flatMap((b) => b.time))).sort((a, b) => a - b);
  const at = (b: BandSeries, values: number[]) =>
    xs.map((x) => {
      const i = b.time.indexOf(x);
      return i >= 0 ? values[i] : null;
    });
  const series: uPlot.Series[] = [{}];
  const data: (number | null)[][] = [xs];
  const uBands: uPlot.Band[] = [];
  bands.forEach((b, i) => {
    const c = color(i);
    const base = series.length;
    series.push({ label: `${b.label} mean`, stroke: c, width: 2.5 });
    series.push({ label: `${b.label} min`, stroke: c, width: 0.8, dash: [2, 3] });
    series.push({ label: `${b.label} max`, stroke: c, width: 0.8, dash: [2, 3] });
    series.push({ label: `${b.label} CI high`, stroke: "transparent", width: 0 });
    series.push({ label: `${b.label} CI low`, stroke: "transparent", width: 0 });
    data.push(at(b, b.mean), at(b, b.min), at(b, b.max), at(b, b.ciHigh), at(b, b.ciLow));
    uBands.push({ series: [base + 3, base + 4], fill: `${c}33` });
    for (const [r, run] of (b.runs ?? []).entries()) {
      series.push({ label: `${b.label} run ${r + 1}`, stroke: `${c}88`, width: 0.6 });
      data.push(
        xs.map((x) => {
          const i = run.time.indexOf(x);
          return i >= 0 ? run.values[i] : null;
        }),
      );
    }
  });
  if (reference !== null) {
    series.push({ label: "near-optimal", stroke: "#888", dash: [6, 4], width: 1 });
    data.push(xs.map(() => reference));
  }
  return new uPlot(
    {
      width,
      height: 360,
      scales: { x: { time: false } },
      axes: [{ label: "interaction time [s]" }, { label: "average return", size: 70 }],
      series,
      bands: uBands,
    },
    data as uPlot.AlignedData,
    target,
  );
}
