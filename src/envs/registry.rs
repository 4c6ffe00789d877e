//! The environments a config can name, with what the data pipeline needs to know about each.

use super::{Env, EnvFactory, PointMass, RenderSettings};
use crate::config::{EnvConfig, EnvName};
use crate::seeded::SplitMix64;
use anyhow::{bail, Result};
use std::sync::Arc;

/// One environment kind, built for a config.
pub struct EnvSetup {
    pub factory: EnvFactory,
    /// The observation part that pretraining's probe head predicts (REFERENCE.md §4).
    pub target_key: &'static str,
    pub max_steps: usize,
    /// The context (task) of a task id: the reference seeds each context's task from its id.
    pub context_of: fn(u64) -> Vec<f64>,
}

fn point_mass_goal(task_id: u64) -> Vec<f64> {
    PointMass::sample_goal(&mut SplitMix64::new(task_id))
}

/// The environment `env` names, checked against the config's declared shapes.
pub fn setup(env: &EnvConfig, settings: RenderSettings) -> Result<EnvSetup> {
    let check = |action: u32, state: u32, target: u32| -> Result<()> {
        let declared = (env.action_dim, env.state_dim, env.target_dim);
        if declared != (action, state, target) {
            bail!(
                "env {:?} has action_dim {action}, state_dim {state}, target_dim {target}, but \
                 the config declares {}, {}, {}",
                env.name,
                declared.0,
                declared.1,
                declared.2
            );
        }
        Ok(())
    };
    match env.name {
        EnvName::PointMass => {
            check(2, 2, 2)?;
            let size = env.image_size as usize;
            Ok(EnvSetup {
                factory: Arc::new(move || {
                    Ok(Box::new(PointMass::with_image_size(settings, size)?) as Box<dyn Env>)
                }),
                target_key: "position",
                max_steps: super::point_mass::EPISODE_STEPS,
                context_of: point_mass_goal,
            })
        }
        EnvName::Synthetic => {
            bail!("the synthetic env has no simulator; it only feeds `idx train-synthetic`")
        }
        other => bail!(
            "env {other:?} is not ported to Rust yet (issue 3 lists the remaining environments); \
             point_mass runs today"
        ),
    }
}
