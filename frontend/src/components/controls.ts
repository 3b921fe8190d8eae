import { api, ApiError, type Session, type SessionAction } from "../api";
import { el } from "./dom";

const LABELS: Record<SessionAction, string> = {
  start: "start",
  resume: "resume",
  pause: "pause",
  stop: "stop",
  delete: "delete",
};

/** A session's buttons, one per action its status allows now (the server's list, ``session.actions``).
 * They are rebuilt only when that list changes: rebuilt on every update, a button (the emergency stop among
 * them) could be replaced under the pointer between press and release. */
export class SessionControls {
  readonly element: HTMLElement;
  private shown = "";

  constructor(
    private readonly onDone: (session: Session | null) => void,
    private readonly only: readonly SessionAction[] = ["start", "resume", "pause", "stop", "delete"],
    tag: "div" | "td" = "div",
    /** Told of an action the moment its button is pressed, before the server answers (for "pausing…"). */
    private readonly onPress: (action: SessionAction) => void = () => undefined,
  ) {
    this.element = el(tag, { class: "controls" });
  }

  update(session: Session): void {
    const actions = session.actions.filter((a) => this.only.includes(a));
    const key = actions.join(",");
    if (key === this.shown) return;
    this.shown = key;
    this.element.replaceChildren(...actions.map((action) => this.button(session, action)));
  }

  private button(session: Session, action: SessionAction): HTMLButtonElement {
    const id = session.id;
    // a rig's stop is its emergency stop and waits for nothing; a simulated run's stop only ends it for good
    const asked = action === "stop" && !session.source.startsWith("rig:");
    const danger = action === "stop" || action === "delete";
    const label = action === "stop" && !asked ? "emergency stop" : LABELS[action];
    const button = el("button", { "data-action": action, class: danger ? "danger" : "" }, label);
    button.onclick = async () => {
      try {
        if (action === "delete") {
          if (!confirm(`Delete session ${id} and all its samples?`)) return;
          await api.deleteSession(id);
          this.onDone(null);
        } else {
          if (asked && !confirm(`Stop session ${id} for good? A stopped run cannot be resumed (pause can).`)) return;
          this.onPress(action);
          this.onDone(await api.control(id, action));
        }
      } catch (error) {
        alert(error instanceof ApiError ? error.message : String(error));
      }
    };
    return button;
  }
}
