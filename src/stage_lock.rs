//! One builder per shared stage: an exclusive `flock` on `<stage dir>.lock`. Runs of a sweep (local
//! workers or SLURM array tasks) share datasets and pretrained encoders; whoever takes the lock
//! builds the stage, the others wait and then find it done. The kernel drops the lock when its
//! holder dies, so a killed or requeued worker never leaves a stage locked.

use anyhow::{Context, Result};
use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Held while a stage is built; dropping it (or the process ending) releases the lock.
pub struct StageLock {
    _file: File,
}

impl StageLock {
    /// Blocks until the lock of `stage_dir` is free, saying so if another process holds it.
    pub fn acquire(stage_dir: &Path) -> Result<StageLock> {
        let file = open_lock(stage_dir)?;
        if !lock(&file, libc::LOCK_NB, stage_dir)? {
            eprintln!(
                "{}: another worker is building it; waiting",
                stage_dir.display()
            );
            lock(&file, 0, stage_dir)?;
        }
        Ok(StageLock { _file: file })
    }

    /// The lock of `stage_dir` if no other process holds it, else `None`, without waiting.
    pub fn try_acquire(stage_dir: &Path) -> Result<Option<StageLock>> {
        let file = open_lock(stage_dir)?;
        Ok(lock(&file, libc::LOCK_NB, stage_dir)?.then_some(StageLock { _file: file }))
    }
}

/// An exclusive flock on `file`, waiting unless `flags` holds `LOCK_NB` (then false where another
/// process holds it); an error where the file system refuses locks.
fn lock(file: &File, flags: i32, stage_dir: &Path) -> Result<bool> {
    // SAFETY: flock on a descriptor the caller owns; it touches no memory.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | flags) } == 0 {
        return Ok(true);
    }
    let error = std::io::Error::last_os_error();
    match error.raw_os_error() {
        Some(libc::EWOULDBLOCK) if flags & libc::LOCK_NB != 0 => Ok(false),
        _ => Err(unsupported(&lock_path(stage_dir), error)),
    }
}

/// A lock the file system refused (not one another process holds).
fn unsupported(path: &Path, error: std::io::Error) -> anyhow::Error {
    anyhow::Error::new(error).context(format!(
        "locking {}: this file system does not lock files across processes (Lustre mounted without \
         `-o flock`, NFS with `nolock`?); keep runs and a sweep's shared/ on one that does \
         (docs/reliability.md)",
        path.display()
    ))
}

fn open_lock(stage_dir: &Path) -> Result<File> {
    let path = lock_path(stage_dir);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))
}

fn lock_path(stage_dir: &Path) -> PathBuf {
    let mut name = stage_dir
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".lock");
    stage_dir.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    #[test]
    fn a_second_holder_waits_for_the_first() {
        let dir = tempfile::tempdir().unwrap();
        let stage = dir.path().join("pretrain-id");
        let first = StageLock::acquire(&stage).unwrap();
        let released = Arc::new(AtomicBool::new(false));
        let flag = released.clone();
        let stage2 = stage.clone();
        // flock locks belong to open file descriptions, so a second open in this process contends.
        let waiter = std::thread::spawn(move || {
            let _second = StageLock::acquire(&stage2).unwrap();
            flag.load(Ordering::SeqCst)
        });
        std::thread::sleep(std::time::Duration::from_millis(200));
        released.store(true, Ordering::SeqCst);
        drop(first);
        assert!(
            waiter.join().unwrap(),
            "the second lock was granted while the first was held"
        );
        assert!(dir.path().join("pretrain-id.lock").exists());
    }
}
