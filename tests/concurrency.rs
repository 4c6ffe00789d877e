//! Processes at once on one directory: a second `idx run` on a run's `--out` is refused while
//! the first works; four processes fill one empty compile cache together, every entry valid; two
//! shards of one sweep, started together, share its `shared/` stages and finish with the files of
//! one sweep run alone.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

mod common;
use common::same_files::assert_same_files;
use common::{idx, succeeded, SMOKE_SWEEP};

fn wait_for(path: &Path, child: &mut std::process::Child) {
    let start = Instant::now();
    while !path.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the first run ended");
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_second_run_on_a_busy_out_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let config = common::smoke_with_id_only(&tmp.path().join("busy.yaml"), "[id]", &[]);
    let out = tmp.path().join("run");
    let mut first = idx(&["run", &config, "--pretrain-only", "--out"])
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(&out.join("config.yaml"), &mut first);
    let second = idx(&["run", &config, "--pretrain-only", "--resume", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{message}");
    assert!(
        message.contains("is in use by another idx process")
            && message.contains(&out.display().to_string()),
        "{message}"
    );
    assert!(first.wait().unwrap().success());
    // Once the first has ended, the directory is free again.
    succeeded(idx(&["run", &config, "--pretrain-only", "--resume", "--out"]).arg(&out));
}

#[test]
fn four_processes_fill_one_compile_cache_with_valid_entries() {
    let tmp = tempfile::tempdir().unwrap();
    let config = common::smoke_with_id_only(
        &tmp.path().join("cache.yaml"),
        "[id]",
        &[("head_batches: [4, 80]", "head_batches: []")],
    );
    let cache = tmp.path().join("cache");
    let check = || {
        let mut command = idx(&["check", &config]);
        command.env("IDX_CACHE", &cache);
        command
    };
    let children: Vec<_> = (0..4)
        .map(|_| check().stdout(Stdio::piped()).spawn().unwrap())
        .collect();
    for child in children {
        let output = child.wait_with_output().unwrap();
        assert!(output.status.success());
    }
    let output = succeeded(&mut check());
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().find(|l| l.starts_with("graphs:")).unwrap();
    assert!(
        line.starts_with("graphs: 0 compiled,") && line.contains(" 0 recompiled"),
        "{line}"
    );
    let leftovers: Vec<_> = std::fs::read_dir(cache.join("executables"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn two_shards_of_a_sweep_share_its_stages() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    succeeded(idx(&SMOKE_SWEEP).arg("--out").arg(&whole));
    let out = tmp.path().join("sharded");
    let shard = |i: usize| {
        idx(&SMOKE_SWEEP)
            .arg("--out")
            .arg(&out)
            .args(["--shard", &format!("{i}/2")])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let shards = [shard(0), shard(1)];
    for child in shards {
        let output = child.wait_with_output().unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    // One ID pretraining stage served both shards; the comparison below shows it was built once
    // (its log has each step once, its checkpoint is the lone sweep's).
    let pretrained: Vec<_> = std::fs::read_dir(out.join("shared").join("pretrain"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(pretrained.len(), 1, "{pretrained:?}");
    assert_same_files(&whole, &out, "two shards of a sweep");
}
