-- Public ids (issue 15) and plan jobs (issue 16).
--
-- Datasets and jobs are named by a UUID (version 7: its first 48 bits are the creation time in
-- ms, so ids sort by age) in URLs, bodies and the GUI; the integer row ids stay internal. Rows
-- made before this migration get a UUIDv7 from their `created_at` and random bits. Listings
-- order by `uid`, newest first, and page on it, so a cursor stays valid when rows are deleted.
--
-- A job is either a calibration (`kind = 'calibrate'`, of a dataset) or a pose plan
-- (`kind = 'plan'`, `POST /api/plans` too large to answer at once) that has no dataset. The
-- jobs table is rebuilt for that, since SQLite cannot drop a NOT NULL; its rows, ids and the
-- AUTOINCREMENT counter are kept. A job also keeps its datasets' public ids, so its view still
-- names them after they are deleted. Stored requests of jobs whose dataset still exists name it
-- by its UUID, as new requests do (queued jobs are read again by the worker).

-- The UUIDv7 of a row created at `created_at` (text, UTC): 48 bits of ms, the version 7,
-- 12 random bits, the variant 10, 62 random bits.
ALTER TABLE datasets ADD COLUMN uid TEXT;
UPDATE datasets SET uid =
    printf('%08x', (CAST(strftime('%s', created_at) AS INTEGER) * 1000 + CAST(substr(strftime('%f', created_at), 4) AS INTEGER)) >> 16) || '-' ||
    printf('%04x', (CAST(strftime('%s', created_at) AS INTEGER) * 1000 + CAST(substr(strftime('%f', created_at), 4) AS INTEGER)) & 65535) ||
    '-7' || substr(lower(hex(randomblob(2))), 1, 3) ||
    '-' || substr('89ab', 1 + abs(random() % 4), 1) || substr(lower(hex(randomblob(2))), 1, 3) ||
    '-' || lower(hex(randomblob(6)));
CREATE UNIQUE INDEX datasets_by_uid ON datasets (uid);
-- ADD COLUMN cannot say NOT NULL without a default; these say it.
CREATE TRIGGER datasets_uid_insert BEFORE INSERT ON datasets WHEN NEW.uid IS NULL
BEGIN
    SELECT RAISE(ABORT, 'datasets.uid is required');
END;
CREATE TRIGGER datasets_uid_update BEFORE UPDATE OF uid ON datasets
BEGIN
    SELECT RAISE(ABORT, 'datasets.uid never changes');
END;
DROP INDEX datasets_by_owner;
CREATE INDEX datasets_by_owner ON datasets (owner, uid);

CREATE TABLE jobs_v6 (
    id                     INTEGER PRIMARY KEY AUTOINCREMENT,
    uid                    TEXT    NOT NULL UNIQUE,
    kind                   TEXT    NOT NULL DEFAULT 'calibrate'
                           CHECK (kind IN ('calibrate', 'plan')),
    dataset_id             INTEGER,
    dataset_uid            TEXT,
    validation_dataset_id  INTEGER,
    validation_dataset_uid TEXT,
    status                 TEXT    NOT NULL DEFAULT 'queued'
                           CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    request                TEXT    NOT NULL,
    robot                  TEXT    NOT NULL,
    seed                   INTEGER NOT NULL,
    attempt                INTEGER NOT NULL DEFAULT 0,
    lease_owner            TEXT,
    lease_expires_at       INTEGER,
    progress               REAL    NOT NULL DEFAULT 0,
    cancel_requested       INTEGER NOT NULL DEFAULT 0,
    error                  TEXT,
    result                 TEXT,
    created_at             TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    started_at             TEXT,
    finished_at            TEXT,
    claims                 INTEGER NOT NULL DEFAULT 0,
    crashes                INTEGER NOT NULL DEFAULT 0,
    solo                   INTEGER NOT NULL DEFAULT 0,
    owner                  TEXT,
    -- A calibration has a dataset; a plan has none.
    CHECK ((kind = 'calibrate') = (dataset_id IS NOT NULL)),
    CHECK (validation_dataset_id IS NULL OR kind = 'calibrate')
);

INSERT INTO jobs_v6 (id, uid, kind, dataset_id, dataset_uid, validation_dataset_id,
                     validation_dataset_uid, status, request, robot, seed, attempt, lease_owner,
                     lease_expires_at, progress, cancel_requested, error, result, created_at,
                     started_at, finished_at, claims, crashes, solo, owner)
SELECT j.id,
    printf('%08x', (CAST(strftime('%s', j.created_at) AS INTEGER) * 1000 + CAST(substr(strftime('%f', j.created_at), 4) AS INTEGER)) >> 16) || '-' ||
    printf('%04x', (CAST(strftime('%s', j.created_at) AS INTEGER) * 1000 + CAST(substr(strftime('%f', j.created_at), 4) AS INTEGER)) & 65535) ||
    '-7' || substr(lower(hex(randomblob(2))), 1, 3) ||
    '-' || substr('89ab', 1 + abs(random() % 4), 1) || substr(lower(hex(randomblob(2))), 1, 3) ||
    '-' || lower(hex(randomblob(6))),
    'calibrate', j.dataset_id, d.uid, j.validation_dataset_id, v.uid, j.status,
    CASE WHEN d.uid IS NULL THEN j.request
         WHEN v.uid IS NULL THEN json_set(j.request, '$.dataset_id', d.uid)
         ELSE json_set(j.request, '$.dataset_id', d.uid, '$.validation_dataset_id', v.uid) END,
    j.robot, j.seed, j.attempt, j.lease_owner, j.lease_expires_at, j.progress,
    j.cancel_requested, j.error, j.result, j.created_at, j.started_at, j.finished_at, j.claims,
    j.crashes, j.solo, j.owner
FROM jobs j
LEFT JOIN datasets d ON d.id = j.dataset_id
LEFT JOIN datasets v ON v.id = j.validation_dataset_id;

-- Keep the AUTOINCREMENT counter: an internal id is never used twice.
DELETE FROM sqlite_sequence WHERE name = 'jobs_v6';
INSERT INTO sqlite_sequence (name, seq) SELECT 'jobs_v6', seq FROM sqlite_sequence WHERE name = 'jobs';
DROP TABLE jobs;
ALTER TABLE jobs_v6 RENAME TO jobs;

CREATE INDEX jobs_by_status ON jobs (status, id);
CREATE INDEX jobs_list_by_status ON jobs (status, uid);
CREATE INDEX jobs_by_dataset ON jobs (dataset_id);
CREATE INDEX jobs_by_validation_dataset ON jobs (validation_dataset_id);
CREATE INDEX jobs_by_finished_at ON jobs (finished_at) WHERE finished_at IS NOT NULL;
CREATE INDEX jobs_by_owner ON jobs (owner, uid);
