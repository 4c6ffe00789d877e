//! Demonstration data: episodes, their collection from an expert, and transition sampling.

mod collect;
mod episode;
mod sampler;

pub use collect::collect_expert;
pub use episode::Episode;
pub use sampler::TransitionSampler;
