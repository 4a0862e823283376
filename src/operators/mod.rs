//! Neural operators in tch: the paper's nine model kinds built from a serde `ModelSpec`, the trainer,
//! metrics and self-describing checkpoints. Knows nothing of HTTP or SQL.
