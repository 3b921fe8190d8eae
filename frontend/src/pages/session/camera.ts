import { api } from "../../api";
import { el } from "../../components/dom";

/** One camera frame as the live stream sent it. */
interface Frame {
  l: number;
  tau: number;
  jpeg: string;
  thetaB: number;
  visible: boolean;
  pixel: [number, number] | undefined;
}

/** Frames of a trial kept for the scrub bar: the stream sends at most 30 a second, a goalkeeper shot lasts
 * about a second, so this holds a whole trial with room to spare. */
const KEPT = 400;

/** The goalkeeper's camera (simulated or a rig's `camera` messages): the latest frame with the detection
 * drawn over it (a ring on the detected ball and its bearing θ_b, or "not seen"), a scrub bar over the
 * frames of the latest trajectory, and a replay of any finished trajectory from the frames the lab kept
 * (issue 29, point 10: a finished session's panel was blank). */
export class CameraPanel {
  readonly element: HTMLElement;
  private readonly image = el("img", {
    id: "camera",
    alt: "goalkeeper camera: no frame yet",
    width: "320",
    height: "240",
  });
  private readonly overlay = el("canvas", {
    id: "camera-overlay",
    width: "320",
    height: "240",
    role: "img",
    "aria-label": "ball detection",
  });
  private readonly waiting = el(
    "p",
    { class: "empty", id: "camera-waiting" },
    "No frame yet: frames arrive while a trial runs.",
  );
  private readonly scrub = el("input", {
    type: "range",
    id: "camera-scrub",
    min: "0",
    max: "0",
    value: "0",
    disabled: "",
    "aria-label": "frame of the latest trajectory",
  });
  private readonly live = el("button", { id: "camera-live", disabled: "" }, "live");
  private readonly caption = el("span", { class: "caption", id: "camera-caption" }, "");
  private readonly stored = el("input", {
    id: "camera-l",
    type: "number",
    min: "1",
    step: "1",
    size: "6",
    "aria-label": "stored trajectory to replay",
  });
  private readonly replay = el("button", { id: "camera-replay" }, "replay");
  private playing: number | undefined;
  /** The frames of the trajectory being run, and of the one before it once a new one starts. */
  private current: Frame[] = [];
  private latest: Frame[] = [];
  /** The trajectory being scrubbed: held while the user scrubs, though newer ones end meanwhile. */
  private scrubbed: Frame[] = [];
  private scrubbing = false;

  constructor(
    private readonly sessionId: number,
    /** Seconds between two samples of the plant: a replay plays at the trial's own speed. */
    private readonly ts: number,
  ) {
    this.image.hidden = true;
    this.scrub.oninput = () => {
      this.stopReplay();
      if (!this.scrubbing) this.scrubbed = this.latest;
      this.scrubbing = true;
      this.live.disabled = false;
      const frame = this.scrubbed[Number(this.scrub.value)];
      if (frame) this.show(frame);
    };
    this.replay.onclick = () => void this.open(Number(this.stored.value), true);
    this.live.onclick = () => {
      this.stopReplay();
      this.scrubbing = false;
      this.live.disabled = true;
      this.resetScrub();
      const last = this.current.at(-1) ?? this.latest.at(-1);
      if (last) this.show(last);
    };
    this.element = el(
      "div",
      { class: "camera" },
      el("h3", {}, "Camera"),
      this.waiting,
      el("div", { class: "camera-stack" }, this.image, this.overlay),
      el("div", { class: "controls" }, el("label", {}, "latest trajectory ", this.scrub), this.live, this.caption),
      el("div", { class: "controls" }, el("label", {}, "stored trajectory ", this.stored), this.replay),
    );
  }

  /** The latest trajectory with kept frames, shown at its first frame (a finished session's panel). */
  async openLatest(): Promise<void> {
    const kept = await api.cameraTrajectories(this.sessionId);
    const last = kept.at(-1);
    if (last && this.current.length === 0) await this.open(last.l, false);
  }

  /** Trajectory l's kept frames on the scrub bar; ``play``: played at the trial's speed. */
  private async open(l: number, play: boolean): Promise<void> {
    if (!Number.isInteger(l) || l < 1) return;
    this.stopReplay();
    let frames: Frame[];
    try {
      const replay = await api.cameraReplay(this.sessionId, l);
      frames = replay.frames.map((f) => ({
        l,
        tau: f.tau,
        jpeg: f.jpeg,
        thetaB: f.theta_b,
        visible: f.visible,
        pixel: f.pixel ?? undefined,
      }));
    } catch (error) {
      this.caption.textContent = `trajectory ${String(l)}: ${error instanceof Error ? error.message : String(error)}`;
      return;
    }
    if (frames.length === 0) return;
    this.stored.value = String(l);
    this.scrubbed = frames;
    this.scrubbing = true;
    this.live.disabled = false;
    this.scrub.max = String(frames.length - 1);
    this.scrub.value = "0";
    this.scrub.disabled = false;
    this.scrub.dataset.frames = String(frames.length);
    this.scrub.dataset.trajectory = String(l);
    this.show(frames[0]);
    if (!play) return;
    this.image.dataset.replaying = String(l);
    const began = performance.now();
    const tick = (): void => {
      // the frame whose sample time has come (taus apart by whole sampling periods)
      const elapsed = (performance.now() - began) / 1000;
      let due = 0;
      while (due + 1 < frames.length && (frames[due + 1].tau - frames[0].tau) * this.ts <= elapsed) due++;
      if (String(due) !== this.scrub.value) {
        this.scrub.value = String(due);
        this.show(frames[due]);
      }
      if (due >= frames.length - 1) return this.stopReplay();
      this.playing = window.setTimeout(tick, (this.ts * 1000) / 2);
    };
    tick();
  }

  private stopReplay(): void {
    window.clearTimeout(this.playing);
    this.playing = undefined;
    delete this.image.dataset.replaying;
  }

  close(): void {
    this.stopReplay();
  }

  frame(l: number, tau: number, jpegBase64: string, thetaB: number, visible: boolean, pixel?: [number, number]): void {
    const frame: Frame = { l, tau, jpeg: jpegBase64, thetaB, visible, pixel };
    if (this.current.length > 0 && this.current[0].l !== l) {
      // a new trajectory began: the one before it is now the latest complete one, for the scrub bar
      this.latest = this.current;
      this.current = [];
      if (!this.scrubbing) this.resetScrub();
    }
    if (this.current.length < KEPT) this.current.push(frame);
    this.image.dataset.frames = String(Number(this.image.dataset.frames ?? "0") + 1);
    if (!this.scrubbing) this.show(frame);
  }

  private resetScrub(): void {
    this.scrub.max = String(Math.max(0, this.latest.length - 1));
    this.scrub.value = this.scrub.max;
    this.scrub.disabled = this.latest.length === 0;
    this.scrub.dataset.frames = String(this.latest.length);
    this.scrub.dataset.trajectory = String(this.latest[0]?.l ?? "");
  }

  private show(frame: Frame): void {
    this.waiting.hidden = true;
    this.image.hidden = false;
    this.image.src = `data:image/jpeg;base64,${frame.jpeg}`;
    this.image.alt = `goalkeeper camera, trajectory ${String(frame.l)}, sample ${String(frame.tau)}`;
    this.overlay.dataset.visible = String(frame.visible);
    drawDetection(this.overlay, frame);
    const how = this.playing !== undefined ? " (replay)" : this.scrubbing ? " (scrubbing)" : "";
    this.caption.textContent = `trajectory ${String(frame.l)}, τ = ${String(frame.tau)}${how}`;
    this.image.dataset.tau = String(frame.tau);
  }
}

/** The detection over the frame: a ring where the detector found the ball and a line at its bearing θ_b, or
 * a red "not seen" (the bearing shown is then the held last measurement). A rig reports only θ_b: its ring
 * sits on the bearing line at the frame's middle row. The camera is the simulator's (plants/_camera.py):
 * 90° horizontal field of view. */
function drawDetection(canvas: HTMLCanvasElement, frame: Frame): void {
  const ctx = canvas.getContext("2d");
  if (!ctx) return;
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const focal = w / 2 / Math.tan(Math.PI / 4);
  const bearing = w / 2 + focal * Math.tan(frame.thetaB);
  const degrees = `θ_b = ${((frame.thetaB * 180) / Math.PI).toFixed(1)}°`;
  ctx.font = "14px system-ui";
  if (!frame.visible) {
    ctx.fillStyle = "#ff4040";
    ctx.fillText(`not seen (held ${degrees})`, 8, 18);
    canvas.setAttribute("aria-label", `ball not seen; held bearing ${degrees}`);
    return;
  }
  const [u, v] = frame.pixel ? [frame.pixel[0] * w, frame.pixel[1] * h] : [bearing, h / 2];
  ctx.strokeStyle = "#ffd400";
  ctx.lineWidth = 1;
  ctx.setLineDash([4, 4]);
  ctx.beginPath();
  ctx.moveTo(bearing, 0);
  ctx.lineTo(bearing, h);
  ctx.stroke();
  ctx.setLineDash([]);
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.arc(u, v, 9, 0, 2 * Math.PI);
  ctx.stroke();
  ctx.fillStyle = "#ffffff";
  ctx.fillText(`seen, ${degrees}`, 8, 18);
  canvas.dataset.marker = `${u.toFixed(1)},${v.toFixed(1)}`;
  canvas.setAttribute("aria-label", `ball seen at bearing ${degrees}`);
}
