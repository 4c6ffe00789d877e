//! The report page in a real browser: Debian's headless Chromium opens `<sweep>/report/index.html`
//! through tests/browser/check.html, which lists every image and video that failed to load, then
//! takes a laptop-sized screenshot of the page and checks that it shows figures.

use std::path::Path;
use std::process::Command;

/// The window a screenshot is taken at: a laptop screen's width, a few figures tall.
pub const WINDOW: (u32, u32) = (1366, 2400);

fn chromium(args: &[&str]) -> std::process::Output {
    Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
        ])
        .args(["--hide-scrollbars", "--mute-audio"])
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("chromium: {e} (Debian: apt-get install chromium; make setup does)")
        })
}

/// Checks `<sweep>/report/index.html`: at least `figures` images and exactly `videos` videos,
/// none broken, and a screenshot with figures in it (kept as `report/screenshot.png`).
pub fn check_page(sweep: &Path, figures: usize, videos: usize) {
    let harness = sweep.join("check.html");
    std::fs::copy(super::root().join("tests/browser/check.html"), &harness).unwrap();
    let url = format!("file://{}", harness.canonicalize().unwrap().display());
    let dump = chromium(&[
        "--allow-file-access-from-files",
        "--virtual-time-budget=30000",
        "--dump-dom",
        &url,
    ]);
    let dom = String::from_utf8_lossy(&dump.stdout);
    let json = dom
        .split("RESULT ")
        .nth(1)
        .and_then(|rest| rest.split("</pre>").next())
        .unwrap_or_else(|| {
            panic!(
                "no result from the page:\n{dom}\n{}",
                String::from_utf8_lossy(&dump.stderr)
            )
        });
    let result: serde_json::Value = serde_json::from_str(json).unwrap();
    eprintln!("index.html in Chromium: {result}");
    assert!(
        result["images"].as_u64().unwrap() as usize >= figures,
        "{result}"
    );
    assert_eq!(
        result["videos"].as_u64().unwrap() as usize,
        videos,
        "{result}"
    );
    assert_eq!(result["broken_images"], serde_json::json!([]), "{result}");
    assert_eq!(result["broken_videos"], serde_json::json!([]), "{result}");

    let shot = sweep.join("report/screenshot.png");
    let page = format!(
        "file://{}",
        sweep
            .join("report/index.html")
            .canonicalize()
            .unwrap()
            .display()
    );
    let size = format!("--window-size={},{}", WINDOW.0, WINDOW.1);
    let screenshot = format!("--screenshot={}", shot.display());
    chromium(&[&size, &screenshot, &page]);
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((info.width, info.height), WINDOW);
    let channels = info.line_size / info.width as usize;
    let mut colored = 0usize;
    let mut total = 0usize;
    for px in pixels[..info.buffer_size()].chunks(channels) {
        total += 1;
        // Saturated pixels: the figures' bars and lines, not text, grid or page.
        let (max, min) = (px[..3].iter().max().unwrap(), px[..3].iter().min().unwrap());
        if max - min > 80 {
            colored += 1;
        }
    }
    let share = colored as f64 / total as f64;
    eprintln!(
        "screenshot: {:.1} % of its pixels are the figures' colors",
        100.0 * share
    );
    assert!(
        share > 0.01,
        "the screenshot shows no figures ({share:.4} colored)"
    );
}
