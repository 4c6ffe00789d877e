//! `idx sweep --slurm` on a real SLURM cluster: Debian's slurmctld, slurmd and munge on localhost
//! (`tests/slurm/cluster.sh`), the written job-array script submitted with `sbatch --wait`, one
//! array task requeued while it runs, and every run's output checked. Where the test is not root
//! (the daemons need it) or apt cannot install the packages, it fails and says so; it is skipped,
//! loudly, only when `IDX_SKIP_SLURM=1` asks for that.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::root;

fn cluster(args: &[&str]) -> std::process::ExitStatus {
    Command::new(root().join("tests/slurm/cluster.sh"))
        .args(args)
        .status()
        .unwrap()
}

/// Stops the cluster however the test ends.
struct Cluster(PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("scancel")
            .env("SLURM_CONF", self.0.join("slurm.conf"))
            .arg("--user=root")
            .status();
        cluster(&["stop", self.0.to_str().unwrap()]);
    }
}

/// Skips, loudly, where `IDX_SKIP_SLURM=1` asks for it; fails otherwise, so that a machine that
/// cannot run the cluster never reports the test as passed.
fn skip(why: &str) {
    if std::env::var("IDX_SKIP_SLURM").is_ok_and(|v| v == "1") {
        eprintln!("\n!!!!!!!! SKIPPED tests/slurm.rs (IDX_SKIP_SLURM=1): {why} !!!!!!!!\n");
        return;
    }
    panic!("tests/slurm.rs cannot run: {why}; set IDX_SKIP_SLURM=1 to skip it here");
}

#[test]
fn a_one_node_slurm_cluster_runs_the_sweep_as_a_job_array() {
    // SAFETY: getuid has no preconditions.
    if unsafe { libc::getuid() } != 0 {
        return skip("not root, so slurmctld, slurmd and munged cannot be started");
    }
    match cluster(&["install"]).code() {
        Some(0) => {}
        Some(3) => return skip("apt-get could not install slurmctld, slurmd, munge"),
        other => panic!("cluster.sh install failed: {other:?}"),
    }
    let tmp = tempfile::tempdir().unwrap();
    let state = tmp.path().join("cluster");
    assert!(cluster(&["start", state.to_str().unwrap()]).success());
    let guard = Cluster(state.clone());
    let slurm_conf = state.join("slurm.conf");

    let out = tmp.path().join("sweep");
    let written = Command::new(env!("CARGO_BIN_EXE_idx"))
        .current_dir(root())
        .args([
            "sweep",
            "sweeps/smoke_slurm.yaml",
            "--slurm",
            "2",
            "--threads",
            "1",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stderr)
    );
    let script = out.join("sweep.sbatch");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=0-1") && text.contains("#SBATCH --requeue"),
        "{text}"
    );
    assert!(
        text.contains("--shard \"$SLURM_ARRAY_TASK_ID/2\""),
        "{text}"
    );
    assert!(
        !out.join("runs/smoke_sweep-id-s0/summary.json").exists(),
        "--slurm ran a run"
    );

    let mut job = Command::new("sbatch")
        .env("SLURM_CONF", &slurm_conf)
        .arg("--wait")
        .arg("--parsable")
        .arg(&script)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Requeue array task 1 once one of its runs is under way: it must resume, not start over.
    let started = Instant::now();
    let mut requeued = false;
    while job.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(900),
            "the job array did not finish"
        );
        let running = std::fs::read_dir(out.join("runs"))
            .map(|d| d.flatten().any(|e| e.path().join("worker.pid").exists()))
            .unwrap_or(false);
        if running && !requeued {
            let jobs = Command::new("squeue")
                .env("SLURM_CONF", &slurm_conf)
                .args(["-h", "-o", "%i", "-t", "RUNNING"])
                .output()
                .unwrap();
            let ids = String::from_utf8_lossy(&jobs.stdout).to_string();
            if let Some(task) = ids.lines().find(|l| l.ends_with("_1")) {
                let status = Command::new("scontrol")
                    .env("SLURM_CONF", &slurm_conf)
                    .args(["requeue", task.trim()])
                    .status()
                    .unwrap();
                requeued = status.success();
            }
        }
        if requeued {
            // A requeued task waits two minutes (BeginTime) before it may start again.
            let pending = Command::new("squeue")
                .env("SLURM_CONF", &slurm_conf)
                .args(["-h", "-o", "%i", "-t", "PENDING"])
                .output()
                .unwrap();
            for task in String::from_utf8_lossy(&pending.stdout).lines() {
                let _ = Command::new("scontrol")
                    .env("SLURM_CONF", &slurm_conf)
                    .args(["update", &format!("JobId={}", task.trim()), "StartTime=now"])
                    .status();
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let status = job.wait().unwrap();
    let logs: Vec<String> = std::fs::read_dir(out.join("slurm"))
        .unwrap()
        .flatten()
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        status.success(),
        "sbatch --wait: {status}\n{}",
        logs.join("\n----\n")
    );
    assert!(requeued, "no array task was requeued while running");
    assert_eq!(logs.len(), 2, "one log per array task");

    for id in [
        "smoke_sweep-id-s0",
        "smoke_sweep-id-s1",
        "smoke_sweep-states-s0",
        "smoke_sweep-states-s1",
    ] {
        let run = out.join("runs").join(id);
        common::summary_matching_evaluations(&run);
        assert!(run.join("log.txt").exists());
    }
    let pretrained: Vec<_> = std::fs::read_dir(out.join("shared/pretrain"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .collect();
    assert_eq!(
        pretrained.len(),
        1,
        "the two shards share one ID pretraining"
    );
    drop(guard);
}
