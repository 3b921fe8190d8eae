import { api, type Hyperparameter, type Session } from "../../api";
import { el } from "../../components/dom";

function shown(value: unknown): string {
  if (value === null || value === undefined) return "paper's";
  if (Array.isArray(value)) return value.join(" × ");
  if (typeof value === "number" || typeof value === "boolean" || typeof value === "string") return String(value);
  return JSON.stringify(value);
}

function same(a: unknown, b: unknown): boolean {
  return JSON.stringify(a) === JSON.stringify(b);
}

/** What a session runs with: its seed and source, and every resolved hyperparameter beside the paper's
 * default for the plant, the ones that differ marked (issue 19, point 2). */
export class ConfigPanel {
  // closed: the summary names what differs from the paper; the whole table (30 rows) is one click away
  readonly element = el("details", { id: "session-config" });

  constructor(private readonly session: Session) {}

  async load(): Promise<void> {
    const s = this.session;
    const algorithms = await api.algorithms().catch(() => []);
    const fields: Hyperparameter[] = algorithms.find((a) => a.name === s.algorithm)?.hyperparameters[s.plant] ?? [];
    const defaults = new Map(fields.map((f) => [f.name, f]));
    const rows = Object.entries(s.config)
      .filter(([name]) => name !== "rig")
      .map(([name, value]) => {
        const field = defaults.get(name);
        const differs = field !== undefined && !same(field.default, value);
        return el(
          "tr",
          { "data-field": name, ...(differs ? { class: "differs" } : {}) },
          el("th", { scope: "row", title: field?.doc ?? "" }, name),
          el("td", {}, shown(value)),
          el("td", {}, field === undefined ? "" : shown(field.default)),
        );
      });
    const changed = Object.entries(s.config).filter(([name, value]) => {
      const field = defaults.get(name);
      return name !== "rig" && field !== undefined && !same(field.default, value);
    });
    const listed = changed.map(([name, value]) => `${name} ${shown(value)} (${shown(defaults.get(name)?.default)})`);
    this.element.replaceChildren(
      el(
        "summary",
        {},
        `Configuration: seed ${s.seed}, ${s.source}, ${changed.length} setting(s) not the paper's` +
          (listed.length > 0 ? `: ${listed.join(", ")}` : ""),
      ),
      el(
        "table",
        { class: "config" },
        el(
          "thead",
          {},
          el("tr", {}, el("th", {}, "setting"), el("th", {}, "this run"), el("th", {}, "paper's default")),
        ),
        el("tbody", {}, ...rows),
      ),
    );
  }
}
