//! Validation of a parsed config: every rule a file's values must meet, with errors that name the
//! file and line, or the `--set` that gave the value.

use super::{line_of, overrides, Config, EnvName, Objective, Override};
use anyhow::{bail, Result};

/// Reports a rule broken at a dotted key: the file's line, or the `--set` that set it.
type Fail<'a> = &'a dyn Fn(&str, String) -> Result<()>;

impl Config {
    pub(super) fn validate(&self, text: &str, overrides: &[Override]) -> Result<()> {
        let fail = |key: &str, why: String| -> Result<()> {
            match overrides::set_by(overrides, key) {
                Some(item) => bail!("{}: {item}: `{key}` {why}", self.path.display()),
                None => bail!(
                    "{}:{}: `{key}` {why}",
                    self.path.display(),
                    line_of(text, key)
                ),
            }
        };
        self.check_env(&fail)?;
        self.check_data(&fail)?;
        self.check_pretrain(&fail)?;
        self.check_finetune(&fail)?;
        self.check_probe(&fail)?;
        self.check_eval(&fail)
    }

    /// `env`, and what only some envs allow elsewhere (`render.crop_viewport`, `data.import`).
    fn check_env(&self, fail: Fail) -> Result<()> {
        let env = &self.env;
        if env.image_size < 32 {
            fail(
                "env.image_size",
                format!(
                    "is {}, but the conv encoder needs at least 32 px",
                    env.image_size
                ),
            )?;
        }
        if self.render.crop_viewport && !env.name.is_metaworld() {
            fail(
                "render.crop_viewport",
                format!(
                    "is on, but only Meta-World envs crop their frames, and {:?} does not",
                    env.name
                ),
            )?;
        }
        let splits = [EnvName::MetaworldMl45, EnvName::MetaworldR3m];
        let tasks = match env.name {
            _ if splits.contains(&env.name) => 5,
            EnvName::Kitchen => 3,
            // An imported dataset's task count is known once the store is opened (`idx run`).
            EnvName::Imported => u32::MAX,
            _ => 1,
        };
        if env.finetune_task >= tasks {
            fail(
                "env.finetune_task",
                format!(
                    "is {}, but {:?} has {tasks} finetuning task(s), numbered from 0",
                    env.finetune_task, env.name
                ),
            )?;
        }
        let kitchen_only = [
            ("env.ordered_success", env.ordered_success),
            ("env.noise_free_success", env.noise_free_success),
            ("env.action_noise", env.action_noise != 0.0),
        ];
        for (key, set) in kitchen_only {
            if set && env.name != EnvName::Kitchen {
                fail(
                    key,
                    format!(
                        "is set, but only the kitchen has it (env is {:?})",
                        env.name
                    ),
                )?;
            }
        }
        if env.episode_steps == Some(0) {
            fail("env.episode_steps", "must be at least 1".into())?;
        }
        if !(0.0..=1.0).contains(&env.action_noise) {
            fail(
                "env.action_noise",
                format!(
                    "is {}, expected a standard deviation in [0, 1]",
                    env.action_noise
                ),
            )?;
        }
        let imports = [EnvName::Kitchen, EnvName::Imported];
        let import = self.data.as_ref().and_then(|d| d.import.as_ref());
        if import.is_some() && !imports.contains(&env.name) {
            fail(
                "data.import",
                format!(
                    "is set, but only the kitchen and `imported` envs read imported data (env is \
                     {:?})",
                    env.name
                ),
            )?;
        }
        if env.name == EnvName::Imported && self.data.is_some() && import.is_none() {
            fail(
                "env.name",
                "is `imported`, which needs `data.import`: the store `idx import lerobot` or \
                 `idx import robomimic` wrote"
                    .into(),
            )?;
        }
        let held_out = [EnvName::Door, EnvName::Kitchen, EnvName::Imported];
        if env.in_distribution && !splits.contains(&env.name) && !held_out.contains(&env.name) {
            fail(
                "env.in_distribution",
                format!(
                    "is set, but {:?} holds no tasks out of pretraining (its finetuning contexts \
                     are fresh draws from the pretraining distribution already); it applies to \
                     door, kitchen, imported, metaworld_ml45 and metaworld_r3m",
                    env.name
                ),
            )?;
        }
        for (key, value) in [
            ("env.action_dim", env.action_dim),
            ("env.state_dim", env.state_dim),
        ] {
            if value == 0 {
                fail(key, "must be at least 1".into())?;
            }
        }
        Ok(())
    }

    /// `data`: counts of at least 1 that divide as the splits need.
    fn check_data(&self, fail: Fail) -> Result<()> {
        if let Some(data) = &self.data {
            for (key, value) in [
                ("data.pretrain_episodes", data.pretrain_episodes),
                ("data.episodes_per_context", data.episodes_per_context),
                ("data.finetune_episodes", data.finetune_episodes),
                ("data.finetune_seeds", data.finetune_seeds),
                ("data.finetune_contexts", data.finetune_contexts),
                ("data.eval_contexts", data.eval_contexts),
                ("data.max_episodes", data.max_episodes.unwrap_or(1)),
            ] {
                if value == 0 {
                    fail(key, "must be at least 1".into())?;
                }
            }
            if !data
                .pretrain_episodes
                .is_multiple_of(data.episodes_per_context)
            {
                fail(
                    "data.episodes_per_context",
                    format!(
                        "is {}, which does not divide data.pretrain_episodes ({})",
                        data.episodes_per_context, data.pretrain_episodes
                    ),
                )?;
            }
            if !data
                .finetune_episodes
                .is_multiple_of(data.finetune_contexts)
            {
                fail(
                    "data.finetune_contexts",
                    format!(
                        "is {}, which does not divide data.finetune_episodes ({})",
                        data.finetune_contexts, data.finetune_episodes
                    ),
                )?;
            }
        }
        Ok(())
    }

    /// `pretrain`: its checkpoints, objectives, horizons, schedule, batch and crop.
    fn check_pretrain(&self, fail: Fail) -> Result<()> {
        let env = &self.env;
        if let Some(pretrain) = &self.pretrain {
            for (objective, dir) in &pretrain.from_checkpoint {
                let key = format!("pretrain.from_checkpoint.{}", objective.name());
                if !pretrain.objectives.contains(objective) {
                    fail(
                        &key,
                        format!(
                            "names {}, which pretrain.objectives does not have",
                            objective.name()
                        ),
                    )?;
                }
                if !crate::checkpoint::exists(dir) {
                    fail(
                        &key,
                        format!(
                            "is {}, which holds no idx checkpoint (checkpoint.json); make one with \
                             `idx import-checkpoint --config {}` or take a run's pretrain/<stage>",
                            dir.display(),
                            self.path.display()
                        ),
                    )?;
                }
            }
        }
        if let Some(pretrain) = &self.pretrain {
            if pretrain.objectives.is_empty() {
                fail("pretrain.objectives", "is empty".into())?;
            }
            if pretrain.objectives.contains(&Objective::FdE)
                && (env.image_size < 24 || !env.image_size.is_multiple_of(4))
            {
                fail(
                    "env.image_size",
                    format!(
                        "is {}, but the FD-e decoder needs 4·s + 20 px",
                        env.image_size
                    ),
                )?;
            }
            if let Some(n) = pretrain.nsteps.iter().find(|&&n| n == 0 || n > 50) {
                fail(
                    "pretrain.nsteps",
                    format!("has {n}; n-step horizons must lie in 1..=50"),
                )?;
            }
            let batches = std::iter::once(pretrain.batch_size)
                .chain(pretrain.batch_overrides.values().copied());
            if batches.into_iter().any(|b| b < 2) {
                fail(
                    "pretrain.batch_size",
                    "must be at least 2 (InfoNCE needs negatives)".into(),
                )?;
            }
            check_schedule(&fail, "pretrain", pretrain.steps, pretrain.lr)?;
            if pretrain.checkpoint_every == 0 {
                fail("pretrain.checkpoint_every", "must be at least 1".into())?;
            }
            if pretrain.device_frames == Some(0) {
                fail("pretrain.device_frames", "must be at least 1".into())?;
            }
            if pretrain.crop.pad > self.env.image_size / 2 {
                fail(
                    "pretrain.crop.pad",
                    format!(
                        "is {} px, more than half the {} px image; the reference pads 8",
                        pretrain.crop.pad, self.env.image_size
                    ),
                )?;
            }
            if pretrain.crop.shared && pretrain.objectives.contains(&Objective::Cont) {
                fail(
                    "pretrain.crop.shared",
                    "cannot be used with cont, whose positive pair is two crops of one frame \
                     (one shared crop makes them the same image)"
                        .into(),
                )?;
            }
            if pretrain.crop.shared && pretrain.crop.pad == 0 {
                fail("pretrain.crop.shared", "needs a crop: pad is 0".into())?;
            }
        }
        Ok(())
    }

    /// `finetune`: representations, their weights, head widths, sizes and seeds.
    fn check_finetune(&self, fail: Fail) -> Result<()> {
        if let Some(finetune) = &self.finetune {
            if finetune.head_batches.iter().any(|&h| h < 2) {
                fail(
                    "finetune.head_batches",
                    "lists widths of at least 2 heads (1 is the plain head)".into(),
                )?;
            }
            for representation in &finetune.representations {
                if representation.brings_weights() && !finetune.weights.contains_key(representation)
                {
                    fail(
                        "finetune.representations",
                        format!(
                            "has {}, whose ResNet-18 weights idx does not bundle; give them as \
                             finetune.weights.{} (a safetensors file; README: Bring your own \
                             weights)",
                            representation.name(),
                            representation.name()
                        ),
                    )?;
                }
            }
            if let Some(r) = finetune.weights.keys().find(|r| !r.brings_weights()) {
                fail(
                    "finetune.weights",
                    format!(
                        "has {}; only imagenet and r3m take brought weights",
                        r.name()
                    ),
                )?;
            }
            if let Some(width) = finetune.head_width {
                if width != 1 && !finetune.head_batches.contains(&width) {
                    fail(
                        "finetune.head_width",
                        format!(
                            "is {width}; give 1 (no batching) or one of finetune.head_batches ({:?})",
                            finetune.head_batches
                        ),
                    )?;
                }
            }
            if finetune.batch_size == 0 {
                fail("finetune.batch_size", "must be at least 1".into())?;
            }
            check_schedule(&fail, "finetune", finetune.steps, finetune.lr)?;
            if finetune.checkpoint_every == 0 {
                fail("finetune.checkpoint_every", "must be at least 1".into())?;
            }
            if let Some(data) = &self.data {
                if let Some(seeds) = &finetune.seeds {
                    let mut sorted = seeds.clone();
                    sorted.sort_unstable();
                    sorted.dedup();
                    if seeds.is_empty() || sorted.len() != seeds.len() {
                        fail(
                            "finetune.seeds",
                            "must list distinct finetuning seeds".into(),
                        )?;
                    }
                    if let Some(s) = seeds.iter().find(|&&s| s >= data.finetune_seeds) {
                        fail(
                            "finetune.seeds",
                            format!(
                                "has {s}, but data.finetune_seeds is {} (seeds 0..{})",
                                data.finetune_seeds, data.finetune_seeds
                            ),
                        )?;
                    }
                }
                if finetune.episodes == 0 || finetune.episodes > data.finetune_episodes {
                    fail(
                        "finetune.episodes",
                        format!(
                            "is {}, but must lie in 1..={} (data.finetune_episodes)",
                            finetune.episodes, data.finetune_episodes
                        ),
                    )?;
                }
            }
        }
        Ok(())
    }

    /// `probe`: it needs pretrained encoders and a schedule.
    fn check_probe(&self, fail: Fail) -> Result<()> {
        if let Some(probe) = &self.probe {
            if self.pretrain.is_none() {
                fail(
                    "probe",
                    "needs a pretrain section: probes read the pretrained encoders".into(),
                )?;
            }
            if probe.episodes == 0 || probe.batch_size == 0 || probe.checkpoint_every == 0 {
                fail(
                    "probe",
                    "episodes, batch_size and checkpoint_every must be at least 1".into(),
                )?;
            }
            check_schedule(&fail, "probe", probe.steps, probe.lr)?;
        }
        Ok(())
    }

    /// `eval`: at least one environment and one rollout.
    fn check_eval(&self, fail: Fail) -> Result<()> {
        if self.eval.num_envs == 0 {
            fail("eval.num_envs", "must be at least 1".into())?;
        }
        if self.eval.episodes == 0 {
            fail("eval.episodes", "must be at least 1".into())?;
        }
        Ok(())
    }
}

fn check_schedule(
    fail: &dyn Fn(&str, String) -> Result<()>,
    section: &str,
    steps: u64,
    lr: f32,
) -> Result<()> {
    if steps == 0 {
        fail(&format!("{section}.steps"), "must be at least 1".into())?;
    }
    if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
        fail(
            &format!("{section}.lr"),
            format!("is {lr}, but must lie in (0, 1]"),
        )?;
    }
    Ok(())
}
