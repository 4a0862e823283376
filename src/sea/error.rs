//! The one error type of the `sea` layer. Messages say which file, which line and what was expected,
//! or which request field was wrong and why, so a person can fix the input without reading code.
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SeaError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}, line {line}: {message}")]
    Parse {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}: {message}")]
    MissingData { file: String, message: String },
    #[error("invalid {field}: {message}")]
    InvalidInput { field: String, message: String },
    #[error("catenary solver: {0}")]
    Catenary(String),
    #[error("record {index} (Hs {hs} m, Tz {tz} s, seed {seed}) became non-finite at t = {t_s:.2} s; the model is unstable for this sea state")]
    NonFinite {
        index: usize,
        hs: f64,
        tz: f64,
        seed: i64,
        t_s: f64,
    },
    #[error("generation cancelled")]
    Cancelled,
}

impl SeaError {
    /// An `InvalidInput` for request field `field`.
    pub fn invalid(field: &str, message: impl Into<String>) -> SeaError {
        SeaError::InvalidInput {
            field: field.to_string(),
            message: message.into(),
        }
    }
}
