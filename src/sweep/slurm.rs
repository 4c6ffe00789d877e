//! `idx sweep --slurm`: an sbatch job-array script whose task `i` runs shard `i` of the sweep.
//! Requeue is safe: a requeued task reruns its shard, which skips finished runs and resumes the
//! rest from their checkpoints, and shared stages are locked per stage (`StageLock`), not per task.

use super::{Sweep, SweepOptions};
use anyhow::{ensure, Context, Result};
use std::path::{Path, PathBuf};

pub fn write_script(
    sweep_path: &Path,
    out: &Path,
    sweep: &Sweep,
    tasks: usize,
    options: &SweepOptions,
) -> Result<PathBuf> {
    ensure!(tasks >= 1, "--slurm needs at least one array task");
    let tasks = tasks.min(sweep.runs.len().max(1));
    let absolute =
        |p: &Path| std::path::absolute(p).with_context(|| format!("resolving {}", p.display()));
    let exe = std::env::current_exe().context("finding the idx binary")?;
    let logs = absolute(&out.join("slurm"))?;
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let threads = options.threads.unwrap_or(1);
    let gpu = match options.device {
        crate::runtime::Device::Cuda => "#SBATCH --gres=gpu:1\n",
        crate::runtime::Device::Cpu => "",
    };
    let script = format!(
        "#!/bin/bash\n\
         # Written by `idx sweep {sweep} --slurm {tasks}`: array task i runs shard i/{tasks}.\n\
         #SBATCH --job-name=idx-{name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --requeue\n\
         #SBATCH --cpus-per-task={threads}\n\
         {gpu}\
         #SBATCH --output={logs}/%A_%a.out\n\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} --artifacts {artifacts} --device {device} sweep {sweep} --out {out} \\\n\
         \x20   --shard \"$SLURM_ARRAY_TASK_ID/{tasks}\" --workers 1 --threads {threads}\n",
        sweep = shell_quote(&absolute(sweep_path)?),
        name = sweep.name,
        last = tasks - 1,
        logs = shell_quote(&logs),
        cwd = shell_quote(&absolute(Path::new("."))?),
        exe = shell_quote(&exe),
        artifacts = shell_quote(&absolute(&options.artifacts_dir)?),
        device = options.device.name(),
        out = shell_quote(&absolute(out)?),
    );
    let path = out.join("sweep.sbatch");
    crate::atomic_file::write_atomic(&path, script.as_bytes())?;
    Ok(path)
}

fn shell_quote(path: &Path) -> String {
    format!("'{}'", path.display().to_string().replace('\'', "'\\''"))
}
