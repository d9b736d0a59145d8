-- Audit retention (issue 26), SQLite's migration 0007 (this dialect's versions follow SQLite's
-- from here on, so one number names one change in both). `kincal audit archive` moves the
-- entries before a date to a JSON-lines file and removes them, in one transaction; a DELETE is
-- let through only for entries older than the date in this one-row guard, which the archive
-- fills and empties inside its own transaction (no other transaction sees it). UPDATE and
-- TRUNCATE stay refused.
CREATE TABLE audit_archive_guard (
    id     BIGINT PRIMARY KEY CHECK (id = 1),
    before TEXT   COLLATE "C" NOT NULL
);

CREATE FUNCTION audit_delete_guarded() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF EXISTS (SELECT 1 FROM audit_archive_guard WHERE OLD.at < before) THEN
        RETURN OLD;
    END IF;
    RAISE EXCEPTION 'the audit log is append-only: only `kincal audit archive` removes entries';
END
$$;

DROP TRIGGER audit_no_update ON audit;
CREATE TRIGGER audit_no_update BEFORE UPDATE ON audit
    FOR EACH ROW EXECUTE FUNCTION audit_append_only();
CREATE TRIGGER audit_no_delete BEFORE DELETE ON audit
    FOR EACH ROW EXECUTE FUNCTION audit_delete_guarded();

CREATE INDEX audit_by_at ON audit (at);
