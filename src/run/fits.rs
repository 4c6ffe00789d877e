//! Whether a run's device-resident pretraining set fits where it goes, checked before any work:
//! otherwise the upload fails after hours of generation.

use crate::config::Config;
use crate::runtime::{Client, Device};
use anyhow::{bail, Result};

/// Refuses a run whose `pretrain.device_frames` (the exported capacity, allocated whole) exceeds
/// what the device may allocate: a CUDA client's limit, or on the CPU the host's available memory.
pub fn check_device_frames(config: &Config, client: &Client) -> Result<()> {
    let Some(frames) = config.pretrain.as_ref().and_then(|p| p.device_frames) else {
        return Ok(());
    };
    let bytes = device_frame_bytes(config);
    let room = match client.device {
        Device::Cpu => crate::host_memory::available().map(|b| (b, "the host's available memory")),
        _ => client.memory_limit().map(|b| {
            (
                b,
                "the GPU's share for this process (IDX_GPU_MEMORY_FRACTION)",
            )
        }),
    };
    match refusal(bytes, room) {
        Some(why) => bail!(
            "pretrain.device_frames of {}: {frames} frames of {px}x{px} px take {why}: set \
             `--set pretrain.device_frames=null` to sample on the host, run fewer workers on this \
             node, or choose a device with more memory",
            config.path.display(),
            px = config.env.image_size
        ),
        None => Ok(()),
    }
}

/// Refuses `workers` runs at once on the CPU whose device-resident pretraining sets together
/// exceed the host's available memory (on CUDA each worker has a GPU of its own, which each run
/// checks for itself).
pub fn check_workers_device_frames(
    configs: &[&Config],
    device: Device,
    workers: usize,
) -> Result<()> {
    let each = configs
        .iter()
        .map(|c| device_frame_bytes(c))
        .max()
        .unwrap_or(0);
    if device != Device::Cpu || workers < 2 || each == 0 {
        return Ok(());
    }
    let Some(available) = crate::host_memory::available() else {
        return Ok(());
    };
    let total = workers as u64 * each;
    if total <= available {
        return Ok(());
    }
    bail!(
        "{workers} runs at once would each hold {:.2} GB of device-resident pretraining frames in \
         this CPU's memory, {:.1} GB in all, more than the host's available memory, {:.1} GB: run \
         `--workers {}`, or `--set pretrain.device_frames=null` to sample on the host",
        each as f64 / 1e9,
        total as f64 / 1e9,
        available as f64 / 1e9,
        (available / each).max(1)
    )
}

/// Bytes of a config's device-resident pretraining set, 0 where it has none.
fn device_frame_bytes(config: &Config) -> u64 {
    config
        .pretrain
        .as_ref()
        .and_then(|p| p.device_frames)
        .map_or(0, |rows| {
            rows as u64 * (config.env.image_size as u64).pow(2) * 3
        })
}

/// Why `bytes` of frames do not fit `room` (its bytes and what it is), or None where they do or
/// the room is unknown.
fn refusal(bytes: u64, room: Option<(u64, &str)>) -> Option<String> {
    let (room, what) = room?;
    (bytes > room).then(|| {
        format!(
            "{:.1} GB, more than {what}, {:.1} GB",
            bytes as f64 / 1e9,
            room as f64 / 1e9
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_beyond_the_room_are_refused_with_both_sizes() {
        let pick_place = 251_000u64 * 120 * 120 * 3;
        let why = refusal(pick_place, Some((8_000_000_000, "the GPU's share"))).unwrap();
        assert_eq!(why, "10.8 GB, more than the GPU's share, 8.0 GB");
        assert_eq!(
            refusal(pick_place, Some((60_000_000_000, "a large GPU"))),
            None
        );
        assert_eq!(refusal(pick_place, None), None);
    }
}
