//! Demonstration data: episodes, their plans and generation, the episode store, and sampling.

mod collect;
mod episode;
mod generate;
mod plan;
mod sampler;
mod source;
mod store;

pub use collect::{collect_expert, Recording};
pub use episode::Episode;
pub use generate::generate;
pub use plan::{finetune_seed, plans, split, DatasetPlan, PlannedEpisode};
pub use sampler::TransitionSampler;
pub use source::{EpisodeSource, StreamedStore};
pub use store::{sha256_hex, write_atomic, DatasetInfo, EpisodeEntry, Index, Store, FORMAT};
