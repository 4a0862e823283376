-- The Postgres twin of ../0006_multi_response_models.sql: the same column, the same meaning.
ALTER TABLE models ADD COLUMN responses TEXT;
