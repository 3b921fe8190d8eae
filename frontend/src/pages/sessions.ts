import { api, placementText, SESSION_STATUSES, type Session } from "../api";
import { SessionControls } from "../components/controls";
import { el, fmt } from "../components/dom";

/** One session's row; ``update`` changes its cells in place (the row and its buttons stay the same nodes). */
class SessionRow {
  readonly element: HTMLTableRowElement;
  private readonly status = el("td");
  private readonly progress = el("td");
  private readonly latest = el("td");
  private readonly experiment = el("td");
  private readonly where = el("td", { class: "placement" });
  private readonly controls: SessionControls;

  constructor(session: Session, refresh: () => void) {
    this.controls = new SessionControls(() => refresh(), undefined, "td");
    this.element = el(
      "tr",
      { "data-session": String(session.id) },
      el("td", {}, el("a", { href: `#/session/${session.id}` }, `#${session.id}`)),
      el("td", {}, session.plant),
      el("td", {}, session.algorithm),
      el("td", {}, session.source),
      el("td", {}, String(session.seed)),
      this.status,
      this.progress,
      this.latest,
      this.where,
      this.experiment,
      this.controls.element,
    );
    this.update(session);
  }

  update(s: Session): void {
    const p = s.progress;
    this.element.dataset.status = s.status;
    this.status.className = `status ${s.status}`;
    this.status.textContent = s.status;
    this.progress.textContent = `${p.trajectories}/${p.total_trajectories} · ${fmt(p.interaction_seconds)} s`;
    this.latest.textContent = fmt(p.latest_return, 1);
    this.where.textContent = placementText(s.placement);
    if (s.experiment_id !== null && !this.experiment.firstChild) {
      this.experiment.append(el("a", { href: `#/experiment/${s.experiment_id}` }, `exp ${s.experiment_id}`));
    }
    this.controls.update(s);
  }
}

export async function sessionsPage(root: HTMLElement): Promise<() => void> {
  const status = el(
    "select",
    { id: "filter-status", "aria-label": "filter by status" },
    el("option", { value: "" }, "any status"),
  );
  for (const s of SESSION_STATUSES) status.append(el("option", { value: s }, s));
  const plant = el(
    "select",
    { id: "filter-plant", "aria-label": "filter by plant" },
    el("option", { value: "" }, "any plant"),
  );
  for (const p of await api.plants()) plant.append(el("option", { value: p.name }, p.name));
  const body = el("tbody");
  const headers = [
    "id",
    "plant",
    "algorithm",
    "source",
    "seed",
    "status",
    "progress",
    "latest return",
    "runs on",
    "experiment",
    "actions",
  ];
  const table = el(
    "table",
    { id: "sessions" },
    el("thead", {}, el("tr", {}, ...headers.map((h) => el("th", {}, h)))),
    body,
  );
  root.append(
    el(
      "div",
      { class: "toolbar" },
      el("a", { href: "#/new", class: "button" }, "New session"),
      el("a", { href: "#/new-experiment", class: "button" }, "New experiment"),
      status,
      plant,
    ),
    table,
  );
  const rows = new Map<number, SessionRow>();
  const refresh = async () => {
    const query: Record<string, string> = {};
    if (status.value) query.status = status.value;
    if (plant.value) query.plant = plant.value;
    const page = await api.sessions(query);
    const shown = page.items.slice().reverse();
    const ids = new Set(shown.map((s) => s.id));
    for (const [id, row] of rows) {
      if (!ids.has(id)) {
        row.element.remove();
        rows.delete(id);
      }
    }
    shown.forEach((s, i) => {
      let row = rows.get(s.id);
      if (row) row.update(s);
      else rows.set(s.id, (row = new SessionRow(s, () => void refresh())));
      // keep the order (newest first) without moving rows that are in place already
      if (body.children[i] !== row.element) body.insertBefore(row.element, body.children[i] ?? null);
    });
  };
  status.onchange = () => void refresh();
  plant.onchange = () => void refresh();
  await refresh();
  const timer = setInterval(() => void refresh(), 1500);
  return () => clearInterval(timer);
}
