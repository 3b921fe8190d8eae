import { api, type SessionStatus } from "../../api";
import { el } from "../../components/dom";

type Playable = "trajectory" | "rollout" | "live";

/** The viser 3D view (relayed by the lab) and what it plays: the latest trajectory, a greedy rollout, or
 * the running trial. The view opens on demand (its button, or any of the play buttons): without a GPU its
 * software WebGL took the page's main thread for seconds at a time, and the page's own controls with it. The
 * scene is set to this session's plant from the start (point 9), so it is right whenever it opens. */
export class ViewerPanel {
  readonly element: HTMLElement;
  private readonly frame = el("iframe", { id: "viewer", height: "460", title: "3D view of the plant" });
  private readonly note = el("span", { id: "viewer-note", class: "caption" });
  private readonly live = el("button", { id: "view-live" }, "follow the running trial");
  private readonly open = el("button", { id: "view-open" }, "open the 3D view");
  private url: Promise<string>;

  constructor(private readonly sessionId: number) {
    const replay = el("button", { id: "view-trajectory" }, "replay latest trajectory");
    const rollout = el("button", { id: "view-rollout" }, "greedy rollout from the first X0 state");
    const live = this.live;
    replay.onclick = () => void this.play("trajectory");
    rollout.onclick = () => void this.play("rollout");
    live.onclick = () => void this.play("live");
    this.open.onclick = () => void this.show();
    this.frame.hidden = true;
    this.element = el(
      "div",
      { class: "viewer" },
      el("h3", {}, "3D view"),
      el("div", { class: "controls" }, this.open, replay, rollout, live, this.note),
      this.frame,
    );
    this.url = api
      .view(sessionId, { what: "scene" })
      .then(() => api.viewer())
      .then((info) => {
        this.frame.dataset.plant = String(info.plant);
        return info.url;
      });
    this.url.catch(() => (this.note.textContent = "3D view unavailable"));
  }

  /** Load the view, once. */
  private async show(): Promise<void> {
    if (!this.frame.hidden) return;
    this.frame.src = await this.url;
    this.frame.hidden = false;
    this.open.hidden = true;
  }

  /** "Follow" only while a trial can run (issue 19, point 9: on a finished session it played 0 frames). */
  update(status: SessionStatus): void {
    const running = status === "running";
    this.live.disabled = !running;
    this.live.title = running ? "" : "nothing runs now: start or resume the session to follow it";
  }

  private async play(what: Playable): Promise<void> {
    try {
      await this.show();
      const out = await api.view(this.sessionId, { what, seconds: 4 });
      this.note.textContent = `playing ${what} (${String(out.frames)} frames, ${Number(out.seconds).toFixed(1)} s)`;
      this.note.dataset.playing = what;
    } catch (error) {
      this.note.textContent = String(error);
    }
  }
}
