import { BulkControls } from "../components/bulkControls";
import { api, placementText, SESSION_STATUSES, type Session } from "../api";
import { SessionControls } from "../components/controls";
import { el, fmt, fmtReturn } from "../components/dom";

/** Runs a page of the table shows: the newest first, older ones a click away (a sweep makes thousands). */
const PAGE = 100;

/** The run table's sortable columns: what each shows and how it orders. */
const COLUMNS: { key: string; label: string; value: (s: Session) => number | string | null }[] = [
  { key: "id", label: "id", value: (s) => s.id },
  { key: "name", label: "name · tags", value: (s) => s.name ?? "" },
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
];

/** "20:45" today, "Dec 18 20:45" before (the full date and time in the cell's title). */
function created(at: number): string {
  const date = new Date(at * 1000);
  const time = date.toLocaleTimeString("en-GB", { hour: "2-digit", minute: "2-digit" });
  if (date.toDateString() === new Date().toDateString()) return time;
  return `${date.toLocaleDateString("en-US", { month: "short", day: "numeric" })} ${time}`;
}

function count(n: number): string {
  return n.toLocaleString("en-US");
}

function duration(s: Session): number | null {
  if (s.started_at === null) return null;
  return (s.finished_at ?? Date.now() / 1000) - s.started_at;
}

function settingText(value: unknown): string {
  if (value === undefined || value === null) return "";
  if (Array.isArray(value)) return value.join("×");
  if (typeof value === "number" || typeof value === "boolean" || typeof value === "string") return String(value);
  return JSON.stringify(value);
}

/** One session's row; ``update`` changes its cells in place (the row and its buttons stay the same nodes). */
class SessionRow {
  readonly element: HTMLTableRowElement;
  readonly select = el("input", { type: "checkbox", class: "select-run" });
  private readonly status = el("td");
  private readonly label = el("td", { class: "run-label" });
  private readonly progress = el("td");
  private readonly latest = el("td");
  private readonly best = el("td");
  private readonly duration = el("td");
  private readonly experiment = el("td");
  private readonly where = el("td", { class: "placement" });
  private readonly settings = el("td", { class: "settings" });
  private readonly controls: SessionControls;
  session: Session;

  constructor(session: Session, refresh: () => void) {
    this.session = session;
    this.select.setAttribute("aria-label", `select session ${session.id}`);
    this.select.dataset.session = String(session.id);
    this.controls = new SessionControls(() => refresh(), undefined, "td");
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
      this.where,
      this.experiment,
      this.settings,
      this.controls.element,
    );
    this.update(session, []);
  }

  update(s: Session, shownSettings: string[]): void {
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
    if (s.experiment_id !== null && !this.experiment.firstChild) {
      this.experiment.append(el("a", { href: `#/experiment/${s.experiment_id}` }, `exp ${s.experiment_id}`));
    }
    const text = shownSettings.map((k) => `${k}=${settingText(s.config[k])}`).join(" · ");
    if (this.settings.textContent !== text) this.settings.textContent = text;
    this.controls.update(s);
  }
}

function compare(a: number | string | null, b: number | string | null): number {
  if (a === null && b === null) return 0;
  if (a === null) return 1; // no value: last, whichever the direction
  if (b === null) return -1;
  return typeof a === "number" && typeof b === "number" ? a - b : String(a).localeCompare(String(b));
}

/** The run table (issue 19): sortable, searchable, filters (status, plant, algorithm, experiment) and the
 * optional setting columns kept in the URL; several runs selected → the compare view. */
export async function sessionsPage(root: HTMLElement, query = new URLSearchParams()): Promise<() => void> {
  const [plants, algorithms] = await Promise.all([api.plants(), api.algorithms()]);
  const select = (id: string, label: string, any: string, values: string[]): HTMLSelectElement => {
    const node = el("select", { id, "aria-label": label }, el("option", { value: "" }, any));
    for (const v of values) node.append(el("option", { value: v }, v));
    return node;
  };
  const status = select("filter-status", "filter by status", "any status", [...SESSION_STATUSES]);
  const plant = select("filter-plant", "filter by plant", "any plant", [...new Set(plants.map((p) => p.name))]);
  const algorithm = select(
    "filter-algorithm",
    "filter by algorithm",
    "any algorithm",
    algorithms.map((a) => a.name),
  );
  const experiment = el("input", {
    id: "filter-experiment",
    "aria-label": "filter by experiment id",
    placeholder: "experiment id",
    size: "10",
    inputmode: "numeric",
  });
  const search = el("input", {
    id: "search",
    type: "search",
    "aria-label": "search runs",
    placeholder: "search: a name, a tag, alpha=0.1, failed…",
  });
  const columns = el("input", {
    id: "setting-columns",
    "aria-label": "settings shown as a column (comma-separated)",
    placeholder: "setting columns: alpha,N",
    size: "18",
  });
  const compareButton = el("button", { id: "compare-selected", disabled: "" }, "compare selected");
  const bulk = new BulkControls(
    (action) => api.sessionsAction(selected(), action),
    "the selected runs",
    () => void refresh(),
    ["pause", "resume", "stop"],
    "selected",
  );
  bulk.enable(false);
  const selectionChanged = (): void => {
    const n = selected().length;
    compareButton.disabled = n < 2;
    bulk.enable(n > 0);
  };
  status.value = query.get("status") ?? "";
  plant.value = query.get("plant") ?? "";
  algorithm.value = query.get("algorithm") ?? "";
  experiment.value = query.get("experiment") ?? "";
  search.value = query.get("q") ?? "";
  columns.value = query.get("cols") ?? "";
  let offset = Math.max(0, (Number(query.get("page") ?? "1") || 1) - 1) * PAGE;
  let sortKey = query.get("sort") ?? "id";
  let descending = (query.get("dir") ?? "desc") === "desc";

  const body = el("tbody");
  const empty = el("tr", { class: "empty" }, el("td", { colspan: String(COLUMNS.length + 5) }, ""));
  const heads = COLUMNS.map((c) => {
    const button = el("button", { class: "sort", "data-sort": c.key }, c.label);
    button.onclick = () => {
      descending = sortKey === c.key ? !descending : c.key !== "plant" && c.key !== "algorithm";
      sortKey = c.key;
      remember();
      place();
    };
    return el("th", { "aria-sort": "none" }, button);
  });
  const table = el(
    "table",
    { id: "sessions" },
    el(
      "thead",
      {},
      el(
        "tr",
        {},
        el("th", {}, "select"),
        ...heads,
        el("th", {}, "runs on"),
        el("th", {}, "experiment"),
        el("th", {}, "settings"),
        el("th", {}, "actions"),
      ),
    ),
    body,
  );
  const pageText = el("span", { id: "sessions-page", role: "status" }, "");
  const newer = el("button", { id: "page-newer", disabled: "" }, "← newer");
  const older = el("button", { id: "page-older", disabled: "" }, "older →");
  newer.onclick = () => ((offset = Math.max(0, offset - PAGE)), remember(), void refresh());
  older.onclick = () => ((offset += PAGE), remember(), void refresh());
  const pager = el("div", { class: "toolbar pager" }, newer, pageText, older);
  root.append(
    el("h1", {}, "Runs"),
    el(
      "div",
      { class: "toolbar wrap" },
      el("a", { href: "#/new", class: "button" }, "New session"),
      el("a", { href: "#/new-experiment", class: "button" }, "New experiment"),
      search,
      status,
      plant,
      algorithm,
      experiment,
      columns,
      compareButton,
      bulk.element,
    ),
    pager,
    table,
  );

  const rows = new Map<number, SessionRow>();
  const settingNames = (): string[] =>
    columns.value
      .split(",")
      .map((c) => c.trim())
      .filter(Boolean);
  const selected = (): number[] =>
    [...rows.values()]
      .filter((r) => r.select.checked && r.element.isConnected)
      .map((r) => r.session.id)
      .sort((a, b) => a - b);
  const remember = (): void => {
    const params = new URLSearchParams();
    const keep: [string, string][] = [
      ["status", status.value],
      ["plant", plant.value],
      ["algorithm", algorithm.value],
      ["experiment", experiment.value.trim()],
      ["q", search.value.trim()],
      ["cols", columns.value.trim()],
      ["sort", sortKey === "id" ? "" : sortKey],
      ["dir", descending ? "" : "asc"],
      ["page", offset > 0 ? String(offset / PAGE + 1) : ""],
    ];
    for (const [k, v] of keep) if (v) params.set(k, v);
    const text = params.toString();
    history.replaceState(null, "", `#/sessions${text ? `?${text}` : ""}`);
  };
  /** Order and show the rows: sort the page on the client, moving only rows that are out of place. */
  const place = (): void => {
    const column = COLUMNS.find((c) => c.key === sortKey) ?? COLUMNS[0];
    heads.forEach((h, i) =>
      h.setAttribute("aria-sort", COLUMNS[i].key === sortKey ? (descending ? "descending" : "ascending") : "none"),
    );
    const shown = [...rows.values()].sort((a, b) => {
      const order = compare(column.value(a.session), column.value(b.session));
      return (descending ? -order : order) || b.session.id - a.session.id;
    });
    for (const r of rows.values()) if (!shown.includes(r)) r.element.remove();
    shown.forEach((r, i) => {
      if (body.children[i] !== r.element) body.insertBefore(r.element, body.children[i] ?? null);
    });
    if (shown.length === 0) {
      (empty.firstChild as HTMLElement).textContent =
        rows.size === 0 ? "No runs yet: start one under New session or New experiment." : "No run matches.";
      body.append(empty);
    } else empty.remove();
    table.dataset.sort = `${sortKey} ${descending ? "desc" : "asc"}`;
    selectionChanged();
  };
  const refresh = async (): Promise<void> => {
    const began = performance.now();
    const filters: Record<string, string> = {};
    if (status.value) filters.status = status.value;
    if (plant.value) filters.plant = plant.value;
    if (algorithm.value) filters.algorithm = algorithm.value;
    if (/^\d+$/.test(experiment.value.trim())) filters.experiment = experiment.value.trim();
    // the search runs on the server, over every page: names, tags, notes, algorithm, plant, source, status,
    // and setting=value words
    if (search.value.trim()) filters.q = search.value.trim();
    const page = await api.sessions({ ...filters, order: "newest", offset: String(offset), limit: String(PAGE) });
    if (page.items.length === 0 && offset > 0 && page.total > 0) {
      offset = Math.floor((page.total - 1) / PAGE) * PAGE; // the page emptied (runs deleted): its last one
      return refresh();
    }
    const first = page.total === 0 ? 0 : offset + 1;
    pageText.textContent =
      `runs ${count(first)}–${count(offset + page.items.length)} of ${count(page.total)}, newest first` +
      (page.total > PAGE ? " (sorted within this page)" : "");
    newer.disabled = offset === 0;
    older.disabled = offset + page.items.length >= page.total;
    const ids = new Set(page.items.map((s) => s.id));
    for (const [id, row] of rows) {
      if (!ids.has(id)) {
        row.element.remove();
        rows.delete(id);
      }
    }
    const names = settingNames();
    for (const s of page.items) {
      const row = rows.get(s.id);
      if (row) row.update(s, names);
      else {
        const made = new SessionRow(s, () => void refresh());
        made.update(s, names);
        made.select.onchange = selectionChanged;
        rows.set(s.id, made);
      }
    }
    place();
    // what one update of the table cost (the request and the rows' changes), for benchmarks/run_table.py
    table.dataset.refreshMs = (performance.now() - began).toFixed(1);
  };
  const filtered = (): void => ((offset = 0), remember(), void refresh());
  for (const input of [status, plant, algorithm]) input.onchange = filtered;
  experiment.onchange = filtered;
  let typing = 0;
  search.oninput = () => {
    window.clearTimeout(typing);
    typing = window.setTimeout(filtered, 250); // one request when the typing pauses, not one a key
  };
  columns.onchange = () => (remember(), void refresh());
  compareButton.onclick = () => (location.hash = `#/compare?ids=${selected().join(",")}`);
  await refresh();
  const timer = setInterval(() => void refresh(), 1500);
  return () => clearInterval(timer);
}
