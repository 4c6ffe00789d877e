//! `idx doctor`: checks the installation in a few seconds and names the fix for each failure.

use crate::artifacts::Artifacts;
use crate::compile_cache::CompileCache;
use crate::runtime::{Client, Device, Plugin};
use anyhow::{Context, Result};
use std::path::Path;

/// Free disk below which `doctor` fails: a paper-scale pretraining set alone is 5–11 GB.
const MIN_FREE_GB: f64 = 20.0;

/// One check's outcome: what was found, or why it failed and how to fix it.
pub struct Finding {
    pub what: &'static str,
    pub result: std::result::Result<String, String>,
}

/// Runs every check for `device`; prints one line each and returns whether all passed.
pub fn doctor(device: Device, artifacts_dir: &Path, runs_dir: &Path) -> Result<bool> {
    let findings = checks(device, artifacts_dir, runs_dir);
    for finding in &findings {
        match &finding.result {
            Ok(found) => println!("ok    {:<10} {found}", finding.what),
            Err(why) => println!("FAIL  {:<10} {why}", finding.what),
        }
    }
    let failed = findings.iter().filter(|f| f.result.is_err()).count();
    match failed {
        0 => println!("idx doctor: all {} checks passed", findings.len()),
        n => println!("idx doctor: {n} of {} checks failed", findings.len()),
    }
    Ok(failed == 0)
}

pub fn checks(device: Device, artifacts_dir: &Path, runs_dir: &Path) -> Vec<Finding> {
    let finding = |what, result: Result<String>| Finding {
        what,
        result: result.map_err(|e| format!("{e:#}")),
    };
    let mut findings = Vec::new();
    if device == Device::Cuda {
        findings.push(finding("gpus", gpus()));
    }
    findings.extend([
        finding("plugin", plugin(device)),
        finding("mujoco", mujoco()),
        finding("assets", assets()),
        finding("egl", egl()),
        finding("fonts", fonts()),
        finding("ffmpeg", ffmpeg()),
        finding("artifacts", artifacts(artifacts_dir)),
        finding("cache", cache()),
        finding("disk", disk(runs_dir)),
    ]);
    findings
}

/// The visible GPUs, and that EGL renders on one of them rather than on the CPU.
fn gpus() -> Result<String> {
    let gpus = crate::sweep::visible_gpus()?;
    let egl = crate::envs::egl::display_count()?.1;
    anyhow::ensure!(
        !egl.contains("llvmpipe"),
        "{} GPU(s) visible, but EGL renders with {egl}, on the CPU: install the NVIDIA driver's \
         EGL library (libnvidia-egl, e.g. from the driver package)",
        gpus.len()
    );
    Ok(format!(
        "visible: {} (EGL renders on {egl})",
        gpus.join(", ")
    ))
}

fn plugin(device: Device) -> Result<String> {
    let (path, source) = Plugin::find_with_source(device)?;
    let client = Client::open(device)?;
    let (platform, version) = client.platform()?;
    let (major, minor) = client.plugin().version;
    let mut device_text = client.device_kind()?;
    let attributes = client.device_attributes()?;
    if !attributes.is_empty() {
        device_text = format!("{device_text}: {}", attributes.join(", "));
    }
    Ok(format!(
        "{}: {} {source} (PJRT C API {major}.{minor}, platform {platform} {version}, device \
         {device_text})",
        device.name(),
        path.display()
    ))
}

fn mujoco() -> Result<String> {
    // SAFETY: returns a static string of the linked library.
    let version = unsafe {
        std::ffi::CStr::from_ptr(mujoco_rs::mujoco_c::mj_versionString())
            .to_string_lossy()
            .into_owned()
    };
    anyhow::ensure!(
        version == "3.17.0",
        "MuJoCo {version} is linked, idx needs 3.17.0: run `make setup` (it extracts the library \
         from the mujoco==3.17.0 wheel into .deps/mujoco/lib), or reinstall the idx wheel"
    );
    Ok(format!(
        "MuJoCo {version} ({})",
        loaded_library("libmujoco")?
    ))
}

fn assets() -> Result<String> {
    let models = [
        crate::envs::POINT_MASS_MODEL,
        crate::envs::kitchen::MODEL,
        "metaworld/assets/sawyer_xyz",
    ];
    let found = models
        .iter()
        .map(|m| crate::envs::find_assets(m))
        .collect::<Result<Vec<_>>>()?;
    Ok(format!(
        "point mass, Meta-World and kitchen models in {} {}",
        found[0].path.display(),
        found[0].source
    ))
}

/// The system libraries neither the checkout nor the wheel ships, and how to get them.
const EGL_HINT: &str = "idx renders headless through the system's libEGL.so.1 and a GL driver: \
    on CPU nodes Mesa (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri; `make setup` \
    does), on GPU nodes the NVIDIA driver's EGL library. Without root, ask the cluster's admins, or \
    point LD_LIBRARY_PATH at a user-space Mesa (e.g. conda-forge's)";

fn egl() -> Result<String> {
    let (n, renderer) = crate::envs::egl::display_count().context(EGL_HINT)?;
    // What llvmpipe rasterizes with, where it draws (src/main.rs sets 0 unless the user set it).
    let threads = match std::env::var("LP_NUM_THREADS") {
        _ if !renderer.starts_with("llvmpipe") => String::new(),
        Ok(value) if value == "0" => {
            "; rasterized on the drawing thread (LP_NUM_THREADS=0)".to_string()
        }
        Ok(value) => format!("; {value} rasterizer thread(s) per display (LP_NUM_THREADS)"),
        Err(_) => String::new(),
    };
    Ok(format!(
        "{n} display(s), GL renderer {renderer}{threads}; EGL devices {}; system {}",
        crate::envs::egl::describe_devices()?,
        loaded_library("libEGL.so")?
    ))
}

/// The report's figures need a sans-serif font through fontconfig.
fn fonts() -> Result<String> {
    use plotters::style::{FontDesc, FontFamily, FontStyle};
    let font = FontDesc::new(FontFamily::SansSerif, 12.0, FontStyle::Normal);
    match font.box_size("idx") {
        Ok((w, h)) if w > 0 && h > 0 => Ok(format!("sans-serif found ({w}x{h} px for 'idx')")),
        _ => anyhow::bail!(
            "no sans-serif font for `idx report`'s figures: apt-get install fontconfig \
             fonts-dejavu-core (or `make setup`)"
        ),
    }
}

fn artifacts(dir: &Path) -> Result<String> {
    let artifacts = Artifacts::open(dir)?;
    let default = Artifacts::default_found();
    let source = if default.path == dir {
        default.source.to_string()
    } else {
        "from --artifacts".to_string()
    };
    Ok(format!(
        "{} shape sets in {} {source}, fresh",
        artifacts.manifest.shape_sets.len(),
        dir.display()
    ))
}

/// Rollout videos need the ffmpeg command (a system program, not in the wheel).
fn ffmpeg() -> Result<String> {
    crate::video::require_ffmpeg(
        "rollout videos (eval.videos)",
        "set eval.videos: 0 in the config",
    )?;
    Ok("ffmpeg found: rollout videos and `idx video` are available".into())
}

/// The file a loaded shared library whose name starts with `prefix` was mapped from.
fn loaded_library(prefix: &str) -> Result<String> {
    let maps = std::fs::read_to_string("/proc/self/maps").context("reading /proc/self/maps")?;
    maps.lines()
        .filter_map(|line| line.split_whitespace().nth(5))
        .find(|path| {
            Path::new(path)
                .file_name()
                .is_some_and(|name| name.to_string_lossy().starts_with(prefix))
        })
        .map(str::to_string)
        .with_context(|| format!("no {prefix} is loaded"))
}

fn cache() -> Result<String> {
    let cache = CompileCache::from_env();
    let Some(dir) = cache.dir() else {
        return Ok("off (IDX_CACHE=off): every process compiles its graphs".into());
    };
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}; set IDX_CACHE", dir.display()))?;
    let probe = dir.join(format!(".doctor-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .map_err(|e| anyhow::anyhow!("cannot write in {}: {e}; set IDX_CACHE", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    cache.describe()
}

fn disk(runs_dir: &Path) -> Result<String> {
    let dir = crate::free_space::existing_ancestor(runs_dir);
    let free = crate::free_space::free_bytes(&dir)
        .with_context(|| format!("statvfs {}", dir.display()))?;
    let gb = free as f64 / 1e9;
    anyhow::ensure!(
        gb >= MIN_FREE_GB,
        "{gb:.1} GB free under {}; paper-scale runs need {MIN_FREE_GB:.0} GB or more (a \
         pretraining set is 5-11 GB): free space, or choose another --out",
        dir.display()
    );
    Ok(format!("{gb:.0} GB free under {}", dir.display()))
}
