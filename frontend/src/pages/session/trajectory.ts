import { api, type PlantSummary, type TrajectorySummary } from "../../api";
import { lineChart } from "../../components/charts";
import { el } from "../../components/dom";

/** The latest trajectory's (or any stored one's) states, actions and rewards, and a rig's timing: of that
 * trial and per trial. */
export class TrajectoryPanel {
  readonly element: HTMLElement;
  private readonly timing = el("div", { id: "rig-timing", class: "stats" });
  private readonly states = el("div", { class: "panel", id: "trajectory-states" });
  private readonly actions = el("div", { class: "panel", id: "trajectory-actions" });
  private readonly rewards = el("div", { class: "panel", id: "trajectory-rewards" });
  private readonly chart = el("div", { id: "trajectory" }, this.states, this.actions, this.rewards);
  private readonly latency = el("div", { class: "panel", id: "timing-latency" });
  private readonly counts = el("div", { class: "panel", id: "timing-counts" });
  private readonly history = el("div", { id: "timing-history" }, this.latency, this.counts);
  private shown = 0;
  private wanted = 0;
  private timer: number | undefined;
  private plantInfo: Promise<PlantSummary | undefined> | undefined;

  /** The trajectory shown: the latest (followed as trajectories end) unless the user opens another. */
  private readonly pick = el("input", {
    id: "trajectory-l",
    type: "number",
    min: "1",
    step: "1",
    size: "6",
    "aria-label": "trajectory to show",
  });
  private readonly follow = el("input", { type: "checkbox", id: "trajectory-follow", checked: "" });
  private readonly heading = el("h3", {}, "Latest trajectory");

  constructor(
    private readonly sessionId: number,
    private readonly plant: string,
  ) {
    this.pick.onchange = () => {
      const l = Number(this.pick.value);
      if (!Number.isInteger(l) || l < 1) return;
      this.follow.checked = false;
      void this.draw(l, true);
    };
    this.follow.onchange = () => {
      if (this.follow.checked) void this.draw(this.wanted, true);
    };
    this.element = el(
      "div",
      {},
      this.history,
      this.heading,
      el(
        "div",
        { class: "controls" },
        el("label", {}, "trajectory ", this.pick),
        el("label", { class: "check" }, this.follow, " follow the latest"),
      ),
      this.timing,
      this.chart,
    );
    this.history.hidden = true;
  }

  /** Show trajectory l soon: at most twice a second, the newest asked for (a fast session ends several
   * trajectories a second, and three panels rebuilt for each kept the page's main thread busy); not while
   * the user looks at one they opened. */
  show(l: number): void {
    this.wanted = Math.max(this.wanted, l);
    this.pick.max = String(this.wanted);
    if (!this.follow.checked) return;
    if (this.timer !== undefined) return;
    this.timer = window.setTimeout(
      () => {
        this.timer = undefined;
        void this.draw(this.wanted);
      },
      this.shown === 0 ? 0 : 500,
    );
  }

  close(): void {
    window.clearTimeout(this.timer);
  }

  private async draw(l: number, opened = false): Promise<void> {
    if (l < this.shown && !opened) return;
    this.shown = l;
    let t: Awaited<ReturnType<typeof api.trajectory>>;
    try {
      t = await api.trajectory(this.sessionId, l);
    } catch (error) {
      this.chart.dataset.error = String(error);
      this.timing.replaceChildren(el("span", { class: "error" }, `trajectory ${String(l)}: ${String(error)}`));
      return;
    }
    if (l !== this.shown) return; // another one was asked for while this one loaded
    delete this.chart.dataset.error;
    this.pick.value = String(l);
    this.heading.textContent = this.follow.checked ? "Latest trajectory" : `Trajectory ${String(l)}`;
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
        el(
          "span",
          { title: "actions that reached the rig after its next sample (the rig's own count)" },
          `late actions ${String(t.timing.late_actions ?? "–")}`,
        ),
        brokenTransitions(t.broken),
      );
    }
    this.plantInfo ??= api.plants().then((all) => all.find((p) => p.name === this.plant));
    const plant = await this.plantInfo;
    const t0 = t.t.slice(0, -1);
    const title = `trajectory ${String(l)}${t.outcome ? ` (${t.outcome})` : ""}`;
    // one panel per quantity, each axis in its unit (issue 19, point 8)
    lineChart(
      this.states,
      `${title}: states`,
      t0,
      (plant?.state ?? []).map((s, d) => ({
        label: s.name,
        unit: s.unit,
        values: t.states.slice(0, -1).map((x) => x[d]),
      })),
    );
    const actions = plant?.action ?? [{ name: "u", unit: "" }];
    lineChart(
      this.actions,
      "actions",
      t0,
      actions.map((a, c) => ({ label: a.name, unit: a.unit, values: t.actions.map((u) => u[c]) })),
      { colourOffset: 3 },
    );
    lineChart(this.rewards, "reward", t0, [{ label: "r", unit: "reward", values: t.rewards }], { colourOffset: 5 });
    this.chart.dataset.l = String(l);
  }

  /** The rig's timing over the whole session: one point per trial. */
  private async refreshHistory(): Promise<void> {
    const timed = (await api.trajectoryList(this.sessionId)).filter((t) => t.timing !== null);
    if (timed.length < 2) return;
    const value = (t: TrajectorySummary, key: string) => Number(t.timing?.[key] ?? 0);
    const trials = timed.map((t) => t.l);
    // milliseconds and counts in panels of their own, each axis labelled (issue 19, point 8)
    lineChart(
      this.latency,
      "rig latency per trial",
      trials,
      [
        { label: "latency p50", unit: "ms", values: timed.map((t) => value(t, "latency_ms_p50")) },
        { label: "latency p99", unit: "ms", values: timed.map((t) => value(t, "latency_ms_p99")) },
      ],
      { xLabel: "trial" },
    );
    lineChart(
      this.counts,
      "missed deadlines and rig overruns per trial",
      trials,
      [
        { label: "missed deadlines", unit: "samples", values: timed.map((t) => value(t, "missed_deadlines")) },
        { label: "rig overruns", unit: "samples", values: timed.map((t) => value(t, "rig_overruns")) },
      ],
      { xLabel: "trial", colourOffset: 2 },
    );
    this.history.hidden = false;
    this.history.dataset.trials = String(timed.length);
  }
}

/** Each transition of the trial that was not one sampling period (kept out of replay), by its sample τ. */
function brokenTransitions(broken: boolean[] | null): HTMLElement {
  const taus = (broken ?? []).flatMap((b, tau) => (b ? [tau] : []));
  const shown = taus.slice(0, 20).join(", ");
  return el(
    "span",
    {
      id: "broken-transitions",
      title: "transitions that were not one sampling period (a state missed, the rig's period off): not replayed",
      "data-count": String(taus.length),
    },
    taus.length === 0
      ? "broken transitions 0"
      : `broken transitions ${String(taus.length)}: τ ${shown}${taus.length > 20 ? ", …" : ""}`,
  );
}
