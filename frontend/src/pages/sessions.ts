import { api, type SelectionAction, type Session, SESSION_STATUSES, type TableMessage } from "../api";
import { BulkControls } from "../components/bulkControls";
import { el } from "../components/dom";
import { LiveStream } from "../components/stream";
import { GROUP_KEYS, GroupsPanel, type Narrow } from "./runs/groups";
import { type Column, COLUMNS, compare, SessionRow, settingColumn } from "./runs/row";

/** Runs a page of the table shows: the newest first, older ones a click away (a sweep makes thousands). */
const PAGE = 100;

function count(n: number): string {
  return n.toLocaleString("en-US");
}

/** The run table (issues 19 and 29): filtered, searched, sorted (by any column or picked setting) and paged
 * by the server, grouped with each group's means, kept in the URL; rows change in place as the lab's
 * stream names them (nothing is polled); a selection is compared, paused, stopped, deleted or tagged. */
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
    "aria-label": "settings shown as columns (comma-separated)",
    placeholder: "setting columns: alpha,N",
    size: "18",
  });
  const groupBy = el("select", { id: "group-by", "aria-label": "group runs by" });
  const tagInput = el("input", {
    id: "bulk-tag",
    "aria-label": "tag to add to or remove from the selected runs",
    placeholder: "tag",
    size: "10",
  });
  const compareButton = el("button", { id: "compare-selected", disabled: "" }, "compare selected");
  const bulk = new BulkControls<SelectionAction>(
    (action) => {
      if (action !== "tag" && action !== "untag") return api.sessionsAction(selected(), action);
      const tag = tagInput.value.trim();
      if (!tag) return Promise.reject(new Error("type the tag to add or remove first"));
      return api.sessionsAction(selected(), action, tag);
    },
    "the selected runs",
    () => void refresh(),
    ["pause", "resume", "stop", "delete", "tag", "untag"],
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

  const settingNames = (): string[] => [
    ...new Set(
      columns.value
        .split(",")
        .map((c) => c.trim())
        .filter((c) => /^[A-Za-z_][A-Za-z0-9_]{0,63}$/.test(c)),
    ),
  ];
  let shownSettings: Column[] = [];
  const shown = (): Column[] => [...COLUMNS, ...shownSettings];
  const groupOptions = (): void => {
    const keep = groupBy.value || (query.get("group") ?? "");
    groupBy.replaceChildren(
      el("option", { value: "" }, "no grouping"),
      ...GROUP_KEYS.map((k) => el("option", { value: k }, `group by ${k}`)),
      ...shownSettings.map((c) => el("option", { value: c.key }, `group by ${c.label}`)),
    );
    groupBy.value = [...groupBy.options].some((o) => o.value === keep) ? keep : "";
  };

  const body = el("tbody");
  const head = el("tr");
  const empty = el("tr", { class: "empty" }, el("td", {}, ""));
  const table = el("table", { id: "sessions" }, el("thead", {}, head), body);
  const groups = new GroupsPanel((narrow: Narrow) => {
    if ("filter" in narrow) {
      const input = { plant, algorithm, status, experiment }[narrow.filter];
      input.value = narrow.value;
    } else search.value = [search.value.trim(), narrow.search].filter(Boolean).join(" ");
    groupBy.value = "";
    filtered();
  });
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
      groupBy,
    ),
    el("div", { class: "toolbar wrap" }, compareButton, tagInput, bulk.element),
    groups.element,
    pager,
    table,
  );

  const rows = new Map<number, SessionRow>();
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
      ["group", groupBy.value],
      ["sort", sortKey === "id" ? "" : sortKey],
      ["dir", descending ? "" : "asc"],
      ["page", offset > 0 ? String(offset / PAGE + 1) : ""],
    ];
    for (const [k, v] of keep) if (v) params.set(k, v);
    const text = params.toString();
    history.replaceState(null, "", `#/sessions${text ? `?${text}` : ""}`);
  };
  /** The header: a sort button per column (the server sorts, over every page), the picked settings too. */
  const buildHead = (): void => {
    shownSettings = settingNames().map(settingColumn);
    if (!shown().some((c) => c.key === sortKey)) sortKey = "id";
    const sortHead = (c: Column): HTMLElement => {
      const button = el("button", { class: "sort", "data-sort": c.key }, c.label);
      button.onclick = () => {
        descending = sortKey === c.key ? !descending : c.key !== "plant" && c.key !== "algorithm";
        sortKey = c.key;
        offset = 0;
        remember();
        void refresh();
      };
      const sorted = c.key === sortKey ? (descending ? "descending" : "ascending") : "none";
      return el("th", { "aria-sort": sorted }, button);
    };
    const [fixed, settings] = [COLUMNS.map(sortHead), shownSettings.map(sortHead)];
    head.replaceChildren(
      el("th", {}, "select"),
      ...fixed,
      ...settings,
      el("th", {}, "runs on"),
      el("th", {}, "actions"),
    );
    (empty.firstChild as HTMLElement).setAttribute("colspan", String(head.children.length));
    for (const row of rows.values()) row.element.remove();
    rows.clear(); // rows have a cell per shown setting: made anew
    groupOptions();
  };
  const filters = (): Record<string, string> => {
    const f: Record<string, string> = {};
    if (status.value) f.status = status.value;
    if (plant.value) f.plant = plant.value;
    if (algorithm.value) f.algorithm = algorithm.value;
    if (/^\d+$/.test(experiment.value.trim())) f.experiment = experiment.value.trim();
    // the search runs on the server, over every page: names, tags, notes, algorithm, plant, source, status,
    // and setting=value words
    if (search.value.trim()) f.q = search.value.trim();
    return f;
  };
  const newRow = (s: Session): SessionRow => {
    const made = new SessionRow(s, shownSettings, () => void refresh());
    made.select.onchange = selectionChanged;
    rows.set(s.id, made);
    return made;
  };
  /** Keep the page's order after rows changed in place (the server's order: value, no value last, then
   * newest first). */
  const place = (): void => {
    const column = shown().find((c) => c.key === sortKey) ?? COLUMNS[0];
    const ordered = [...rows.values()].sort((a, b) => {
      const order = compare(column.value(a.session), column.value(b.session));
      const nulls = column.value(a.session) === null || column.value(b.session) === null;
      return (descending && !nulls ? -order : order) || b.session.id - a.session.id;
    });
    ordered.forEach((r, i) => {
      if (body.children[i] !== r.element) body.insertBefore(r.element, body.children[i] ?? null);
    });
    if (ordered.length === 0) body.append(empty);
    else empty.remove();
    table.dataset.sort = `${sortKey} ${descending ? "desc" : "asc"}`;
    selectionChanged();
  };
  /** The whole page from the server: on opening, a filter, a sort, a page, or runs that came or went. */
  const refresh = async (): Promise<void> => {
    const began = performance.now();
    const [page] = await Promise.all([
      api.sessions({
        ...filters(),
        sort: sortKey,
        dir: descending ? "desc" : "asc",
        offset: String(offset),
        limit: String(PAGE),
      }),
      groups.show(groupBy.value, filters()),
    ]);
    if (page.items.length === 0 && offset > 0 && page.total > 0) {
      offset = Math.floor((page.total - 1) / PAGE) * PAGE; // the page emptied (runs deleted): its last one
      return refresh();
    }
    const first = page.total === 0 ? 0 : offset + 1;
    const order =
      sortKey === "id" ? (descending ? "newest first" : "oldest first") : `by ${sortKey.replace(/^setting\./, "")}`;
    pageText.textContent = `runs ${count(first)}–${count(offset + page.items.length)} of ${count(page.total)}, ${order}`;
    newer.disabled = offset === 0;
    older.disabled = offset + page.items.length >= page.total;
    const ids = new Set(page.items.map((s) => s.id));
    for (const [id, row] of rows) {
      if (!ids.has(id)) {
        row.element.remove();
        rows.delete(id);
      }
    }
    for (const s of page.items) {
      const row = rows.get(s.id);
      if (row) row.update(s);
      else newRow(s);
    }
    (empty.firstChild as HTMLElement).textContent =
      page.total === 0 && Object.keys(filters()).length === 0
        ? "No runs yet: start one under New session or New experiment."
        : "No run matches.";
    place();
    // what one update of the table cost (the request and the rows' changes), for benchmarks/run_table.py
    table.dataset.refreshMs = (performance.now() - began).toFixed(1);
  };
  /** Only the rows the stream named, read by id (a page of the default table: newest first, unfiltered). */
  const updateRows = async (ids: number[]): Promise<void> => {
    const began = performance.now();
    const page = await api.sessions({ ids: ids.join(","), limit: String(ids.length) });
    for (const s of page.items) rows.get(s.id)?.update(s);
    place();
    table.dataset.updateMs = (performance.now() - began).toFixed(1);
    table.dataset.updates = String(Number(table.dataset.updates ?? "0") + 1);
  };
  // one read at a time; what arrives meanwhile is read once the one in flight is done
  let reading: Promise<void> | null = null;
  let wholePage = false;
  const named = new Set<number>();
  const drain = async (): Promise<void> => {
    while (wholePage || named.size > 0) {
      const whole = wholePage;
      const ids = [...named];
      wholePage = false;
      named.clear();
      // a read that fails (the lab is gone) leaves the page to the connection banner and its re-sync
      await (whole ? refresh() : updateRows(ids)).catch(() => undefined);
    }
  };
  const read = (): void => {
    if (reading) return;
    reading = drain().finally(() => {
      reading = null;
      if (wholePage || named.size > 0) read(); // named after the loop's last check
    });
  };
  let membership: string | null = null;
  const onTable = (msg: TableMessage): void => {
    if (msg.type === "membership") {
      const now = `${msg.newest}/${msg.count}`;
      if (membership !== null && now !== membership) wholePage = true; // runs came or went
      membership = now;
    } else {
      const plain = Object.keys(filters()).length === 0 && sortKey === "id" && !groupBy.value;
      const mine = msg.ids.filter((id) => rows.has(id));
      // a changed run may enter or leave a filtered, sorted or grouped page: that page is read again
      if (!plain) wholePage = true;
      else for (const id of mine) named.add(id);
    }
    read();
  };
  const filtered = (): void => ((offset = 0), remember(), void refresh());
  for (const input of [status, plant, algorithm]) input.onchange = filtered;
  experiment.onchange = filtered;
  groupBy.onchange = () => (remember(), void refresh());
  let typing = 0;
  search.oninput = () => {
    window.clearTimeout(typing);
    typing = window.setTimeout(filtered, 250); // one request when the typing pauses, not one a key
  };
  columns.onchange = () => (buildHead(), remember(), void refresh());
  compareButton.onclick = () => (location.hash = `#/compare?ids=${selected().join(",")}`);
  buildHead();
  await refresh();
  const stream = new LiveStream<TableMessage>("/api/sessions/stream", onTable);
  // a running row's duration counts on between the stream's updates
  const clock = setInterval(() => {
    for (const row of rows.values()) if (row.session.status === "running") row.update(row.session);
  }, 1000);
  return () => (stream.close(), clearInterval(clock));
}
