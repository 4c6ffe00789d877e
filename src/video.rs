//! Videos of frames: H.264 MP4 through Debian's `ffmpeg` command. H.264 in MP4 plays in every
//! browser and in TensorBoard-free notebooks; ffmpeg's libx264 is maintained and also decodes the
//! field's datasets. The frames stay at the size the policy saw (the report page scales them up
//! without smoothing), which keeps a 100-step rollout's video at a few kilobytes.

use anyhow::{bail, ensure, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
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

/// Whether the `ffmpeg` command can be started; asked once per process.
pub fn ffmpeg_available() -> bool {
    static AVAILABLE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        Command::new("ffmpeg")
            .arg("-version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// An error that says how to get ffmpeg, and `otherwise`: how to do without it.
pub fn require_ffmpeg(what: &str, otherwise: &str) -> Result<()> {
    ensure!(
        ffmpeg_available(),
        "{what} needs the ffmpeg command, which was not found: install it (Debian: apt-get install \
         ffmpeg; `make setup` does; without root, a static ffmpeg build on PATH), or {otherwise}"
    );
    Ok(())
}

/// Writes videos of `width` × `height` RGB frames (row 0 at the top) as H.264 MP4 files, all
/// through one ffmpeg process (its start costs more than encoding a short, small video): the
/// frames go in as one stream, and each output trims its own span. Each file appears whole or not
/// at all. Odd sizes are padded by one pixel, as yuv420p needs even ones.
pub fn write_mp4s(videos: &[(PathBuf, Vec<Vec<u8>>)], width: usize, height: usize) -> Result<()> {
    let Some((first, _)) = videos.first() else {
        return Ok(());
    };
    let size = width * height * 3;
    for (path, frames) in videos {
        ensure!(
            !frames.is_empty(),
            "{}: a video of no frames",
            path.display()
        );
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
    }
    let partial = |path: &Path| path.with_extension("partial.mp4");
    let mut graph = format!("[0:v]pad=ceil(iw/2)*2:ceil(ih/2)*2,split={}", videos.len());
    graph.extend((0..videos.len()).map(|i| format!("[s{i}]")));
    let mut start = 0;
    for (i, (_, frames)) in videos.iter().enumerate() {
        let end = start + frames.len();
        graph.push_str(&format!(
            ";[s{i}]trim=start_frame={start}:end_frame={end},setpts=PTS-STARTPTS[v{i}]"
        ));
        start = end;
    }
    let mut command = Command::new("ffmpeg");
    command
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
        .args(["-s", &format!("{width}x{height}"), "-r", &FPS.to_string()])
        .args(["-i", "-", "-filter_complex", &graph]);
    for (i, (path, _)) in videos.iter().enumerate() {
        command
            .args([
                "-map",
                &format!("[v{i}]"),
                "-c:v",
                "libx264",
                "-preset",
                "veryfast",
            ])
            .args([
                "-crf",
                "18",
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
            ])
            .args(["-threads", "1"])
            .arg(partial(path));
    }
    let mut child = command
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("{}: starting ffmpeg", first.display()))?;
    let mut stdin = child.stdin.take().expect("piped");
    let written =
        (videos.iter().flat_map(|(_, frames)| frames)).try_for_each(|f| stdin.write_all(f));
    drop(stdin);
    let output = child.wait_with_output()?;
    if written.is_err() || !output.status.success() {
        for (path, _) in videos {
            let _ = std::fs::remove_file(partial(path));
        }
        bail!(
            "{}: ffmpeg failed ({}): {}",
            first.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    for (path, _) in videos {
        std::fs::rename(partial(path), path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Encodes `frames` (each `width` × `height` RGB, row 0 at the top) into one MP4 at `path` with
/// ffmpeg's `codec` arguments (`-c:v ...`), at `fps`; the file appears whole or not at all.
pub fn encode_mp4<'a>(
    path: &Path,
    frames: impl Iterator<Item = Result<Vec<u8>>> + 'a,
    (width, height): (usize, usize),
    fps: u32,
    codec: &[&str],
) -> Result<usize> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let partial = path.with_extension("partial.mp4");
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
        .args(["-s", &format!("{width}x{height}"), "-r", &fps.to_string()])
        .args(["-i", "-"])
        .args(codec)
        .args(["-movflags", "+faststart"])
        .arg(&partial)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("{}: starting ffmpeg", path.display()))?;
    let mut stdin = child.stdin.take().expect("piped");
    let mut count = 0;
    let mut fed = Ok(());
    for frame in frames {
        let frame = match frame {
            Ok(frame) if frame.len() == width * height * 3 => frame,
            Ok(frame) => {
                fed = Err(anyhow::anyhow!(
                    "{}: a frame of {} bytes, not {width}x{height}x3",
                    path.display(),
                    frame.len()
                ));
                break;
            }
            Err(e) => {
                fed = Err(e);
                break;
            }
        };
        if stdin.write_all(&frame).is_err() {
            break;
        }
        count += 1;
    }
    drop(stdin);
    let output = child.wait_with_output()?;
    if fed.is_err() || !output.status.success() {
        let _ = std::fs::remove_file(&partial);
        fed?;
        // SVT-AV1 logs its settings on stderr; only the rest explains a failure.
        let stderr = String::from_utf8_lossy(&output.stderr);
        let errors: Vec<&str> = stderr.lines().filter(|l| !l.contains("[info]")).collect();
        bail!(
            "{}: ffmpeg failed ({}): {}",
            path.display(),
            output.status,
            errors.join("\n").trim()
        );
    }
    std::fs::rename(&partial, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(count)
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
