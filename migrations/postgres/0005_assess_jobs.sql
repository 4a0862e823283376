-- The Postgres twin of ../0005_assess_jobs.sql: Postgres alters a CHECK in place (the column's
-- constraint is named jobs_kind_check by Postgres's default naming).
ALTER TABLE jobs DROP CONSTRAINT jobs_kind_check;
ALTER TABLE jobs ADD CONSTRAINT jobs_kind_check CHECK (kind IN ('generate', 'train', 'assess'));
CREATE INDEX jobs_by_kind ON jobs (kind, created_at);
