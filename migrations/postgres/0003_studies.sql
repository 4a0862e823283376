-- The Postgres twin of ../0003_studies.sql.
CREATE TABLE studies (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    dataset_id  TEXT NOT NULL,
    request     TEXT NOT NULL,
    created_at  TEXT NOT NULL
);

ALTER TABLE jobs ADD COLUMN study_id TEXT REFERENCES studies (id) ON DELETE SET NULL;
CREATE INDEX jobs_by_study ON jobs (study_id);
