//! Files the project's set-up puts in its tree (`.venv`, `.deps`, `artifacts`, `jax_export`): found
//! relative to the working directory, else in the source tree this binary was built from.

use std::path::{Path, PathBuf};

/// The places `relative` may be, in the order they are tried.
pub fn candidates(relative: &str) -> [PathBuf; 2] {
    [
        PathBuf::from(relative),
        Path::new(env!("CARGO_MANIFEST_DIR")).join(relative),
    ]
}

/// The first of [`candidates`] that exists.
pub fn locate(relative: &str) -> Option<PathBuf> {
    candidates(relative).into_iter().find(|p| p.exists())
}
