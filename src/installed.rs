//! The commands that serve an installed idx as `make` serves a checkout: `idx export` exports a
//! user's own configs' graphs with the installed exporter, and `idx configs` copies out the
//! shipped configs and sweeps.

use crate::config::Override;
use crate::project_files::{self, Part, Source};
use anyhow::{bail, ensure, Context, Result};
use std::path::{Path, PathBuf};

/// `idx export`: the shape sets of `configs` and `sweeps`, exported into `out` (else
/// `$IDX_ARTIFACTS`) by jax_export/export.py. The directory then holds exactly those shape sets.
pub fn export(
    configs: &[PathBuf],
    sweeps: &[PathBuf],
    overrides: &[Override],
    out: Option<&Path>,
    jobs: usize,
) -> Result<()> {
    let out = match out {
        Some(dir) => dir.to_path_buf(),
        None => std::env::var_os("IDX_ARTIFACTS")
            .map(PathBuf::from)
            .context(
            "idx export: name the directory to export into with --out DIR (or set IDX_ARTIFACTS)",
        )?,
    };
    if let Some(package) = project_files::package_dir() {
        let shipped = package.join("share/artifacts");
        ensure!(
            !same_dir(&out, &shipped),
            "idx export: {} holds the installed package's graphs, which an export would replace; \
             export into a directory of your own",
            out.display()
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let shapes = out.join("shapes.json");
    crate::commands::shapes(configs, sweeps, overrides, Some(&shapes))?;
    let python = crate::jax_reference::python()?;
    let script = crate::jax_reference::exporter_dir()?.join("export.py");
    let status = std::process::Command::new(&python)
        .arg(&script)
        .arg("--shapes")
        .arg(&shapes)
        .arg("--out")
        .arg(&out)
        .arg("--jobs")
        .arg(jobs.max(1).to_string())
        .status()
        .with_context(|| format!("starting {}", python.display()))?;
    if !status.success() {
        bail!(
            "idx export: {} {} failed ({status}); its output is above. Does {} have jax \
             (`pip install 'idx[export]'`)?",
            python.display(),
            script.display(),
            python.display()
        );
    }
    println!(
        "run with these graphs: idx run CONFIG --artifacts {0} (or export IDX_ARTIFACTS={0})",
        out.display()
    );
    Ok(())
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// The shipped configs and sweeps: the installed package's, else a checkout's.
fn shipped(name: &str) -> Result<(PathBuf, Source)> {
    let packaged = format!("share/{name}");
    let part = Part {
        env: None,
        package: Some(&packaged),
        checkout: Some(name),
    };
    let found = part.find().map_err(|looked| {
        anyhow::anyhow!(
            "no shipped {name}/ (looked at {})",
            crate::project_files::list_paths(&looked)
        )
    })?;
    Ok((found.path, found.source))
}

/// `idx configs`: lists the shipped configs and sweeps, or copies them into `out/configs` and
/// `out/sweeps` (sweeps name their base configs relative to themselves), refusing to overwrite.
pub fn configs(out: Option<&Path>) -> Result<()> {
    for name in ["configs", "sweeps"] {
        let (dir, source) = shipped(name)?;
        let files = yaml_files(&dir)?;
        let Some(out) = out else {
            println!("{name} {source}: {}", dir.display());
            for file in &files {
                println!(
                    "  {}",
                    file.file_name().unwrap_or_default().to_string_lossy()
                );
            }
            continue;
        };
        let target = out.join(name);
        std::fs::create_dir_all(&target)
            .with_context(|| format!("creating {}", target.display()))?;
        for file in &files {
            let copy = target.join(file.file_name().unwrap_or_default());
            ensure!(
                !copy.exists(),
                "{} exists; idx configs never overwrites a config (remove it, or choose another --out)",
                copy.display()
            );
            let text =
                std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
            crate::atomic_file::write_atomic(&copy, &text)?;
        }
        println!("{} {name} copied to {}", files.len(), target.display());
    }
    Ok(())
}

fn yaml_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    Ok(files)
}
