//! Bad set-up gets a clear error: missing or stale artifacts name `make export`, a missing plugin or
//! one with the wrong PJRT API version names the expected path and version, and a config asking for
//! a shape that was not exported is refused before any work starts.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::root;

/// Runs `idx` and returns (success, stderr).
fn idx(args: &[&str], env: &[(&str, &Path)]) -> (bool, String) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_idx"));
    command.args(args).current_dir(root());
    for (key, value) in env {
        command.env(key, value);
    }
    let output = command.output().unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn smoke() -> String {
    root().join("configs/smoke.yaml").display().to_string()
}

/// A copy of artifacts/ (manifest only) and jax_export/ in a temporary project root.
fn project_copy() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("artifacts")).unwrap();
    std::fs::copy(
        root().join("artifacts/manifest.json"),
        dir.path().join("artifacts/manifest.json"),
    )
    .unwrap();
    copy_tree(&root().join("jax_export"), &dir.path().join("jax_export"));
    dir
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_tree(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// `idx check` on the smoke config against `artifacts` must fail, naming all of `expected`.
fn check_refused(artifacts: &Path, expected: &[&str]) {
    let (ok, err) = idx(
        &[
            "check",
            &smoke(),
            "--artifacts",
            artifacts.to_str().unwrap(),
        ],
        &[],
    );
    assert!(!ok, "idx check accepted {}", artifacts.display());
    for text in expected {
        assert!(err.contains(text), "expected {text:?} in: {err}");
    }
}

#[test]
fn missing_artifacts_name_make_export() {
    let empty = tempfile::tempdir().unwrap();
    check_refused(
        &empty.path().join("artifacts"),
        &["manifest.json", "make export"],
    );
}

#[test]
fn changed_exporter_sources_make_artifacts_stale() {
    let project = project_copy();
    let networks = project.path().join("jax_export/networks.py");
    let text = std::fs::read_to_string(&networks).unwrap();
    std::fs::write(
        &networks,
        text.replace("LAYER_NORM_EPS = 1e-6", "LAYER_NORM_EPS = 1e-5"),
    )
    .unwrap();
    check_refused(&project.path().join("artifacts"), &["stale", "make export"]);
}

#[test]
fn stale_shape_hash_is_refused() {
    let project = project_copy();
    let manifest = project.path().join("artifacts/manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let config = idx::config::Config::load(Path::new(&smoke())).unwrap();
    let key = config
        .pretrain_key(idx::config::Objective::Id)
        .unwrap()
        .key();
    let key = key.as_str();
    assert!(
        json["shape_sets"][key].is_object(),
        "smoke.yaml's {key} is not exported"
    );
    json["shape_sets"][key]["shape_hash"] = "0000000000000000".into();
    std::fs::write(&manifest, json.to_string()).unwrap();
    check_refused(
        &project.path().join("artifacts"),
        &[key, "stale", "make export"],
    );
}

#[test]
fn unexported_shape_is_refused_before_work_starts() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("odd.yaml");
    let text = std::fs::read_to_string(root().join("configs/smoke.yaml")).unwrap();
    std::fs::write(&config, text.replace("batch_size: 16", "batch_size: 17")).unwrap();
    // A bogus plugin path proves no device work was attempted: the shape check comes first.
    let bogus = dir.path().join("no-plugin.so");
    let (ok, err) = idx(
        &["train-synthetic", config.to_str().unwrap(), "--steps", "1"],
        &[("IDX_PJRT_CPU_PLUGIN", &bogus)],
    );
    assert!(!ok);
    assert!(
        err.contains("-b17-k4 was not exported") && err.contains("make export"),
        "{err}"
    );
    assert!(!err.contains("no-plugin.so"), "{err}");
}

#[test]
fn missing_plugin_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let bogus = dir.path().join("xla_cpu_pjrt.so");
    let (ok, err) = idx(&["check", &smoke()], &[("IDX_PJRT_CPU_PLUGIN", &bogus)]);
    assert!(!ok);
    assert!(
        err.contains(bogus.to_str().unwrap()) && err.contains("make setup"),
        "{err}"
    );
}

#[test]
fn missing_cuda_plugin_names_the_install_step() {
    let dir = tempfile::tempdir().unwrap();
    let bogus = dir.path().join("xla_cuda_plugin.so");
    let (ok, err) = idx(
        &["--device", "cuda", "check", &smoke()],
        &[("IDX_PJRT_CUDA_PLUGIN", &bogus)],
    );
    assert!(!ok);
    assert!(
        err.contains("xla_cuda_plugin.so") && err.contains("jax-cuda12-pjrt==0.8.1"),
        "{err}"
    );
}

/// A shared library whose GetPjrtApi reports C API version `major.minor`, followed by a table of
/// `functions` entry points, all empty.
fn fake_plugin(dir: &Path, major: i32, minor: i32, functions: usize) -> PathBuf {
    let source = dir.join(format!("fake-{major}-{minor}-{functions}.c"));
    std::fs::write(
        &source,
        format!(
            "#include <stddef.h>\n\
             struct version {{ size_t struct_size; void *ext; int major; int minor; }};\n\
             struct api {{ size_t struct_size; void *ext; struct version version; \
             void *functions[{functions}]; }};\n\
             static struct api table = {{ sizeof(struct api), 0, \
             {{ sizeof(struct version), 0, {major}, {minor} }}, {{ 0 }} }};\n\
             const struct api *GetPjrtApi(void) {{ return &table; }}\n"
        ),
    )
    .unwrap();
    let library = source.with_extension("so");
    let status = Command::new("cc")
        .args(["-shared", "-fPIC", "-o"])
        .arg(&library)
        .arg(&source)
        .status()
        .expect("a C compiler (cc) to build the fake plugin");
    assert!(status.success());
    library
}

#[test]
fn plugins_of_another_api_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let check = |fake: &Path| {
        let (ok, err) = idx(&["check", &smoke()], &[("IDX_PJRT_CPU_PLUGIN", fake)]);
        assert!(!ok);
        assert!(err.contains(fake.to_str().unwrap()), "{err}");
        err
    };
    let err = check(&fake_plugin(dir.path(), 1, 0, 1));
    assert!(
        err.contains("C API 1.0") && err.contains("built for 0.81"),
        "{err}"
    );
    // An older minor version's table ends before entries idx calls.
    let err = check(&fake_plugin(dir.path(), 0, 54, 4));
    assert!(
        err.contains("C API 0.54")
            && err.contains("PJRT_Client_Compile")
            && err.contains("table has 72 bytes")
            && err.contains("make setup"),
        "{err}"
    );
    // A table of the full size with entry points left empty.
    let err = check(&fake_plugin(dir.path(), 0, 81, 400));
    assert!(
        err.contains("PJRT_Error_Destroy") && err.contains("PJRT_Client_Compile"),
        "{err}"
    );
}

/// `idx generate` on a tiny pick-place config (it builds its environments before any other
/// work) with one environment variable set; returns (success, stderr).
fn generate_pick_place_with(key: &str, value: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/smoke.yaml")).unwrap();
    let text = text
        .replace("name: point_mass", "name: pick_place")
        .replace("action_dim: 2", "action_dim: 4")
        .replace("target_dim: 2", "target_dim: 18")
        .replace("state_dim: 2", "state_dim: 18");
    let config = dir.path().join("pick_place.yaml");
    std::fs::write(&config, text).unwrap();
    let out = dir.path().join("data");
    let value = dir.path().join(value);
    idx(
        &[
            "generate",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &[(key, &value)],
    )
}

#[test]
fn missing_model_assets_name_make_setup() {
    let (ok, stderr) = generate_pick_place_with("IDX_ASSETS", "no-assets");
    assert!(!ok);
    assert!(
        stderr.contains("sawyer_pick_place_v3.xml not found") && stderr.contains("make setup"),
        "{stderr}"
    );
}

#[test]
fn unusable_egl_names_the_debian_packages() {
    // glvnd finds no EGL vendor library, as on a machine without Mesa's EGL.
    let (ok, stderr) = generate_pick_place_with("__EGL_VENDOR_LIBRARY_FILENAMES", "none.json");
    assert!(!ok);
    assert!(
        stderr.contains("libegl-mesa0") && stderr.contains("make setup"),
        "{stderr}"
    );
}

#[test]
fn overrides_are_checked_and_a_rerun_with_other_overrides_is_refused() {
    let (ok, err) = idx(&["check", &smoke(), "--set", "pretrain.stepz=10"], &[]);
    assert!(
        !ok && err.contains("--set pretrain.stepz=10") && err.contains("stepz"),
        "{err}"
    );
    let (ok, err) = idx(&["check", &smoke(), "--set", "pretrain.steps"], &[]);
    assert!(!ok && err.contains("KEY=VALUE"), "{err}");

    // A run directory records its resolved config; one made with other values refuses the run
    // before any work starts.
    let dir = tempfile::tempdir().unwrap();
    let config = idx::config::Config::load(&root().join("configs/smoke.yaml")).unwrap();
    std::fs::write(
        dir.path().join("config.yaml"),
        serde_yaml::to_string(&config).unwrap(),
    )
    .unwrap();
    let out = dir.path().to_str().unwrap();
    let (ok, err) = idx(
        &["run", &smoke(), "--out", out, "--set", "pretrain.steps=10"],
        &[],
    );
    assert!(
        !ok && err.contains("holds a run of another config"),
        "{err}"
    );
    assert!(
        !dir.path().join("data").exists(),
        "work started before the refusal"
    );
}

/// `scripts/gpu-check` (`make gpu-check`) and `scripts/gpu-paper-cell` (`make gpu-paper-cell`): a
/// bad argument gets the usage, and on a machine without a GPU each stops at `idx doctor --device
/// cuda` with a message that says so.
#[test]
fn gpu_scripts_refuse_bad_arguments_and_a_machine_without_a_gpu() {
    for name in ["gpu-check", "gpu-paper-cell"] {
        let script = |args: &[&str]| {
            let output = Command::new(root().join("scripts").join(name))
                .args(args)
                .env("IDX", env!("CARGO_BIN_EXE_idx"))
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&output.stdout).into_owned()
                + &String::from_utf8_lossy(&output.stderr);
            (output.status.code(), text)
        };
        let (code, text) = script(&["--bogus"]);
        assert_eq!(code, Some(2), "{name}: {text}");
        assert!(
            text.contains("unknown argument '--bogus'") && text.contains("usage:"),
            "{name}: {text}"
        );
        if Path::new("/dev/nvidia0").exists() {
            continue; // A GPU machine runs the real scripts with `make gpu-check` and the cell.
        }
        let out = tempfile::tempdir().unwrap();
        let (code, text) = script(&["--out", out.path().to_str().unwrap()]);
        assert_eq!(code, Some(1), "{name}: {text}");
        assert!(
            text.contains("FAIL  gpus") && text.contains("no GPU is visible"),
            "{name}: {text}"
        );
        assert!(
            text.contains("idx doctor --device cuda failed"),
            "{name}: {text}"
        );
    }
}

#[test]
fn doctor_passes_on_this_installation_and_names_fixes() {
    let output = Command::new(env!("CARGO_BIN_EXE_idx"))
        .arg("doctor")
        .current_dir(root())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&output.stdout);
    // Free disk depends on the machine the tests run on; every other check must pass here.
    for line in text.lines().filter(|l| l.starts_with("FAIL")) {
        assert!(line.starts_with("FAIL  disk"), "{text}");
    }
    assert!(
        text.contains("ok    egl") && text.contains("ok    artifacts"),
        "{text}"
    );
    let output = Command::new(env!("CARGO_BIN_EXE_idx"))
        .args(["doctor", "--artifacts", "/nonexistent/artifacts"])
        .env("IDX_ASSETS", "/nonexistent/assets")
        .current_dir(root())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(!output.status.success());
    assert!(
        text.contains("FAIL  artifacts") && text.contains("make export"),
        "{text}"
    );
    assert!(
        text.contains("FAIL  assets") && text.contains("make setup"),
        "{text}"
    );
    assert!(text.contains("ok    plugin"), "{text}");
}

/// A run directory from an idx whose default rendering was the fast one (its resolved config has
/// no `render` section) is refused with the reason, before anything is generated, not resumed with
/// frames drawn another way.
#[test]
fn a_run_directory_without_its_rendering_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/smoke.yaml")).unwrap();
    let before = &text[..text.find("\nrender:").expect("smoke.yaml sets render")];
    let out = dir.path().join("old-run");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("config.yaml"), before).unwrap();
    let (ok, err) = idx(&["run", &smoke(), "--out", out.to_str().unwrap()], &[]);
    assert!(!ok);
    assert!(
        err.contains("without shadows, reflections and multisampling")
            && err.contains("render.fast=true"),
        "{err}"
    );
    assert!(!out.join("data").exists(), "nothing may be generated");
}

/// A run and a sweep whose datasets need more disk than is free, and a sweep whose workers'
/// device-resident frames need more memory than the host has, are refused before any work, naming
/// the fix; the plan's figures come first.
#[test]
fn runs_that_the_disk_or_memory_cannot_hold_are_refused_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // More raw 48 px point-mass episodes (101 frames each) than the disk has room for.
    let free = Command::new("df")
        .args(["-B1", "--output=avail"])
        .arg(dir.path())
        .output()
        .unwrap();
    let free: u64 = String::from_utf8_lossy(&free.stdout)
        .lines()
        .nth(1)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let episodes = format!("data.pretrain_episodes={}", free / (101 * 48 * 48 * 3) + 1);
    // A run's datasets, and a sweep's, shared by its runs.
    let sweep_out = dir.path().join("sweep");
    for (command, config, out) in [
        ("run", smoke(), &out),
        ("sweep", "sweeps/smoke.yaml".into(), &sweep_out),
    ] {
        let set = ["--set", &episodes, "--set", "data.compress=false"];
        let mut args = vec![command, &config, "--out", out.to_str().unwrap()];
        args.extend(set);
        let (ok, err) = idx(&args, &[]);
        assert!(!ok);
        assert!(
            err.contains("the datasets still to write take")
                && err.contains(&format!("free under {}", out.display()))
                && err.contains("another --out"),
            "{err}"
        );
        assert!(
            err.contains("disk: ") && err.contains("memory: peak host RAM"),
            "{err}"
        );
        assert!(!out.exists(), "{err}");
    }
    let (ok, err) = idx(
        &[
            "sweep",
            "sweeps/smoke.yaml",
            "--set",
            "pretrain.device_frames=808",
            "--workers",
            "100000",
            "--out",
            sweep_out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(!ok);
    assert!(
        err.contains("100000 runs at once would each hold")
            && err.contains("than the host's available memory")
            && err.contains("--set pretrain.device_frames=null"),
        "{err}"
    );
    assert!(err.contains("node, 100000 runs at once"), "{err}");
    assert!(!sweep_out.exists(), "{err}");
}

/// Output into a reader that has gone (`idx configs | head`) ends idx quietly and successfully,
/// not in a panic.
#[test]
fn a_closed_stdout_ends_idx_quietly() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let output = Command::new(env!("CARGO_BIN_EXE_idx"))
        .arg("configs")
        .current_dir(root())
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{:?}: {err}", output.status);
    assert!(err.is_empty(), "{err}");
}
