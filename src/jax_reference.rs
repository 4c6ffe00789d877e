//! The reference side of parity tests and benchmarks: jax running the same exported graphs, through
//! `jax_export/run_exported.py` in the project's virtual environment, on batches Rust wrote.

use crate::data::HostBatch;
use crate::npy;
use crate::train::Schedule;
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

/// The venv's Python: `$IDX_PYTHON`, else the installed package's venv, else a checkout's
/// `.venv/bin/python`.
pub fn python() -> Result<PathBuf> {
    crate::project_files::python()
        .map(|found| found.path)
        .map_err(|looked| {
            anyhow::anyhow!(
            "no Python with jax for idx's exporter (looked at {}): run `make setup` in a checkout, \
             `pip install 'idx[export]'` beside the idx package, or set IDX_PYTHON",
            crate::project_files::list_paths(&looked)
        )
        })
}

/// The exporter's sources: the installed package's copy, else a checkout's `jax_export/`.
pub fn exporter_dir() -> Result<PathBuf> {
    let part = crate::project_files::Part {
        env: None,
        package: Some("share/jax_export"),
        checkout: Some("jax_export"),
    };
    part.find().map(|found| found.path).map_err(|looked| {
        anyhow::anyhow!(
            "idx's exporter (jax_export/) not found: looked at {}",
            crate::project_files::list_paths(&looked)
        )
    })
}

fn runner_script() -> PathBuf {
    exporter_dir()
        .map(|dir| dir.join("run_exported.py"))
        .unwrap_or_else(|_| "jax_export/run_exported.py".into())
}

/// Writes batches as `<dir>/batch_<k>_<input>.npy`, the layout run_exported.py reads.
pub fn write_batches(dir: &Path, batches: &[HostBatch]) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    for (k, batch) in batches.iter().enumerate() {
        for array in &batch.0 {
            npy::write(
                &dir.join(format!("batch_{k}_{}.npy", array.spec.name)),
                &array.spec,
                &array.bytes,
            )?;
        }
    }
    Ok(())
}

fn command(
    mode: &str,
    artifacts: &Path,
    key: &str,
    inputs: &Path,
    seed: u64,
    schedule: Schedule,
) -> Result<Command> {
    let mut command = Command::new(python()?);
    command
        .arg(runner_script())
        .arg(mode)
        .arg("--artifacts")
        .arg(artifacts)
        .args(["--key", key])
        .arg("--inputs")
        .arg(inputs)
        .args(["--seed", &seed.to_string()])
        .args(["--lr", &schedule.lr.to_string()])
        .args(["--total-steps", &schedule.total_steps.to_string()]);
    Ok(command)
}

#[derive(Deserialize)]
struct TrainOutput {
    names: Vec<String>,
    metrics: Vec<Vec<f32>>,
}

/// Runs init and `steps` train steps in jax; returns the metric names and every step's metrics.
pub fn train(
    artifacts: &Path,
    key: &str,
    inputs: &Path,
    steps: usize,
    seed: u64,
    schedule: Schedule,
) -> Result<(Vec<String>, Vec<Vec<f32>>)> {
    let output = command("train", artifacts, key, inputs, seed, schedule)?
        .args(["--steps", &steps.to_string()])
        .stderr(Stdio::inherit())
        .output()
        .context("starting jax_export/run_exported.py")?;
    if !output.status.success() {
        bail!(
            "jax_export/run_exported.py train failed ({})",
            output.status
        );
    }
    let parsed: TrainOutput =
        serde_json::from_slice(&output.stdout).context("parsing the jax side's metrics")?;
    Ok((parsed.names, parsed.metrics))
}

/// A jax process holding a trained state, answering timing requests.
pub struct JaxServer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

#[derive(Deserialize)]
struct Timing {
    seconds: Vec<f64>,
}

impl JaxServer {
    pub fn start(
        artifacts: &Path,
        key: &str,
        inputs: &Path,
        seed: u64,
        schedule: Schedule,
    ) -> Result<JaxServer> {
        let mut child = command("serve", artifacts, key, inputs, seed, schedule)?
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("starting jax_export/run_exported.py")?;
        let stdin = child.stdin.take().expect("piped");
        let mut stdout = BufReader::new(child.stdout.take().expect("piped"));
        let mut ready = String::new();
        stdout.read_line(&mut ready)?;
        if !ready.contains("ready") {
            bail!("the jax side did not start (got {ready:?}); run it by hand to see why");
        }
        Ok(JaxServer {
            child,
            stdin,
            stdout,
        })
    }

    /// Seconds each of `steps` train steps took in jax.
    pub fn time_steps(&mut self, steps: usize) -> Result<Vec<f64>> {
        writeln!(self.stdin, "time {steps}")?;
        self.stdin.flush()?;
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        let timing: Timing =
            serde_json::from_str(&line).with_context(|| format!("jax side answered {line:?}"))?;
        Ok(timing.seconds)
    }
}

impl Drop for JaxServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
