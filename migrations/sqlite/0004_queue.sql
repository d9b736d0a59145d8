-- Queue correctness (issue 13).
-- `claims` is the fencing token: every claim bumps it and every later write of that run is
-- fenced on (id, claims). `attempt` now counts only the runs that count against the job: a
-- claim bumps it and a graceful hand-back (shutdown) takes it back. `crashes` counts the
-- expired leases charged to the job: only those of runs where it was the only job its process
-- ran (see `db::jobs::recover`). `solo` marks a job that died beside others: it runs alone from
-- then on, so a job that keeps killing its process is isolated and charged, its neighbours not.
ALTER TABLE jobs ADD COLUMN claims INTEGER NOT NULL DEFAULT 0;
UPDATE jobs SET claims = attempt;
ALTER TABLE jobs ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN solo INTEGER NOT NULL DEFAULT 0;
-- Retention sweeps finished jobs by age.
CREATE INDEX jobs_by_finished_at ON jobs (finished_at) WHERE finished_at IS NOT NULL;
