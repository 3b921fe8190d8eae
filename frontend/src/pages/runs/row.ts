import { placementText, type Session } from "../../api";
import { SessionControls } from "../../components/controls";
import { el, fmt, fmtReturn } from "../../components/dom";

/** A column of the run table: what it shows and how it orders (the server sorts by the same ``key``). */
export interface Column {
  key: string;
  label: string;
  value: (s: Session) => number | string | null;
}

/** The fixed columns; the picked settings follow them, each a ``setting.<name>`` column of its own. */
export const COLUMNS: Column[] = [
  { key: "id", label: "id", value: (s) => s.id },
  { key: "name", label: "name · tags", value: (s) => s.name },
  { key: "plant", label: "plant", value: (s) => s.plant },
  { key: "algorithm", label: "algorithm", value: (s) => s.algorithm },
  { key: "source", label: "source", value: (s) => s.source },
  { key: "seed", label: "seed", value: (s) => s.seed },
  { key: "status", label: "status", value: (s) => s.status },
  {
    key: "progress",
    label: "progress",
    value: (s) => s.progress.trajectories / Math.max(1, s.progress.total_trajectories),
  },
  { key: "latest", label: "latest return", value: (s) => s.progress.latest_return },
  { key: "best", label: "best return", value: (s) => s.progress.best_return },
  { key: "duration", label: "duration [s]", value: (s) => duration(s) },
  { key: "created", label: "created", value: (s) => s.created_at },
  { key: "experiment", label: "sweep · experiment", value: (s) => s.experiment_id },
];

export function settingColumn(name: string): Column {
  return {
    key: `setting.${name}`,
    label: name,
    value: (s) => {
      const v = s.config[name];
      if (v === undefined || v === null) return null;
      return typeof v === "number" ? v : settingText(v);
    },
  };
}

/** "20:45" today, "Dec 18 20:45" before (the full date and time in the cell's title). */
function created(at: number): string {
  const date = new Date(at * 1000);
  const time = date.toLocaleTimeString("en-GB", { hour: "2-digit", minute: "2-digit" });
  if (date.toDateString() === new Date().toDateString()) return time;
  return `${date.toLocaleDateString("en-US", { month: "short", day: "numeric" })} ${time}`;
}

/** Seconds from its start to its end, or to now while it runs; none while it is paused or interrupted
 * (issue 29: an interrupted run's duration kept counting, though nothing ran it). */
function duration(s: Session): number | null {
  if (s.started_at === null) return null;
  if (s.finished_at !== null) return s.finished_at - s.started_at;
  return s.status === "running" || s.status === "queued" ? Date.now() / 1000 - s.started_at : null;
}

export function settingText(value: unknown): string {
  if (value === undefined || value === null) return "";
  if (Array.isArray(value)) return value.join("×");
  if (typeof value === "number" || typeof value === "boolean" || typeof value === "string") return String(value);
  return JSON.stringify(value);
}

export function compare(a: number | string | null, b: number | string | null): number {
  if (a === null && b === null) return 0;
  if (a === null) return 1; // no value: last, whichever the direction (as the server orders)
  if (b === null) return -1;
  return typeof a === "number" && typeof b === "number" ? a - b : String(a).localeCompare(String(b));
}

/** What a run belongs to: its sweep (by name, linked) or its experiment. */
function membership(s: Session): HTMLElement[] {
  if (s.experiment_id === null) return [];
  const name = s.experiment_name ?? `experiment ${s.experiment_id}`;
  if (s.sweep_id !== null) {
    const [sweep, point = ""] = name.split(": ", 2);
    return [
      el("a", { href: `#/sweep/${s.sweep_id}`, "data-sweep": String(s.sweep_id) }, `sweep ${sweep}`),
      el("a", { href: `#/experiment/${s.experiment_id}`, class: "point" }, point || `exp ${s.experiment_id}`),
    ];
  }
  return [el("a", { href: `#/experiment/${s.experiment_id}` }, name)];
}

/** One session's row; ``update`` changes its cells in place (the row and its buttons stay the same nodes). */
export class SessionRow {
  readonly element: HTMLTableRowElement;
  readonly select = el("input", { type: "checkbox", class: "select-run" });
  private readonly status = el("td");
  private readonly label = el("td", { class: "run-label" });
  private readonly progress = el("td");
  private readonly latest = el("td");
  private readonly best = el("td");
  private readonly duration = el("td");
  private readonly experiment = el("td", { class: "membership" });
  private readonly where = el("td", { class: "placement" });
  private readonly settings: HTMLTableCellElement[];
  private readonly controls: SessionControls;
  session: Session;

  constructor(
    session: Session,
    private readonly shown: Column[],
    refresh: () => void,
  ) {
    this.session = session;
    this.select.setAttribute("aria-label", `select session ${session.id}`);
    this.select.dataset.session = String(session.id);
    this.controls = new SessionControls(() => refresh(), undefined, "td");
    this.settings = shown.map((c) => el("td", { "data-setting": c.label }));
    this.element = el(
      "tr",
      { "data-session": String(session.id) },
      el("td", {}, this.select),
      el("td", {}, el("a", { href: `#/session/${session.id}` }, `#${session.id}`)),
      this.label,
      el("td", {}, session.plant),
      el("td", {}, session.algorithm),
      el("td", {}, session.source),
      el("td", {}, String(session.seed)),
      this.status,
      this.progress,
      this.latest,
      this.best,
      this.duration,
      el("td", { title: new Date(session.created_at * 1000).toLocaleString() }, created(session.created_at)),
      this.experiment,
      ...this.settings,
      this.where,
      this.controls.element,
    );
    this.experiment.append(...membership(session));
    this.update(session);
  }

  update(s: Session): void {
    this.session = s;
    const p = s.progress;
    this.element.dataset.status = s.status;
    this.status.className = `status ${s.status}`;
    this.status.textContent = s.status;
    const label = `${s.name ?? ""}|${s.tags.join(",")}`;
    if (this.label.dataset.shown !== label) {
      this.label.dataset.shown = label;
      this.label.replaceChildren(s.name ?? "", ...s.tags.map((t) => el("span", { class: "tag", "data-tag": t }, t)));
    }
    this.progress.textContent = `${p.trajectories}/${p.total_trajectories} · ${fmt(p.interaction_seconds)} s`;
    this.latest.textContent = fmtReturn(p.latest_return);
    this.best.textContent = fmtReturn(p.best_return);
    this.duration.textContent = fmt(duration(s), 0);
    this.where.textContent = placementText(s.placement);
    this.shown.forEach((c, i) => {
      const text = settingText(s.config[c.label]);
      if (this.settings[i].textContent !== text) this.settings[i].textContent = text;
    });
    this.controls.update(s);
  }
}
