//! A full disk, on real small tmpfs mounts (mounting needs root, as `make test` runs): dataset
//! generation, a pretraining checkpoint, the compile cache and a sweep's shared stage each meet a
//! file system that fills up. Each gives an error naming the path and the free space (the compile
//! cache: a warning, the run going on), leaves no partial file a later run would trust, and,
//! once space is freed, a rerun completes to exactly the files of a run that had room.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::same_files::assert_same_files;
use common::{idx, succeeded};

/// A tmpfs of a given size, unmounted when dropped.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    fn mount(dir: &Path, kib: usize) -> Tmpfs {
        std::fs::create_dir_all(dir).unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(dir)
            .status()
            .unwrap();
        assert!(
            status.success(),
            "mounting a tmpfs at {} failed: these tests need root (make test runs as root)",
            dir.display()
        );
        Tmpfs {
            dir: dir.to_path_buf(),
        }
    }

    /// Frees space: the same mount, grown (its files stay).
    fn grow(&self, kib: usize) {
        let status = Command::new("mount")
            .args(["-o", &format!("remount,size={kib}k")])
            .arg(&self.dir)
            .status()
            .unwrap();
        assert!(status.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

/// The command's stderr, which must say it failed for a full disk, naming `path` and the free
/// space.
fn failed_full(output: Output, path: &str) -> String {
    let message = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(!output.status.success(), "{message}");
    assert!(
        message.contains("is full (") && message.contains("bytes free)") && message.contains(path),
        "{message}"
    );
    message
}

/// Files and directories whose names say they are temporary (`.<name>.tmp` of an atomic write,
/// `.tmp-<id>` of an episode being written): what an interrupted write leaves and no reader
/// trusts. With `directories` false, only files.
fn assert_no_temporaries(dir: &Path, directories: bool) {
    let found: Vec<PathBuf> = (common::paths_under(dir).into_iter())
        .filter(|path| {
            let name = path.file_name().unwrap().to_string_lossy();
            (name.ends_with(".tmp") || name.starts_with(".tmp-")) && (directories || path.is_file())
        })
        .collect();
    assert!(found.is_empty(), "temporaries left: {found:?}");
}

#[test]
fn generation_on_a_full_disk_fails_clearly_and_completes_once_freed() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    succeeded(idx(&["generate", "configs/smoke.yaml", "--out"]).arg(&whole));
    let disk = Tmpfs::mount(&tmp.path().join("disk"), 256);
    let out = disk.dir.join("data");
    let output = idx(&["generate", "configs/smoke.yaml", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let message = failed_full(output, &disk.dir.display().to_string());
    // The dataset being written when the disk filled has no index: it is not taken as whole.
    let interrupted: Vec<PathBuf> = (std::fs::read_dir(&out).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|d| d.is_dir() && message.contains(&format!("{}/", d.display())))
        .collect();
    assert_eq!(interrupted.len(), 1, "{message}");
    assert!(!interrupted[0].join("index.json").exists());
    assert_no_temporaries(&out, false);
    disk.grow(16 << 10);
    succeeded(idx(&["generate", "configs/smoke.yaml", "--out"]).arg(&out));
    assert_no_temporaries(&out, true);
    assert_same_files(&whole, &out, "generation after a full disk");
}

#[test]
fn a_checkpoint_or_cache_entry_on_a_full_disk_loses_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    // Pretraining ID alone, a checkpoint every 20 of its 150 steps.
    let config = common::smoke_with_id_only(
        &tmp.path().join("pretrain.yaml"),
        "[id]",
        &[(
            "  checkpoint_every: 50\n  # Device-resident",
            "  checkpoint_every: 20\n  # Device-resident",
        )],
    );
    let config = config.as_str();
    // The uninterrupted run keeps its compile cache on a full disk: it warns and goes on.
    let cache = Tmpfs::mount(&tmp.path().join("cache"), 64);
    let ballast = cache.dir.join("ballast");
    let _ = std::fs::write(&ballast, vec![0u8; 64 << 10]);
    let whole = tmp.path().join("whole");
    let output = succeeded(
        idx(&["run", config, "--pretrain-only", "--out"])
            .arg(&whole)
            .env("IDX_CACHE", &cache.dir),
    );
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(
        log.contains("warning: compile cache entry") && log.contains("is full ("),
        "{log}"
    );
    assert_no_temporaries(&cache.dir, true);

    // The run's disk holds the datasets and little more: the first checkpoint does not fit.
    let disk = Tmpfs::mount(&tmp.path().join("disk"), 1024);
    let out = disk.dir.join("run");
    let output = idx(&["run", config, "--pretrain-only", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let message = failed_full(output, ".checkpoint.safetensors.tmp");
    let stage = out.join("pretrain").join("id-n1");
    assert!(!stage.join("done.json").exists(), "{message}");
    assert_no_temporaries(&out, false);
    disk.grow(64 << 10);
    succeeded(idx(&["run", config, "--pretrain-only", "--resume", "--out"]).arg(&out));
    assert_no_temporaries(&out, true);
    assert_same_files(&whole, &out, "pretraining after a full disk");
}

#[test]
fn a_sweeps_shared_stage_on_a_full_disk_completes_once_freed() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = |out: &Path| {
        let mut command = idx(&common::SMOKE_SWEEP);
        command.arg("--out").arg(out);
        command
    };
    let whole = tmp.path().join("whole");
    succeeded(&mut sweep(&whole));
    let out = tmp.path().join("sweep");
    let shared = Tmpfs::mount(&out.join("shared"), 512);
    let output = sweep(&out).output().unwrap();
    assert!(!output.status.success());
    let logs: String = (std::fs::read_dir(out.join("runs")).unwrap())
        .filter_map(|run| std::fs::read_to_string(run.unwrap().path().join("log.txt")).ok())
        .collect();
    assert!(
        logs.contains("is full (") && logs.contains(&shared.dir.display().to_string()),
        "{logs}"
    );
    assert_no_temporaries(&out, false);
    shared.grow(64 << 10);
    succeeded(&mut sweep(&out));
    assert_no_temporaries(&out, true);
    assert_same_files(&whole, &out, "a sweep after a full shared disk");
}
