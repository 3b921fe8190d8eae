import { api, ApiError, type Rig } from "../api";
import { el, fmt } from "../components/dom";

// State flags of the rig protocol (docs/rig-protocol.md).
const FLAGS: [number, string][] = [
  [8, "running"],
  [4, "safe"],
  [256, "latched"],
  [64, "watchdog"],
  [1, "clipped"],
  [16, "ended"],
  [128, "overrun"],
];

function flagText(flags: number): string {
  return FLAGS.filter(([bit]) => flags & bit)
    .map(([, name]) => name)
    .join(", ");
}

function stopText(r: Rig): string {
  const stop = r.stop;
  if (stop === null) return "–";
  if (stop.alarm) return `ALARM: ${stop.alarm} (sent ${stop.sends} times)`;
  if (!stop.acknowledged) return `sent, not confirmed yet (${stop.sends})`;
  return `latched, confirmed in ${fmt(stop.confirmed_ms, 1)} ms`;
}

function health(r: Rig): string {
  if (!r.valid) return "invalid";
  if (r.conflict) return "conflict";
  return r.online ? "online" : "offline";
}

// One row per rig id, updated in place: the stop button is never rebuilt under the pointer.
class RigRow {
  readonly row: HTMLTableRowElement;
  private readonly cells: Record<string, HTMLTableCellElement> = {};
  private readonly stop: HTMLButtonElement;

  constructor(rig: string, onStop: (rig: string) => void) {
    this.row = el("tr", { "data-rig": rig });
    for (const name of [
      "rig",
      "health",
      "plant",
      "protocol",
      "teleport",
      "session",
      "state",
      "flags",
      "applied",
      "estop",
    ]) {
      this.cells[name] = el("td", { class: name });
      this.row.append(this.cells[name]);
    }
    this.stop = el(
      "button",
      { class: "danger", "data-action": "rig-safe", "aria-label": `emergency stop of rig ${rig}` },
      "stop (emergency)",
    );
    this.stop.onclick = () => onStop(rig);
    this.row.append(el("td", {}, this.stop));
  }

  update(r: Rig): void {
    const set = (name: string, value: Node | string) => this.cells[name].replaceChildren(value);
    this.row.dataset.health = health(r);
    set("rig", r.rig);
    set("health", r.problem ? `${health(r)}: ${r.problem}` : health(r));
    set("plant", r.plant ?? "–");
    set("protocol", r.protocol === null ? "–" : String(r.protocol));
    set("teleport", r.can_teleport === null ? "–" : r.can_teleport ? "yes" : "no");
    set("session", r.session === null ? "–" : el("a", { href: `#/session/${r.session}` }, `#${r.session}`));
    const s = r.last_state;
    set("state", s ? `k ${s.k} · [${s.state.map((v) => fmt(v, 2)).join(", ")}] · ${fmt(s.age_s, 1)} s ago` : "–");
    set("flags", s ? flagText(s.flags) : "–");
    set("applied", s?.applied ? `[${s.applied.map((v) => fmt(v, 2)).join(", ")}]` : "–");
    this.row.dataset.flags = String(s?.flags ?? 0);
    set("estop", stopText(r));
    this.cells.estop.className = `estop${r.stop?.alarm ? " alarm" : ""}`;
    this.cells.estop.setAttribute("role", r.stop?.alarm ? "alert" : "cell");
    this.row.dataset.stop = r.stop === null ? "none" : r.stop.acknowledged ? "confirmed" : "unconfirmed";
    // a stop of a rig that does not answer now is kept and sent again the moment it is heard from
    this.stop.disabled = !r.id_valid;
  }
}

export async function rigsPage(root: HTMLElement): Promise<() => void> {
  const body = el("tbody");
  const note = el("p", { id: "rig-note", role: "status" });
  const empty = el("p", { id: "rigs-empty" }, "No rig has been seen yet.");
  // the address a rig connects to is this lab's own (it was a hard-coded default that another lab's
  // settings did not have)
  void api
    .health()
    .then((health) => {
      const zenoh = health.zenoh ?? {};
      const listen = Array.isArray(zenoh.listen) ? (zenoh.listen as unknown[]).map(String) : [];
      empty.textContent =
        listen.length === 0
          ? "No rig has been seen yet, and this lab's Zenoh peer listens nowhere: set ERLAB_ZENOH_LISTEN to let rigs connect."
          : `No rig has been seen yet: admit one with \`erlab rig add --id rig1\`, then start it with ` +
            `\`erlab rig serve --plant pendulum --id rig1 --connect ${listen[0]}\`` +
            (zenoh.authenticated ? " and the credentials file the first command wrote." : ".");
    })
    .catch(() => undefined);
  const headers = [
    "rig",
    "status",
    "plant",
    "protocol",
    "can teleport",
    "session",
    "last state",
    "flags",
    "applied action",
    "last emergency stop",
    "stop",
  ];
  const table = el(
    "table",
    { id: "rigs" },
    el("thead", {}, el("tr", {}, ...headers.map((h) => el("th", { scope: "col" }, h)))),
    body,
  );
  root.append(el("h1", {}, "Rigs"), note, empty, table);
  const rows = new Map<string, RigRow>();

  const onStop = async (rig: string) => {
    try {
      const answer = await api.rigSafe(rig);
      note.textContent = answer.stop_acknowledged
        ? `rig ${rig} safe and latched in ${fmt(answer.safe_ms, 1)} ms` +
          (answer.stopped_session === null ? "" : `; session #${answer.stopped_session} stopped`)
        : `rig ${rig} did not acknowledge the stop: it is sent again until the rig's states show it latched`;
    } catch (error) {
      note.textContent = `stop failed: ${error instanceof ApiError ? String(error.detail) : String(error)}`;
    }
    void refresh();
  };

  const refresh = async () => {
    const rigs = await api.rigs().catch(() => null);
    if (rigs === null) return;
    empty.hidden = rigs.length > 0;
    for (const r of rigs) {
      let row = rows.get(r.rig);
      if (!row) {
        row = new RigRow(r.rig, (id) => void onStop(id));
        rows.set(r.rig, row);
        body.append(row.row);
      }
      row.update(r);
    }
  };
  await refresh();
  const timer = window.setInterval(() => void refresh(), 1000);
  return () => window.clearInterval(timer);
}
