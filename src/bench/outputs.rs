//! `idx bench outputs`: what rollout videos and TensorBoard events cost a run. The same config
//! runs whole, as `idx run` child processes into fresh directories, with them (the defaults) and
//! without (`eval.videos=0`, `log.tensorboard=false`), alternating, after one untimed run that
//! fills the compile cache; each run generates its own datasets, as a fresh `idx run` does. The ratio is the median over pairs of
//! (with / without) within the pair.

use anyhow::{ensure, Context, Result};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

const WITHOUT: [&str; 4] = ["--set", "eval.videos=0", "--set", "log.tensorboard=false"];

fn timed_run(config: &Path, out: &Path, artifacts: &Path, extra: &[&str]) -> Result<f64> {
    if out.exists() {
        std::fs::remove_dir_all(out)?;
    }
    let start = Instant::now();
    let status = Command::new(std::env::current_exe()?)
        .arg("run")
        .arg(config)
        .arg("--out")
        .arg(out)
        .arg("--artifacts")
        .arg(artifacts)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .context("starting idx run")?;
    ensure!(
        status.success(),
        "idx run {} failed: {status}",
        config.display()
    );
    Ok(start.elapsed().as_secs_f64())
}

pub fn outputs(config: &Path, artifacts: &Path, pairs: usize, scratch: &Path) -> Result<()> {
    ensure!(pairs >= 1, "--pairs must be at least 1");
    let (on, off) = (scratch.join("with"), scratch.join("without"));
    println!(
        "bench outputs: {} whole, with videos and TensorBoard events against without",
        config.display()
    );
    let warm = timed_run(config, &on, artifacts, &[])?;
    println!("warm-up run (untimed): {warm:.1} s");
    let (mut with, mut without, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for pair in 0..pairs {
        // Alternate which side goes first, so that drift hits both.
        let (a, b) = if pair % 2 == 0 {
            let a = timed_run(config, &on, artifacts, &[])?;
            (a, timed_run(config, &off, artifacts, &WITHOUT)?)
        } else {
            let b = timed_run(config, &off, artifacts, &WITHOUT)?;
            (timed_run(config, &on, artifacts, &[])?, b)
        };
        println!(
            "pair {pair}: with {a:.2} s, without {b:.2} s, ratio {:.3}",
            a / b
        );
        with.push(a);
        without.push(b);
        ratios.push(a / b);
    }
    println!(
        "median: with {:.2} s, without {:.2} s",
        super::median(&with),
        super::median(&without)
    );
    println!("ratio {:.3}", super::median(&ratios));
    Ok(())
}
