import type uPlot from "uplot";
import { el } from "./dom";

/** How a learning curve is drawn: smoothed or raw, on a linear or a symmetric-log return axis. */
export interface ViewOptions {
  /** EMA weight in [0, 1): 0 draws the raw curve only; otherwise the smoothed line over a faint raw one. */
  smoothing: number;
  /** A symmetric log (asinh) return axis: returns are negative, so a plain log scale cannot show them. */
  log: boolean;
}

const SMOOTHING_CHOICES = [0, 0.6, 0.8, 0.9, 0.95];

/** TensorBoard's smoothing: an exponential moving average, debiased so the first points are not pulled
 * towards zero; gaps (null) are kept as gaps. */
export function ema(values: (number | null)[], weight: number): (number | null)[] {
  if (weight <= 0) return values;
  let last = 0;
  let n = 0;
  return values.map((v) => {
    if (v === null || !Number.isFinite(v)) return null;
    last = last * weight + (1 - weight) * v;
    n += 1;
    return last / (1 - weight ** n);
  });
}

/** The return axis' scale for these options (uPlot's distr 4 is asinh: linear near 0, log beyond 1). */
export function returnScale(options: ViewOptions): uPlot.Scale {
  return options.log ? { distr: 4, asinh: 1 } : {};
}

/** The smoothing and log-scale controls above a chart; ``onChange`` gets the new options. ``name`` makes
 * the controls' ids unique on a page. */
export class ChartToolbar {
  readonly element: HTMLElement;
  readonly options: ViewOptions = { smoothing: 0, log: false };

  constructor(name: string, onChange: (options: ViewOptions) => void) {
    const smoothing = el("select", { id: `${name}-smoothing`, name: `${name}-smoothing` });
    for (const w of SMOOTHING_CHOICES)
      smoothing.append(el("option", { value: String(w) }, w === 0 ? "off" : `EMA ${String(w)}`));
    const log = el("input", { type: "checkbox", id: `${name}-log`, name: `${name}-log` });
    smoothing.onchange = () => {
      this.options.smoothing = Number(smoothing.value);
      onChange(this.options);
    };
    log.onchange = () => {
      this.options.log = log.checked;
      onChange(this.options);
    };
    this.element = el(
      "div",
      { class: "controls chart-toolbar" },
      el("label", {}, "smoothing ", smoothing),
      el("label", { class: "check" }, log, " log scale (symmetric)"),
    );
  }
}
