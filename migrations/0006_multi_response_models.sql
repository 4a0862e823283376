-- Multi-response models: one network answering for several responses (operators::train_multi). The
-- model's `response` stays its first response; `responses` lists every one, in the order of its output
-- blocks, as a JSON array of names (["surge", "heave"]); NULL for a single-response model, which
-- answers for `response` alone. GET /v1/models?response=X lists a model when X is either.
ALTER TABLE models ADD COLUMN responses TEXT;
