import { api, ApiError, type Session } from "../api";
import { el, fmt } from "../components/dom";

const ACTIONS: Record<string, ("start" | "pause" | "resume" | "stop")[]> = {
  created: ["start", "stop"],
  queued: ["pause", "stop"],
  running: ["pause", "stop"],
  paused: ["resume", "stop"],
  interrupted: ["resume", "stop"],
};

function row(s: Session, refresh: () => void): HTMLTableRowElement {
  const controls = el("td", { class: "controls" });
  for (const action of ACTIONS[s.status] ?? []) {
    const button = el("button", { "data-action": action }, action);
    button.onclick = async () => {
      await api.control(s.id, action).catch((e: unknown) => alert(String(e)));
      refresh();
    };
    controls.append(button);
  }
  if (!["queued", "running"].includes(s.status)) {
    const del = el("button", { "data-action": "delete", class: "danger" }, "delete");
    del.onclick = async () => {
      if (!confirm(`Delete session ${s.id} and all its samples?`)) return;
      await api.deleteSession(s.id).catch((e: unknown) => alert(e instanceof ApiError ? String(e.detail) : String(e)));
      refresh();
    };
    controls.append(del);
  }
  const p = s.progress;
  const link = el("a", { href: `#/session/${s.id}` }, `#${s.id}`);
  return el(
    "tr",
    { "data-session": String(s.id), "data-status": s.status },
    el("td", {}, link),
    el("td", {}, s.plant),
    el("td", {}, s.algorithm),
    el("td", {}, s.source),
    el("td", { class: `status ${s.status}` }, s.status),
    el("td", {}, `${p.trajectories}/${p.total_trajectories} · ${fmt(p.interaction_seconds)} s`),
    el("td", {}, fmt(p.latest_return, 1)),
    el("td", {}, s.experiment_id === null ? "" : el("a", { href: `#/experiment/${s.experiment_id}` }, `exp ${s.experiment_id}`)),
    controls,
  );
}

export async function sessionsPage(root: HTMLElement): Promise<() => void> {
  const status = el("select", { id: "filter-status" }, el("option", { value: "" }, "any status"));
  for (const s of ["created", "queued", "running", "paused", "finished", "stopped", "failed", "interrupted"]) status.append(el("option", { value: s }, s));
  const plant = el("select", { id: "filter-plant" }, el("option", { value: "" }, "any plant"));
  for (const p of await api.plants()) plant.append(el("option", { value: p.name }, p.name));
  const body = el("tbody");
  const table = el(
    "table",
    { id: "sessions" },
    el("thead", {}, el("tr", {}, ...["id", "plant", "algorithm", "source", "status", "progress", "latest return", "experiment", ""].map((h) => el("th", {}, h)))),
    body,
  );
  root.append(
    el("div", { class: "toolbar" }, el("a", { href: "#/new", class: "button" }, "New session"), el("a", { href: "#/new-experiment", class: "button" }, "New experiment"), status, plant),
    table,
  );
  const refresh = async () => {
    const query: Record<string, string> = {};
    if (status.value) query.status = status.value;
    if (plant.value) query.plant = plant.value;
    const page = await api.sessions(query);
    body.replaceChildren(...page.items.slice().reverse().map((s) => row(s, () => void refresh())));
  };
  status.onchange = () => void refresh();
  plant.onchange = () => void refresh();
  await refresh();
  const timer = setInterval(() => void refresh(), 1500);
  return () => clearInterval(timer);
}
