//! Reading the field's dataset videos through Debian's `ffprobe` and `ffmpeg` commands: a file's
//! stream (codec, size, frame rate) and its frames, center-cropped to a square and scaled to the
//! store's image size, streamed so that a file of many episodes never sits in memory whole. Raw
//! frames (an HDF5 file's) go through the same crop and scale.

use anyhow::{bail, ensure, Context, Result};
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

/// The codecs idx decodes: those LeRobot and robomimic datasets are written in.
pub const CODECS: [&str; 4] = ["h264", "av1", "hevc", "vp9"];

/// A video file's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Stream {
    pub codec: String,
    pub width: usize,
    pub height: usize,
    /// Frames per second (the stream's average rate).
    pub fps: f64,
}

/// The first video stream of `path`; an error names the file for a corrupt or truncated one, one
/// without video, and a codec outside [`CODECS`].
pub fn probe(path: &Path) -> Result<Stream> {
    crate::video::require_ffmpeg(
        &format!("reading {}", path.display()),
        "import a dataset whose frames are stored otherwise",
    )?;
    ensure!(path.is_file(), "{}: video file not found", path.display());
    let output = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,avg_frame_rate",
        ])
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(path)
        .output()
        .with_context(|| format!("{}: starting ffprobe", path.display()))?;
    let text = String::from_utf8_lossy(&output.stdout);
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
            .map(str::trim)
    };
    let (Some(codec), true) = (field("codec_name"), output.status.success()) else {
        bail!(
            "{}: not a readable video (corrupt or truncated?): {}",
            path.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        );
    };
    ensure!(
        CODECS.contains(&codec),
        "{}: unsupported video codec {codec}; idx decodes {}",
        path.display(),
        CODECS.join(", ")
    );
    let number = |key: &str| -> Result<usize> {
        field(key)
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("{}: no {key} in its video stream", path.display()))
    };
    let fps = field("avg_frame_rate")
        .and_then(|rate| {
            let (n, d) = rate.split_once('/').unwrap_or((rate, "1"));
            Some(n.parse::<f64>().ok()? / d.parse::<f64>().ok()?)
        })
        .filter(|fps| fps.is_finite() && *fps > 0.0)
        .with_context(|| format!("{}: no frame rate in its video stream", path.display()))?;
    Ok(Stream {
        codec: codec.to_string(),
        width: number("width")?,
        height: number("height")?,
        fps,
    })
}

/// Decodes every frame of `path` in order, center-cropped to a square and scaled to `size` × `size`
/// RGB (area averaging, the usual downscale), and hands each to `frame` with its number. Returns
/// the number of frames. `frame` returning false stops decoding early.
pub fn decode(
    path: &Path,
    size: usize,
    mut frame: impl FnMut(usize, &[u8]) -> Result<bool>,
) -> Result<usize> {
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:v:0",
            "-vf",
            &square_filter(size),
            "-vsync",
            "passthrough",
        ])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("{}: starting ffmpeg", path.display()))?;
    let mut stdout = child.stdout.take().expect("piped");
    // ffmpeg's log is drained as it comes: a long damaged file logs more than a pipe holds.
    let mut stderr = child.stderr.take().expect("piped");
    let log = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let mut buffer = vec![0u8; size * size * 3];
    let mut count = 0;
    let read = (|| -> Result<bool> {
        loop {
            if !read_whole(&mut stdout, &mut buffer)
                .with_context(|| format!("{}: reading frames", path.display()))?
            {
                return Ok(false);
            }
            let more = frame(count, &buffer)?;
            count += 1;
            if !more {
                return Ok(true);
            }
        }
    })();
    drop(stdout);
    if !matches!(read, Ok(false)) {
        // Stopped early, by choice or by an error: ffmpeg has nothing left to do.
        let _ = child.kill();
    }
    let status = child.wait()?;
    let log = log.join().unwrap_or_default();
    let stopped = read?;
    ensure!(
        stopped || status.success(),
        "{}: ffmpeg could not decode it ({status}): {}",
        path.display(),
        log.trim()
    );
    Ok(count)
}

/// The center crop to a square, then the scale to `size` × `size` (area averaging, the usual
/// downscale), as RGB.
fn square_filter(size: usize) -> String {
    format!("crop='min(iw,ih)':'min(iw,ih)',scale={size}:{size}:flags=area,format=rgb24")
}

/// `frames` (stacked `width` × `height` RGB images) center-cropped and scaled as [`decode`] does;
/// frames already `size` × `size` are returned as they are.
pub fn square_frames(
    frames: Vec<u8>,
    (width, height): (usize, usize),
    size: usize,
    what: &str,
) -> Result<Vec<u8>> {
    if (width, height) == (size, size) {
        return Ok(frames);
    }
    crate::video::require_ffmpeg(
        &format!("resizing {what}"),
        &format!("import at --image-size {width} (square frames only)"),
    )?;
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"])
        .args(["-s", &format!("{width}x{height}"), "-i", "-"])
        .args([
            "-vf",
            &square_filter(size),
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("{what}: starting ffmpeg"))?;
    let mut stdin = child.stdin.take().expect("piped");
    // Fed from a thread: ffmpeg's output fills its pipe while the input is still coming.
    let feeder = std::thread::spawn(move || {
        use std::io::Write;
        stdin.write_all(&frames)
    });
    let output = child.wait_with_output()?;
    let fed = feeder
        .join()
        .map_err(|_| anyhow::anyhow!("{what}: the frame writer panicked"))?;
    ensure!(
        output.status.success() && fed.is_ok(),
        "{what}: ffmpeg could not resize the frames ({}): {}",
        output.status,
        String::from_utf8_lossy(&output.stderr).trim()
    );
    Ok(output.stdout)
}

/// Fills `buffer` from `reader`: true when whole, false at a clean end before its first byte.
fn read_whole(reader: &mut impl Read, buffer: &mut [u8]) -> Result<bool> {
    let mut filled = 0;
    while filled < buffer.len() {
        match reader.read(&mut buffer[filled..])? {
            0 if filled == 0 => return Ok(false),
            0 => bail!(
                "a partial frame at the end ({filled} of {} bytes)",
                buffer.len()
            ),
            n => filled += n,
        }
    }
    Ok(true)
}
