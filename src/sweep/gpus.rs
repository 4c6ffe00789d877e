//! Which GPU each sweep worker uses: worker i of N gets GPU i mod G alone, G being the GPUs this
//! process may use, by setting `CUDA_VISIBLE_DEVICES` for the worker's `idx run` process.

use anyhow::{bail, Result};
use std::path::Path;

/// The GPUs visible to this process: `CUDA_VISIBLE_DEVICES` when set (indices or UUIDs, as CUDA
/// takes them; SLURM sets it per job), else every `/dev/nvidia<N>`.
pub fn visible(cuda_visible_devices: Option<&str>, dev: &Path) -> Vec<String> {
    if let Some(list) = cuda_visible_devices {
        return list
            .split(',')
            .map(str::trim)
            .filter(|id| !id.is_empty())
            .map(String::from)
            .collect();
    }
    let mut found: Vec<u32> = std::fs::read_dir(dev)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("nvidia")?.parse().ok())
        .collect();
    found.sort_unstable();
    found.into_iter().map(|n| n.to_string()).collect()
}

/// The GPU of each of `workers` workers, or an error naming what was looked at.
pub fn assign(workers: usize, gpus: &[String]) -> Result<Vec<String>> {
    if gpus.is_empty() {
        bail!(
            "--device cuda: no GPU is visible (CUDA_VISIBLE_DEVICES is empty or unset, and there \
             is no /dev/nvidia<N>); run on a GPU node, or use --device cpu"
        );
    }
    Ok((0..workers.max(1))
        .map(|worker| gpus[worker % gpus.len()].clone())
        .collect())
}

/// The GPUs this process may use, from its environment; an error if there are none.
pub fn visible_gpus() -> Result<Vec<String>> {
    let listed = std::env::var("CUDA_VISIBLE_DEVICES").ok();
    let gpus = visible(listed.as_deref(), Path::new("/dev"));
    assign(1, &gpus)?;
    Ok(gpus)
}

/// The GPUs for this process's workers, from its environment.
pub fn for_workers(workers: usize) -> Result<Vec<String>> {
    assign(workers, &visible_gpus()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn workers_take_gpus_round_robin() {
        let gpus = visible(Some("3, 5,7"), Path::new("/nonexistent"));
        assert_eq!(gpus, ["3", "5", "7"]);
        assert_eq!(assign(5, &gpus).unwrap(), ["3", "5", "7", "3", "5"]);
        assert_eq!(assign(1, &gpus).unwrap(), ["3"]);
    }

    #[test]
    fn device_files_count_when_nothing_is_listed() {
        let dev = tempfile::tempdir().unwrap();
        for name in ["nvidia10", "nvidia2", "nvidia0", "nvidiactl", "nvidia-uvm"] {
            std::fs::write(dev.path().join(name), b"").unwrap();
        }
        assert_eq!(visible(None, dev.path()), ["0", "2", "10"]);
    }

    #[test]
    fn no_gpu_is_a_clear_error() {
        let none = visible(Some(""), Path::new("/nonexistent"));
        let err = assign(2, &none).unwrap_err().to_string();
        assert!(
            err.contains("no GPU is visible") && err.contains("--device cpu"),
            "{err}"
        );
    }
}
