-- Every start of the server, with the build that ran: the audit trail crash recovery reads
-- ("which jobs were leased by a process that is gone") and operators read ("what ran here, when").
CREATE TABLE server_starts (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at  TEXT    NOT NULL,          -- RFC 3339, UTC
    version     TEXT    NOT NULL,          -- seakeep crate version
    git_rev     TEXT    NOT NULL,
    libtorch    TEXT    NOT NULL,
    pid         INTEGER NOT NULL
);
