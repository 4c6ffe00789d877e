//! Two output trees compared file by file, byte for byte, except for what cannot be the same
//! between two runs of one config: timing fields (TensorBoard events are compared by their
//! scalars, without wall times), logs and timings measured to choose a head width. Paths that name the output directory are compared with it replaced.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Files left out of the comparison, each for its reason.
pub const EXCLUDED: [(&str, &str); 3] = [
    ("log.txt", "a run's log: timings and progress"),
    (
        "head_widths.json",
        "measured train-step times per head width",
    ),
    (
        ".lock",
        "stage lock files: empty, created by whoever takes the lock",
    ),
];

/// Every file under `dir` by its relative path, as compared: timing fields dropped and `dir`'s
/// own path replaced.
fn comparable_files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    for path in super::paths_under(dir).into_iter().filter(|p| p.is_file()) {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if EXCLUDED.iter().any(|(end, _)| name.ends_with(end)) {
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        let bytes = match name.as_str() {
            "done.json" => without_wall_seconds(&bytes),
            "train.csv" => without_column(&bytes, "steps_per_second"),
            _ if name.starts_with("events.out.tfevents") => event_scalars(&path),
            _ => bytes,
        };
        let relative = path.strip_prefix(dir).unwrap().to_path_buf();
        files.insert(relative, replaced(&bytes, dir));
    }
    files
}

/// An event file's scalars without their wall times and the train step rate: as text, one
/// `tag step value` per line.
fn event_scalars(path: &Path) -> Vec<u8> {
    let scalars = idx::tensorboard::read_scalars(path).unwrap();
    (scalars.iter())
        .filter(|s| s.tag != "train/steps_per_second")
        .map(|s| format!("{} {} {:e}\n", s.tag, s.step, s.value))
        .collect::<String>()
        .into_bytes()
}

fn without_wall_seconds(bytes: &[u8]) -> Vec<u8> {
    let mut value: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    value.as_object_mut().unwrap().remove("wall_seconds");
    serde_json::to_vec(&value).unwrap()
}

fn without_column(bytes: &[u8], column: &str) -> Vec<u8> {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let Some(drop) = header.iter().position(|c| *c == column) else {
        return bytes.to_vec();
    };
    std::iter::once(text.lines().next().unwrap())
        .chain(lines)
        .map(|line| {
            let cells: Vec<&str> = line.split(',').collect();
            let kept: Vec<&str> = (cells.iter().enumerate())
                .filter(|(i, _)| *i != drop)
                .map(|(_, c)| *c)
                .collect();
            kept.join(",") + "\n"
        })
        .collect::<String>()
        .into_bytes()
}

/// `bytes` with every occurrence of `dir`'s path replaced by `<out>`.
fn replaced(bytes: &[u8], dir: &Path) -> Vec<u8> {
    let needle = dir.to_string_lossy();
    match std::str::from_utf8(bytes) {
        Ok(text) if text.contains(needle.as_ref()) => text.replace(needle.as_ref(), "<out>").into(),
        _ => bytes.to_vec(),
    }
}

/// Compares two output trees file by file; returns how many files were compared.
pub fn assert_same_files(reference: &Path, resumed: &Path, what: &str) -> usize {
    let (a, b) = (comparable_files(reference), comparable_files(resumed));
    let missing: Vec<_> = a.keys().filter(|p| !b.contains_key(*p)).collect();
    let extra: Vec<_> = b.keys().filter(|p| !a.contains_key(*p)).collect();
    let differing: Vec<_> = a
        .iter()
        .filter(|(p, bytes)| b.get(*p).is_some_and(|other| other != *bytes))
        .map(|(p, _)| p)
        .collect();
    assert!(
        missing.is_empty() && extra.is_empty() && differing.is_empty(),
        "{what}: against the uninterrupted run, missing {missing:?}, extra {extra:?}, differing {differing:?}"
    );
    a.len()
}
