//! Writes the example frames of docs/frames/ as PNG: one per Meta-World task
//! (`idx::envs::metaworld::example_frame`, the frames tests/metaworld_env.rs requires value for
//! value) and the kitchen's first frame at 120×120. `make frames` runs it.
//!
//!     cargo run --release --example frames [-- OUT_DIR]     (default: docs/frames)

use anyhow::{Context, Result};
use idx::envs::kitchen::{Kitchen, KitchenOptions};
use idx::envs::{metaworld, Env, RenderSettings};
use std::path::{Path, PathBuf};

/// The kitchen's frame: microwave, kettle, light switch, slide cabinet, at seed 0.
const KITCHEN_CONTEXT: [f64; 4] = [5.0, 6.0, 2.0, 3.0];

fn write_png(path: &Path, size: u32, rgb: &[u8]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), size, size);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()?
        .write_image_data(rgb)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn main() -> Result<()> {
    let out = std::env::args().nth(1).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/frames"),
        PathBuf::from,
    );
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for task in metaworld::tasks() {
        write_png(
            &out.join(format!("{task}.png")),
            120,
            &metaworld::example_frame(task)?,
        )?;
    }
    let mut kitchen = Kitchen::new(
        Some((RenderSettings::fast(), 120)),
        KitchenOptions::default(),
    )?;
    kitchen.reset(0, &KITCHEN_CONTEXT)?;
    write_png(&out.join("kitchen.png"), 120, &kitchen.observe()?.pixels)?;
    println!(
        "wrote {} frames to {}",
        metaworld::tasks().count() + 1,
        out.display()
    );
    Ok(())
}
