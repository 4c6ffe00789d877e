//! Demonstration data: episodes, their plans and generation, the episode store, and sampling.

mod collect;
pub mod compressed;
mod convert;
mod device_sampler;
mod episode;
mod generate;
mod host_batch;
pub(crate) mod kitchen_import;
mod plan;
mod sampler;
mod select;
mod source;
mod store;

pub use collect::{collect_expert, Recording};
pub use convert::{convert, Converted};
pub use device_sampler::{DeviceDataset, Gather, RowIndex};
pub use episode::Episode;
pub use generate::{generate, ENVS_PER_THREAD};
pub use host_batch::{HostArray, HostBatch};
pub use kitchen_import::{import_kitchen, ImportSummary};
pub use plan::{finetune_seed, plans, split, DatasetPlan, PlannedEpisode};
pub use sampler::TransitionSampler;
pub use select::{materialize, relay_selections, Selection};
pub use source::{EpisodeSource, StreamedStore, STREAM_CACHE_BYTES};
pub use store::{build_in_place, DatasetInfo, EpisodeEntry, Index, Store, FORMAT};
