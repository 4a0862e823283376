//! Datasets: the arrays of DESIGN.md in memory, their file formats (NPZ, CSV, JSON, MATLAB .mat),
//! validation, splits and summaries.

mod types;
pub use types::*;
