//! Videos of frames: H.264 MP4 through Debian's `ffmpeg` command. H.264 in MP4 plays in every
//! browser and in TensorBoard-free notebooks; ffmpeg's libx264 is maintained and also decodes the
//! field's datasets. The frames stay at the size the policy saw (the report page scales them up
//! without smoothing), which keeps a 100-step rollout's video at a few kilobytes.

use anyhow::{bail, ensure, Context, Result};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

/// The frame rate of rollout and dataset videos.
pub const FPS: u32 = 20;

/// A video's name: the task, the context's values, the rollout's seed and episode, the outcome.
pub fn video_name(task: &str, context: &[f64], seed: u64, episode: usize, success: bool) -> String {
    let values: Vec<String> = context
        .iter()
        .map(|v| {
            let text = format!("{v:.3}");
            let text = text.trim_end_matches('0').trim_end_matches('.');
            if text == "-0" {
                "0".into()
            } else {
                text.to_string()
            }
        })
        .collect();
    let context = if values.is_empty() {
        "none".into()
    } else {
        values.join("_")
    };
    let outcome = if success { "success" } else { "failure" };
    format!("{task}-context_{context}-seed_{seed}-episode_{episode}-{outcome}.mp4")
}

/// Whether the `ffmpeg` command can be started.
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// An error that says how to get ffmpeg, or how to do without videos.
pub fn require_ffmpeg(what: &str) -> Result<()> {
    ensure!(
        ffmpeg_available(),
        "{what} needs the ffmpeg command, which was not found: install it (Debian: apt-get install \
         ffmpeg; `make setup` does) or set eval.videos: 0"
    );
    Ok(())
}

/// Writes `frames` (RGB, `width` × `height`, row 0 at the top) to `path` as an H.264 MP4,
/// atomically: the file appears whole or not at all. Odd sizes are padded by one pixel, as
/// yuv420p needs even ones.
pub fn write_mp4(path: &Path, frames: &[Vec<u8>], width: usize, height: usize) -> Result<()> {
    ensure!(
        !frames.is_empty(),
        "{}: a video of no frames",
        path.display()
    );
    let size = width * height * 3;
    if let Some(bad) = frames.iter().find(|f| f.len() != size) {
        bail!(
            "{}: a frame of {} bytes, not {width}x{height}x3",
            path.display(),
            bad.len()
        );
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let partial = path.with_extension("partial.mp4");
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
        .args(["-s", &format!("{width}x{height}"), "-r", &FPS.to_string()])
        .args(["-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
        .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "18"])
        .args([
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-threads",
            "1",
        ])
        .arg(&partial)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("{}: starting ffmpeg", path.display()))?;
    let mut stdin = child.stdin.take().expect("piped");
    let written = frames.iter().try_for_each(|f| stdin.write_all(f));
    drop(stdin);
    let output = child.wait_with_output()?;
    if written.is_err() || !output.status.success() {
        let _ = std::fs::remove_file(&partial);
        bail!(
            "{}: ffmpeg failed ({}): {}",
            path.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    std::fs::rename(&partial, path).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_says_task_context_seed_episode_and_outcome() {
        let name = video_name("point_mass", &[0.25, -0.0001, 3.0], 17, 4, false);
        assert_eq!(
            name,
            "point_mass-context_0.25_0_3-seed_17-episode_4-failure.mp4"
        );
        assert!(video_name("door", &[], 1, 0, true)
            .ends_with("context_none-seed_1-episode_0-success.mp4"));
    }
}
