-- Audit retention (issue 26): `kincal audit archive` (and `serve --audit-keep-days`) moves the
-- entries before a date to a JSON-lines file and removes them, in one transaction. Nothing else
-- may remove an entry: a DELETE is let through only for entries older than the date in this
-- one-row guard, which the archive fills and empties inside its own transaction, so no other
-- connection ever sees it set. UPDATE stays refused. (Whoever can write the file can drop a
-- trigger too: this keeps the service's own statements honest, not an administrator out.)
CREATE TABLE audit_archive_guard (
    id     INTEGER PRIMARY KEY CHECK (id = 1),
    before TEXT    NOT NULL
);

DROP TRIGGER audit_no_delete;
CREATE TRIGGER audit_no_delete BEFORE DELETE ON audit
WHEN NOT EXISTS (SELECT 1 FROM audit_archive_guard WHERE OLD.at < before)
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only: only `kincal audit archive` removes entries');
END;

-- The archive removes by time.
CREATE INDEX audit_by_at ON audit (at);
