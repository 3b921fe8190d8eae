import { api, placementText, provenanceText, type Session, type SessionAction, type SessionStatus } from "../../api";
import { SessionControls } from "../../components/controls";
import { el, fmt } from "../../components/dom";

/** The exploration in use while the latest trajectory ran: ε for ε-greedy, the temperature for softmax. */
function explorationText(session: Session): string {
  const softmax = session.config.exploration === "softmax";
  const value = session.progress.exploration[softmax ? "temperature" : "epsilon"];
  return softmax ? `temperature ${fmt(value, 3)}` : `ε ${fmt(value, 3)}`;
}

const PENDING: Partial<Record<SessionAction, { shown: string; until: SessionStatus[] }>> = {
  start: { shown: "starting…", until: ["queued", "running", "finished", "failed"] },
  resume: { shown: "resuming…", until: ["queued", "running", "finished", "failed"] },
  pause: { shown: "pausing…", until: ["paused", "finished", "stopped", "failed"] },
  stop: { shown: "stopping…", until: ["stopped", "finished", "failed"] },
};

/** The head of a session page: title, status, link state, controls, the progress figures and the running
 * update stage. ``update`` redraws the figures; the controls change only with the allowed actions. */
export class SessionHeader {
  readonly element: HTMLElement;
  private readonly status = el("span", { id: "session-status" });
  private readonly link = el("span", { id: "link-state" }, "");
  private readonly alarm = el("p", { id: "stop-alarm", class: "alarm", role: "alert", hidden: "" });
  private readonly stats = el("div", { id: "stats", class: "stats" });
  private readonly stage = el("progress", { id: "stage-progress", max: "1", value: "0" });
  /** Shown while the session may run: a finished one showed an empty bar (issue 29, point 9). */
  private readonly stageRow = el("div", { id: "stage-row" }, el("span", {}, "update stage "), this.stage);
  private linked: "open" | "reconnecting" = "open";
  private readonly controls: SessionControls;
  private pending: SessionAction | null = null;
  private poll = 0;

  constructor(
    private session: Session,
    private readonly onControl: (session: Session) => void,
  ) {
    this.controls = new SessionControls(
      (s) => s && this.onControl(s),
      ["start", "resume", "pause", "stop"],
      "div",
      (action) => this.press(action),
    );
    this.controls.element.id = "session-controls";
    this.element = el(
      "div",
      {},
      el(
        "div",
        { class: "session-head" },
        el(
          "h1",
          {},
          `Session #${session.id}: ${session.algorithm} on ${session.plant}` +
            (session.source.startsWith("rig:") ? ` (rig ${session.source.slice(4)})` : " (simulated)") +
            `, seed ${session.seed}`,
        ),
        this.status,
        this.link,
      ),
      this.alarm,
      this.controls.element,
      this.stats,
      this.stageRow,
    );
  }

  /** An action was pressed: say so at once ("pausing…"), and ask the server every half second until its
   * status shows the outcome (a pause waits for the running step; the stream may be reconnecting). */
  private press(action: SessionAction): void {
    if (PENDING[action] === undefined) return;
    this.pending = action;
    this.show();
    window.clearInterval(this.poll);
    this.poll = window.setInterval(() => {
      void api.session(this.session.id).then((s) => this.onControl(s));
    }, 500);
  }

  private show(): void {
    const pending = this.pending === null ? undefined : PENDING[this.pending];
    this.status.textContent = pending ? pending.shown : this.session.status;
    this.status.className = `status ${this.session.status}` + (pending ? " pending" : "");
    this.status.dataset.pending = this.pending ?? "";
  }

  close(): void {
    window.clearInterval(this.poll);
  }

  update(session: Session): void {
    const p = session.progress;
    this.session = session;
    const pending = this.pending === null ? undefined : PENDING[this.pending];
    if (pending && pending.until.includes(session.status)) {
      this.pending = null;
      window.clearInterval(this.poll);
    }
    this.show();
    this.stageRow.hidden = !["running", "queued"].includes(session.status);
    this.linkState(this.linked);
    this.stats.replaceChildren(
      el("span", {}, `trajectories ${p.trajectories}/${p.total_trajectories}`),
      el("span", {}, `samples ${p.samples}`),
      el("span", {}, `interaction ${fmt(p.interaction_seconds)} s`),
      el("span", {}, `updates ${p.updates.toLocaleString()}`),
      el("span", { id: "exploration" }, explorationText(session)),
      el("span", { id: "latest-return" }, `latest return ${fmt(p.latest_return, 2)}`),
      ...(session.placement
        ? [
            el(
              "span",
              { id: "placement" },
              `${["running", "queued"].includes(session.status) ? "runs" : "ran"} on ${placementText(session.placement)}` +
                (session.placement.pid ? `, pid ${session.placement.pid}` : "") +
                `, run ${session.epoch}`,
            ),
            el("span", { id: "provenance" }, provenanceText(session.placement)),
          ]
        : []),
      ...(session.ingest
        ? [
            el(
              "span",
              { id: "ingest", "data-waiting": String(session.ingest.waiting_for_lab) },
              (session.ingest.waiting_for_lab ? "waits for the lab" : "lab keeps up") +
                ` · lag ${session.ingest.lag_s.toFixed(1)} s` +
                (session.ingest.waited_s > 0 ? ` · waited ${session.ingest.waited_s.toFixed(1)} s` : ""),
            ),
          ]
        : []),
      ...(session.error ? [el("span", { class: "error" }, session.error)] : []),
    );
    this.controls.update(session);
    if (session.stop_acknowledged === false && this.alarm.hidden) {
      this.stopAlarm(`rig ${session.source.slice(4)} has not acknowledged the emergency stop`);
    } else if (session.stop_acknowledged === true) {
      this.stopAlarm(null);
    }
  }

  /** The emergency stop of its rig is unconfirmed (an alarm until the rig's states show the latch), or
   * confirmed (``null``). */
  stopAlarm(text: string | null): void {
    this.alarm.hidden = text === null;
    this.alarm.textContent = text ?? "";
  }

  /** "live" only while something runs: a finished session's stream is up, but nothing on it is live. */
  linkState(state: "open" | "reconnecting"): void {
    this.linked = state;
    const active = ["running", "queued"].includes(this.session.status);
    this.link.textContent = state === "reconnecting" ? "reconnecting…" : active ? "live" : "";
    this.link.dataset.state = state;
  }

  stageProgress(fraction: number): void {
    this.stage.value = fraction;
  }
}
