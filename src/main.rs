//! The `idx` command line. It parses arguments and calls the library; the work lives in `idx::*`.

use anyhow::Result;
use clap::{Parser, Subcommand};
use idx::config::Objective;
use idx::runtime::Device;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "idx",
    version,
    about = "Inverse dynamics pretraining for multitask imitation"
)]
struct Cli {
    /// Directory of exported graphs (default: $IDX_ARTIFACTS, else the installed package's, else
    /// ./artifacts or the checkout's).
    #[arg(long, global = true)]
    artifacts: Option<PathBuf>,
    /// Where graphs execute.
    #[arg(long, global = true, value_enum, default_value = "cpu")]
    device: Device,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a config and that every graph it needs is exported and compiles.
    Check {
        config: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
    },
    /// Pretrain one objective on the synthetic dataset (fresh batch per step) and print the loss.
    TrainSynthetic {
        config: PathBuf,
        #[arg(long, value_enum, default_value = "id")]
        objective: Objective,
        /// Defaults to the config's pretrain.steps.
        #[arg(long)]
        steps: Option<u64>,
    },
    /// Run a config end to end: generate data, pretrain, finetune, evaluate, summarize.
    Run {
        config: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Run directory (default: runs/<config name>, then -KEY=VALUE for each --set).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue an interrupted stage from its last checkpoint.
        #[arg(long)]
        resume: bool,
        /// Worker threads for simulation (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Stop after the pretraining stage.
        #[arg(long)]
        pretrain_only: bool,
        /// Start even where the plan's estimate passes a day (asked on a terminal only).
        #[arg(long)]
        yes: bool,
        /// Keep datasets and encoders under this shared root, keyed by what determines them
        /// (`idx sweep` passes it to its runs).
        #[arg(long, hide = true)]
        shared: Option<PathBuf>,
    },
    /// Several of a sweep's runs in one process, each in a directory holding its config.yaml, so
    /// that their heads finetune together (`idx sweep` starts it; always resumes).
    #[command(hide = true)]
    RunGroup {
        dirs: Vec<PathBuf>,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long)]
        shared: Option<PathBuf>,
    },
    /// The plan a sweep prints before it starts, and its refusals, in a process of its own: a
    /// sweep on a GPU runs it so that its own process never opens the workers' GPUs.
    #[command(hide = true)]
    StartCheck {
        sweep: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        workers: usize,
        #[arg(long)]
        yes: bool,
    },
    /// Generate the config's datasets (pretraining, finetuning, validation splits) with the experts.
    Generate {
        config: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Output directory (default: runs/<config name>[-KEY=VALUE for each --set]/data).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write episodes of a dataset (an idx episode store) as H.264 MP4 videos, named as the
    /// evaluation's rollout videos are: the first look at generated or imported data.
    Video {
        store: PathBuf,
        /// Episode ids, comma-separated (default: the first 3).
        #[arg(long, value_delimiter = ',')]
        episodes: Vec<usize>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a grid of configs (sweeps/*.yaml) as `idx run` processes that share datasets and
    /// encoders; finished runs are skipped on a rerun, failed ones reported at the end.
    Sweep {
        sweep: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Sweep directory (default: runs/sweep-<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at once, each its own process.
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// Simulation threads per run (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Only shard I of N (I/N): runs I, I + N, … in grid order.
        #[arg(long, value_parser = idx::sweep::parse_shard)]
        shard: Option<(usize, usize)>,
        /// Write an sbatch job-array script with this many array tasks (default 8) instead of
        /// running.
        #[arg(long, num_args = 0..=1, default_missing_value = "8")]
        slurm: Option<usize>,
        /// Start even where the plan's estimate passes a day (asked on a terminal only).
        #[arg(long)]
        yes: bool,
    },
    /// The paper's figures (PNG, SVG) and markdown tables from a sweep directory's finished runs.
    Report {
        sweep_dir: PathBuf,
        /// Where to write them (default: <sweep_dir>/report).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// What a run or sweep will do (datasets, train steps, heads, rollouts) and its estimated
    /// time on --device, from rates measured there once and cached.
    Plan {
        /// A config, or a sweep file (with `grids:`).
        path: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Print every part (dataset, stage, head set, rollouts), not only the totals.
        #[arg(long)]
        details: bool,
        /// Also write the estimate as JSON here: every part's seconds and train steps.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Runs at once on the node (as `idx sweep --workers`): prints the node's memory totals.
        #[arg(long, default_value_t = 1)]
        workers: usize,
    },
    /// Put idx next to the reference implementation (a checkout of
    /// davidbrandfonbrener/imitation_pretraining): every network's output, every objective's
    /// loss, metrics and gradients, 20 optimizer steps, the crop and the point-mass env, as a
    /// table of errors against tolerances (non-zero exit above them). Needs `make reference-venv`.
    CompareReference {
        /// The reference checkout.
        #[arg(long)]
        reference: PathBuf,
        /// The config whose shapes (action, target and state widths) the comparison takes.
        #[arg(long, default_value = "configs/point_mass.yaml")]
        config: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Where the table (compare.json) and the training curves go.
        #[arg(long, default_value = "runs/compare-reference")]
        out: PathBuf,
        /// Train the reference's ID learner and idx's ID train_step side by side for this many
        /// steps on an idx point-mass store, instead of the table.
        #[arg(long)]
        train: Option<u64>,
        /// Seeds per side for --train.
        #[arg(long, default_value_t = 3)]
        seeds: u32,
        /// Also export this idx checkpoint (an ID stage's directory) and check that the
        /// reference's restore_checkpoint loads it with the same encoder outputs.
        #[arg(long)]
        idx_checkpoint: Option<PathBuf>,
    },
    /// Read a reference checkpoint (its learner's save_checkpoint: PATH/state/checkpoint_<step>)
    /// into an idx checkpoint that `pretrain.from_checkpoint` can use.
    ImportCheckpoint {
        /// The reference learner's checkpoint path, its state/ directory or one checkpoint file.
        #[arg(long)]
        reference: PathBuf,
        /// The objective whose learner saved it (id, bc, fd_i, fd_e, cont).
        #[arg(long)]
        objective: Objective,
        /// The config whose pretraining shape set the checkpoint is for.
        #[arg(long, required_unless_present = "shape_key")]
        config: Option<PathBuf>,
        #[command(flatten)]
        overrides: Overrides,
        /// A shape set of the manifest instead of a config's (any objective with a reference
        /// learner: also pixels_aug, states, finetune_bc).
        #[arg(long, conflicts_with = "config")]
        shape_key: Option<String>,
        /// The idx checkpoint directory to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write an idx checkpoint (a pretraining stage's directory, e.g. RUN/pretrain/id-n1) as the
    /// reference learner state its restore_checkpoint(OUT) loads.
    ExportCheckpoint {
        dir: PathBuf,
        #[arg(long)]
        to_reference: PathBuf,
    },
    /// The reference names of the idx state arrays named on stdin (for compare-reference).
    #[command(hide = true)]
    ReferenceNames {
        #[arg(long)]
        objective: String,
    },
    /// The shape sets that configs and sweeps need, as the JSON `jax_export/export.py --shapes`
    /// exports: the one derivation of shape keys.
    Shapes {
        #[command(flatten)]
        sources: ShapeSources,
        /// Write the JSON here (atomically) instead of to stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Export the graphs of your own configs and sweeps with the installed exporter (jax_export;
    /// `pip install 'idx[export]'` brings jax), into --out or $IDX_ARTIFACTS; run with
    /// `--artifacts DIR` then. In a checkout, `make export` does this for configs/ and sweeps/.
    #[command(args_conflicts_with_subcommands = true)]
    Export {
        /// `idx export lerobot STORE --out DIR`: a dataset, not graphs.
        #[command(subcommand)]
        dataset: Option<ExportDataset>,
        #[command(flatten)]
        sources: ShapeSources,
        /// The artifact directory to write (default $IDX_ARTIFACTS); it then holds exactly these
        /// configs' shape sets.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Shape sets exported in parallel (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// The configs and sweeps idx ships: where they are, or copied into --out (as configs/ and
    /// sweeps/, so that `idx run configs/smoke.yaml` runs there).
    Configs {
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// One shape set as `idx shapes` writes it (batch, feature width, crop), from the JSON of its
    /// key's fields: for the exporter's tests.
    #[command(hide = true)]
    ShapeSet { fields: String },
    /// Check the installation for --device: plugin, MuJoCo, assets, EGL, fonts, artifacts,
    /// compile cache and free disk; each failure names its fix.
    Doctor,
    /// The compile cache ($IDX_CACHE, default ~/.cache/idx): where it is and its size.
    Cache {
        #[command(subcommand)]
        action: Option<CacheAction>,
    },
    /// Episode stores: `idx store convert DIR` compresses a store's frames in place.
    Store {
        #[command(subcommand)]
        action: StoreAction,
    },
    /// Import demonstrations recorded elsewhere into an idx episode store.
    Import {
        #[command(subcommand)]
        import: Import,
    },
    /// Benchmarks; each prints medians and a final `ratio <x>` line.
    Bench {
        #[command(subcommand)]
        bench: Bench,
    },
}

/// `--set KEY=VALUE`, shared by the commands that read a config (for a sweep: every base config).
#[derive(clap::Args)]
struct Overrides {
    /// Override a config key, e.g. `--set pretrain.steps=200` (repeatable; the value is YAML; for
    /// a sweep, every base config's).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<idx::config::Override>,
}

/// The configs and sweeps whose shape sets `idx shapes` lists and `idx export` exports.
#[derive(clap::Args)]
struct ShapeSources {
    /// Config files (configs/*.yaml).
    #[arg(long, num_args = 0..)]
    configs: Vec<PathBuf>,
    /// Sweep files (sweeps/*.yaml): every run's config.
    #[arg(long, num_args = 0..)]
    sweeps: Vec<PathBuf>,
    /// Applied to every config, e.g. to export the shapes of a variant.
    #[command(flatten)]
    overrides: Overrides,
}

#[derive(Subcommand)]
enum CacheAction {
    /// Remove every cached executable.
    Clear,
}

#[derive(Subcommand)]
enum StoreAction {
    /// Rewrite a finished store's frames zstd-compressed (or raw with --raw), in place: each file
    /// verified against the index before and after, the old one removed only then.
    Convert {
        dir: PathBuf,
        /// Back to raw `.npy` frames (which numpy can memory-map).
        #[arg(long)]
        raw: bool,
    },
}

#[derive(Subcommand)]
enum ExportDataset {
    /// An idx episode store (generated or imported) as a LeRobotDataset v3.0: parquet frames,
    /// one video per file of episodes, and the metadata LeRobot's loader reads.
    Lerobot {
        /// The episode store (a dataset directory with index.json).
        store: PathBuf,
        /// The LeRobotDataset directory to create (it must not exist yet).
        #[arg(long)]
        out: PathBuf,
        /// How the frames are encoded.
        #[arg(long, value_enum, default_value = "h264")]
        codec: idx::lerobot::VideoCodec,
        /// The frame rate the dataset declares.
        #[arg(long, default_value_t = idx::video::FPS)]
        fps: u32,
    },
}

#[derive(Subcommand)]
enum Import {
    /// robomimic HDF5 files (data/demo_<i>/obs/<camera>_image, actions, states, mask/): file k's
    /// demos are task k; for configs with `env.name: imported`.
    Robomimic {
        /// The HDF5 file (repeat for several tasks, one file each).
        #[arg(long, required = true)]
        from: Vec<PathBuf>,
        /// The camera, e.g. agentview (reads obs/agentview_image).
        #[arg(long)]
        camera: String,
        /// The episode store to create (it must not exist yet; default data/<first file's name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Frames are center-cropped to a square and scaled to this size.
        #[arg(long, default_value_t = 84)]
        image_size: usize,
        /// The States baseline's input: a dataset of each demo, such as obs/robot0_eef_pos.
        #[arg(long, default_value = "states")]
        state: String,
        /// The probes' target (default: --state).
        #[arg(long)]
        target: Option<String>,
    },
    /// A LeRobotDataset (v3.0, or v2.1): one camera's video frames, the actions, the state and
    /// the task index as each episode's context; for configs with `env.name: imported`.
    Lerobot {
        /// The dataset's directory (holding meta/info.json).
        #[arg(long)]
        from: PathBuf,
        /// The video feature to import, e.g. observation.images.top.
        #[arg(long)]
        camera: String,
        /// The episode store to create (it must not exist yet; default data/<dataset name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Frames are center-cropped to a square and scaled to this size.
        #[arg(long, default_value_t = 84)]
        image_size: usize,
        #[arg(long, default_value = "action")]
        action: String,
        /// The States baseline's input.
        #[arg(long, default_value = "observation.state")]
        state: String,
        /// The probes' target (default: observation.environment_state if present, else --state).
        #[arg(long)]
        target: Option<String>,
    },
    /// The relay-policy-learning kitchen data as play-to-policy preprocessed it
    /// (observations_seq.npy, actions_seq.npy, existence_mask.npy, optionally
    /// completed_task_ids.npy), with images re-rendered from the stored states.
    Kitchen {
        /// The directory holding the play-to-policy arrays.
        #[arg(long)]
        from: PathBuf,
        /// The episode store to create (it must not exist yet).
        #[arg(long, default_value = "data/kitchen-relay")]
        out: PathBuf,
        /// Rendered image size (the reference's 120).
        #[arg(long, default_value_t = 120)]
        image_size: usize,
        /// Draw with the fast settings (`render.fast`) instead of MuJoCo's defaults; runs on the
        /// store must then set `render.fast: true`.
        #[arg(long)]
        fast: bool,
    },
}

#[derive(Subcommand)]
enum Bench {
    /// The same exported train step, run by JAX (jit in .venv) and by Rust, alternating A, B, A, B
    /// (Rust alone on a GPU), with the achieved FLOP/s and its share of the device's peak.
    TrainStep {
        #[arg(long, value_enum, default_value = "id")]
        objective: Objective,
        /// The config whose shapes to time.
        #[arg(long, default_value = "configs/point_mass.yaml")]
        config: PathBuf,
        /// Alternating (JAX, Rust) pairs.
        #[arg(long, default_value_t = 7)]
        pairs: usize,
        /// Timed steps per side in each pair.
        #[arg(long, default_value_t = 3)]
        steps: usize,
    },
    /// Rollout episodes/s: one batched policy call per step for all environments, against one call
    /// per environment per step.
    Eval {
        /// The config whose environments, image size and eval.num_envs to use.
        #[arg(long, default_value = "configs/point_mass.yaml")]
        config: PathBuf,
        /// The same shapes exported with eval.num_envs: 1.
        #[arg(long, default_value = "configs/point_mass_single_env.yaml")]
        single_config: PathBuf,
        /// Alternating (batched, one call per env) pairs.
        #[arg(long, default_value_t = 5)]
        pairs: usize,
        /// Groups of num_envs episodes per side in each pair.
        #[arg(long, default_value_t = 1)]
        groups: usize,
        /// Applied to both configs, e.g. `--set render.crop_viewport=true`.
        #[command(flatten)]
        overrides: Overrides,
    },
    /// Finetuning plus evaluating S BC heads on one frozen encoder: one vmapped learner and one
    /// rollout loop over S x K environments, against the S heads one after another.
    Heads {
        /// The config whose env, shapes and finetune.head_batches to use.
        #[arg(long, default_value = "configs/smoke.yaml")]
        config: PathBuf,
        /// Heads (the paper's 80 finetuning datasets per representation).
        #[arg(long, default_value_t = 80)]
        heads: usize,
        /// Finetuning steps per head.
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Evaluation episodes per head (a multiple of eval.num_envs).
        #[arg(long, default_value_t = 4)]
        episodes: usize,
        /// Alternating (batched, one after another) pairs.
        #[arg(long, default_value_t = 3)]
        pairs: usize,
    },
    /// Transition batches/s from an episode store: in memory, streamed warm, streamed cold.
    Sampler {
        /// Where to write the synthetic store (reused if present).
        #[arg(long, default_value = "target/bench-store")]
        dir: PathBuf,
        #[command(flatten)]
        sizes: idx::bench::SamplerBench,
    },
    /// Rendered env-steps/s and per-core rates at MuJoCo's defaults and at `render.fast`, each
    /// against the same scene and settings through Python's `mujoco.Renderer` (MuJoCo 3.17.0 in
    /// the oracle venv), with Mesa's default rasterizer threads and with idx's.
    Render {
        /// `point-mass`, a ported Meta-World task (e.g. pick-place or door-open), or `kitchen`.
        #[arg(long, default_value = "pick-place")]
        env: String,
        /// Passes; each times idx and both Pythons side by side at each setting (in turn),
        /// then idx on all threads and, for Meta-World, `render.crop_viewport`.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Env-steps per environment in each repeat.
        #[arg(long, default_value_t = 100)]
        steps: usize,
    },
    /// A whole `idx run` with rollout videos and TensorBoard events (the defaults) against one
    /// without (`eval.videos=0`, `log.tensorboard=false`), alternating, in fresh directories.
    Outputs {
        #[arg(long, default_value = "configs/smoke.yaml")]
        config: PathBuf,
        /// Alternating (with, without) pairs, after one untimed run.
        #[arg(long, default_value_t = 3)]
        pairs: usize,
        /// Where the runs go (replaced each time).
        #[arg(long, default_value = "target/bench-outputs")]
        scratch: PathBuf,
    },
    /// Point-mass physics and rendering: frames/s with the reference's render settings (shadows and
    /// reflections on) against idx's fast defaults, alternating, and expert steps/s without pixels.
    PointMass {
        /// Alternating (reference settings, fast settings) pairs.
        #[arg(long, default_value_t = 5)]
        pairs: usize,
        /// Frames rendered per side in each pair.
        #[arg(long, default_value_t = 200)]
        frames: usize,
    },
}

/// Output piped into a reader that stops early (`idx configs | head`) ends idx quietly and
/// successfully, as the reader chose, instead of in `println!`'s panic. SIGPIPE stays ignored, so
/// that a child that closes its pipe (ffmpeg, Python) is an error idx reports.
fn end_quietly_on_a_closed_stdout() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info.payload_as_str().unwrap_or_default();
        if message.starts_with("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        report(info);
    }));
}

/// One arm per subcommand, each parsing its flags into a library call (long because the
/// subcommands are many, not because an arm is).
fn main() -> Result<()> {
    // llvmpipe rasterizes on the thread that draws, with no rasterizer threads of its own: idx
    // renders on a worker per core, and Mesa's default of a rasterizer thread per core on every
    // display competes with them. Frames do not depend on it (tests/render_threads.rs); what it
    // saves is in docs/metaworld.md, Speed. Set before any thread.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        std::env::set_var("LP_NUM_THREADS", "0");
    }
    // Batches are allocated and freed every step, megabytes each; glibc maps blocks that size
    // afresh every time, page-faulting through them. A fixed threshold keeps them in the heap.
    // SAFETY: mallopt only tunes the allocator; called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 512 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
    end_quietly_on_a_closed_stdout();
    let cli = Cli::parse();
    let artifacts_dir = cli
        .artifacts
        .unwrap_or_else(idx::artifacts::Artifacts::default_dir);
    match cli.command {
        Command::Check { config, overrides } => {
            idx::commands::check(&config, &overrides.set, &artifacts_dir, cli.device)
        }
        Command::TrainSynthetic {
            config,
            objective,
            steps,
        } => idx::commands::train_synthetic(&config, &artifacts_dir, cli.device, objective, steps),
        Command::Run {
            config,
            overrides,
            out,
            resume,
            threads,
            pretrain_only,
            yes,
            shared,
        } => {
            // A config mistake is reported before the plugin starts.
            let loaded = idx::config::Config::load_with(&config, &overrides.set)?;
            let client = idx::runtime::Client::open(cli.device)?;
            // A sweep's runs (`--shared`) were planned by the sweep.
            if shared.is_none() {
                let out = out
                    .clone()
                    .unwrap_or_else(|| loaded.default_run_dir(&overrides.set));
                let start = idx::plan::Start {
                    out: &out,
                    shared: None,
                    workers: 1,
                    yes,
                };
                idx::plan::before_start(&config, &overrides.set, &artifacts_dir, &client, &start)?;
            }
            let options = idx::run::RunOptions {
                out,
                resume,
                threads,
                device: cli.device,
                artifacts_dir,
                pretrain_only,
                shared,
                overrides: overrides.set,
            };
            idx::run::run_on(&client, &config, &options).map(|_| ())
        }
        Command::RunGroup {
            dirs,
            threads,
            shared,
        } => {
            let options = idx::run::RunOptions {
                out: None,
                resume: true,
                threads,
                device: cli.device,
                artifacts_dir,
                pretrain_only: false,
                shared,
                overrides: Vec::new(),
            };
            idx::run::run_group(&dirs, &options)
        }
        Command::Sweep {
            sweep,
            overrides,
            out,
            workers,
            threads,
            shard,
            slurm,
            yes,
        } => {
            if slurm.is_none() {
                let loaded = idx::sweep::Sweep::load_with(&sweep, &overrides.set)?;
                let out = out
                    .clone()
                    .unwrap_or_else(|| idx::sweep::default_out(&loaded));
                SweepStart {
                    sweep: &sweep,
                    overrides: &overrides.set,
                    artifacts_dir: &artifacts_dir,
                    device: cli.device,
                    out: &out,
                    workers,
                    yes,
                }
                .check()?;
            }
            let options = idx::sweep::SweepOptions {
                out,
                workers,
                threads,
                shard,
                slurm,
                device: cli.device,
                artifacts_dir,
                overrides: overrides.set,
            };
            idx::sweep::sweep(&sweep, &options).map(|_| ())
        }
        Command::Report { sweep_dir, out } => {
            let out = out.unwrap_or_else(|| sweep_dir.join("report"));
            for path in idx::report::report(&sweep_dir, &out)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::StartCheck {
            sweep,
            overrides,
            out,
            workers,
            yes,
        } => SweepStart {
            sweep: &sweep,
            overrides: &overrides.set,
            artifacts_dir: &artifacts_dir,
            device: cli.device,
            out: &out,
            workers,
            yes,
        }
        .check_here(),
        Command::Generate {
            config,
            overrides,
            out,
            threads,
        } => idx::commands::generate(&config, &overrides.set, out.as_deref(), threads),
        Command::Video {
            store,
            episodes,
            out,
        } => idx::commands::dataset_videos(&store, &episodes, &out),
        Command::Plan {
            path,
            overrides,
            details,
            json,
            workers,
        } => idx::plan::plan(
            &path,
            &overrides.set,
            &artifacts_dir,
            cli.device,
            &idx::plan::PlanOptions {
                details,
                json,
                workers,
            },
        ),
        Command::Shapes { sources, out } => idx::commands::shapes(
            &sources.configs,
            &sources.sweeps,
            &sources.overrides.set,
            out.as_deref(),
        ),
        Command::Export {
            dataset:
                Some(ExportDataset::Lerobot {
                    store,
                    out,
                    codec,
                    fps,
                }),
            ..
        } => idx::commands::export_lerobot(&store, &out, codec, fps),
        Command::Export {
            sources, out, jobs, ..
        } => {
            let jobs = jobs.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            });
            idx::installed::export(
                &sources.configs,
                &sources.sweeps,
                &sources.overrides.set,
                out.as_deref(),
                jobs,
            )
        }
        Command::Configs { out } => idx::installed::configs(out.as_deref()),
        Command::ShapeSet { fields } => {
            println!("{}", idx::commands::shape_set(&fields)?);
            Ok(())
        }
        Command::CompareReference {
            reference,
            config,
            overrides,
            out,
            train,
            seeds,
            idx_checkpoint,
        } => idx::reference::compare::compare(&idx::reference::compare::CompareOptions {
            reference: &reference,
            config: &config,
            overrides: &overrides.set,
            out: &out,
            train,
            seeds,
            idx_checkpoint: idx_checkpoint.as_deref(),
            artifacts: &artifacts_dir,
        }),
        Command::ImportCheckpoint {
            reference,
            objective,
            config,
            overrides,
            shape_key,
            out,
        } => idx::commands::import_checkpoint(
            &reference,
            objective,
            config.as_deref(),
            &overrides.set,
            shape_key.as_deref(),
            &out,
            &artifacts_dir,
        ),
        Command::ExportCheckpoint { dir, to_reference } => {
            let path = idx::reference::flax_checkpoint::export(&dir, &to_reference)?;
            println!("wrote {}", path.display());
            Ok(())
        }
        Command::ReferenceNames { objective } => {
            let names = std::io::read_to_string(std::io::stdin())?;
            println!(
                "{}",
                idx::reference::compare::reference_names(&objective, &names)?
            );
            Ok(())
        }
        Command::Doctor => {
            if !idx::doctor::doctor(cli.device, &artifacts_dir, std::path::Path::new("runs"))? {
                std::process::exit(1);
            }
            Ok(())
        }
        Command::Store {
            action: StoreAction::Convert { dir, raw },
        } => {
            let done = idx::data::convert(&dir, !raw)?;
            println!(
                "{}: {} frame files rewritten; frames {:.1} MB on disk before, {:.1} MB after",
                dir.display(),
                done.files,
                done.bytes_before as f64 / 1e6,
                done.bytes_after as f64 / 1e6
            );
            Ok(())
        }
        Command::Cache { action } => {
            idx::commands::cache(matches!(action, Some(CacheAction::Clear)))
        }
        Command::Import {
            import:
                Import::Kitchen {
                    from,
                    out,
                    image_size,
                    fast,
                },
        } => idx::commands::import_kitchen(&from, &out, image_size, fast),
        Command::Import {
            import:
                Import::Lerobot {
                    from,
                    camera,
                    out,
                    image_size,
                    action,
                    state,
                    target,
                },
        } => {
            let options = idx::lerobot::ImportOptions {
                camera,
                image_size,
                action,
                state,
                target,
            };
            let out = out.unwrap_or_else(|| idx::commands::default_import_dir(&from));
            idx::commands::import_lerobot(&from, &out, &options)
        }
        Command::Import {
            import:
                Import::Robomimic {
                    from,
                    camera,
                    out,
                    image_size,
                    state,
                    target,
                },
        } => {
            let options = idx::robomimic::ImportOptions {
                camera,
                image_size,
                state,
                target,
            };
            let out = out.unwrap_or_else(|| idx::commands::default_import_dir(&from[0]));
            idx::commands::import_robomimic(&from, &out, &options)
        }
        Command::Bench {
            bench:
                Bench::TrainStep {
                    objective,
                    config,
                    pairs,
                    steps,
                },
        } => idx::bench::train_step(&config, &artifacts_dir, cli.device, objective, pairs, steps),
        Command::Bench {
            bench:
                Bench::Eval {
                    config,
                    single_config,
                    pairs,
                    groups,
                    overrides,
                },
        } => idx::bench::eval(
            &config,
            &single_config,
            &overrides.set,
            &artifacts_dir,
            cli.device,
            pairs,
            groups,
        ),
        Command::Bench {
            bench:
                Bench::Heads {
                    config,
                    heads,
                    steps,
                    episodes,
                    pairs,
                },
        } => idx::bench::heads(
            &idx::bench::HeadsBench {
                config: &config,
                heads,
                steps,
                episodes,
                pairs,
            },
            &artifacts_dir,
            cli.device,
        ),
        Command::Bench {
            bench: Bench::Sampler { dir, sizes },
        } => idx::bench::sampler(&dir, &sizes, cli.device),
        Command::Bench {
            bench:
                Bench::Render {
                    env,
                    repeats,
                    steps,
                },
        } => idx::bench::render(&env, repeats, steps, idx::envs::default_threads()),
        Command::Bench {
            bench: Bench::PointMass { pairs, frames },
        } => idx::bench::point_mass(pairs, frames),
        Command::Bench {
            bench:
                Bench::Outputs {
                    config,
                    pairs,
                    scratch,
                },
        } => idx::bench::outputs(&config, &artifacts_dir, pairs, &scratch),
    }
}

/// What a sweep's plan and refusals before it starts (`idx::plan::before_start`) need.
struct SweepStart<'a> {
    sweep: &'a std::path::Path,
    overrides: &'a [idx::config::Override],
    artifacts_dir: &'a std::path::Path,
    device: Device,
    out: &'a std::path::Path,
    workers: usize,
    yes: bool,
}

impl SweepStart<'_> {
    /// On the CPU in this process; on a GPU in a child `idx start-check`, which shares this
    /// terminal: a GPU client, once open, holds every visible GPU for the life of its process,
    /// and the sweep's workers need them.
    fn check(&self) -> Result<()> {
        match self.device {
            Device::Cpu => self.check_here(),
            _ => self.check_in_child(),
        }
    }

    fn check_here(&self) -> Result<()> {
        let start = idx::plan::Start {
            out: self.out,
            shared: Some(&self.out.join("shared")),
            workers: self.workers,
            yes: self.yes,
        };
        let client = idx::runtime::Client::open(self.device)?;
        idx::plan::before_start(
            self.sweep,
            self.overrides,
            self.artifacts_dir,
            &client,
            &start,
        )
    }

    fn check_in_child(&self) -> Result<()> {
        let mut command = std::process::Command::new(std::env::current_exe()?);
        command
            .arg("--artifacts")
            .arg(self.artifacts_dir)
            .arg("--device")
            .arg(self.device.name())
            .arg("start-check")
            .arg(self.sweep)
            .arg("--out")
            .arg(self.out)
            .args(["--workers", &self.workers.to_string()]);
        for o in self.overrides {
            command.arg("--set").arg(format!("{}={}", o.key, o.value));
        }
        if self.yes {
            command.arg("--yes");
        }
        let status = command.status()?;
        anyhow::ensure!(status.success(), "not started: the check above refused it");
        Ok(())
    }
}
