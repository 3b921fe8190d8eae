import { api, type TrajectorySummary } from "../../api";
import { lineChart } from "../../components/charts";
import { el } from "../../components/dom";

/** The latest trajectory's states, actions and rewards, and a rig's timing: of that trial and per trial. */
export class TrajectoryPanel {
  readonly element: HTMLElement;
  private readonly timing = el("div", { id: "rig-timing", class: "stats" });
  private readonly history = el("div", { id: "timing-history" });
  private readonly chart = el("div", { id: "trajectory" });
  private shown = 0;

  constructor(
    private readonly sessionId: number,
    private readonly plant: string,
  ) {
    this.element = el("div", {}, this.history, el("h3", {}, "Latest trajectory"), this.timing, this.chart);
  }

  async show(l: number): Promise<void> {
    if (l < this.shown) return;
    this.shown = l;
    const t = await api.trajectory(this.sessionId, l);
    if (l < this.shown) return; // a newer one was asked for while this one loaded
    if (t.timing) {
      void this.refreshHistory();
      const ms = (v: number | null | undefined) => (v === null || v === undefined ? "–" : `${v.toFixed(2)} ms`);
      this.timing.replaceChildren(
        el("span", {}, `rig timing, trial ${l}:`),
        el("span", {}, `latency p50 ${ms(t.timing.latency_ms_p50)}`),
        el("span", {}, `p99 ${ms(t.timing.latency_ms_p99)}`),
        el("span", {}, `max ${ms(t.timing.latency_ms_max)}`),
        el("span", {}, `jitter max ${ms(t.timing.jitter_ms_max)}`),
        el("span", { id: "missed-deadlines" }, `missed deadlines ${String(t.timing.missed_deadlines)}`),
        el(
          "span",
          { title: "samples for which the rig itself woke late" },
          `rig overruns ${String(t.timing.rig_overruns ?? 0)}`,
        ),
      );
    }
    const names = (await api.plants()).find((p) => p.name === this.plant)?.state.map((s) => s.name) ?? [];
    lineChart(this.chart, `trajectory ${l}${t.outcome ? ` (${t.outcome})` : ""}`, t.t.slice(0, -1), [
      ...names.map((n, d) => ({ label: n, values: t.states.slice(0, -1).map((s) => s[d]) })),
      { label: "u", values: t.actions.map((a) => a[0]) },
      { label: "r", values: t.rewards },
    ]);
  }

  /** The rig's timing over the whole session: one point per trial. */
  private async refreshHistory(): Promise<void> {
    const timed = (await api.trajectoryList(this.sessionId)).filter((t) => t.timing !== null);
    if (timed.length < 2) return;
    const value = (t: TrajectorySummary, key: string) => Number(t.timing?.[key] ?? 0);
    lineChart(
      this.history,
      "rig timing per trial",
      timed.map((t) => t.l),
      [
        { label: "latency p99 [ms]", values: timed.map((t) => value(t, "latency_ms_p99")) },
        { label: "missed deadlines", values: timed.map((t) => value(t, "missed_deadlines")) },
        { label: "rig overruns", values: timed.map((t) => value(t, "rig_overruns")) },
      ],
      { xLabel: "trial" },
    );
    this.history.dataset.trials = String(timed.length);
  }
}
