//! idx: inverse dynamics pretraining for multitask imitation.
//!
//! Graphs are authored in JAX (`jax_export/`) and exported as StableHLO; this crate runs them through
//! PJRT ([`runtime`]), guided by the manifest that `make export` writes ([`artifacts`]).

pub mod artifacts;
pub mod atomic_file;
pub mod batch_layout;
pub mod bench;
pub mod checkpoint;
pub mod commands;
pub mod compile_cache;
pub mod config;
pub mod data;
pub mod doctor;
pub mod envs;
pub mod free_space;
pub mod fuzz;
pub mod host_memory;
pub mod installed;
pub mod interrupt;
pub mod jax_reference;
pub mod lerobot;
pub mod npy;
pub mod plan;
pub mod progress;
pub mod project_files;
pub mod reference;
pub mod report;
pub mod robomimic;
pub mod run;
pub mod runtime;
pub mod safetensors;
pub mod seeded;
pub mod stage_lock;
pub mod sweep;
pub mod tensorboard;
pub mod train;
pub mod trained;
pub mod video;
pub mod video_decode;
pub mod weights;
