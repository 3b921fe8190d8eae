import { api, type SessionStatus } from "../../api";
import { el } from "../../components/dom";

type Playable = "trajectory" | "rollout" | "live";

/** The viser 3D view (relayed by the lab) and what it plays: the latest trajectory, a greedy rollout, or
 * the running trial. */
export class ViewerPanel {
  readonly element: HTMLElement;
  private readonly frame = el("iframe", { id: "viewer", height: "460", title: "3D view of the plant" });
  private readonly note = el("span", { id: "viewer-note", class: "caption" });
  private readonly live = el("button", { id: "view-live" }, "follow the running trial");

  constructor(private readonly sessionId: number) {
    const replay = el("button", { id: "view-trajectory" }, "replay latest trajectory");
    const rollout = el("button", { id: "view-rollout" }, "greedy rollout from the first X0 state");
    const live = this.live;
    replay.onclick = () => void this.play("trajectory");
    rollout.onclick = () => void this.play("rollout");
    live.onclick = () => void this.play("live");
    this.element = el(
      "div",
      { class: "viewer" },
      el("h3", {}, "3D view"),
      el("div", { class: "controls" }, replay, rollout, live, this.note),
      this.frame,
    );
    // the scene shows this session's plant from the start, not whichever plant played last (point 9)
    api
      .view(sessionId, { what: "scene" })
      .then(() => api.viewer())
      .then((info) => {
        this.frame.src = info.url;
        this.frame.dataset.plant = String(info.plant);
      })
      .catch(() => (this.note.textContent = "3D view unavailable"));
  }

  /** "Follow" only while a trial can run (issue 19, point 9: on a finished session it played 0 frames). */
  update(status: SessionStatus): void {
    const running = status === "running";
    this.live.disabled = !running;
    this.live.title = running ? "" : "nothing runs now: start or resume the session to follow it";
  }

  private async play(what: Playable): Promise<void> {
    try {
      const out = await api.view(this.sessionId, { what, seconds: 4 });
      this.note.textContent = `playing ${what} (${String(out.frames)} frames, ${Number(out.seconds).toFixed(1)} s)`;
      this.note.dataset.playing = what;
    } catch (error) {
      this.note.textContent = String(error);
    }
  }
}
