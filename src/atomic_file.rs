//! Files that are either whole or absent: atomic replacement, claim-once writes and checksums.
//!
//! Every file idx writes that another process may read at the same time (episode indexes,
//! checkpoints, run configs, compiled-executable cache entries) goes through here.

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The sha256 of `bytes`, as the stores and the manifest record it.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Creates `path`, writes `bytes` and syncs them to disk.
pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    match file.write_all(bytes).and_then(|_| file.sync_all()) {
        Err(e) if crate::free_space::is_full(&e) => Err(e).with_context(|| {
            format!(
                "writing {}: {}",
                path.display(),
                crate::free_space::full_disk_hint(path)
            )
        }),
        other => other.with_context(|| format!("writing {}", path.display())),
    }
}

/// Syncs a directory, so that a rename inside it survives a crash.
pub fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing {}", dir.display()))
}

/// Replaces `path` with `bytes` so that readers see the old file or the new one, never a mix.
/// The temporary file is `.<name>.tmp` beside it: for files one writer owns at a time (a stage's
/// checkpoint under its lock, a run's config); see [`write_atomic_shared`] for the others.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    replace(path, bytes, &path.with_file_name(format!(".{name}.tmp")))
}

/// As [`write_atomic`], for files that several processes or threads may replace at once (the
/// compile cache's entries, a sweep's plan that every SLURM shard writes): the temporary is named
/// after the process and a counter, so no two writers share one.
pub fn write_atomic_shared(path: &Path, bytes: &[u8]) -> Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let unique = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.{}.{unique}.tmp", std::process::id()));
    replace(path, bytes, &tmp)
}

fn replace(path: &Path, bytes: &[u8], tmp: &Path) -> Result<()> {
    if let Err(e) = write_synced(tmp, bytes) {
        let _ = std::fs::remove_file(tmp);
        return Err(e);
    }
    std::fs::rename(tmp, path).with_context(|| format!("replacing {}", path.display()))?;
    if let Some(parent) = path.parent() {
        sync_dir(parent)?;
    }
    Ok(())
}

/// Writes `bytes` to `path` (atomically) unless the file exists; returns whether the file now
/// holds exactly `bytes`, so a directory claimed by one config or grid refuses another.
pub fn write_or_compare(path: &Path, bytes: &[u8]) -> Result<bool> {
    match std::fs::read(path) {
        Ok(existing) => Ok(existing == bytes),
        Err(_) => write_atomic(path, bytes).map(|()| true),
    }
}

/// `path` opened for appending, the error naming it.
pub fn open_append(path: &Path) -> Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_or_compare_claims_a_file_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.yaml");
        assert!(write_or_compare(&path, b"a: 1\n").unwrap());
        assert!(write_or_compare(&path, b"a: 1\n").unwrap());
        assert!(!write_or_compare(&path, b"a: 2\n").unwrap());
        assert_eq!(std::fs::read(&path).unwrap(), b"a: 1\n");
    }

    #[test]
    fn concurrent_replacements_leave_one_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("entry.bin");
        std::thread::scope(|scope| {
            for writer in 0..4u8 {
                let path = &path;
                scope.spawn(move || {
                    for _ in 0..20 {
                        write_atomic_shared(path, &vec![writer; 64 << 10]).unwrap();
                    }
                });
            }
        });
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len(), 64 << 10);
        assert!(bytes.iter().all(|&b| b == bytes[0]), "a mix of two writers");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "temporary files left behind");
    }
}
