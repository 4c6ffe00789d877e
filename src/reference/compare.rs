//! `idx compare-reference`: runs jax_export/compare_reference.py in the reference's venv
//! (`make reference-venv`), against the user's checkout of the reference repository. The Python
//! side imports the reference's own modules; this side checks that everything is in place, hands
//! it the config's shapes, and answers its questions about names and checkpoints (it calls back
//! into this binary, so the name table of [`super::names`] is the only one).

use crate::artifacts::ShapeKey;
use crate::config::{Config, Objective, Override};
use anyhow::{bail, ensure, Context, Result};
use std::path::{Path, PathBuf};

/// The reference venv `make reference-venv` builds.
pub const VENV_PYTHON: &str = ".deps/reference-venv/bin/python";
const SCRIPT: &str = "jax_export/compare_reference.py";
/// A file only the reference repository has, to recognise a checkout.
const MARKER: &str = "imitation_pretraining/networks/registry.py";

pub struct CompareOptions<'a> {
    pub reference: &'a Path,
    pub config: &'a Path,
    pub overrides: &'a [Override],
    pub out: &'a Path,
    /// `--train STEPS`: the side-by-side training curves instead of the table.
    pub train: Option<u64>,
    pub seeds: u32,
    /// An idx ID checkpoint to export and restore in the reference.
    pub idx_checkpoint: Option<&'a Path>,
    pub artifacts: &'a Path,
}

fn python() -> Result<PathBuf> {
    if let Ok(python) = std::env::var("IDX_REFERENCE_PYTHON") {
        return Ok(PathBuf::from(python));
    }
    crate::project_files::locate(VENV_PYTHON).with_context(|| {
        format!("no reference venv at {VENV_PYTHON}: run `make reference-venv` (or set IDX_REFERENCE_PYTHON)")
    })
}

/// The reference checkout, or an error that says how to get one.
pub fn check_checkout(reference: &Path) -> Result<()> {
    ensure!(
        reference.join(MARKER).exists(),
        "{} is not a checkout of the reference implementation (no {MARKER}); clone it with \
         `git clone https://github.com/davidbrandfonbrener/imitation_pretraining {}`",
        reference.display(),
        reference.display()
    );
    Ok(())
}

/// The shape the comparison starts from: the config's ID pretraining shape set.
fn base_shape(config: &Config) -> Result<ShapeKey> {
    config.pretrain_key(Objective::Id)
}

/// The States baseline's input width, where the config finetunes it (else its target's).
fn state_dim(config: &Config) -> u32 {
    config
        .shape_keys()
        .iter()
        .find(|k| k.objective == "states")
        .map_or(0, |k| k.state_dim)
}

pub fn compare(options: &CompareOptions) -> Result<()> {
    check_checkout(options.reference)?;
    let config = Config::load_with(options.config, options.overrides)?;
    let shape = base_shape(&config)?;
    let python = python()?;
    let script = crate::project_files::locate(SCRIPT)
        .with_context(|| format!("{SCRIPT} is missing from this installation"))?;
    std::fs::create_dir_all(options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let idx = std::env::current_exe().context("locating the idx binary")?;
    let mut command = std::process::Command::new(&python);
    if std::env::var_os("MUJOCO_GL").is_none() {
        // dm_control renders the reference's point mass headless, as idx does.
        command.env("MUJOCO_GL", "egl");
    }
    command
        .arg(&script)
        .arg("--reference")
        .arg(options.reference)
        .arg("--shape")
        .arg(serde_json::to_string(&shape)?)
        .arg("--state-dim")
        .arg(state_dim(&config).to_string())
        .arg("--config")
        .arg(options.config)
        .arg("--out")
        .arg(options.out)
        .arg("--idx")
        .arg(&idx)
        .arg("--artifacts")
        .arg(options.artifacts)
        .arg("--seeds")
        .arg(options.seeds.to_string());
    for o in options.overrides {
        command.arg("--set").arg(o.to_string());
    }
    if let Some(dir) = options.idx_checkpoint {
        command.arg("--idx-checkpoint").arg(dir);
    }
    if let Some(steps) = options.train {
        command.arg("--train").arg(steps.to_string());
    }
    let status = command
        .status()
        .with_context(|| format!("running {}", python.display()))?;
    if !status.success() {
        bail!(
            "compare-reference: {} exited with {status} (the table above names what disagrees)",
            script.display()
        );
    }
    Ok(())
}

/// `idx reference-names`: the reference name of each idx state array named on stdin, one per
/// line, as JSON `{idx name: "field/params/path"}`.
pub fn reference_names(objective: &str, names: &str) -> Result<String> {
    let learner = super::names::learner(objective)?;
    let mut out = serde_json::Map::new();
    for name in names.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let reference = learner.reference_name(name)?;
        out.insert(name.to_string(), reference.params_path().into());
    }
    Ok(serde_json::to_string_pretty(&out)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_that_is_not_the_reference_says_how_to_clone_it() {
        let dir = tempfile::tempdir().unwrap();
        let err = check_checkout(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("git clone https://github.com/davidbrandfonbrener/imitation_pretraining"),
            "{err}"
        );
    }

    #[test]
    fn names_come_back_as_reference_paths() {
        let json =
            reference_names("id", "params/encoder/params/SimpleConv_0/Conv_0/bias\n").unwrap();
        assert!(
            json.contains("\"phi/params/backbone/Conv_0/bias\""),
            "{json}"
        );
        assert!(reference_names("id", "mu/encoder/params/Dense_0/bias").is_err());
    }
}
