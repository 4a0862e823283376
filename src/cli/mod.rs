//! The CLI's commands other than `serve`: each parses its flags and calls the same library functions
//! the server's jobs call.

pub mod bench;
pub mod ceiling;
pub mod mooring;
pub mod paper;
pub mod plot;
pub mod predict;
pub mod progress;
pub mod simulate;
pub mod stream;
pub mod study;
pub mod train;
