//! `idx bench render`: rendered env-steps per second of the point mass, a Meta-World task or the
//! kitchen, at MuJoCo's defaults (idx's default) and at `render.fast`, each against the same
//! scene and settings drawn through the Python bindings' `mujoco.Renderer`: as its users run it
//! (Mesa's default rasterizer threads) and with idx's Mesa setting, where the two sides run the
//! same MuJoCo and Mesa code. Per core compares env-steps per CPU-second of each process.

use super::median;
use crate::envs::kitchen::{self, Kitchen, KitchenOptions};
use crate::envs::metaworld::{self, MetaWorld, Pixels, StateKeys};
use crate::envs::{Env, EnvFactory, PointMass, RenderSettings, VecEnv};
use crate::project_files;
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::time::Instant;

const PYTHON: &str = ".deps/oracle-venv-mujoco317/bin/python";
const SCRIPT: &str = "tests/oracle/render_bench.py";

/// What `idx bench render` draws.
#[derive(Clone, Copy)]
enum Scene {
    /// The paper's 84 px point mass.
    PointMass,
    MetaWorld(&'static str),
    Kitchen,
}

impl Scene {
    fn parse(name: &str) -> Result<Scene> {
        Ok(match name {
            "point-mass" => Scene::PointMass,
            "kitchen" => Scene::Kitchen,
            task => Scene::MetaWorld(metaworld::spec(task)?.name),
        })
    }

    fn describe(self) -> String {
        match self {
            Scene::PointMass => {
                "point mass, camera `fixed` at 84x84, 1 physics step per env-step".into()
            }
            Scene::MetaWorld(task) => format!("{task}, corner2 320x240 cropped to 120x120"),
            Scene::Kitchen => "kitchen, the reference's free camera at 120x120 rendered from the \
                               noisy observed state, 40 physics steps per env-step"
                .into(),
        }
    }

    /// The scene's env factory, its action width and `envs` episode starts. `demonstrator`: the
    /// kitchen plans its demonstrator's action every step, as runs do (the Python loop does not).
    fn envs(
        self,
        envs: usize,
        settings: RenderSettings,
        demonstrator: bool,
        rng: &mut SplitMix64,
    ) -> Result<(EnvFactory, usize, Starts)> {
        Ok(match self {
            Scene::PointMass => {
                let factory: EnvFactory =
                    Arc::new(move || Ok(Box::new(PointMass::new(settings)?) as Box<dyn Env>));
                let starts = (0..envs as u64)
                    .map(|i| (i, PointMass::sample_goal(rng)))
                    .collect();
                (factory, 2, starts)
            }
            Scene::Kitchen => {
                let factory: EnvFactory = Arc::new(move || {
                    let pixels = Some((settings, kitchen::IMAGE_SIZE));
                    let options = KitchenOptions {
                        without_demonstrator: !demonstrator,
                        ..KitchenOptions::default()
                    };
                    Ok(Box::new(Kitchen::new(pixels, options)?) as Box<dyn Env>)
                });
                let context = kitchen::subtasks::eval_contexts().remove(0);
                let starts = (0..envs as u64).map(|i| (i, context.clone())).collect();
                (factory, kitchen::ROBOT_DOF, starts)
            }
            Scene::MetaWorld(task) => {
                let factory: EnvFactory = Arc::new(move || {
                    let pixels = Some(Pixels {
                        settings,
                        image_size: metaworld::IMAGE_SIZE,
                        hide_goal: task == "pick-place",
                    });
                    let env = MetaWorld::new(task, pixels, StateKeys::PositionGoalObject)?;
                    Ok(Box::new(env) as Box<dyn Env>)
                });
                let spec = metaworld::spec(task)?;
                let starts = (0..envs as u64)
                    .map(|i| (i, metaworld::draw_layout(spec, rng)))
                    .collect();
                (factory, 4, starts)
            }
        })
    }

    /// The Python side's scene, model file and flags.
    fn python_args(self) -> Result<(&'static str, PathBuf, Vec<&'static str>)> {
        Ok(match self {
            Scene::PointMass => {
                let model = crate::envs::POINT_MASS_MODEL;
                (
                    "point-mass",
                    crate::envs::asset_dir(model)?.join(model),
                    vec![],
                )
            }
            Scene::Kitchen => (
                "kitchen",
                crate::envs::asset_dir(kitchen::MODEL)?.join(kitchen::MODEL),
                vec![],
            ),
            Scene::MetaWorld(task) => {
                let model = metaworld::model_path(metaworld::spec(task)?)?;
                let hide = if task == "pick-place" {
                    vec!["--hide-goal"]
                } else {
                    vec![]
                };
                ("metaworld", model, hide)
            }
        })
    }
}

/// Episode starts: (seed, context) per environment.
type Starts = Vec<(u64, Vec<f64>)>;

/// Untimed steps before the first timed pass: Mesa compiles shader variants on the first frames a
/// context draws (the Python side draws as many before it reports ready).
const WARM_UP: usize = 5;

/// `envs` lockstep environments of one scene, warmed up, stepped with random actions.
struct Lockstep {
    pool: VecEnv,
    rng: SplitMix64,
    envs: usize,
    action_dim: usize,
}

impl Lockstep {
    fn new(
        scene: Scene,
        envs: usize,
        threads: usize,
        settings: RenderSettings,
        demonstrator: bool,
    ) -> Result<Self> {
        let mut rng = SplitMix64::new(0);
        let (factory, action_dim, starts) = scene.envs(envs, settings, demonstrator, &mut rng)?;
        let pool = VecEnv::new(factory, envs, threads)?;
        pool.reset(&starts)?;
        pool.observe()?;
        let mut lockstep = Lockstep {
            pool,
            rng,
            envs,
            action_dim,
        };
        for _ in 0..WARM_UP {
            lockstep.step()?;
        }
        Ok(lockstep)
    }

    fn step(&mut self) -> Result<()> {
        let actions: Vec<Vec<f32>> = (0..self.envs)
            .map(|_| {
                (0..self.action_dim)
                    .map(|_| self.rng.range(-1.0, 1.0))
                    .collect()
            })
            .collect();
        self.pool.step(&actions)?;
        self.pool.observe()?;
        Ok(())
    }

    /// Rendered env-steps/s over `steps` steps of every environment, and the process's CPU
    /// seconds per env-step (all its threads: Mesa's rasterizer included).
    fn fps(&mut self, steps: usize) -> Result<(f64, f64)> {
        let (start, cpu) = (Instant::now(), process_cpu_seconds());
        for _ in 0..steps {
            self.step()?;
        }
        let n = (self.envs * steps) as f64;
        Ok((
            n / start.elapsed().as_secs_f64(),
            (process_cpu_seconds() - cpu) / n,
        ))
    }
}

/// CPU seconds this process has used, user and system, all threads.
fn process_cpu_seconds() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::uninit();
    // SAFETY: getrusage writes a whole rusage for RUSAGE_SELF.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// How many rasterizer threads a Python baseline's llvmpipe runs.
#[derive(Clone, Copy)]
enum MesaThreads {
    /// Mesa's own default (a thread per core): `mujoco.Renderer` as its users run it.
    Default,
    /// idx's setting (`LP_NUM_THREADS` as src/main.rs leaves it): the same GL work as idx's.
    Idx,
}

/// The same scene drawn through the Python bindings' `mujoco.Renderer`, in a process that stays
/// up and renders on request, so that each of its timed passes sits beside one of idx's in the
/// same seconds of a noisy machine.
struct PythonRenderer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    /// The bindings' MuJoCo version.
    mujoco: String,
}

impl PythonRenderer {
    fn start(scene: Scene, mujoco_defaults: bool, threads: MesaThreads) -> Result<Self> {
        let python = project_files::candidates(PYTHON)
            .into_iter()
            .find(|p| p.exists())
            .with_context(|| format!("{PYTHON} is missing; `make oracle-venv` installs it"))?;
        let script = project_files::candidates(SCRIPT)
            .into_iter()
            .find(|p| p.exists())
            .with_context(|| format!("{SCRIPT} not found"))?;
        let (name, model, flags) = scene.python_args()?;
        let mut command = Command::new(python);
        // Headless, as idx renders: EGL (the bindings default to GLFW, which needs a display).
        command.env("MUJOCO_GL", "egl");
        if let MesaThreads::Default = threads {
            command.env_remove("LP_NUM_THREADS");
        }
        command
            .arg(script)
            .args(["--scene", name, "--model"])
            .arg(model)
            .args(["--warm-up", &WARM_UP.to_string()])
            .args(flags)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
        if mujoco_defaults {
            command.arg("--mujoco-defaults");
        }
        let mut child = command.spawn().context("starting the Python renderer")?;
        let stdin = child.stdin.take().context("the Python renderer's stdin")?;
        let stdout = BufReader::new(
            child
                .stdout
                .take()
                .context("the Python renderer's stdout")?,
        );
        let mut renderer = PythonRenderer {
            child,
            stdin,
            stdout,
            mujoco: String::new(),
        };
        #[derive(serde::Deserialize)]
        struct Ready {
            mujoco: String,
        }
        let ready: Ready = renderer.reply()?;
        renderer.mujoco = ready.mujoco;
        Ok(renderer)
    }

    fn reply<T: serde::de::DeserializeOwned>(&mut self) -> Result<T> {
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        if line.is_empty() {
            let status = self.child.wait()?;
            bail!("the Python renderer stopped ({status}); its error is above");
        }
        serde_json::from_str(&line).with_context(|| format!("the Python renderer said {line:?}"))
    }

    /// Rendered env-steps/s over `steps` steps, and CPU seconds per env-step.
    fn fps(&mut self, steps: usize) -> Result<(f64, f64)> {
        writeln!(self.stdin, "{steps}")?;
        self.stdin.flush()?;
        #[derive(serde::Deserialize)]
        struct Pass {
            fps: f64,
            cpu: f64,
        }
        let pass: Pass = self.reply()?;
        Ok((pass.fps, pass.cpu))
    }
}

impl Drop for PythonRenderer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Each pass's env-steps/s and CPU seconds per env-step, of one side.
#[derive(Default)]
struct Passes {
    fps: Vec<f64>,
    cpu: Vec<f64>,
}

impl Passes {
    fn push(&mut self, (fps, cpu): (f64, f64)) {
        self.fps.push(fps);
        self.cpu.push(cpu);
    }
}

/// Per-core ratios of idx to a baseline: env-steps per CPU-second (all threads of each process,
/// Mesa's rasterizer threads included), the median of the passes' ratios and their range; each
/// pair ran back to back, so a slow spell of the machine slows both.
fn per_core(idx: &Passes, baseline: &Passes) -> (f64, f64, f64) {
    let ratios: Vec<f64> = baseline
        .cpu
        .iter()
        .zip(&idx.cpu)
        .map(|(b, a)| b / a)
        .collect();
    let (lo, hi) = ratios.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &r| {
        (lo.min(r), hi.max(r))
    });
    (median(&ratios), lo, hi)
}

/// One setting: idx on one thread beside the Python renderer with Mesa's default threads and with
/// idx's.
struct Side {
    idx: Lockstep,
    python: [PythonRenderer; 2],
    idx_passes: Passes,
    python_passes: [Passes; 2],
}

impl Side {
    fn new(scene: Scene, settings: RenderSettings, mujoco_defaults: bool) -> Result<Self> {
        Ok(Side {
            // The same work as the Python loop: no demonstrator.
            idx: Lockstep::new(scene, 1, 1, settings, false)?,
            python: [
                PythonRenderer::start(scene, mujoco_defaults, MesaThreads::Default)?,
                PythonRenderer::start(scene, mujoco_defaults, MesaThreads::Idx)?,
            ],
            idx_passes: Passes::default(),
            python_passes: Default::default(),
        })
    }

    /// One pass of each of the three, starting with the one `repeat` picks, so that none always
    /// follows another.
    fn measure(&mut self, steps: usize, repeat: usize) -> Result<()> {
        for turn in 0..3 {
            match (repeat + turn) % 3 {
                0 => self.idx_passes.push(self.idx.fps(steps)?),
                k => self.python_passes[k - 1].push(self.python[k - 1].fps(steps)?),
            }
        }
        Ok(())
    }
}

pub fn render(env: &str, repeats: usize, steps: usize, threads: usize) -> Result<()> {
    let scene = Scene::parse(env)?;
    println!("bench render: {}", scene.describe());
    let (displays, renderer) = crate::envs::egl::display_count()?;
    println!(
        "EGL: {displays} display(s) with GL renderer {renderer}, taken by worker threads in turn"
    );
    let fast = RenderSettings::fast();
    let reference = RenderSettings::mujoco_defaults();
    let cropped = RenderSettings {
        crop_viewport: true,
        ..fast
    };
    let cropping = matches!(scene, Scene::MetaWorld(_));
    let mut fast_side = Side::new(scene, fast, false)?;
    let mut reference_side = Side::new(scene, reference, true)?;
    let mut all_threads = Lockstep::new(scene, 2 * threads, threads, fast, true)?;
    let mut crop_side = cropping
        .then(|| Lockstep::new(scene, 1, 1, cropped, true))
        .transpose()?;
    let kitchen = matches!(scene, Scene::Kitchen);
    let mut planned_side = kitchen
        .then(|| Lockstep::new(scene, 1, 1, fast, true))
        .transpose()?;
    let (mut all, mut crop, mut planned) = (Vec::new(), Vec::new(), Passes::default());
    // Interleave every measurement so that machine noise hits each.
    for repeat in 0..repeats {
        fast_side.measure(steps, repeat)?;
        reference_side.measure(steps, repeat + 1)?;
        all.push(all_threads.fps(steps)?.0);
        if let Some(side) = &mut crop_side {
            crop.push(side.fps(steps)?.0);
        }
        if let Some(side) = &mut planned_side {
            planned.push(side.fps(steps)?);
        }
    }
    let threads_set = std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into());
    println!(
        "medians of {repeats} passes; Python is mujoco {}'s mujoco.Renderer, with Mesa's default \
         rasterizer threads and with idx's (LP_NUM_THREADS={threads_set}), each pass beside one \
         of idx's; per core is env-steps per CPU-second of the whole process",
        fast_side.python[0].mujoco
    );
    println!(
        "| setting | env-steps/s: idx, 1 thread | Python | Python, idx's threads | per core, \
         idx/Python (range) | per core, idx/Python with idx's threads (range) | CPU ms per \
         env-step: idx / Python / Python with idx's threads |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, side) in [
        ("MuJoCo's defaults (idx's default)", &reference_side),
        ("render.fast", &fast_side),
    ] {
        let [default, same] = &side.python_passes;
        let (ratio, lo, hi) = per_core(&side.idx_passes, default);
        let (same_ratio, same_lo, same_hi) = per_core(&side.idx_passes, same);
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {ratio:.2} ({lo:.2}-{hi:.2}) | {same_ratio:.2} \
             ({same_lo:.2}-{same_hi:.2}) | {:.1} / {:.1} / {:.1} |",
            median(&side.idx_passes.fps),
            median(&default.fps),
            median(&same.fps),
            1e3 * median(&side.idx_passes.cpu),
            1e3 * median(&default.cpu),
            1e3 * median(&same.cpu),
        );
    }
    let one = median(&fast_side.idx_passes.fps);
    println!(
        "MuJoCo's defaults cost {:.1}x render.fast's time per env-step (idx, 1 thread)",
        one / median(&reference_side.idx_passes.fps)
    );
    let all = median(&all);
    println!(
        "idx, {threads} threads, fast: {all:.1} env-steps/s ({:.2}x one thread)",
        all / one
    );
    if cropping {
        let crop = median(&crop);
        println!(
            "idx, 1 thread, render.fast with render.crop_viewport: {crop:.1} env-steps/s ({:.2}x \
             render.fast alone; not pixel-identical)",
            crop / one
        );
    }
    if kitchen {
        let (cpu, alone) = (median(&planned.cpu), median(&fast_side.idx_passes.cpu));
        println!(
            "idx, 1 thread, render.fast, planning the demonstrator every step as runs do: {:.1} \
             env-steps/s, {:.1} CPU ms per env-step (the demonstrator {:.1} ms of it)",
            median(&planned.fps),
            1e3 * cpu,
            1e3 * (cpu - alone)
        );
    }
    let ratio = |side: &Side, k: usize| per_core(&side.idx_passes, &side.python_passes[k]).0;
    println!("ratio {:.2}", ratio(&reference_side, 0));
    println!("ratio render.fast {:.2}", ratio(&fast_side, 0));
    println!(
        "ratio with idx's threads {:.2}, render.fast {:.2}",
        ratio(&reference_side, 1),
        ratio(&fast_side, 1)
    );
    Ok(())
}
