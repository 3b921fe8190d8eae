"""The database schema, versioned with ``PRAGMA user_version`` and upgraded by forward migrations.

Sample layout (table ``samples``): one row per trajectory block, so a trajectory and its samples are one
write and a session reads back as a handful of contiguous blobs. Every array column is a little-endian,
C-order BLOB:

| column        | type               | shape             | meaning                                    |
|---------------|--------------------|-------------------|--------------------------------------------|
| x             | float64            | (count, state_dim)| x_k                                        |
| u             | float64            | (count, action_dim)| u_k (physical units, as applied)          |
| x_next        | float64            | (count, state_dim)| x_{k+1}                                    |
| r             | float64            | (count,)          | r_{k+1}                                    |
| u_index       | int32              | (count,)          | index of u_k in the session's action set   |
| u_next_index  | int32              | (count,)          | index of the action drawn at x_{k+1}       |
| terminal      | uint8              | (count,)          | 1 where x_{k+1} ended the trial            |
| applied_differs | uint8 or NULL    | (count,)          | 1 where a rig applied another action than the lab sent (u is the applied one); NULL where the plant does not report it |
| broken        | uint8 or NULL      | (count,)          | 1 where the transition is not one sampling period (a state missed, the rig's period off): kept out of replay; NULL where none is |

Sample τ of the block has k = first_k + τ and trajectory index l; (k, l, τ, x, u, x′, r) is the paper's
tuple (Algorithm 1, line 8).
"""

from __future__ import annotations

SCHEMA_VERSION = 10

# MIGRATIONS[i] upgrades a database at user_version i to i + 1.
MIGRATIONS: list[str] = [
    """
    CREATE TABLE experiments (
        id          INTEGER PRIMARY KEY,
        name        TEXT NOT NULL,
        plant       TEXT NOT NULL,
        algorithms  TEXT NOT NULL,           -- JSON list
        runs        INTEGER NOT NULL,
        params      TEXT NOT NULL DEFAULT '{}',  -- JSON
        created_at  REAL NOT NULL
    );
    CREATE TABLE sessions (
        id            INTEGER PRIMARY KEY,
        experiment_id INTEGER REFERENCES experiments(id) ON DELETE CASCADE,
        plant         TEXT NOT NULL,
        source        TEXT NOT NULL DEFAULT 'simulated',   -- 'simulated' or a rig id
        algorithm     TEXT NOT NULL,
        config        TEXT NOT NULL,                       -- JSON, the full resolved configuration
        seed          INTEGER NOT NULL,
        status        TEXT NOT NULL DEFAULT 'created',
        created_at    REAL NOT NULL,
        started_at    REAL,
        finished_at   REAL,
        error         TEXT
    );
    CREATE INDEX sessions_by_experiment ON sessions(experiment_id);
    CREATE INDEX sessions_by_status ON sessions(status);
    CREATE TABLE trajectories (
        session_id  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
        l           INTEGER NOT NULL,
        first_k     INTEGER NOT NULL,
        length      INTEGER NOT NULL,
        start_state BLOB NOT NULL,          -- float64 (state_dim,)
        outcome     TEXT,
        timing      TEXT,                   -- JSON timing statistics of real-time rigs
        created_at  REAL NOT NULL,
        PRIMARY KEY (session_id, l)
    ) WITHOUT ROWID;
    CREATE TABLE samples (
        session_id   INTEGER NOT NULL,
        l            INTEGER NOT NULL,
        first_k      INTEGER NOT NULL,
        count        INTEGER NOT NULL,
        state_dim    INTEGER NOT NULL,
        action_dim   INTEGER NOT NULL,
        x            BLOB NOT NULL,
        u            BLOB NOT NULL,
        x_next       BLOB NOT NULL,
        r            BLOB NOT NULL,
        u_index      BLOB NOT NULL,
        u_next_index BLOB NOT NULL,
        terminal     BLOB NOT NULL,
        PRIMARY KEY (session_id, l),
        FOREIGN KEY (session_id, l) REFERENCES trajectories(session_id, l) ON DELETE CASCADE
    ) WITHOUT ROWID;
    CREATE TABLE snapshots (
        session_id       INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
        l                INTEGER NOT NULL,
        interaction_time REAL NOT NULL,
        theta            BLOB NOT NULL,     -- float64 (n_actions, n_state_features)
        theta_shape      TEXT NOT NULL,     -- JSON [rows, cols]
        state            TEXT NOT NULL,     -- JSON: RNG state, counters, exploration
        created_at       REAL NOT NULL,
        PRIMARY KEY (session_id, l)
    ) WITHOUT ROWID;
    CREATE TABLE evaluations (
        session_id       INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
        l                INTEGER NOT NULL,
        interaction_time REAL NOT NULL,
        average_return   REAL NOT NULL,
        returns          TEXT NOT NULL,     -- JSON list, one per evaluation state
        extra            TEXT,              -- JSON (outcomes, horizon)
        PRIMARY KEY (session_id, l)
    ) WITHOUT ROWID;
    CREATE TABLE events (
        id         INTEGER PRIMARY KEY,
        session_id INTEGER REFERENCES sessions(id) ON DELETE CASCADE,
        at         REAL NOT NULL,
        level      TEXT NOT NULL,           -- info, warning, error
        kind       TEXT NOT NULL,
        message    TEXT NOT NULL
    );
    CREATE INDEX events_by_session ON events(session_id, id);
    """,
    # 2: what a rig really did — the applied-action flags, a trial's fault (not learned from) and whose word
    # its actions are; why a session is paused (only a rig's absence or conflict resumes by itself); ids
    # handed out once only (INTEGER PRIMARY KEY alone reuses a deleted highest id)
    """
    ALTER TABLE samples ADD COLUMN applied_differs BLOB;
    ALTER TABLE trajectories ADD COLUMN fault TEXT;
    ALTER TABLE trajectories ADD COLUMN actions TEXT;
    ALTER TABLE sessions ADD COLUMN paused_by TEXT;
    CREATE INDEX sessions_by_paused ON sessions(status, paused_by);
    CREATE TABLE id_sequence (name TEXT PRIMARY KEY, last INTEGER NOT NULL) WITHOUT ROWID;
    INSERT INTO id_sequence SELECT 'sessions', COALESCE(MAX(id), 0) FROM sessions;
    INSERT INTO id_sequence SELECT 'experiments', COALESCE(MAX(id), 0) FROM experiments;
    """,
    # 3: the counters a session list shows (updates so far, the explorer's state) as columns of their own,
    # handed over by the caller, instead of read out of the learner's snapshot JSON; the files written
    # before kept them in that JSON, read once here
    """
    ALTER TABLE snapshots ADD COLUMN updates INTEGER NOT NULL DEFAULT 0;
    ALTER TABLE snapshots ADD COLUMN exploration TEXT NOT NULL DEFAULT '{}';
    UPDATE snapshots SET updates = CAST(COALESCE(json_extract(state, '$.updates'), 0) AS INTEGER),
                         exploration = COALESCE(json_extract(state, '$.exploration'), '{}');
    """,
    # 4: sweeps — a search over hyperparameters, each point of it an ordinary experiment of R runs
    """
    CREATE TABLE sweeps (
        id          INTEGER PRIMARY KEY,
        name        TEXT NOT NULL,
        plant       TEXT NOT NULL,
        algorithm   TEXT NOT NULL,
        spec        TEXT NOT NULL,          -- JSON: method, space, runs, metric, fixed params, seed
        points      TEXT NOT NULL,          -- JSON list: {"params": {...}, "experiment": id}
        created_at  REAL NOT NULL
    );
    INSERT INTO id_sequence VALUES ('sweeps', 0);
    """,
    # 5: ownership — each start or resume of a session takes the next run epoch and every write of the run
    # carries it (a stale run's writes are refused: fencing); where the last run went, kept after it ends;
    # the event log's fields as JSON beside its message
    """
    ALTER TABLE sessions ADD COLUMN epoch INTEGER NOT NULL DEFAULT 0;
    ALTER TABLE sessions ADD COLUMN placement TEXT;
    ALTER TABLE events ADD COLUMN data TEXT;
    """,
    # 6: timing truth — which of a rig trial's transitions were not one sampling period (kept out of replay)
    """
    ALTER TABLE samples ADD COLUMN broken BLOB;
    """,
    # 7: runs a researcher can organise — a name, tags and notes on each session, the user's own words
    """
    ALTER TABLE sessions ADD COLUMN name TEXT;
    ALTER TABLE sessions ADD COLUMN tags TEXT NOT NULL DEFAULT '[]';
    ALTER TABLE sessions ADD COLUMN notes TEXT NOT NULL DEFAULT '';
    """,
    # 8: the camera's frames of each trajectory as the live view showed them (≤ 30 a second, JPEG), so a
    # finished trajectory can be replayed: one row a trajectory, the frames a JSON list
    """
    CREATE TABLE camera_frames (
        session_id  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
        l           INTEGER NOT NULL,
        frames      BLOB NOT NULL,           -- zlib-compressed JSON: [{tau, jpeg, visible, pixel, theta_b}]
        count       INTEGER NOT NULL,
        PRIMARY KEY (session_id, l)
    ) WITHOUT ROWID;
    """,
    # 9: each run tied to the exact plant it ran — its spec, origin and fingerprint, kept once per
    # fingerprint so that a session stays readable when its plug-in is gone and a resume on changed code
    # is refused
    """
    CREATE TABLE plant_versions (
        fingerprint TEXT PRIMARY KEY,
        name        TEXT NOT NULL,
        origin      TEXT NOT NULL,           -- JSON: kind, name, version
        spec        TEXT NOT NULL,           -- JSON: PlantSpec.to_dict()
        recorded_at REAL NOT NULL
    ) WITHOUT ROWID;
    ALTER TABLE sessions ADD COLUMN plant_fingerprint TEXT;
    ALTER TABLE experiments ADD COLUMN plant_fingerprint TEXT;
    ALTER TABLE sweeps ADD COLUMN plant_fingerprint TEXT;
    """,
    # 10: what a learner reports is data — every scalar of each learning stage (its loss or TD error, the
    # exploration's strength, the replay set's size, …) as a named series beside the return
    """
    CREATE TABLE metrics (
        session_id  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
        name        TEXT NOT NULL,
        l           INTEGER NOT NULL,
        value       REAL NOT NULL,
        PRIMARY KEY (session_id, name, l)
    ) WITHOUT ROWID;
    """,
]
assert len(MIGRATIONS) == SCHEMA_VERSION
