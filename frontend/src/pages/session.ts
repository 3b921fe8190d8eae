import { api, type Session, type StreamMessage, type TrajectorySummary } from "../api";
import { CurveChart, lineChart } from "../components/charts";
import { el, fmt } from "../components/dom";
import { drawPolicy } from "../components/heatmap";
import { LiveStream } from "../components/stream";

/** The detected ball's bearing on the frame: the column the detector found, and θ_b in degrees. The camera
 * is the simulator's (plants/_camera.py): 90° horizontal field of view. */
function drawBallMarker(canvas: HTMLCanvasElement, thetaB: number, visible: boolean): void {
  const ctx = canvas.getContext("2d");
  if (!ctx) return;
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const focal = w / 2 / Math.tan(Math.PI / 4);
  const u = w / 2 + focal * Math.tan(thetaB);
  ctx.strokeStyle = visible ? "#ffd400" : "#ff4040";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(u, 0);
  ctx.lineTo(u, h);
  ctx.stroke();
  ctx.beginPath();
  ctx.arc(u, h / 2 + 4, 9, 0, 2 * Math.PI);
  ctx.stroke();
  ctx.fillStyle = "#ffffff";
  ctx.font = "14px system-ui";
  ctx.fillText(`θ_b = ${((thetaB * 180) / Math.PI).toFixed(1)}°${visible ? "" : " (not seen)"}`, 8, 18);
}

export async function sessionPage(root: HTMLElement, id: number): Promise<() => void> {
  let session: Session = await api.session(id);
  const title = el("h2", {}, `Session #${id}: ${session.algorithm} on ${session.plant}`);
  const status = el("span", { id: "session-status", class: `status ${session.status}` }, session.status);
  const link = el("span", { id: "link-state" }, "");
  const stats = el("div", { id: "stats", class: "stats" });
  const controls = el("div", { class: "controls" });
  const stage = el("progress", { id: "stage-progress", max: "1", value: "0" });
  const curveBox = el("div", { id: "curve" });
  const actionCanvas = el("canvas", { id: "policy-map", width: "300", height: "300" });
  const qCanvas = el("canvas", { id: "q-map", width: "300", height: "300" });
  const mapLabel = el("p", { class: "caption" }, "");
  const trajBox = el("div", { id: "trajectory" });
  const camera = el("img", { id: "camera", alt: "goalkeeper camera", width: "320", height: "240" });
  const overlay = el("canvas", { id: "camera-overlay", width: "320", height: "240" });
  const viewerFrame = el("iframe", { id: "viewer", width: "900", height: "460", title: "3D view" });
  const replay = el("button", { id: "view-trajectory" }, "replay latest trajectory");
  const rollout = el("button", { id: "view-rollout" }, "greedy rollout from the first X0 state");
  const live = el("button", { id: "view-live" }, "follow the running trial");
  const timingBox = el("div", { id: "rig-timing", class: "stats" });
  const timingHistory = el("div", { id: "timing-history" });
  const viewerNote = el("span", { id: "viewer-note", class: "caption" });
  const viewerBox = el("div", { class: "viewer" }, el("h3", {}, "3D view"), el("div", { class: "controls" }, replay, rollout, live, viewerNote), viewerFrame);
  const cameraBox = el("div", { class: "camera" }, el("h3", {}, "Camera (detected ball and θ_b)"), el("div", { class: "camera-stack" }, camera, overlay));

  root.append(
    el("div", { class: "session-head" }, title, status, link),
    controls,
    stats,
    el("div", {}, el("span", {}, "update stage "), stage),
    curveBox,
    el("div", { class: "maps" }, el("div", {}, el("h3", {}, "Greedy policy"), actionCanvas), el("div", {}, el("h3", {}, "max Q"), qCanvas)),
    mapLabel,
    timingHistory,
    el("h3", {}, "Latest trajectory"),
    timingBox,
    trajBox,
    viewerBox,
  );
  if (session.plant === "goalkeeper") root.append(cameraBox);

  const chart = new CurveChart(curveBox, "average return over X0");
  api.reference(session.plant).then((ref) => chart.setReference(ref.mean_return)).catch(() => undefined);
  // the curve so far in one request; the stream then sends only what comes after it
  const history = await api.curve(id);
  chart.add(history);
  curveBox.dataset.points = String(chart.length);
  const lastSeen = history.length > 0 ? history[history.length - 1].l : -1;

  const renderStats = () => {
    const p = session.progress;
    status.textContent = session.status;
    status.className = `status ${session.status}`;
    stats.replaceChildren(
      el("span", {}, `trajectories ${p.trajectories}/${p.total_trajectories}`),
      el("span", {}, `samples ${p.samples}`),
      el("span", {}, `interaction ${fmt(p.interaction_seconds)} s`),
      el("span", {}, `updates ${p.updates.toLocaleString()}`),
      el("span", {}, `ε ${fmt(p.exploration.epsilon, 3)}`),
      el("span", { id: "latest-return" }, `latest return ${fmt(p.latest_return, 2)}`),
      ...(session.error ? [el("span", { class: "error" }, session.error)] : []),
    );
    // The buttons are rebuilt only when the status changes: rebuilt on every progress message, a button
    // (the emergency stop among them) could be replaced under the pointer between press and release.
    if (controls.dataset.status === session.status) return;
    controls.dataset.status = session.status;
    const actions: Record<string, string[]> = {
      created: ["start"], queued: ["pause", "stop"], running: ["pause", "stop"], paused: ["resume", "stop"], interrupted: ["resume", "stop"],
    };
    controls.replaceChildren(
      ...(actions[session.status] ?? []).map((a) => {
        const b = el("button", { "data-action": a, class: a === "stop" ? "danger" : "" }, a === "stop" ? "stop (emergency)" : a);
        b.onclick = async () => {
          session = await api.control(id, a as "start" | "pause" | "resume" | "stop");
          renderStats();
        };
        return b;
      }),
    );
  };
  renderStats();

  let visited: number[][] = [];
  const refreshMaps = async () => {
    try {
      const [map, samples] = await Promise.all([api.policy(id, 60), api.samples(id, 0, 100_000)]);
      // the paper shows 10% of the samples
      visited = samples.samples.x.filter((_, i) => i % 10 === 0);
      drawPolicy(actionCanvas, map, "action", visited);
      drawPolicy(qCanvas, map, "q");
      mapLabel.textContent = `after trajectory ${map.l}: ${map.names[0]} → , ${map.names[1]} ↑; black = most negative action, white = most positive`;
    } catch {
      mapLabel.textContent = "no policy yet";
    }
  };
  // the rig's timing over the whole session: one point per trial
  const refreshTimingHistory = async () => {
    const timed = (await api.trajectoryList(id)).filter((t) => t.timing !== null);
    if (timed.length < 2) return;
    const value = (t: TrajectorySummary, key: string) => Number(t.timing?.[key] ?? 0);
    lineChart(
      timingHistory,
      "rig timing per trial",
      timed.map((t) => t.l),
      [
        { label: "latency p99 [ms]", values: timed.map((t) => value(t, "latency_ms_p99")) },
        { label: "missed deadlines", values: timed.map((t) => value(t, "missed_deadlines")) },
        { label: "rig overruns", values: timed.map((t) => value(t, "rig_overruns")) },
      ],
      { xLabel: "trial" },
    );
    timingHistory.dataset.trials = String(timed.length);
  };
  let shownTrajectory = 0;
  const refreshTrajectory = async (l: number) => {
    if (l < shownTrajectory) return;
    shownTrajectory = l;
    const t = await api.trajectory(id, l);
    if (l < shownTrajectory) return; // a newer one was asked for while this one loaded
    if (t.timing) {
      void refreshTimingHistory();
      const ms = (v: number | null | undefined) => (v === null || v === undefined ? "–" : `${v.toFixed(2)} ms`);
      timingBox.replaceChildren(
        el("span", {}, `rig timing, trial ${l}:`),
        el("span", {}, `latency p50 ${ms(t.timing.latency_ms_p50)}`),
        el("span", {}, `p99 ${ms(t.timing.latency_ms_p99)}`),
        el("span", {}, `max ${ms(t.timing.latency_ms_max)}`),
        el("span", {}, `jitter max ${ms(t.timing.jitter_ms_max)}`),
        el("span", { id: "missed-deadlines" }, `missed deadlines ${String(t.timing.missed_deadlines)}`),
        el("span", { title: "samples for which the rig itself woke late" }, `rig overruns ${String(t.timing.rig_overruns ?? 0)}`),
      );
    }
    const names = (await api.plants()).find((p) => p.name === session.plant)?.state.map((s) => s.name) ?? [];
    lineChart(
      trajBox,
      `trajectory ${l}${t.outcome ? ` (${t.outcome})` : ""}`,
      t.t.slice(0, -1),
      [...names.map((n, d) => ({ label: n, values: t.states.slice(0, -1).map((s) => s[d]) })), { label: "u", values: t.actions.map((a) => a[0]) }, { label: "r", values: t.rewards }],
    );
  };
  // maps follow every stored snapshot, at most twice a second
  let mapsTimer: number | undefined;
  let mapsDirty = false;
  const scheduleMaps = () => {
    mapsDirty = true;
    if (mapsTimer !== undefined) return;
    mapsTimer = window.setTimeout(async () => {
      mapsTimer = undefined;
      if (!mapsDirty) return;
      mapsDirty = false;
      await refreshMaps();
    }, 500);
  };
  if (session.progress.trajectories > 0) {
    void refreshMaps();
    void refreshTrajectory(session.progress.trajectories);
  }

  api.viewer()
    .then((info) => {
      viewerFrame.src = info.url;
    })
    .catch(() => (viewerNote.textContent = "3D view unavailable"));
  const play = async (what: "trajectory" | "rollout" | "live") => {
    try {
      const out = await api.view(id, { what, seconds: 4 });
      viewerNote.textContent = `playing ${what} (${String(out.frames)} frames, ${Number(out.seconds).toFixed(1)} s)`;
      viewerNote.dataset.playing = what;
    } catch (error) {
      viewerNote.textContent = String(error);
    }
  };
  replay.onclick = () => void play("trajectory");
  rollout.onclick = () => void play("rollout");
  live.onclick = () => void play("live");

  const stream = new LiveStream(
    `/api/sessions/${id}/stream`,
    (msg: StreamMessage) => {
      if (msg.type === "evaluation") {
        chart.add([msg]);
        curveBox.dataset.points = String(chart.length);
        session.progress.latest_return = msg.return;
        renderStats();
      } else if (msg.type === "trajectory") {
        session.progress.trajectories = msg.l;
        session.progress.samples = msg.samples;
        session.progress.interaction_seconds = msg.interaction_time;
        void refreshTrajectory(msg.l);
        renderStats();
      } else if (msg.type === "snapshot") {
        scheduleMaps();
      } else if (msg.type === "stage_progress") {
        stage.value = msg.fraction;
      } else if (msg.type === "stage") {
        stage.value = 1;
        session.progress.updates = msg.total_updates;
      } else if (msg.type === "status") {
        void api.session(id).then((s) => {
          session = s;
          renderStats();
        });
      } else if (msg.type === "state" && msg.frame_jpeg) {
        camera.src = `data:image/jpeg;base64,${msg.frame_jpeg}`;
        camera.dataset.frames = String(Number(camera.dataset.frames ?? "0") + 1);
        drawBallMarker(overlay, msg.x[0], msg.ball_visible ?? true);
      }
    },
    (state) => (link.textContent = state === "open" ? "live" : "reconnecting…"),
    lastSeen,
  );
  return () => stream.close();
}
