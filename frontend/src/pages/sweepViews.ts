import type { Sweep } from "../api";
import { el, fmt } from "../components/dom";

const SVG = "http://www.w3.org/2000/svg";

/** An SVG element with its attributes (and text). */
export function svg<K extends keyof SVGElementTagNameMap>(
  tag: K,
  attrs: Record<string, string | number>,
  text?: string,
): SVGElementTagNameMap[K] {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (text !== undefined) node.textContent = text;
  return node;
}

/** Viridis at nine stops (dark blue, worst → yellow, best): ordered in lightness and readable with any
 * colour vision (the red-to-green scale was not). */
const VIRIDIS = ["#440154", "#472d7b", "#3b528b", "#2c728e", "#21918c", "#28ae80", "#5ec962", "#addc30", "#fde725"];

export function colour(t: number): string {
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const mix = (a: string, b: string, f: number) =>
    Math.round(parseInt(a, 16) * (1 - f) + parseInt(b, 16) * f)
      .toString(16)
      .padStart(2, "0");
  const [a, b] = [VIRIDIS[i], VIRIDIS[i + 1]];
  const f = x - i;
  return `#${mix(a.slice(1, 3), b.slice(1, 3), f)}${mix(a.slice(3, 5), b.slice(3, 5), f)}${mix(a.slice(5, 7), b.slice(5, 7), f)}`;
}

/** Every measured point as a line across one axis per swept setting and a last one for the metric, coloured
 * by its score (best yellow): which settings the good points share shows as bundles. */
export function parallelCoordinates(sweep: Sweep, names: string[]): SVGSVGElement {
  const points = sweep.points.filter((p) => p.score.value !== null);
  const axes = [...names, "score"];
  const gap = 150;
  const top = 30;
  const h = 220;
  const width = 80 + gap * (axes.length - 1) + 80;
  const root = svg("svg", { width, height: top + h + 40, role: "img", id: "sweep-parallel" });
  root.append(svg("title", {}, `the sweep's points across ${names.join(", ")} and the score`));
  const values = points.map((p) => p.score.value ?? 0);
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const good = (v: number) => {
    const t = hi === lo ? 0.5 : (v - lo) / (hi - lo);
    return sweep.metric === "time_to_5" ? 1 - t : t;
  };
  // each setting's values in their own order, spread over the axis; the score on a linear axis
  const positions = names.map((n) => {
    const seen = [...new Set(sweep.points.map((p) => p.params[n]))];
    const numeric = seen.every((v) => typeof v === "number");
    const sorted = numeric ? seen.sort((a, b) => a - b) : seen.map(String).sort();
    return { labels: sorted.map(String), at: (v: unknown) => sorted.map(String).indexOf(String(v)) };
  });
  const y = (axis: number, p: (typeof points)[number]): number => {
    if (axis === names.length) return top + h * (1 - good(p.score.value ?? 0));
    const { labels, at } = positions[axis];
    return (
      top + (labels.length === 1 ? h / 2 : (h * (labels.length - 1 - at(p.params[names[axis]]))) / (labels.length - 1))
    );
  };
  const ordered = [...points].sort((a, b) => good(a.score.value ?? 0) - good(b.score.value ?? 0)); // best on top
  for (const p of ordered) {
    const d = axes.map((_, i) => `${i === 0 ? "M" : "L"}${80 + gap * i},${y(i, p)}`).join(" ");
    const line = svg("path", {
      d,
      fill: "none",
      stroke: colour(good(p.score.value ?? 0)),
      "stroke-width": 2,
      "data-point": p.index,
      class: "parallel-line",
    });
    line.append(
      svg("title", {}, `${names.map((n) => `${n} = ${String(p.params[n])}`).join(", ")}: ${fmt(p.score.value, 1)}`),
    );
    root.append(line);
  }
  axes.forEach((name, i) => {
    const x = 80 + gap * i;
    root.append(
      svg("line", { x1: x, y1: top, x2: x, y2: top + h, stroke: "#555" }),
      svg("text", { x, y: top + h + 24, "text-anchor": "middle", "font-weight": 600 }, name),
    );
    if (i < names.length) {
      const { labels } = positions[i];
      labels.forEach((label, k) =>
        root.append(
          svg(
            "text",
            {
              x: x - 6,
              y: top + (labels.length === 1 ? h / 2 : (h * (labels.length - 1 - k)) / (labels.length - 1)) + 4,
              "text-anchor": "end",
              "font-size": 11,
            },
            label,
          ),
        ),
      );
    } else {
      const best = sweep.metric === "time_to_5" ? lo : hi;
      const worst = sweep.metric === "time_to_5" ? hi : lo;
      root.append(
        svg("text", { x: x + 6, y: top + 4, "font-size": 11 }, `best ${fmt(best, 1)}`),
        svg("text", { x: x + 6, y: top + h + 4, "font-size": 11 }, `worst ${fmt(worst, 1)}`),
      );
    }
  });
  return root;
}

/** The server's estimate of how much each setting matters (an extra-trees fit of the scores), as bars. */
export function importanceList(sweep: Sweep): HTMLElement {
  const shares = sweep.importance;
  if (!shares)
    return el(
      "p",
      { id: "sweep-importance", class: "caption" },
      "Setting importance: not estimated yet (it needs two swept settings and four measured points).",
    );
  const rows = Object.entries(shares).sort((a, b) => b[1] - a[1]);
  return el(
    "div",
    { id: "sweep-importance" },
    el("p", { class: "caption" }, "Setting importance (share of the score's variation an extra-trees fit explains):"),
    el(
      "ul",
      { class: "importance" },
      ...rows.map(([name, share]) => {
        const bar = el("span", { class: "bar" });
        bar.style.width = `${Math.round(200 * share)}px`;
        return el(
          "li",
          { "data-setting": name, "data-share": share.toFixed(3) },
          `${name} `,
          bar,
          ` ${(100 * share).toFixed(0)}%`,
        );
      }),
    ),
  );
}
