//! The environments a config can name, with what the data pipeline needs to know about each.

use super::kitchen::{self, Kitchen, KitchenOptions};
use super::metaworld::{self, MetaWorld, MultiTask, Pixels, StateKeys};
use super::{Env, EnvFactory, PointMass, RenderSettings};
use crate::config::{EnvConfig, EnvName, RenderConfig};
use crate::seeded::SplitMix64;
use anyhow::{bail, Result};
use std::sync::Arc;

/// One environment kind, built for a config.
pub struct EnvSetup {
    pub factory: EnvFactory,
    /// The observation part that pretraining's probe head predicts (docs/reference.md §4).
    pub target_key: &'static str,
    /// Agent steps per episode, at most.
    pub max_steps: usize,
    /// Episodes end at their first success (Meta-World), else they run `max_steps`.
    pub stop_on_success: bool,
    /// The context (task) of a pretraining task id: the reference seeds each context from its id.
    pub context_of: ContextOf,
    /// The same for finetuning datasets (the door split finetunes on a task it never pretrains on).
    pub finetune_context_of: ContextOf,
    /// Evaluation draws fresh layouts of the finetuning task (task splits, docs/reference.md §10) rather
    /// than revisiting the demos' contexts (a latent goal, as point mass's and pick-place's).
    pub eval_draws_layouts: bool,
}

/// A context from a task id.
pub type ContextOf = Arc<dyn Fn(u64) -> Vec<f64> + Send + Sync>;

fn metaworld_pixels(settings: RenderSettings, env: &EnvConfig, hide_goal: bool) -> Pixels {
    Pixels {
        settings,
        image_size: env.image_size as usize,
        hide_goal,
    }
}

/// What every Meta-World dataset shares: episodes of 249 agent steps that end at the first
/// success, and hand, gripper and objects as the probe target.
fn metaworld_setup(
    factory: EnvFactory,
    context_of: ContextOf,
    finetune_context_of: ContextOf,
    eval_draws_layouts: bool,
) -> EnvSetup {
    EnvSetup {
        factory,
        target_key: "position_object",
        max_steps: metaworld::AGENT_STEPS,
        stop_on_success: true,
        context_of,
        finetune_context_of,
        eval_draws_layouts,
    }
}

/// A pick-place context is its object and goal layout, drawn from the task seed.
fn pick_place_layout(task_id: u64) -> Vec<f64> {
    metaworld::draw_layout(&metaworld::PICK_PLACE, &mut SplitMix64::new(task_id))
}

/// A door pretraining context: one of door-unlock, -close and -open (and door-lock, in
/// distribution), then its layout.
fn door_pretrain_context(tasks: usize, task_id: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(task_id);
    let task = rng.below(tasks as u64) as usize;
    MultiTask::context(metaworld::DOOR_TASKS, task, &mut rng)
}

/// A door finetuning context: door-lock with a layout from the task seed.
fn door_lock_context(task_id: u64) -> Vec<f64> {
    let lock = metaworld::DOOR_TASKS.len() - 1;
    MultiTask::context(metaworld::DOOR_TASKS, lock, &mut SplitMix64::new(task_id))
}

/// The kitchen's pretraining contexts: the 24 scripted orderings less the three evaluation ones
/// (21, as the paper says; docs/reference.md §10), or all 24 in distribution.
fn kitchen_pretrain_contexts(in_distribution: bool) -> Vec<Vec<f64>> {
    let evals = kitchen::subtasks::eval_contexts();
    kitchen::subtasks::scripted_contexts()
        .into_iter()
        .map(|order| kitchen::subtasks::as_context(&order))
        .filter(|c| in_distribution || !evals.contains(c))
        .collect()
}

fn point_mass_goal(task_id: u64) -> Vec<f64> {
    PointMass::sample_goal(&mut SplitMix64::new(task_id))
}

/// One task by name, for callers outside a config (the Python package): `point-mass`, `kitchen`
/// (contexts over all 24 scripted orderings) or any Meta-World task (`metaworld::tasks()`), whose
/// contexts are layouts drawn from the seed. Pick-place hides its goal, as `configs/pick_place.yaml`.
/// `settings: None` is for callers that never read frames: Meta-World's envs then build no renderer
/// (the point mass and the kitchen still do).
pub fn single_task(
    name: &str,
    image_size: u32,
    settings: Option<RenderSettings>,
) -> Result<EnvSetup> {
    let config = |name, action_dim, state_dim| EnvConfig {
        name,
        image_size,
        action_dim,
        target_dim: state_dim,
        state_dim,
        in_distribution: true,
        ..EnvConfig::default()
    };
    match name {
        "point-mass" => setup(
            &config(EnvName::PointMass, 2, 2),
            settings.unwrap_or_else(RenderSettings::fast),
        ),
        "kitchen" => setup(
            &config(EnvName::Kitchen, 9, 30),
            settings.unwrap_or_else(RenderSettings::fast),
        ),
        task => {
            let spec = metaworld::spec(task).map_err(|_| {
                let known: Vec<&str> = metaworld::tasks().collect();
                anyhow::anyhow!(
                    "unknown task {task:?}; idx has point-mass, kitchen and the Meta-World tasks {}",
                    known.join(", ")
                )
            })?;
            let pixels = settings.map(|settings| Pixels {
                settings,
                image_size: image_size as usize,
                hide_goal: task == "pick-place",
            });
            let task = spec.name;
            let layout: ContextOf =
                Arc::new(move |seed| metaworld::draw_layout(spec, &mut SplitMix64::new(seed)));
            Ok(metaworld_setup(
                Arc::new(move || {
                    let env = MetaWorld::new(task, pixels, StateKeys::PositionGoalObject)?;
                    Ok(Box::new(env) as Box<dyn Env>)
                }),
                layout.clone(),
                layout,
                false,
            ))
        }
    }
}

impl From<&RenderConfig> for RenderSettings {
    fn from(config: &RenderConfig) -> RenderSettings {
        let base = if config.fast {
            RenderSettings::fast()
        } else {
            RenderSettings::mujoco_defaults()
        };
        RenderSettings {
            crop_viewport: config.crop_viewport,
            ..base
        }
    }
}

/// The environment `env` names, checked against the config's declared shapes.
pub fn setup(env: &EnvConfig, settings: RenderSettings) -> Result<EnvSetup> {
    let mut setup = env_setup(env, settings)?;
    if let Some(steps) = env.episode_steps {
        // Shortened episodes (smoke runs of paper configs): generation and evaluation alike.
        setup.max_steps = setup.max_steps.min(steps);
    }
    Ok(setup)
}

/// One arm per env, each declaring its factory, expert and contexts in one place (long because
/// the envs are many, not because an arm is).
fn env_setup(env: &EnvConfig, settings: RenderSettings) -> Result<EnvSetup> {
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
                stop_on_success: false,
                context_of: Arc::new(point_mass_goal),
                finetune_context_of: Arc::new(point_mass_goal),
                eval_draws_layouts: false,
            })
        }
        EnvName::PickPlace => {
            check(4, 18, 18)?;
            let pixels = metaworld_pixels(settings, env, true);
            Ok(metaworld_setup(
                Arc::new(move || {
                    let env =
                        MetaWorld::new("pick-place", Some(pixels), StateKeys::PositionObject)?;
                    Ok(Box::new(env) as Box<dyn Env>)
                }),
                Arc::new(pick_place_layout),
                Arc::new(pick_place_layout),
                false,
            ))
        }
        EnvName::Door => {
            check(4, 21, 18)?;
            let door_tasks = if env.in_distribution {
                metaworld::DOOR_TASKS.len()
            } else {
                metaworld::DOOR_PRETRAIN_TASKS
            };
            let pixels = metaworld_pixels(settings, env, false);
            Ok(metaworld_setup(
                Arc::new(move || {
                    let env = MultiTask::new(
                        metaworld::DOOR_TASKS,
                        Some(pixels),
                        StateKeys::PositionGoalObject,
                    )?;
                    Ok(Box::new(env) as Box<dyn Env>)
                }),
                Arc::new(move |task_id| door_pretrain_context(door_tasks, task_id)),
                Arc::new(door_lock_context),
                true,
            ))
        }
        EnvName::MetaworldMl45 | EnvName::MetaworldR3m => {
            check(4, 21, 18)?;
            let pixels = metaworld_pixels(settings, env, false);
            let split = if env.name == EnvName::MetaworldMl45 {
                metaworld::Split::ml45()
            } else {
                metaworld::Split::r3m()
            };
            let split = Arc::new(if env.in_distribution {
                split.with_finetune_tasks_in_pretraining()
            } else {
                split
            });
            let task = env.finetune_task as usize;
            let pretrain = split.clone();
            Ok(metaworld_setup(
                Arc::new(move || {
                    let env = MultiTask::new(
                        &metaworld::ENV_LIST,
                        Some(pixels),
                        StateKeys::PositionGoalObject,
                    )?;
                    Ok(Box::new(env) as Box<dyn Env>)
                }),
                Arc::new(move |task_id| pretrain.pretrain_context(task_id)),
                Arc::new(move |task_id| split.finetune_context(task, task_id)),
                true,
            ))
        }
        EnvName::Synthetic => {
            bail!("the synthetic env has no simulator; it only feeds `idx train-synthetic`")
        }
        EnvName::Imported => {
            // Contexts are the dataset's task indices; the shapes are checked against the store
            // when a run opens it. Nothing is generated or rolled out.
            let finetuning = vec![env.finetune_task as f64];
            Ok(EnvSetup {
                factory: Arc::new(|| {
                    bail!(
                        "an imported dataset has no simulator: its policies are evaluated offline"
                    )
                }),
                target_key: "state",
                max_steps: 0,
                stop_on_success: false,
                context_of: Arc::new(|task| vec![task as f64]),
                finetune_context_of: Arc::new(move |_| finetuning.clone()),
                eval_draws_layouts: false,
            })
        }
        EnvName::Kitchen => {
            check(9, 30, 30)?;
            let size = env.image_size as usize;
            let options = KitchenOptions {
                ordered_success: env.ordered_success,
                noise_free_success: env.noise_free_success,
                action_noise: env.action_noise,
                without_demonstrator: false,
            };
            let pretraining = kitchen_pretrain_contexts(env.in_distribution);
            let finetuning = kitchen::subtasks::eval_contexts().remove(env.finetune_task as usize);
            Ok(EnvSetup {
                factory: Arc::new(move || {
                    Ok(Box::new(Kitchen::new(Some((settings, size)), options)?) as Box<dyn Env>)
                }),
                target_key: "position_object",
                max_steps: kitchen::EPISODE_STEPS,
                stop_on_success: true,
                context_of: Arc::new(move |task_id| {
                    let pick = SplitMix64::new(task_id).below(pretraining.len() as u64);
                    pretraining[pick as usize].clone()
                }),
                finetune_context_of: Arc::new(move |_| finetuning.clone()),
                eval_draws_layouts: false,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    /// The paper's configs draw the reference's pixels (MuJoCo's defaults); the CPU-scale ones
    /// say that they do not. A run directory records which (its resolved config's `render`).
    #[test]
    fn the_paper_configs_render_as_the_reference_did() {
        let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let render_of = |name: &str| {
            let path = configs.join(format!("{name}.yaml"));
            let text = std::fs::read_to_string(&path).unwrap();
            let config = crate::config::Config::parse_with(&text, &path, &[]).unwrap();
            let resolved = serde_yaml::to_string(&config).unwrap();
            assert!(resolved.contains("render:"), "{name}: {resolved}");
            config.render
        };
        for name in [
            "point_mass",
            "pick_place",
            "door",
            "metaworld_ml45",
            "metaworld_r3m",
            "kitchen",
            "kitchen_relay",
        ] {
            let render = render_of(name);
            assert_eq!(render, crate::config::RenderConfig::default(), "{name}");
            let settings = RenderSettings::from(&render);
            assert_eq!(settings, RenderSettings::mujoco_defaults(), "{name}");
        }
        for name in [
            "demo",
            "point_mass_cpu",
            "point_mass_48",
            "smoke",
            "smoke_policy",
        ] {
            let settings = RenderSettings::from(&render_of(name));
            assert_eq!(settings, RenderSettings::fast(), "{name}");
        }
    }

    use super::*;

    fn door(in_distribution: bool) -> EnvConfig {
        EnvConfig {
            name: EnvName::Door,
            image_size: 48,
            action_dim: 4,
            target_dim: 18,
            state_dim: 21,
            finetune_task: 0,
            in_distribution,
            ..EnvConfig::default()
        }
    }

    /// Kitchen pretraining draws the 21 scripted orderings that are not evaluation orderings
    /// (all 24 in distribution); finetuning uses split `finetune_task`'s ordering.
    #[test]
    fn kitchen_pretraining_holds_out_the_evaluation_orderings() {
        let evals = kitchen::subtasks::eval_contexts();
        for (in_distribution, count) in [(false, 21), (true, 24)] {
            let contexts = kitchen_pretrain_contexts(in_distribution);
            assert_eq!(contexts.len(), count);
            assert_eq!(evals.iter().any(|e| contexts.contains(e)), in_distribution);
        }
        let env = EnvConfig {
            name: EnvName::Kitchen,
            image_size: 32,
            action_dim: 9,
            target_dim: 30,
            state_dim: 30,
            finetune_task: 2,
            ..EnvConfig::default()
        };
        let setup = setup(&env, RenderSettings::fast()).unwrap();
        assert_eq!((setup.finetune_context_of)(7), evals[2]);
        let drawn: std::collections::BTreeSet<String> = (0..400)
            .map(|id| format!("{:?}", (setup.context_of)(id)))
            .collect();
        assert_eq!(drawn.len(), 21);
        assert!(evals.iter().all(|e| !drawn.contains(&format!("{e:?}"))));
    }

    /// Door pretraining holds door-lock (task 3) out, unless in distribution.
    #[test]
    fn in_distribution_adds_the_evaluation_task_to_pretraining() {
        for (in_distribution, lock_drawn) in [(false, false), (true, true)] {
            let setup = setup(&door(in_distribution), RenderSettings::fast()).unwrap();
            let tasks: Vec<f64> = (0..60).map(|id| (setup.context_of)(id)[0]).collect();
            assert_eq!(tasks.contains(&3.0), lock_drawn, "{tasks:?}");
            assert_eq!((setup.finetune_context_of)(0)[0], 3.0);
            // Evaluation draws door-lock layouts afresh; other task ids, other layouts.
            assert!(setup.eval_draws_layouts);
            assert_ne!(
                (setup.finetune_context_of)(1)[1..],
                (setup.finetune_context_of)(2)[1..]
            );
        }
    }
}
