//! The wheel `make wheel` builds is a package: installed into a fresh venv by a user without root,
//! with the checkout hidden, its `idx` command checks the installation, runs the smoke config end to
//! end from the package's own configs, its Python package steps an environment, and with the
//! `export` extra it exports and compiles a config of the user's own. No file of the wheel names
//! the directory it was built in.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The one wheel in target/wheels/dist (`make wheel` leaves exactly one there).
fn wheel() -> PathBuf {
    let dir = common::root().join("target/wheels/dist");
    let wheels: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}; run `make wheel`", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "whl"))
        .collect();
    assert_eq!(
        wheels.len(),
        1,
        "one wheel in {}: {wheels:?}",
        dir.display()
    );
    wheels[0].clone()
}

/// Every member of the wheel, unpacked under `dir`.
fn unpack(wheel: &Path, dir: &Path) -> Vec<PathBuf> {
    let status = Command::new("/usr/bin/python3")
        .args(["-m", "zipfile", "-e"])
        .arg(wheel)
        .arg(dir)
        .status()
        .unwrap();
    assert!(status.success());
    common::paths_under(dir)
        .into_iter()
        .filter(|p| p.is_file())
        .collect()
}

fn readelf_dynamic(path: &Path) -> String {
    let output = common::succeeded(Command::new("readelf").arg("-d").arg(path));
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn the_wheel_names_no_build_path_and_finds_its_libraries_from_its_own_place() {
    let wheel = wheel();
    let dir = tempfile::tempdir().unwrap();
    let files = unpack(&wheel, dir.path());
    let root = common::root().canonicalize().unwrap();
    let needle = root.to_string_lossy().into_owned();
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        let found = bytes.windows(needle.len()).any(|w| w == needle.as_bytes());
        assert!(
            !found,
            "{} names the build directory {needle}",
            file.display()
        );
    }
    let has = |relative: &str| files.iter().any(|f| f.ends_with(relative));
    for part in [
        "idx/bin/idx",
        "idx/share/package.json",
        "idx/share/artifacts/manifest.json",
        "idx/share/assets/dm_control/suite/point_mass.xml",
        "idx/share/assets/gymnasium_robotics/envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml",
        "idx/share/configs/smoke.yaml",
        "idx/share/jax_export/export.py",
        "idx/share/licenses/mujoco/LICENSE",
    ] {
        assert!(has(part), "the wheel has no {part}");
    }
    assert!(
        files.iter().any(|f| f
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("libmujoco"))),
        "libmujoco is not in the wheel"
    );
    for elf in ["idx/bin/idx", "idx/_native.abi3.so"] {
        let dynamic = readelf_dynamic(&dir.path().join(elf));
        let paths: Vec<&str> = dynamic
            .lines()
            .filter(|l| l.contains("(RPATH)") || l.contains("(RUNPATH)"))
            .collect();
        assert!(
            !paths.is_empty() && paths.iter().all(|l| l.contains("[$ORIGIN")),
            "{elf}: its library paths must be relative to itself: {paths:?}"
        );
        assert!(
            !dynamic.contains("debug"),
            "{elf} is not stripped of debug information"
        );
    }
}

#[test]
fn the_wheel_installs_without_root_and_runs_with_the_checkout_hidden() {
    let wheel = wheel();
    let scratch = std::env::temp_dir().join(format!("idx-wheel-test-{}", std::process::id()));
    let output = Command::new(common::root().join("tests/wheel/install-and-run"))
        .arg(&wheel)
        .arg(common::root())
        .arg(&scratch)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "install-and-run failed ({}):\n{stdout}\n{stderr}",
        output.status
    );
    println!("{stdout}");
    assert!(stdout.contains("checkout hidden"), "{stdout}");
    assert!(stdout.contains("idx doctor: all"), "{stdout}");
    // Each part came from the installed package, none from the (hidden) checkout.
    for part in ["plugin", "assets", "artifacts"] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("ok") && l.split_whitespace().nth(1) == Some(part))
            .unwrap_or_else(|| panic!("no doctor line for {part}:\n{stdout}"));
        assert!(line.contains("in the installed package"), "{line}");
    }
    let summary = scratch.join("work/runs/smoke/summary.json");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).expect("the smoke run wrote summary.json"))
            .unwrap();
    let representations = summary.as_array().unwrap();
    assert_eq!(representations.len(), 7, "{summary}");
    for representation in representations {
        assert_eq!(representation["episodes"], 2 * 4, "{representation}");
    }
    assert!(stdout.contains("python: idx 0.1.0 from"), "{stdout}");
    assert!(stdout.contains("stepped (2, 48, 48, 3)"), "{stdout}");
    // `idx export` with the installed exporter, of a shape the wheel does not ship (40 px).
    assert!(stdout.contains("export: wrote 5 shape sets"), "{stdout}");
    assert!(stdout.contains("ok  id-px40-"), "{stdout}");
    let manifest = scratch.join("work/my-artifacts/manifest.json");
    assert!(manifest.is_file(), "no {}", manifest.display());
    let _ = Command::new("rm").arg("-rf").arg(&scratch).status();
}
