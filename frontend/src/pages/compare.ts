import { api, type CurvePoint, type Session } from "../api";
import { CurveChart } from "../components/curveChart";
import { MetricsChart } from "../components/metricsChart";
import { el, fmt } from "../components/dom";

function text(value: unknown): string {
  if (value === undefined || value === null) return "–";
  if (Array.isArray(value)) return value.join("×");
  if (typeof value === "number" || typeof value === "boolean" || typeof value === "string") return String(value);
  return JSON.stringify(value);
}

/** Several runs side by side (issue 19): their learning curves overlaid, and a table of what differs
 * between them — algorithm, plant, seed, source and every setting whose value is not the same in all. */
export async function comparePage(root: HTMLElement, query: URLSearchParams): Promise<() => void> {
  const ids = (query.get("ids") ?? "")
    .split(",")
    .map(Number)
    .filter((n) => Number.isInteger(n) && n > 0);
  root.append(el("h1", {}, `Compare runs ${ids.map((i) => `#${i}`).join(", ")}`));
  if (ids.length < 2) {
    root.append(el("p", { class: "empty" }, "Select two or more runs in the run table to compare them."));
    return () => undefined;
  }
  const sessions: Session[] = await Promise.all(ids.map((id) => api.session(id)));
  const curves: CurvePoint[][] = await Promise.all(ids.map((id) => api.curve(id)));
  const name = (s: Session): string => `#${s.id} ${s.algorithm} (seed ${s.seed})`;

  // everything a session's chart has: the x picker, log x, smoothing, symmetric log, the near-optimal line,
  // zoom, PNG and CSV, and its box's width (issue 29, point 3: a 1 352 px chart in a 900 px window)
  const box = el("div", { id: "compare-chart" });
  root.append(box);
  const plants = new Set(sessions.map((s) => s.plant));
  const plantInfo = plants.size === 1 ? (await api.plants()).find((p) => p.name === sessions[0].plant) : undefined;
  const simulated = sessions.every((s) => !s.source.startsWith("rig:"));
  const reference =
    plants.size === 1 && simulated
      ? ((await api.reference(sessions[0].plant).catch(() => null))?.mean_return ?? null)
      : null;
  const chart = new CurveChart(
    box,
    "average return over X0",
    reference === null ? null : "near-optimal (simulator, the paper's X0)",
    { name: "compare", ts: plantInfo?.ts ?? null, labels: sessions.map(name) },
  );
  curves.forEach((curve, i) => chart.add(curve, i));
  if (reference !== null) chart.setReference(reference);
  // each run's own learner series overlaid, one series at a time (a loss, a TD error, ε, …)
  const metrics = new MetricsChart(ids, sessions.map(name), plantInfo?.ts ?? null);
  root.append(metrics.element);
  await metrics.refresh();

  const all = new Set(sessions.flatMap((s) => Object.keys(s.config)));
  const fixed: [string, (s: Session) => unknown][] = [
    ["algorithm", (s) => s.algorithm],
    ["plant", (s) => s.plant],
    ["seed", (s) => s.seed],
    ["source", (s) => s.source],
  ];
  const rows: [string, unknown[]][] = [];
  for (const [label, get] of fixed) rows.push([label, sessions.map(get)]);
  for (const key of [...all].sort()) rows.push([key, sessions.map((s) => s.config[key])]);
  const differing = rows.filter(([, values]) => new Set(values.map(text)).size > 1);
  const same = rows.length - differing.length;
  root.append(
    el(
      "table",
      { id: "compare-diff" },
      el("caption", {}, `What differs (${differing.length}; ${same} the same in all)`),
      el("thead", {}, el("tr", {}, el("th", {}, "setting"), ...sessions.map((s) => el("th", {}, `#${s.id}`)))),
      el(
        "tbody",
        {},
        ...differing.map(([label, values]) =>
          el(
            "tr",
            { "data-field": label },
            el("th", { scope: "row" }, label),
            ...values.map((v) => el("td", {}, text(v))),
          ),
        ),
        el(
          "tr",
          { "data-field": "final return" },
          el("th", { scope: "row" }, "final return"),
          ...curves.map((c) => el("td", {}, fmt(c.length ? c[c.length - 1].return : null, 1))),
        ),
      ),
    ),
  );
  return () => {
    chart.close();
    metrics.close();
  };
}
