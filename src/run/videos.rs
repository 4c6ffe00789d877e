//! The evaluation's rollout videos: for each finetuned policy, its first `eval.videos` successful
//! and first `eval.videos` failed rollouts among those recorded, as H.264 MP4 files in
//! `<head>/videos/` (src/video.rs), named by task, context, seed, episode and outcome, and listed
//! in eval.json and summary.json.
//!
//! The frames are the camera frames the pixel policies see (a States policy's rollouts are
//! shown through the same camera). A group of rollouts records at most 2 ×
//! `eval.videos` of each head's environments, and fewer where their frames would pass
//! [`FRAME_BUDGET`], so that long, large-framed rollouts (the kitchen's 281 steps at 120 px) stay
//! within memory. The videos are encoded together, through one ffmpeg process per chunk of heads
//! (or per [`FRAME_BUDGET`] of frames).

use super::evaluate::{Recorder, Rollout};
use anyhow::Result;
use std::path::PathBuf;

/// The most bytes of frames one group of rollouts keeps.
pub const FRAME_BUDGET: usize = 256 << 20;

/// One head's part: where its videos go, how many of each outcome it wants, its starts.
pub struct HeadVideos<'a> {
    pub dir: PathBuf,
    pub per_outcome: usize,
    pub starts: &'a [(u64, Vec<f64>)],
}

pub struct Videos<'a> {
    heads: Vec<HeadVideos<'a>>,
    task: String,
    /// Environments per head in a group, and the group's rollouts per head that are recorded.
    envs_per_head: usize,
    recorded_per_group: usize,
    frame_size: usize,
    /// Per head: the names taken, successes then failures.
    written: Vec<[Vec<String>; 2]>,
    /// Videos taken but not yet encoded, and their frames' bytes.
    pending: Vec<(PathBuf, Vec<Vec<u8>>)>,
    pending_bytes: usize,
}

impl<'a> Videos<'a> {
    /// Videos for a chunk's heads, rolled out `envs_per_head` at a time for up to `max_steps`
    /// steps on frames of `frame_size` × `frame_size` pixels. Clears any videos an interrupted
    /// evaluation left.
    pub fn new(
        heads: Vec<HeadVideos<'a>>,
        task: &str,
        envs_per_head: usize,
        max_steps: usize,
        frame_size: usize,
    ) -> Result<Videos<'a>> {
        // Run::open has checked for ffmpeg where a run wants videos.
        let most = heads.iter().map(|h| h.per_outcome).max().unwrap_or(0);
        for head in &heads {
            let dir = head.dir.join("videos");
            if dir.exists() {
                std::fs::remove_dir_all(&dir)?;
            }
        }
        let per_rollout = (max_steps + 1) * frame_size * frame_size * 3;
        let affordable = FRAME_BUDGET / (per_rollout * heads.len()).max(1);
        Ok(Videos {
            written: vec![[Vec::new(), Vec::new()]; heads.len()],
            heads,
            task: task.to_string(),
            envs_per_head,
            recorded_per_group: (2 * most).min(envs_per_head).min(affordable.max(1)),
            frame_size,
            pending: Vec::new(),
            pending_bytes: 0,
        })
    }

    /// Encodes the videos taken so far, all through one ffmpeg process.
    fn flush(&mut self) -> Result<()> {
        let size = self.frame_size;
        crate::video::write_mp4s(&self.pending, size, size)?;
        self.pending.clear();
        self.pending_bytes = 0;
        Ok(())
    }

    /// Writes the videos, and returns the names each head's were written under, relative to its
    /// directory.
    pub fn finish(mut self) -> Result<Vec<Vec<String>>> {
        self.flush()?;
        let relative = |name: &String| format!("videos/{name}");
        Ok((self.written.into_iter())
            .map(|[ok, failed]| ok.iter().chain(&failed).map(relative).collect())
            .collect())
    }

    /// The head, its episode and its place in the group of a start index (see `evaluate`), or
    /// `None` for a padded start.
    fn locate(&self, index: usize) -> Option<(usize, usize, usize)> {
        let k = self.envs_per_head;
        let group = index / (k * self.heads.len());
        let within = index % (k * self.heads.len());
        let (head, place) = (within / k, within % k);
        let episode = group * k + place;
        (episode < self.heads[head].starts.len()).then_some((head, episode, place))
    }
}

impl Recorder for Videos<'_> {
    fn wants(&self, index: usize) -> bool {
        let Some((head, _, place)) = self.locate(index) else {
            return false;
        };
        let want = self.heads[head].per_outcome;
        let [ok, failed] = &self.written[head];
        place < self.recorded_per_group && (ok.len() < want || failed.len() < want)
    }

    fn finished(&mut self, index: usize, rollout: &Rollout, frames: Vec<Vec<u8>>) -> Result<()> {
        let Some((head, episode, _)) = self.locate(index) else {
            return Ok(());
        };
        let part = &self.heads[head];
        let list = &mut self.written[head][usize::from(!rollout.success)];
        if list.len() >= part.per_outcome {
            return Ok(());
        }
        let context = &part.starts[episode].1;
        let name =
            crate::video::video_name(&self.task, context, rollout.seed, episode, rollout.success);
        list.push(name.clone());
        self.pending_bytes += frames.iter().map(Vec::len).sum::<usize>();
        self.pending
            .push((part.dir.join("videos").join(name), frames));
        if self.pending_bytes > FRAME_BUDGET {
            self.flush()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_map_to_heads_and_padding_is_left_out() {
        let starts: Vec<(u64, Vec<f64>)> = (0..5).map(|s| (s, vec![])).collect();
        let head = |dir: &str| HeadVideos {
            dir: dir.into(),
            per_outcome: 0,
            starts: &starts,
        };
        // Two heads, three environments each: groups of six starts, the second group padded.
        let videos = Videos {
            heads: vec![head("a"), head("b")],
            task: "t".into(),
            envs_per_head: 3,
            recorded_per_group: 1,
            frame_size: 2,
            written: vec![Default::default(), Default::default()],
            pending: Vec::new(),
            pending_bytes: 0,
        };
        assert_eq!(videos.locate(0), Some((0, 0, 0)));
        assert_eq!(videos.locate(4), Some((1, 1, 1)));
        assert_eq!(videos.locate(7), Some((0, 4, 1)));
        assert_eq!(videos.locate(8), None);
        assert_eq!(videos.locate(10), Some((1, 4, 1)));
    }
}
