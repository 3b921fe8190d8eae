import uPlot from "uplot";

import { api, type CurvePoint, type Session } from "../api";
import { color } from "../components/charts";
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

  // the curves on one time axis: every run's evaluation times, each run null where it was not evaluated
  const times = [...new Set(curves.flatMap((c) => c.map((p) => p.interaction_time)))].sort((a, b) => a - b);
  const data: (number | null)[][] = [times];
  for (const curve of curves) {
    const at = new Map(curve.map((p) => [p.interaction_time, p.return]));
    data.push(times.map((t) => at.get(t) ?? null));
  }
  const box = el("div", { id: "compare-chart" });
  root.append(box);
  const plot = new uPlot(
    {
      title: "average return over X0",
      width: Math.max(480, root.clientWidth - 40),
      height: 320,
      scales: { x: { time: false } },
      axes: [{ label: "interaction time [s]" }, { label: "average return", size: 70 }],
      series: [
        { label: "interaction time [s]" },
        ...sessions.map((s, i) => ({ label: name(s), stroke: color(i), width: 2, spanGaps: true })),
      ],
    },
    data as uPlot.AlignedData,
    box,
  );
  box.dataset.series = String(sessions.length);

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
  return () => plot.destroy();
}
