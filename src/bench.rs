//! Benchmarks (filled below).
use crate::config::Objective;
use crate::runtime::Device;
use anyhow::Result;
use std::path::Path;

pub fn train_step(
    _c: &Path,
    _a: &Path,
    _d: Device,
    _o: Objective,
    _p: usize,
    _s: usize,
) -> Result<()> {
    anyhow::bail!("not yet")
}
