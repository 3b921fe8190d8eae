import { api, type Experiment, type ExperimentCurves, type Session } from "../api";
import { bandChart } from "../components/charts";
import { BulkControls } from "../components/bulkControls";
import { ChartToolbar } from "../components/chartView";
import { el, fmt } from "../components/dom";
import { LiveStream } from "../components/stream";

function timeToThreshold(time: number[], mean: number[], threshold: number): number | null {
  for (let i = 0; i < mean.length; i++) if (mean[i] >= threshold) return time[i];
  return null;
}

/** How far below near-optimal a final mean return lies, in % of |near-optimal|, with its 95% CI. */
function gapText(
  ref: number | null,
  mean: number | null | undefined,
  low: number | null | undefined,
  high: number | null | undefined,
): string {
  if (ref === null || mean === undefined || mean === null) return "–";
  const gap = (v: number) => `${((100 * (ref - v)) / Math.abs(ref)).toFixed(1)}%`;
  // one run has no CI (its bounds come as null: read as 0 they showed "[−100.0%, −100.0%]", issue 29)
  if (low === null || low === undefined || high === null || high === undefined) return `${gap(mean)} (one run: no CI)`;
  // the CI of the gap runs the other way: the return's upper bound is the gap's lower one
  return `${gap(mean)} [${gap(high)}, ${gap(low)}]`;
}

/** Every experiment, newest first: what it compares, how far its runs are, a link to each. */
export async function experimentsPage(root: HTMLElement): Promise<() => void> {
  const experiments = await api.experiments();
  const body = el("tbody");
  root.append(
    el("h1", {}, "Experiments"),
    el(
      "table",
      { id: "experiments-table" },
      el(
        "thead",
        {},
        el(
          "tr",
          {},
          ...["experiment", "name", "plant", "algorithms", "runs each", "finished", "created"].map((h) =>
            el("th", {}, h),
          ),
        ),
      ),
      body,
    ),
  );
  if (experiments.length === 0)
    body.append(el("tr", {}, el("td", { colspan: "7" }, "No experiments yet: create one under New experiment.")));
  for (const e of experiments) {
    body.append(
      el(
        "tr",
        { "data-experiment": String(e.id) },
        el("td", {}, el("a", { href: `#/experiment/${e.id}` }, `#${e.id}`)),
        el("td", {}, e.name),
        el("td", {}, e.plant),
        el("td", {}, e.algorithms.join(", ")),
        el("td", {}, String(e.runs)),
        el("td", {}, `${e.statuses.finished ?? 0}/${e.sessions}`),
        el("td", {}, new Date(e.created_at * 1000).toLocaleString()),
      ),
    );
  }
  return () => undefined;
}

/** The runs of an experiment, each linking to its session page. */
function runsTable(sessions: Session[], finals: Map<number, number>): HTMLTableElement {
  return el(
    "table",
    { id: "experiment-runs" },
    el("caption", {}, "Runs"),
    el(
      "thead",
      {},
      el("tr", {}, ...["session", "algorithm", "seed", "source", "status", "final return"].map((h) => el("th", {}, h))),
    ),
    el(
      "tbody",
      {},
      ...sessions.map((s) =>
        el(
          "tr",
          { "data-session": String(s.id) },
          el("td", {}, el("a", { href: `#/session/${s.id}` }, `#${s.id}`)),
          el("td", {}, s.algorithm),
          el("td", {}, String(s.seed)),
          el("td", {}, s.source),
          el("td", { class: `status ${s.status}` }, s.status),
          el("td", {}, fmt(finals.get(s.id) ?? s.progress.latest_return, 1)),
        ),
      ),
    ),
  );
}

export async function experimentPage(root: HTMLElement, id: number): Promise<() => void> {
  const exp: Experiment = await api.experiment(id);
  const chartBox = el("div", { id: "experiment-chart" });
  const table = el("tbody");
  const statusLine = el("p", { id: "experiment-status" });
  const perRun = el("input", { type: "checkbox", id: "per-run" });
  const csv = el("a", { href: `/api/experiments/${id}/export`, id: "experiment-csv" }, "all runs as CSV");
  const reference = await api.reference(exp.plant).catch(() => null);
  const runs = el("div", { id: "experiment-runs-box" });
  const toolbar = new ChartToolbar("experiment", () => void redraw());
  root.append(
    el("h1", {}, `Experiment #${id}: ${exp.name}`),
    el("p", {}, `${exp.plant} · ${exp.algorithms.join(", ")} · ${exp.runs} runs each`),
    statusLine,
    new BulkControls(
      (action) => api.experimentAction(id, action),
      `experiment #${id}`,
      () => void redraw(),
    ).element,
    el("div", { class: "toolbar" }, el("label", {}, perRun, " per-run lines"), toolbar.element, csv),
    chartBox,
    el(
      "table",
      { id: "experiment-table" },
      el(
        "thead",
        {},
        el(
          "tr",
          {},
          ...[
            "algorithm",
            "runs",
            "final mean return",
            "final min",
            "final max",
            "final gap to near-optimal [95% CI]",
            "time to within 5% of near-optimal [s]",
            "CSV",
          ].map((h) => el("th", {}, h)),
        ),
      ),
      table,
    ),
    runs,
  );
  let pending = false;
  let again = false;
  const redraw = async (): Promise<void> => {
    if (pending) {
      again = true; // an event came in while drawing: draw once more after this one
      return;
    }
    pending = true;
    try {
      const curves: ExperimentCurves = await api.experimentCurves(id, perRun.checked);
      const ref = reference?.mean_return ?? null;
      const bands = Object.entries(curves.algorithms)
        .filter(([, b]) => b.time.length > 0)
        .map(([label, b]) => ({
          label,
          time: b.time,
          mean: b.mean,
          min: b.min,
          max: b.max,
          ciLow: b.ci_low,
          ciHigh: b.ci_high,
          runs: (b.per_run ?? []).map((r) => ({
            time: r.curve.map((p) => p.interaction_time),
            values: r.curve.map((p) => p.return),
          })),
        }));
      if (bands.length > 0) bandChart(chartBox, bands, ref, toolbar.options);
      else
        chartBox.replaceChildren(
          el("p", { class: "empty" }, "No evaluations yet: the curves appear as the runs evaluate."),
        );
      chartBox.dataset.bands = String(bands.length);
      chartBox.dataset.runs = String(bands.reduce((n, b) => n + (b.runs?.length ?? 0), 0));
      const sessions = (await api.experiment(id)).sessions;
      table.replaceChildren(
        ...Object.entries(curves.algorithms).map(([alg, b]) => {
          const last = b.mean.length - 1;
          const threshold = ref === null ? null : ref - 0.05 * Math.abs(ref);
          const ttt = threshold === null ? null : timeToThreshold(b.time, b.mean, threshold);
          return el(
            "tr",
            { "data-algorithm": alg },
            el("td", {}, alg),
            el("td", {}, String(b.runs)),
            el("td", {}, fmt(b.mean[last], 1)),
            el("td", {}, fmt(b.min[last], 1)),
            el("td", {}, fmt(b.max[last], 1)),
            el("td", { class: "gap" }, gapText(ref, b.mean[last], b.ci_low[last], b.ci_high[last])),
            el("td", {}, ttt === null ? "not reached" : fmt(ttt, 1)),
            el(
              "td",
              {},
              el(
                "a",
                { href: `/api/experiments/${id}/export?algorithm=${encodeURIComponent(alg)}` },
                `all ${String(b.runs)} runs`,
              ),
            ),
          );
        }),
      );
      const finals = new Map<number, number>();
      for (const band of Object.values(curves.algorithms))
        for (const run of band.per_run ?? [])
          if (run.curve.length) finals.set(run.session, run.curve[run.curve.length - 1].return);
      runs.replaceChildren(runsTable(sessions, finals));
      const done = sessions.filter((s) => ["finished", "stopped", "failed"].includes(s.status)).length;
      statusLine.textContent = `${done}/${sessions.length} sessions done`;
    } finally {
      pending = false;
      if (again) {
        again = false;
        void redraw();
      }
    }
  };
  perRun.onchange = () => void redraw();
  await redraw();
  const stream = new LiveStream(`/api/experiments/${id}/stream`, (msg) => {
    if (msg.type === "evaluation" || msg.type === "status") void redraw();
  });
  return () => stream.close();
}
