import { api, type CurvePoint, type Metrics } from "../api";
import { CurveChart } from "./curveChart";
import { el } from "./dom";

/** The series a learner reports first where it has them (its loss or TD error), then the rest by name. */
const FIRST = ["loss", "td_error", "mean_abs_td", "critic_loss", "actor_loss"];

function points(metrics: Metrics, name: string): CurvePoint[] {
  const s = metrics.series[name];
  if (s === undefined) return [];
  return s.l.map((l, i) => ({ l, interaction_time: s.interaction_time[i] ?? 0, return: s.value[i] }));
}

/** A learner's own series (every scalar its stages reported: loss or TD error, updates, ε, replay size, a
 * stage's seconds) for one run or several overlaid, one series at a time by a picker, on the curve chart
 * (any x, smoothing, log axes, zoom, PNG and CSV). */
export class MetricsChart {
  readonly element = el("section", { class: "panel wide metrics-panel", id: "metrics" });
  private chart: CurveChart | null = null;
  private readonly pick = el("select", { id: "metric-name", "aria-label": "series" });
  private readonly box = el("div", { id: "metrics-chart" });
  private readonly note = el("p", { class: "note", id: "metrics-note" });
  private shown = "";
  private data: Metrics[] = [];
  private pending = false;
  /** Points drawn of each run's shown series (a refresh adds only the new ones: the zoom survives). */
  private drawn: number[] = [];

  constructor(
    private readonly ids: number[],
    private readonly labels: string[],
    private readonly ts: number | null,
  ) {
    this.element.append(el("h2", {}, "Learner metrics"), el("label", {}, "series ", this.pick), this.note, this.box);
    this.pick.onchange = () => this.draw(this.pick.value);
  }

  /** Read every run's series again and redraw (at most one read in flight). */
  async refresh(): Promise<void> {
    if (this.pending) return;
    this.pending = true;
    try {
      this.data = await Promise.all(this.ids.map((id) => api.metrics(id)));
    } catch (error) {
      this.note.textContent = `Learner metrics could not be read: ${String(error)}`;
      return;
    } finally {
      this.pending = false;
    }
    const names = [...new Set(this.data.flatMap((m) => m.names))];
    names.sort((a, b) => {
      const ra = FIRST.indexOf(a) < 0 ? FIRST.length : FIRST.indexOf(a);
      const rb = FIRST.indexOf(b) < 0 ? FIRST.length : FIRST.indexOf(b);
      return ra - rb || a.localeCompare(b);
    });
    const have = [...this.pick.options].map((o) => o.value);
    if (have.join() !== names.join()) this.pick.replaceChildren(...names.map((n) => el("option", { value: n }, n)));
    this.element.dataset.names = names.join(",");
    if (names.length === 0) {
      this.note.textContent = "No learner metrics yet: they come with each learning stage.";
      return;
    }
    this.note.textContent = "";
    this.draw(names.includes(this.shown) ? this.shown : names[0]);
  }

  private draw(name: string): void {
    this.pick.value = name;
    if (this.chart === null || name !== this.shown) {
      this.chart?.close();
      this.box.replaceChildren();
      this.chart = new CurveChart(this.box, name, null, {
        name: "metric",
        ts: this.ts,
        labels: this.labels,
        yLabel: name,
      });
      this.shown = name;
      this.data.forEach((m, i) => this.chart?.add(points(m, name), i));
    } else {
      // the same series: only the points it did not have yet
      this.data.forEach((m, i) => {
        const all = points(m, name);
        this.chart?.add(all.slice(this.drawn[i] ?? 0), i);
      });
    }
    this.drawn = this.data.map((m) => points(m, name).length);
    this.box.dataset.metric = name;
    this.box.dataset.metricPoints = String(this.drawn.reduce((a, b) => a + b, 0));
  }

  close(): void {
    this.chart?.close();
  }
}
