import { api, type SessionStatus } from "../../api";
import { el } from "../../components/dom";

type Playable = "trajectory" | "rollout" | "live";

/** A key of this tab's own: 16 random bytes, URL-safe (``crypto.randomUUID`` needs a secure context, and a
 * lab on a LAN address is not one). */
function viewerKey(): string {
  const bytes = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

/** The viser 3D view (relayed by the lab) and what it plays: the latest trajectory, a greedy rollout, or
 * the running trial. The view opens on demand (its button, or any of the play buttons): without a GPU its
 * software WebGL took the page's main thread for seconds at a time, and the page's own controls with it. The
 * scene is set to this session's plant from the start (point 9), so it is right whenever it opens. Each
 * page has a view of its own (issue 29, point 8): another tab on another session changes nothing here. */
export class ViewerPanel {
  readonly element: HTMLElement;
  private readonly frame = el("iframe", { id: "viewer", height: "460", title: "3D view of the plant" });
  private readonly note = el("span", { id: "viewer-note", class: "caption" });
  private readonly live = el("button", { id: "view-live" }, "follow the running trial");
  private readonly open = el("button", { id: "view-open" }, "open the 3D view");
  private url: Promise<string>;
  private readonly key = viewerKey();

  constructor(private readonly sessionId: number) {
    this.frame.dataset.viewer = this.key;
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
      .view(sessionId, { what: "scene", viewer: this.key })
      .then(() => api.viewer(this.key))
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
      const out = await api.view(this.sessionId, { what, seconds: 4, viewer: this.key });
      this.note.textContent = `playing ${what} (${String(out.frames)} frames, ${Number(out.seconds).toFixed(1)} s)`;
      this.note.dataset.playing = what;
    } catch (error) {
      this.note.textContent = String(error);
    }
  }
}
