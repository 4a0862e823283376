-- The Postgres twin of ../0004_platforms.sql.
CREATE TABLE platforms (
    id          TEXT PRIMARY KEY,
    name        TEXT    NOT NULL,
    nt          BIGINT  NOT NULL,
    dt          DOUBLE PRECISION NOT NULL,
    varying_ic  BOOLEAN NOT NULL,
    created_at  TEXT    NOT NULL
);

CREATE TABLE platform_members (
    platform_id  TEXT    NOT NULL REFERENCES platforms (id) ON DELETE CASCADE,
    response     TEXT    NOT NULL,
    model_id     TEXT    NOT NULL REFERENCES models (id) ON DELETE RESTRICT,
    output       TEXT,
    position     BIGINT  NOT NULL,
    PRIMARY KEY (platform_id, response, model_id)
);
CREATE INDEX platform_members_by_model ON platform_members (model_id);
