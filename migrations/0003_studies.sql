-- Studies: one request that trains several operator kinds (and trials) on one dataset, as one job per
-- (kind, response, trial) in the ordinary queue.
CREATE TABLE studies (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    dataset_id  TEXT NOT NULL,
    request     TEXT NOT NULL,      -- JSON, as submitted (validated)
    created_at  TEXT NOT NULL
);

ALTER TABLE jobs ADD COLUMN study_id TEXT REFERENCES studies (id) ON DELETE SET NULL;
CREATE INDEX jobs_by_study ON jobs (study_id);
