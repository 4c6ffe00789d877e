//! Training: an objective-agnostic loop over exported train steps.

mod host_batch;
mod learner;
mod synthetic;

pub use host_batch::{HostArray, HostBatch};
pub use learner::{Learner, Metrics, Schedule};
pub use synthetic::synthetic_batch;
