import { api, type Session, type StreamMessage } from "../../api";
import { CurveChart } from "../../components/curveChart";
import { MetricsChart } from "../../components/metricsChart";
import { el } from "../../components/dom";
import { LiveStream } from "../../components/stream";
import { CameraPanel } from "./camera";
import { ConfigPanel } from "./config";
import { EventLog } from "./events";
import { PolicyMaps } from "./maps";
import { RunNotes } from "./notes";
import { SessionHeader } from "./stats";
import { TrajectoryPanel } from "./trajectory";
import { ViewerPanel } from "./viewer";

/** A session's page: its parts (head and controls, learning curve, maps, latest trajectory, 3D view, camera),
 * each with its own update, driven by the session's live stream. */
const INGEST_EVERY_MS = 2000;

export async function sessionPage(root: HTMLElement, id: number): Promise<() => void> {
  let session: Session = await api.session(id);
  const update = (s: Session): void => {
    session = s;
    header.update(session);
    viewer.update(session.status);
  };
  const header = new SessionHeader(session, update);
  const curveBox = el("div", { id: "curve" });
  const maps = new PolicyMaps(id, session.plant);
  const trajectory = new TrajectoryPanel(id, session.plant);
  const viewer = new ViewerPanel(id);
  const plantInfo = (await api.plants()).find((p) => p.name === session.plant);
  const camera = new CameraPanel(id, plantInfo?.ts ?? 0.04);
  const metrics = new MetricsChart([id], [`#${String(id)}`], plantInfo?.ts ?? null);
  void metrics.refresh();
  const config = new ConfigPanel(session);
  void config.load();
  const events = new EventLog(id);
  void events.refresh();
  // the camera sits beside the curve (point 5); the panels share the screen's width (point 7)
  const curveRow = el("div", { class: "curve-row wide" }, curveBox);
  if (plantInfo?.capabilities?.camera === true) {
    curveRow.append(camera.element);
    if (session.status !== "running") void camera.openLatest().catch(() => undefined);
  }
  viewer.element.classList.add("wide");
  // a new run with this one's plant, source, algorithm, seed and settings, to change one thing
  const clone = el("a", { href: `#/new?clone=${String(id)}`, class: "button", id: "clone-run" }, "clone this run");
  // which plant exactly: its origin, version and fingerprint (a plug-in's or a plant file's too)
  const origin = session.plant_origin;
  const badge = el(
    "span",
    { class: "plant-badge", id: "plant-badge", title: session.plant_fingerprint ?? "not recorded" },
    `${plantInfo?.title ?? session.plant} · ${origin === null ? "origin not recorded" : `${origin.kind} ${origin.kind === "built-in" ? "" : origin.name} ${origin.version}`.replace(/\s+/g, " ").trim()}` +
      (session.plant_fingerprint === null ? "" : ` · ${session.plant_fingerprint.slice(0, 12)}`),
  );
  root.append(
    header.element,
    el("div", { class: "toolbar" }, clone, badge),
    new RunNotes(id, session).element,
    config.element,
    events.element,
    el("div", { class: "session-grid" }, curveRow, metrics.element, maps.element, trajectory.element, viewer.element),
  );
  update(session);

  const onRig = session.source.startsWith("rig:");
  // the legend lists a near-optimal line only where there is one (issue 29, point 9: the goalkeeper's
  // listed a line that does not exist)
  const reference = onRig ? null : ((await api.reference(session.plant).catch(() => null))?.mean_return ?? null);
  const chart = new CurveChart(
    curveBox,
    "average return over X0",
    reference === null ? null : "near-optimal (simulator, the paper's X0)",
    { ts: plantInfo?.ts ?? null },
  );
  if (reference !== null) chart.setReference(reference);
  const why = onRig
    ? // a rig evaluates from its own start states (the paper's real-system X0, reached by driving the rig):
      // the simulator's near-optimal line is not its scale
      "No near-optimal line: this rig is evaluated from its own start states, not the simulator's X0."
    : reference === null
      ? `No near-optimal line: the ${session.plant} has no near-optimal reference.`
      : null;
  if (why) curveBox.append(el("p", { class: "note", id: "reference-note" }, why));
  // the curve so far in one request; the stream then sends only what comes after it
  const history = await api.curve(id);
  chart.add(history);
  curveBox.dataset.points = String(chart.length);
  const lastSeen = history.length > 0 ? history[history.length - 1].l : -1;
  if (session.progress.trajectories > 0) {
    void maps.refresh();
    trajectory.show(session.progress.trajectories);
  }

  // a learner's series re-read at most once a second while stages come in (not on every stage of a fast run)
  let metricsTimer: number | undefined;
  const scheduleMetrics = (): void => {
    if (metricsTimer !== undefined || document.hidden) return;
    metricsTimer = window.setTimeout(() => {
      metricsTimer = undefined;
      void metrics.refresh();
    }, 1000);
  };
  let ingestReadAt = 0;
  const onMessage = (msg: StreamMessage) => {
    switch (msg.type) {
      case "evaluation":
        chart.add([msg]);
        curveBox.dataset.points = String(chart.length);
        session.progress.latest_return = msg.return;
        header.update(session);
        break;
      case "trajectory":
        session.progress.trajectories = msg.l;
        session.progress.samples = msg.samples;
        session.progress.interaction_seconds = msg.interaction_time;
        session.progress.exploration = msg.exploration;
        trajectory.show(msg.l);
        header.update(session);
        break;
      case "snapshot":
        maps.schedule();
        // on a Ray node the lab's ingest (lag, waiting) changes as it runs: re-read it now and then
        if (session.placement?.executor === "ray" && Date.now() - ingestReadAt > INGEST_EVERY_MS) {
          ingestReadAt = Date.now();
          void api.session(id).then((s) => {
            session.ingest = s.ingest;
            header.update(session);
          });
        }
        break;
      case "stage_progress":
        header.stageProgress(msg.fraction);
        break;
      case "stage":
        header.stageProgress(1);
        session.progress.updates = msg.total_updates;
        scheduleMetrics();
        break;
      case "status":
        void api.session(id).then(update);
        void events.refresh();
        break;
      case "alarm":
        header.stopAlarm(msg.alarm);
        void events.refresh();
        break;
      case "state":
        if (msg.frame_jpeg)
          camera.frame(msg.l, msg.tau, msg.frame_jpeg, msg.x[0], msg.ball_visible ?? false, msg.ball_pixel);
        break;
    }
  };
  const stream = new LiveStream(`/api/sessions/${id}/stream`, onMessage, (state) => header.linkState(state), lastSeen);
  return () => {
    stream.close();
    maps.close();
    trajectory.close();
    camera.close();
    header.close();
    chart.close();
    metrics.close();
    if (metricsTimer !== undefined) window.clearTimeout(metricsTimer);
  };
}
