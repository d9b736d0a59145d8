-- Accounts, owners and the audit log (issue 12).
--
-- A user's token is shown once, when it is issued; only its SHA-256 is kept (tokens carry 256
-- random bits, so a fast hash is enough: there is nothing to brute-force). A revoked user keeps
-- its row, so the audit log and the owners it names stay meaningful; adding the name again
-- reactivates it with a new token.
CREATE TABLE users (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL UNIQUE COLLATE NOCASE,
    role       TEXT NOT NULL CHECK (role IN ('viewer', 'operator', 'admin')),
    token_hash BLOB NOT NULL UNIQUE,
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    rotated_at TEXT,
    revoked_at TEXT
);

-- Who created a dataset, job or saved robot: a user's name, '(token)' for the bootstrap
-- `--token`, NULL when accounts were off.
ALTER TABLE datasets ADD COLUMN owner TEXT;
ALTER TABLE jobs ADD COLUMN owner TEXT;
ALTER TABLE robots ADD COLUMN owner TEXT;
CREATE INDEX datasets_by_owner ON datasets (owner, id);
CREATE INDEX jobs_by_owner ON jobs (owner, id);

-- Every write, allowed or refused: who (actor and role at the time), what (action, method,
-- path), which resource, when, from where (the peer address; `forwarded` is the client's own
-- X-Forwarded-For, recorded but not trusted), with what outcome (status, and the error).
CREATE TABLE audit (
    id        INTEGER PRIMARY KEY AUTOINCREMENT,
    at        TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    actor     TEXT,
    role      TEXT,
    action    TEXT    NOT NULL,
    method    TEXT    NOT NULL,
    path      TEXT    NOT NULL,
    resource  TEXT,
    status    INTEGER NOT NULL,
    outcome   TEXT    NOT NULL CHECK (outcome IN ('ok', 'refused', 'rejected', 'error')),
    remote    TEXT,
    forwarded TEXT,
    detail    TEXT
);
CREATE INDEX audit_by_actor ON audit (actor, id);

-- Append-only: no statement may change or remove an entry.
CREATE TRIGGER audit_no_update BEFORE UPDATE ON audit
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;
CREATE TRIGGER audit_no_delete BEFORE DELETE ON audit
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;
