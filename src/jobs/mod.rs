//! Jobs: the durable queue in the store, the worker pool that runs generation and training off the async
//! runtime, leases, cancellation and progress. Orchestrates `sea`, `dataset`, `operators` and `store`.
