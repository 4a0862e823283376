-- The job server's tables. Times are RFC 3339 UTC text except lease times (unix milliseconds, compared
-- arithmetically by the claim and reaper queries). Ids are UUID v7 text: unique and sortable by creation.

CREATE TABLE datasets (
    id          TEXT PRIMARY KEY,
    name        TEXT    NOT NULL,
    source      TEXT    NOT NULL CHECK (source IN ('upload', 'generated')),
    status      TEXT    NOT NULL CHECK (status IN ('generating', 'ready', 'failed')),
    format      TEXT,                       -- format of the original upload: npz, csv, json, mat
    path        TEXT,                       -- file under the data directory (always NPZ), relative
    bytes       INTEGER,
    sha256      TEXT,
    summary     TEXT,                       -- JSON: n, nt, dt, responses, varying_ic, sea states
    recipe      TEXT,                       -- JSON: the generation request, for generated datasets
    job_id      TEXT,
    error       TEXT,
    created_at  TEXT    NOT NULL
);

CREATE TABLE jobs (
    id                TEXT PRIMARY KEY,
    kind              TEXT    NOT NULL CHECK (kind IN ('generate', 'train')),
    state             TEXT    NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    request           TEXT    NOT NULL,     -- JSON, validated at submission
    idempotency_key   TEXT    UNIQUE,
    request_digest    TEXT,                 -- sha256 of the client's body, compared on a repeated key
    attempts          INTEGER NOT NULL DEFAULT 0,
    max_attempts      INTEGER NOT NULL DEFAULT 3,
    lease_owner       TEXT,
    lease_expires_ms  INTEGER,
    cancel_requested  INTEGER NOT NULL DEFAULT 0,
    progress          REAL    NOT NULL DEFAULT 0,   -- 0..1
    message           TEXT,                         -- last progress message
    error             TEXT,
    result            TEXT,                         -- JSON on success
    dataset_id        TEXT,
    created_at        TEXT    NOT NULL,
    started_at        TEXT,
    finished_at       TEXT,
    updated_at        TEXT    NOT NULL
);
CREATE INDEX jobs_queue ON jobs (state, created_at);

-- Every change of a job, in order: the SSE stream replays and follows this table.
CREATE TABLE job_events (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id      TEXT    NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    kind        TEXT    NOT NULL,           -- state, progress, metrics
    data        TEXT    NOT NULL,           -- JSON
    created_at  TEXT    NOT NULL
);
CREATE INDEX job_events_by_job ON job_events (job_id, seq);

CREATE TABLE runs (
    id             TEXT PRIMARY KEY,
    job_id         TEXT    NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    trial          INTEGER NOT NULL,
    kind           TEXT    NOT NULL,        -- model kind
    response       TEXT    NOT NULL,
    dataset_id     TEXT    NOT NULL,
    params         TEXT    NOT NULL,        -- JSON: spec, training options, seed
    state          TEXT    NOT NULL CHECK (state IN ('running', 'succeeded', 'failed', 'cancelled')),
    code_version   TEXT    NOT NULL,
    test_metrics   TEXT,                    -- JSON
    train_seconds  REAL,
    started_at     TEXT    NOT NULL,
    finished_at    TEXT,
    UNIQUE (job_id, trial)
);

-- Metric history: one value per (run, name, step). A resumed run rewrites the steps it repeats, so a
-- crash never leaves a step twice.
CREATE TABLE metrics (
    run_id     TEXT    NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    name       TEXT    NOT NULL,
    step       INTEGER NOT NULL,
    value      REAL    NOT NULL,
    wall_ms    INTEGER NOT NULL,
    PRIMARY KEY (run_id, name, step)
) WITHOUT ROWID;

CREATE TABLE models (
    id               TEXT PRIMARY KEY,
    name             TEXT    NOT NULL,
    run_id           TEXT    REFERENCES runs (id) ON DELETE SET NULL,
    kind             TEXT    NOT NULL,
    response         TEXT    NOT NULL,
    dataset_id       TEXT,
    varying_ic       INTEGER NOT NULL,
    nt               INTEGER NOT NULL,
    dt               REAL    NOT NULL,
    metrics          TEXT    NOT NULL,      -- JSON test metrics
    checkpoint_path  TEXT    NOT NULL,      -- directory under the data directory, relative
    created_at       TEXT    NOT NULL
);
