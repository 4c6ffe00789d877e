//! Errors of the PJRT runtime.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error(
        "PJRT plugin not found for device {device}: looked at {}. {hint}",
        crate::project_files::list_paths(looked)
    )]
    PluginMissing {
        device: String,
        looked: Vec<PathBuf>,
        hint: &'static str,
    },
    #[error("cannot load PJRT plugin {path}: {source}")]
    PluginLoad {
        path: PathBuf,
        source: libloading::Error,
    },
    #[error(
        "PJRT plugin {path} speaks C API {major}.{minor}, but idx is built for {expected_major}.{expected_minor} \
         (major versions must match); install the pinned plugin with `make setup`"
    )]
    ApiVersion {
        path: PathBuf,
        major: i32,
        minor: i32,
        expected_major: u32,
        expected_minor: u32,
    },
    #[error(
        "PJRT plugin {path} (C API {major}.{minor}) lacks what idx calls: {missing}. idx is built \
         for C API {expected_major}.{expected_minor} and takes any {expected_major}.x plugin that \
         has every entry point it calls; install the pinned plugin with `make setup`"
    )]
    ApiTable {
        path: PathBuf,
        major: i32,
        minor: i32,
        missing: String,
        expected_major: u32,
        expected_minor: u32,
    },
    #[error("PJRT {call} failed: {message}")]
    Pjrt { call: &'static str, message: String },
    #[error("{0}")]
    Usage(String),
}

pub type Result<T> = std::result::Result<T, RuntimeError>;
