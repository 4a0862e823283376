//! The one error type of the dataset layer. Every variant names what was wrong with the input
//! (which array, what shape was expected, what was received) so the API can pass the message on.
//!
//! Suggested HTTP mapping for the api layer: `TooLarge` → 413, `UnknownFormat` → 415, `Io` → 500
//! (log, do not leak), everything else → 422 (the bytes arrived but their content is invalid).

/// Everything that can go wrong reading, validating or writing a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file could not be read or written (the path is in the message).
    #[error("cannot {action} {path}: {source}")]
    Io {
        action: &'static str,
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not in any format this module reads, or not the format that was asked for.
    #[error("unrecognised file format: {0}")]
    UnknownFormat(String),
    /// The bytes claim to be `format` but are broken (truncated, bad header, bad zip, bad JSON...).
    #[error("malformed {format} data: {message}")]
    Malformed {
        format: &'static str,
        message: String,
    },
    /// Well-formed, but uses a feature this module does not read (structured dtypes, HDF5 .mat, ...).
    #[error("unsupported {format} content: {message}")]
    Unsupported {
        format: &'static str,
        message: String,
    },
    /// Decoding would need more memory than the configured limit; refused before allocating.
    #[error("{what} would need {needed} bytes, more than the limit of {limit} bytes")]
    TooLarge {
        what: String,
        needed: u64,
        limit: u64,
    },
    /// A required array is absent. `found` lists the arrays that were present.
    #[error("required array `{name}` is missing (arrays found: {found})")]
    MissingArray { name: String, found: String },
    /// An array's shape does not fit the dataset contract.
    #[error("array `{array}` has shape {got}, expected {expected}")]
    Shape {
        array: String,
        expected: String,
        got: String,
    },
    /// An array's element type cannot hold what the contract needs (e.g. bool for `eta`).
    #[error("array `{array}` has dtype {dtype}, expected {expected}")]
    DType {
        array: String,
        dtype: String,
        expected: String,
    },
    /// NaN or ±inf. `position` is "row R, column C" (0-based) or "index I".
    #[error("array `{array}` holds a non-finite value ({value}) at {position}")]
    NonFinite {
        array: String,
        position: String,
        value: String,
    },
    /// A value outside its allowed set (split code, non-integral seed, ...).
    #[error("array `{array}` has an invalid value at {position}: {message}")]
    InvalidValue {
        array: String,
        position: String,
        message: String,
    },
    /// The time grid `t` is not uniform, does not start at 0, or is not increasing.
    #[error("time grid `t` is invalid: {0}")]
    TimeGrid(String),
    /// Anything else wrong with the dataset as a whole (no records, no response, ...).
    #[error("invalid dataset: {0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, DatasetError>;

pub(crate) fn malformed(format: &'static str, message: impl Into<String>) -> DatasetError {
    DatasetError::Malformed {
        format,
        message: message.into(),
    }
}

pub(crate) fn unsupported(format: &'static str, message: impl Into<String>) -> DatasetError {
    DatasetError::Unsupported {
        format,
        message: message.into(),
    }
}

/// Formats a shape as numpy does: `(3,)`, `(2, 1000)`, `()`.
pub(crate) fn shape_str(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}
