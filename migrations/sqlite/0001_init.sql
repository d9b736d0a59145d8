-- Datasets are stored whole (the bytes that were sent) with what the parser found.
CREATE TABLE datasets (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT    NOT NULL,
    kind       TEXT    NOT NULL CHECK (kind IN ('3d', '1d')),
    points     INTEGER NOT NULL,
    joints     INTEGER NOT NULL,
    csv        BLOB    NOT NULL,
    created_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

-- Custom DH robots saved by users; names are unique regardless of case.
CREATE TABLE robots (
    name       TEXT NOT NULL PRIMARY KEY COLLATE NOCASE,
    spec       TEXT NOT NULL,
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

-- The queue. A claim bumps `attempt` and takes a lease; every later write is fenced on
-- (id, attempt, status = 'running'). No foreign keys to datasets: a finished job keeps its
-- record after its dataset is deleted; deletion is refused while the job is queued or running.
CREATE TABLE jobs (
    id                    INTEGER PRIMARY KEY AUTOINCREMENT,
    dataset_id            INTEGER NOT NULL,
    validation_dataset_id INTEGER,
    status                TEXT    NOT NULL DEFAULT 'queued'
                          CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    request               TEXT    NOT NULL,
    robot                 TEXT    NOT NULL,
    seed                  INTEGER NOT NULL,
    attempt               INTEGER NOT NULL DEFAULT 0,
    lease_owner           TEXT,
    lease_expires_at      INTEGER,
    progress              REAL    NOT NULL DEFAULT 0,
    cancel_requested      INTEGER NOT NULL DEFAULT 0,
    error                 TEXT,
    result                TEXT,
    created_at            TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    started_at            TEXT,
    finished_at           TEXT
);

CREATE INDEX jobs_by_status ON jobs (status, id);
CREATE INDEX jobs_by_dataset ON jobs (dataset_id);
CREATE INDEX jobs_by_validation_dataset ON jobs (validation_dataset_id);
