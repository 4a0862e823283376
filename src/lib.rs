//! seakeep: sea-state simulation, neural-operator training and real-time response prediction for moored
//! floating platforms. The layers follow DESIGN.md and data flows one way:
//! `sea` → `dataset` → `operators` → `jobs` → `store` → `api`. The CLI (`src/main.rs`) calls the same
//! library functions as the server.

pub mod api;
pub mod bench;
pub mod config;
pub mod dataset;
pub mod figures;
pub mod jobs;
pub mod operators;
pub mod sea;
pub mod server;
pub mod store;
pub mod telemetry;

/// The crate version, the git revision it was built from, the libtorch it was compiled against and the
/// simulator's source digest.
pub mod build_info {
    pub const VERSION: &str = env!("CARGO_PKG_VERSION");
    pub const GIT_REVISION: &str = env!("SEAKEEP_GIT_REV");
    pub const LIBTORCH_VERSION: &str = env!("SEAKEEP_LIBTORCH_VERSION");
    /// A digest of the simulator's sources (`src/sea/`) and platform data (`data/platforms/`): data
    /// simulated by builds with the same digest are the same.
    pub const SIMULATOR_SOURCE: &str = env!("SEAKEEP_SIMULATOR_SOURCE");
}
