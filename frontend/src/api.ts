// Typed client for the lab's HTTP API. The types mirror the service's OpenAPI schema
// (tests/frontend/test_api_types.py checks the field names against /openapi.json).
import { connection } from "./components/connection";

export interface Health {
  /** "degraded" when the lab cannot do work it has room for; problems says why. */
  status: "ok" | "degraded";
  version: string;
  // the rest only with the token (the dashboard has it)
  problems?: string[];
  database?: string;
  zenoh?: Record<string, unknown>;
  workers?: { size: number; running: number[]; queued: number[]; ingest?: IngestLoad };
}

/** With the Ray executor: the lab's ingest of what the sessions on the cluster send. */
export interface IngestLoad {
  steps_per_s: number;
  steps_total: number;
  commit_ms_p50: number;
  commit_ms_p99: number;
  /** The largest lag of any session: seconds from a step made on its node to committed here. */
  lag_s: number;
  sessions: number;
  /** Sessions whose outbox on the node is full: they wait for the lab before their next step. */
  waiting_for_lab: number;
  writer_queue: number;
  in_flight_bytes: number;
}

/** How the lab keeps up with one session on a Ray node. */
export interface SessionIngest {
  lag_s: number;
  waiting_for_lab: boolean;
  waited_s: number;
  backlog_steps: number;
}

/** "ingest 4 812 steps/s · lag 0.4 s · 2 sessions wait for the lab", or "" without the Ray executor. */
export function ingestText(load: IngestLoad | undefined): string {
  if (!load) return "";
  const n = load.waiting_for_lab;
  const waiting = n ? ` · ${n} ${n === 1 ? "session waits" : "sessions wait"} for the lab` : "";
  return `ingest ${Math.round(load.steps_per_s).toLocaleString()} steps/s · lag ${load.lag_s.toFixed(1)} s${waiting}`;
}

export interface StateDim {
  name: string;
  unit: string;
  low: number;
  high: number;
  wraps: boolean;
}
export interface PlantSummary {
  name: string;
  title: string;
  ts: number;
  gamma: number;
  trial_steps: number;
  state: StateDim[];
  action: { name: string; unit: string; low: number; high: number }[];
  actions: number[][];
  episodic: boolean;
  /** What the plant can do; the dashboard follows these, never the plant's name. */
  capabilities?: { camera: boolean; easy_mission_guide: boolean; rig_reaches_eval_states: boolean };
  kind?: "simulated" | "rig";
  rig?: string;
  /** Where a registered plant comes from (built-in, plugin, plant file) and its fingerprint. */
  origin?: { kind: string; name: string; version: string };
  fingerprint?: string;
}

export interface Hyperparameter {
  name: string;
  type: string;
  default: number | string | boolean | number[] | null;
  range: [number, number | null] | null; // null: no upper bound (JSON has no infinity)
  choices: string[] | null;
  doc: string;
  /** The other settings' values for which this one matters (null: always). */
  applies_when: Record<string, string[]> | null;
}
export interface AlgorithmInfo {
  name: string;
  summary: string;
  /** False for the deep baselines where their optional install is missing; ``install`` says how to add it. */
  installed: boolean;
  install: string | null;
  hyperparameters: Record<string, Hyperparameter[]>;
}

export interface Progress {
  trajectories: number;
  total_trajectories: number;
  samples: number;
  interaction_seconds: number;
  updates: number;
  exploration: Record<string, number>;
  latest_return: number | null;
  best_return: number | null;
}

/** A session's status, as the server's status machine names them (backend/services/session_status.py). */
export type SessionStatus =
  "created" | "queued" | "running" | "paused" | "finished" | "stopped" | "failed" | "interrupted";
export const SESSION_STATUSES: readonly SessionStatus[] = [
  "created",
  "queued",
  "running",
  "paused",
  "finished",
  "stopped",
  "failed",
  "interrupted",
];
/** What a session's status allows now; each session lists its own (``actions``). */
export type SessionAction = "start" | "resume" | "pause" | "stop" | "delete";
export type BulkAction = "start" | "pause" | "resume" | "stop";
/** What one call does to runs picked in the run table (tag and untag carry the tag). */
export type SelectionAction = BulkAction | "delete" | "tag" | "untag";

/** What one action on many runs did (POST /api/experiments/{id}/{action} and the like). */
export interface BulkResult {
  action: SelectionAction;
  changed: number[];
  skipped: { session: number; reason: string }[];
}
export type ControlAction = Exclude<SessionAction, "delete">;

export interface Session {
  id: number;
  experiment_id: number | null;
  plant: string;
  source: string;
  algorithm: string;
  seed: number;
  status: SessionStatus;
  config: Record<string, unknown>;
  created_at: number;
  started_at: number | null;
  finished_at: number | null;
  error: string | null;
  paused_by: string | null;
  /** The exact plant it was created on (null: older than the lab's plant records). */
  plant_fingerprint: string | null;
  plant_origin: { kind: string; name: string; version: string } | null;
  progress: Progress;
  actions: SessionAction[];
  /** Where it runs now, or where its last run went (kept after it ended). */
  placement: Placement | null;
  /** The run epoch that owns the session (every start or resume takes the next one). */
  epoch: number;
  /** On a rig, whether its rig acknowledged its latest emergency stop (null when none was asked for). */
  stop_acknowledged: boolean | null;
  /** How the lab keeps up with the steps of a session on a Ray node (null for a local worker). */
  ingest: SessionIngest | null;
  /** The user's name, tags and notes (PATCH /api/sessions/{id}). */
  name: string | null;
  tags: string[];
  notes: string;
  /** Its experiment's name (a sweep point's is "sweep name: its settings") and the sweep, if any. */
  experiment_name: string | null;
  sweep_id: number | null;
}

/** One line of a session's lifecycle log (``GET /api/sessions/{id}/events``). */
export interface SessionEvent {
  id: number;
  at: number;
  level: "info" | "warning" | "error";
  kind: string;
  message: string;
  data: Record<string, unknown> | null;
}

/** Where a session runs or ran: a local worker process, or a Ray actor on a cluster node. */
export interface Placement {
  executor: "local" | "ray";
  host: string | null;
  node?: string | null;
  pid?: number | null;
  /** The machine and the code a run ran on (services/provenance.py), and its learning's kernels. */
  cpu?: string;
  cores?: number;
  os?: string;
  python?: string;
  lab_version?: string;
  commit?: string | null;
  backend?: string;
}

/** "Intel Xeon … (2 cores) · Linux 6.1 · Python 3.11.7 · lab 0.1.0, commit 1a2b3c · C replay kernel", or "". */
export function provenanceText(p: Placement | null): string {
  if (!p || !p.cpu) return "";
  return [
    `${p.cpu}${p.cores ? ` (${p.cores} cores)` : ""}`,
    p.os,
    p.python ? `Python ${p.python}` : undefined,
    p.lab_version ? `lab ${p.lab_version}${p.commit ? `, commit ${p.commit}` : ""}` : undefined,
    p.backend,
  ]
    .filter(Boolean)
    .join(" · ");
}

/** "ray node 3bc3ca00 (host)", "local worker (host)", or "" when it does not run. */
export function placementText(p: Placement | null): string {
  if (!p) return "";
  const where = p.executor === "ray" ? `ray node ${(p.node ?? "?").slice(0, 8)}` : "local worker";
  return p.host ? `${where} (${p.host})` : where;
}

export interface SessionPage {
  items: Session[];
  offset: number;
  limit: number;
  /** Sessions matching the filters over every page. */
  total: number;
  order: "oldest" | "newest";
  /** What the page is sorted by on the server (id, a column, setting.name). */
  sort: string;
  descending: boolean;
}

/** The runs sharing one value of a grouping key (``GET /api/session-groups``). */
export interface SessionGroup {
  value: unknown;
  runs: number;
  statuses: Record<string, number>;
  /** Runs with an evaluation (the means are over these). */
  evaluated: number;
  latest_mean: number | null;
  latest_sd: number | null;
  best_mean: number | null;
}
export interface SessionGroups {
  by: string;
  groups: SessionGroup[];
  total: number;
}

/** The run table's stream: rows that changed, and the newest id and count when runs came or went. */
export type TableMessage = { type: "changed"; ids: number[] } | { type: "membership"; newest: number; count: number };
export interface CurvePoint {
  l: number;
  interaction_time: number;
  return: number;
  /** Updates made by then, and the session's compute (wall) seconds (``?compute=true``; null where not kept). */
  updates?: number | null;
  wall?: number | null;
}
/** Every series a session's learning stages reported, by name (a learner's own scalars, ε, replay size). */
export interface Metrics {
  names: string[];
  series: Record<string, { l: number[]; interaction_time: (number | null)[]; value: number[] }>;
}
export interface PolicyMap {
  l: number;
  dims: number[];
  names: string[];
  units: string[];
  /** The state the other dimensions are held at. */
  fixed: number[];
  x: number[];
  y: number[];
  action: number[][];
  /** Every action component's grid (the manipulator has two torques). */
  actions: number[][][];
  action_names: string[];
  action_units: string[];
  /** The discrete action set, one row per action. */
  action_set: number[][];
  action_index: number[][];
  q_max: number[][];
}
/** A trajectory's camera frames as the lab kept them (``GET /api/sessions/{id}/camera/{l}``). */
export interface CameraReplay {
  session: number;
  l: number;
  frames: { tau: number; jpeg: string; visible: boolean; pixel: [number, number] | null; theta_b: number }[];
}
export interface TrajectoryData {
  l: number;
  t: number[];
  states: number[][];
  actions: number[][];
  rewards: number[];
  outcome: string | null;
  timing: Record<string, number | null> | null;
  /** Per sample: the transition was not one sampling period (kept out of replay); null when none was. */
  broken: boolean[] | null;
}
export interface TrajectorySummary {
  l: number;
  first_k: number;
  length: number;
  outcome: string | null;
  timing: Record<string, number | null> | null;
}
export interface Experiment {
  id: number;
  name: string;
  plant: string;
  algorithms: string[];
  runs: number;
  params: Record<string, unknown>;
  created_at: number;
  sessions: Session[];
}
export interface ExperimentSummary {
  id: number;
  name: string;
  plant: string;
  algorithms: string[];
  runs: number;
  created_at: number;
  sessions: number;
  statuses: Record<string, number>;
}
export interface Band {
  time: number[];
  mean: number[];
  min: number[];
  max: number[];
  ci_low: number[];
  ci_high: number[];
  runs: number;
  per_run?: { session: number; seed: number; curve: CurvePoint[] }[];
}
export interface ExperimentCurves {
  experiment: number;
  algorithms: Record<string, Band>;
}
export interface Reference {
  plant: string;
  mean_return: number | null;
  grid: number | null;
  note: string;
}

export type SweepMetric = "final" | "auc" | "time_to_5";
export interface SweepScore {
  value: number | null;
  ci_low: number | null;
  ci_high: number | null;
  runs: number;
}
export interface SweepPoint {
  index: number;
  params: Record<string, number | string | boolean>;
  experiment: number;
  sessions: number;
  finished: number;
  failed: number;
  score: SweepScore;
}
export interface Sweep {
  id: number;
  name: string;
  plant: string;
  algorithm: string;
  created_at: number;
  spec: Record<string, unknown>;
  metric: SweepMetric;
  reference: number | null;
  sessions: number;
  finished: number;
  points: SweepPoint[];
  ranking: number[];
  /** Each swept setting's share of the score's variation (an extra-trees fit), or null with too few points. */
  importance: Record<string, number> | null;
}

export interface RigState {
  k: number;
  rig_time: number;
  state: number[];
  flags: number;
  applied: number[] | null;
  outcome: string | null;
  age_s: number | null;
}
export interface Rig {
  rig: string;
  /** Sessions may run on it (a well-formed id, and an info that matches its plant). */
  valid: boolean;
  /** Its id is well formed (it can be stopped, whatever its info says). */
  id_valid: boolean;
  online: boolean;
  conflict: boolean;
  instances: number;
  problem: string | null;
  plant: string | null;
  protocol: number | null;
  can_teleport: boolean | null;
  watchdog: number | null;
  ts: number | null;
  session: number | null;
  last_state: RigState | null;
  /** Its latest emergency stop, kept until its states confirm it; null when none was asked for. */
  stop: RigStop | null;
}
export interface RigStop {
  asked_at: number;
  session: number | null;
  command: string;
  /** Its states show the stop (latched). */
  acknowledged: boolean;
  replied_ms: number | null;
  confirmed_ms: number | null;
  sends: number;
  /** "rig … did not confirm the emergency stop" while unconfirmed past its deadline. */
  alarm: string | null;
}
export interface RigSafe {
  rig: string;
  acknowledged: boolean;
  stop_acknowledged: boolean;
  safe_ms: number | null;
  stopped_session: number | null;
}

export interface ViewerInfo {
  url: string;
  port: number;
  /** Clients showing this viewer's view, and the lab's in all. */
  clients: number;
  all_clients: number;
  plant: string | null;
  playing: Record<string, unknown>;
}

export interface FieldError {
  loc: (string | number)[];
  msg: string;
  type: string;
}

export class ApiError extends Error {
  constructor(
    readonly status: number,
    readonly detail: unknown,
  ) {
    super(typeof detail === "string" ? detail : `HTTP ${status}`);
  }

  fieldErrors(): FieldError[] {
    return Array.isArray(this.detail) ? (this.detail as FieldError[]) : [];
  }
}

/** Longest wait for an answer: a server that accepts connections but does not answer (shutting down, stopped)
 * must show as gone, not leave the page waiting on a request that never ends. */
const ANSWER_WITHIN_MS = 20_000;

/** Where the browser goes when its token is no longer the lab's (revoked, or the lab restarted with another):
 * the lab's log-in page. */
export function toLogin(): void {
  // a URL the browser has not cached: "/" itself may come from its cache (the dashboard again, whose
  // requests fail again), where the lab answers an unknown token with its log-in page
  location.assign(`/?login=${String(Date.now())}`);
}

async function request<T>(method: string, path: string, body?: unknown, within = ANSWER_WITHIN_MS): Promise<T> {
  let response: Response;
  try {
    response = await fetch(path, {
      method,
      headers:
        body === undefined
          ? { Accept: "application/json" }
          : { Accept: "application/json", "Content-Type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
      signal: AbortSignal.timeout(within),
    });
  } catch (error) {
    connection.lose(error instanceof DOMException && error.name === "TimeoutError" ? "no answer" : "unreachable");
    throw error;
  }
  connection.regain();
  if (response.status === 401) toLogin();
  if (response.status === 204) return undefined as T;
  const payload: unknown = await response.json().catch(() => null);
  if (!response.ok) {
    const detail = payload && typeof payload === "object" && "detail" in payload ? payload.detail : payload;
    throw new ApiError(response.status, detail);
  }
  return payload as T;
}

export const api = {
  health: () => request<Health>("GET", "/api/health", undefined, 4000),
  plants: () => request<PlantSummary[]>("GET", "/api/plants"),
  reference: (plant: string) => request<Reference>("GET", `/api/plants/${plant}/reference`),
  algorithms: () => request<AlgorithmInfo[]>("GET", "/api/algorithms"),
  sessions: (query: Record<string, string> = {}) =>
    request<SessionPage>("GET", `/api/sessions?${new URLSearchParams({ limit: "100", ...query })}`),
  session: (id: number) => request<Session>("GET", `/api/sessions/${id}`),
  createSession: (body: {
    plant: string;
    algorithm: string;
    params: Record<string, unknown>;
    seed: number;
    trajectories?: number;
    source?: { rig: string };
  }) => request<Session>("POST", "/api/sessions", body),
  control: (id: number, action: ControlAction) => request<Session>("POST", `/api/sessions/${id}/${action}`),
  deleteSession: (id: number) => request<void>("DELETE", `/api/sessions/${id}`),
  annotate: (id: number, body: { name?: string; tags?: string[]; notes?: string }) =>
    request<Session>("PATCH", `/api/sessions/${id}`, body),
  metrics: (id: number) => request<Metrics>("GET", `/api/sessions/${id}/metrics`),
  curve: (id: number, since = -1) =>
    request<CurvePoint[]>("GET", `/api/sessions/${id}/curve?since=${since}&compute=true`),
  events: (id: number, since = 0) => request<SessionEvent[]>("GET", `/api/sessions/${id}/events?since=${since}`),
  /** The greedy policy and max-Q of the snapshot after trajectory ``l`` (null: the latest). */
  policy: (
    id: number,
    resolution = 60,
    dims: [number, number] = [0, 1],
    fixed: number[] | null = null,
    l: number | null = null,
  ) =>
    request<PolicyMap>(
      "GET",
      `/api/sessions/${id}/policy?resolution=${resolution}&dims=${dims.join(",")}` +
        (fixed ? `&fixed=${fixed.join(",")}` : "") +
        (l !== null ? `&l=${l}` : ""),
    ),
  cameraTrajectories: (id: number) => request<{ l: number; frames: number }[]>("GET", `/api/sessions/${id}/camera`),
  cameraReplay: (id: number, l: number) => request<CameraReplay>("GET", `/api/sessions/${id}/camera/${l}`),
  trajectory: (id: number, l: number) => request<TrajectoryData>("GET", `/api/sessions/${id}/trajectories/${l}`),
  trajectoryList: (id: number) => request<TrajectorySummary[]>("GET", `/api/sessions/${id}/trajectories`),
  /** A page of the stored samples' states: every ``every``-th from ``offset``, the x column only. */
  visitedStates: (id: number, offset: number, limit: number, every = 1) =>
    request<{ total: number; samples: { x: number[][] } }>(
      "GET",
      `/api/sessions/${id}/samples?offset=${offset}&limit=${limit}&every=${every}&fields=x`,
    ),
  createExperiment: (body: {
    name: string;
    plant: string;
    algorithms: string[];
    runs: number;
    trajectories?: number;
    params: Record<string, unknown>;
    seed?: number;
    start?: boolean;
    source?: { rig: string | string[] };
  }) => request<Experiment>("POST", "/api/experiments", body),
  experiment: (id: number) => request<Experiment>("GET", `/api/experiments/${id}`),
  experimentAction: (id: number, action: BulkAction) => request<BulkResult>("POST", `/api/experiments/${id}/${action}`),
  sweepAction: (id: number, action: BulkAction) => request<BulkResult>("POST", `/api/sweeps/${id}/${action}`),
  sessionGroups: (query: Record<string, string>) =>
    request<SessionGroups>("GET", `/api/session-groups?${new URLSearchParams(query)}`),
  sessionsAction: (ids: number[], action: SelectionAction, tag?: string) =>
    request<BulkResult>("POST", "/api/session-actions", tag === undefined ? { ids, action } : { ids, action, tag }),
  experiments: () => request<ExperimentSummary[]>("GET", "/api/experiments?limit=500"),
  viewer: (key?: string) =>
    request<ViewerInfo>("GET", `/api/viewer?${new URLSearchParams(key === undefined ? {} : { viewer: key })}`),
  rigs: () => request<Rig[]>("GET", "/api/rigs?limit=1000"),
  rigSafe: (id: string) => request<RigSafe>("POST", `/api/rigs/${encodeURIComponent(id)}/safe`),
  view: (
    id: number,
    body: {
      what: "trajectory" | "rollout" | "live" | "scene";
      l?: number;
      state?: number[];
      seconds?: number;
      /** The tab's own view (its key); none: the shared one. */
      viewer?: string;
    },
  ) => request<Record<string, unknown>>("POST", `/api/sessions/${id}/view`, body),
  sweeps: () => request<Sweep[]>("GET", "/api/sweeps?limit=100"),
  createSweep: (body: {
    name: string;
    plant: string;
    algorithm: string;
    method: "grid" | "random";
    space: Record<string, unknown>;
    runs: number;
    metric: SweepMetric;
    samples?: number;
    trajectories?: number;
  }) => request<Sweep>("POST", "/api/sweeps", body),
  sweep: (id: number, metric?: SweepMetric) =>
    request<Sweep>("GET", `/api/sweeps/${id}` + (metric ? `?metric=${metric}` : "")),
  experimentCurves: (id: number, perRun = false) =>
    request<ExperimentCurves>("GET", `/api/experiments/${id}/curves?per_run=${perRun}`),
};

export type StreamMessage =
  | { type: "hello"; status?: string }
  | {
      type: "evaluation";
      session: number;
      l: number;
      interaction_time: number;
      return: number;
      updates?: number | null;
      wall?: number | null;
    }
  | {
      type: "trajectory";
      session: number;
      l: number;
      length: number;
      return: number;
      outcome: string | null;
      samples: number;
      interaction_time: number;
      /** The explorer's state while this trajectory ran (ε and the softmax temperature). */
      exploration: Record<string, number>;
    }
  | { type: "snapshot"; session: number; l: number; interaction_time: number }
  | { type: "alarm"; session: number; rig: string; alarm: string | null; stop: RigStop }
  | { type: "status"; session: number; status: SessionStatus; error?: string }
  | { type: "stage"; session: number; updates: number; total_updates: number; seconds: number }
  | { type: "stage_progress"; session: number; l: number; fraction: number }
  | {
      type: "state";
      session: number;
      l: number;
      tau: number;
      x: number[];
      u: number[];
      frame_jpeg?: string;
      ball_visible?: boolean;
      /** Where the detector found the ball, as fractions of the frame's width and height (simulator only:
       * a rig reports the bearing θ_b, not the pixel). */
      ball_pixel?: [number, number];
    };
