import { api, type SessionGroup } from "../../api";
import { el, fmtReturn } from "../../components/dom";
import { settingText } from "./row";

/** What the run table groups by: its columns that repeat, and tags (a run is in each of its tags' groups);
 * a picked setting column is offered as ``setting.<name>``. */
export const GROUP_KEYS = ["plant", "algorithm", "status", "source", "experiment", "tag"];

/** How a group narrows the table when the user opens it: a filter the page has, or a search word. */
export type Narrow = { filter: "plant" | "algorithm" | "status" | "experiment"; value: string } | { search: string };

function narrowing(by: string, value: unknown): Narrow | null {
  if (value === null || value === undefined) return null;
  const text = settingText(value);
  if (by === "plant" || by === "algorithm" || by === "status" || by === "experiment") {
    return { filter: by, value: text };
  }
  if (by.startsWith("setting.")) {
    // booleans are stored as 1 and 0, and a search word matches what is stored
    const stored = typeof value === "boolean" ? String(Number(value)) : text;
    return /\s/.test(stored) ? null : { search: `${by.slice(8)}=${stored}` };
  }
  return /\s/.test(text) ? null : { search: text };
}

/** The groups of the runs the table's filters keep, each with its runs by status and the mean (± sd) of
 * their latest and best returns; "show" narrows the table to a group. */
export class GroupsPanel {
  readonly element = el("table", { id: "run-groups", class: "groups" });
  private readonly caption = el("caption");

  constructor(private readonly open: (narrow: Narrow) => void) {
    this.element.hidden = true;
  }

  async show(by: string, filters: Record<string, string>): Promise<void> {
    if (!by) {
      this.element.hidden = true;
      this.element.replaceChildren();
      return;
    }
    const answer = await api.sessionGroups({ ...filters, by });
    this.caption.textContent =
      `${answer.total.toLocaleString("en-US")} runs by ${by.replace(/^setting\./, "")}` +
      ` (${answer.groups.length} group${answer.groups.length === 1 ? "" : "s"}; means over runs with an evaluation)`;
    const head = el(
      "tr",
      {},
      ...["group", "runs", "statuses", "latest return, mean ± sd", "best return, mean", ""].map((h) =>
        el("th", { scope: "col" }, h),
      ),
    );
    this.element.replaceChildren(
      this.caption,
      el("thead", {}, head),
      el("tbody", {}, ...answer.groups.map((g) => this.row(by, g))),
    );
    this.element.dataset.by = by;
    this.element.hidden = false;
  }

  private row(by: string, g: SessionGroup): HTMLTableRowElement {
    const label = g.value === null ? `(no ${by === "tag" ? "tag" : "value"})` : settingText(g.value);
    const statuses = Object.entries(g.statuses)
      .map(([status, n]) => `${n} ${status}`)
      .join(", ");
    const latest =
      g.latest_mean === null
        ? "–"
        : `${fmtReturn(g.latest_mean)}${g.latest_sd === null ? "" : ` ± ${fmtReturn(g.latest_sd)}`}`;
    const narrow = narrowing(by, g.value);
    const open = el("button", { class: "open-group" }, "show");
    open.setAttribute("aria-label", `show the runs of ${label}`);
    if (narrow) open.onclick = () => this.open(narrow);
    else open.disabled = true;
    return el(
      "tr",
      { "data-group": label },
      el("th", { scope: "row" }, label),
      el("td", { class: "runs" }, String(g.runs)),
      el("td", {}, statuses),
      el("td", { class: "latest-mean", "data-value": String(g.latest_mean ?? "") }, `${latest} (n = ${g.evaluated})`),
      el("td", {}, fmtReturn(g.best_mean)),
      el("td", {}, open),
    );
  }
}
