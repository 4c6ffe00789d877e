//! Whether a run's device-resident pretraining set fits where it goes, checked before any work:
//! otherwise the upload fails after hours of generation.

use crate::config::Config;
use crate::runtime::{Client, Device};
use anyhow::{bail, Result};

/// Refuses a run whose device-resident pretraining set exceeds what the device may allocate: on
/// a GPU the exported capacity against the client's limit, on the CPU the set's frames against
/// the host's available memory.
pub fn check_device_frames(config: &Config, client: &Client) -> Result<()> {
    let Some(frames) = config.pretrain.as_ref().and_then(|p| p.device_frames) else {
        return Ok(());
    };
    let bytes = device_frame_bytes(config, client.device)?;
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
            "pretrain.device_frames of {}: the device-resident set of up to {frames} frames of \
             {px}x{px} px takes {why}: set \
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
    let mut each = 0;
    for config in configs {
        each = each.max(device_frame_bytes(config, device)?);
    }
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

/// Bytes a config's device-resident pretraining set takes on `device`, 0 where it has none: a GPU
/// allocates the gather's whole capacity; the CPU uses the upload's pages in place, whose padding
/// costs nothing, so there it is the frames the pretraining set will hold, at most the capacity.
fn device_frame_bytes(config: &Config, device: Device) -> Result<u64> {
    let Some(rows) = config.pretrain.as_ref().and_then(|p| p.device_frames) else {
        return Ok(0);
    };
    let frame = (config.env.image_size as u64).pow(2) * 3;
    let mut rows = rows as u64;
    if let (Device::Cpu, Some(data)) = (device, &config.data) {
        let steps = crate::envs::setup(&config.env, (&config.render).into())?.max_steps as u64;
        let episodes = data.max_episodes.map_or(data.pretrain_episodes, |cap| {
            cap.min(data.pretrain_episodes)
        });
        rows = rows.min(episodes as u64 * (steps + 1));
    }
    Ok(rows * frame)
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
