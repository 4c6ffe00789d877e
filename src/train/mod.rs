//! Training: an objective-agnostic loop over exported train steps.

mod host_batch;
mod inference;
mod learner;
mod synthetic;

pub use host_batch::{HostArray, HostBatch};
pub use inference::Inference;
pub use learner::{load_params, Learner, Metrics, Schedule};
pub use synthetic::synthetic_batch;
