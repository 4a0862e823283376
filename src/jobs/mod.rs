//! Jobs: the worker pool that runs dataset generation and training off the async runtime, with leases
//! renewed by a heartbeat, cancellation between batches and progress written as it happens. Orchestrates
//! `sea`, `dataset`, `operators` and `store`; the queue itself is `store::jobs`.

pub mod assess;
pub mod extremes;
pub mod generate;
pub mod inference;
pub mod ingest;
pub mod long_sea;
pub mod node;
pub mod platform;
pub mod platform_stream;
pub mod retention;
pub mod schema;
pub mod study;
pub mod train;
pub mod trial;
pub mod worker;

pub use worker::{JobContext, JobOutcome, StopReason, WorkerSettings, WorkerWaker, Workers};

/// Runs a claimed job according to its kind.
pub fn execute(ctx: &JobContext) -> JobOutcome {
    use crate::store::jobs::JobKind;
    match ctx.job.kind {
        JobKind::Generate => generate::run(ctx),
        JobKind::Train => train::run(ctx),
        JobKind::Assess => assess::run(ctx),
    }
}
