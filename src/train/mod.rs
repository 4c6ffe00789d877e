//! Training: an objective-agnostic loop over exported train steps.

mod inference;
mod learner;
mod synthetic;

pub use inference::Inference;
pub use learner::{load_params, Learner, Metrics, Schedule};
pub use synthetic::synthetic_batch;
