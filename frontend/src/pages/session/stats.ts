import { placementText, type Session } from "../../api";
import { SessionControls } from "../../components/controls";
import { el, fmt } from "../../components/dom";

/** The exploration in use while the latest trajectory ran: ε for ε-greedy, the temperature for softmax. */
function explorationText(session: Session): string {
  const softmax = session.config.exploration === "softmax";
  const value = session.progress.exploration[softmax ? "temperature" : "epsilon"];
  return softmax ? `temperature ${fmt(value, 3)}` : `ε ${fmt(value, 3)}`;
}

/** The head of a session page: title, status, link state, controls, the progress figures and the running
 * update stage. ``update`` redraws the figures; the controls change only with the allowed actions. */
export class SessionHeader {
  readonly element: HTMLElement;
  private readonly status = el("span", { id: "session-status" });
  private readonly link = el("span", { id: "link-state" }, "");
  private readonly stats = el("div", { id: "stats", class: "stats" });
  private readonly stage = el("progress", { id: "stage-progress", max: "1", value: "0" });
  private readonly controls: SessionControls;

  constructor(session: Session, onControl: (session: Session) => void) {
    this.controls = new SessionControls((s) => s && onControl(s), ["start", "resume", "pause", "stop"]);
    this.controls.element.id = "session-controls";
    this.element = el(
      "div",
      {},
      el(
        "div",
        { class: "session-head" },
        el(
          "h2",
          {},
          `Session #${session.id}: ${session.algorithm} on ${session.plant}` +
            (session.source.startsWith("rig:") ? ` (rig ${session.source.slice(4)})` : " (simulated)") +
            `, seed ${session.seed}`,
        ),
        this.status,
        this.link,
      ),
      this.controls.element,
      this.stats,
      el("div", {}, el("span", {}, "update stage "), this.stage),
    );
  }

  update(session: Session): void {
    const p = session.progress;
    this.status.textContent = session.status;
    this.status.className = `status ${session.status}`;
    this.stats.replaceChildren(
      el("span", {}, `trajectories ${p.trajectories}/${p.total_trajectories}`),
      el("span", {}, `samples ${p.samples}`),
      el("span", {}, `interaction ${fmt(p.interaction_seconds)} s`),
      el("span", {}, `updates ${p.updates.toLocaleString()}`),
      el("span", { id: "exploration" }, explorationText(session)),
      el("span", { id: "latest-return" }, `latest return ${fmt(p.latest_return, 2)}`),
      ...(session.placement ? [el("span", { id: "placement" }, `runs on ${placementText(session.placement)}`)] : []),
      ...(session.error ? [el("span", { class: "error" }, session.error)] : []),
    );
    this.controls.update(session);
  }

  linkState(state: "open" | "reconnecting"): void {
    this.link.textContent = state === "open" ? "live" : "reconnecting…";
  }

  stageProgress(fraction: number): void {
    this.stage.value = fraction;
  }
}
