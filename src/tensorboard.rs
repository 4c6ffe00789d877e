//! TensorBoard event files: scalars beside a stage's CSV logs, so that `tensorboard --logdir
//! runs/` shows every stage of a sweep, one TensorBoard run per directory.
//!
//! The file is TensorFlow's record format: each record is its length (u64, little-endian), the
//! masked CRC-32C of those 8 bytes, the bytes of a protobuf `Event`, and their masked CRC-32C. The
//! messages are the few fields of tensorflow/core/util/event.proto and summary.proto that scalars
//! use, encoded by prost. One file per directory (`events.out.tfevents.idx`): TensorBoard polls
//! only a directory's last event file for new data, so train and validation scalars share it.

use anyhow::{bail, Context, Result};
use prost::Message;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The event file of a directory.
pub const FILE_NAME: &str = "events.out.tfevents.idx";

/// tensorflow.Event: the fields scalars use.
#[derive(Clone, PartialEq, Message)]
pub struct Event {
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    #[prost(int64, tag = "2")]
    pub step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    pub what: Option<What>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum What {
    /// The first record of every file: "brain.Event:2".
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

/// tensorflow.Summary.
#[derive(Clone, PartialEq, Message)]
pub struct Summary {
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<Value>,
}

/// tensorflow.Summary.Value with a scalar: `simple_value` is a member of a oneof, so it is
/// written even when it is 0.
#[derive(Clone, PartialEq, Message)]
pub struct Value {
    #[prost(string, tag = "1")]
    pub tag: String,
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
}

/// One scalar as read back: tag, step, value, wall time.
#[derive(Clone, Debug, PartialEq)]
pub struct Scalar {
    pub tag: String,
    pub step: i64,
    pub value: f32,
    pub wall_time: f64,
}

fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    (crc.rotate_right(15)).wrapping_add(0xa282_ead8)
}

fn record(event: &Event) -> Vec<u8> {
    let data = event.encode_to_vec();
    let length = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&length);
    out.extend_from_slice(&masked_crc(&length).to_le_bytes());
    out.extend_from_slice(&data);
    out.extend_from_slice(&masked_crc(&data).to_le_bytes());
    out
}

fn header(wall_time: f64) -> Event {
    Event {
        wall_time,
        step: 0,
        what: Some(What::FileVersion("brain.Event:2".into())),
    }
}

fn scalars_event(step: u64, wall_time: f64, scalars: &[(String, f32)]) -> Event {
    Event {
        wall_time,
        step: step as i64,
        what: Some(What::Summary(Summary {
            value: scalars
                .iter()
                .map(|(tag, v)| Value {
                    tag: tag.clone(),
                    simple_value: Some(*v),
                })
                .collect(),
        })),
    }
}

pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Every event of `path`. A last record cut short (a kill while writing) ends the file; a record
/// whose checksum does not match is an error.
pub fn read_events(path: &Path) -> Result<Vec<Event>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(parse_records(&bytes, path)?.0)
}

/// The events of a file's `bytes`, and how many bytes their whole records take.
fn parse_records(bytes: &[u8], path: &Path) -> Result<(Vec<Event>, usize)> {
    let mut events = Vec::new();
    let mut at = 0usize;
    while bytes.len() - at >= 12 {
        let length_bytes = &bytes[at..at + 8];
        let stored = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
        if masked_crc(length_bytes) != stored {
            bail!(
                "{}: a record's length at byte {at} fails its checksum",
                path.display()
            );
        }
        let length = u64::from_le_bytes(length_bytes.try_into().unwrap());
        let Some(end) = usize::try_from(length)
            .ok()
            .and_then(|n| (at + 12).checked_add(n))
            .filter(|end| end + 4 <= bytes.len())
        else {
            break;
        };
        let data = &bytes[at + 12..end];
        let stored = u32::from_le_bytes(bytes[end..end + 4].try_into().unwrap());
        if masked_crc(data) != stored {
            bail!(
                "{}: the record at byte {at} fails its checksum",
                path.display()
            );
        }
        events.push(
            Event::decode(data)
                .with_context(|| format!("{}: the record at byte {at}", path.display()))?,
        );
        at = end + 4;
    }
    Ok((events, at))
}

/// Every scalar of `path`, in file order.
pub fn read_scalars(path: &Path) -> Result<Vec<Scalar>> {
    let mut out = Vec::new();
    for event in read_events(path)? {
        if let Some(What::Summary(summary)) = event.what {
            for value in summary.value {
                if let Some(v) = value.simple_value {
                    out.push(Scalar {
                        tag: value.tag,
                        step: event.step,
                        value: v,
                        wall_time: event.wall_time,
                    });
                }
            }
        }
    }
    Ok(out)
}

/// An event file open for appending.
pub struct EventLog {
    path: PathBuf,
    file: std::fs::File,
}

impl EventLog {
    /// The event file of `dir`, rewritten to hold `kept` (tag, step, value) scalars: those the
    /// directory's CSV logs kept on resume, or none. Wall times come from the old file where it
    /// has the same scalar; a file that cannot be read is replaced (it holds only copies of the
    /// CSV logs).
    pub fn open(dir: &Path, kept: &[(String, u64, f32)]) -> Result<EventLog> {
        let path = dir.join(FILE_NAME);
        let old: Vec<Scalar> = match path.exists() && !kept.is_empty() {
            true => read_scalars(&path).unwrap_or_else(|e| {
                eprintln!("warning: {e:#}; rewriting it from the CSV logs");
                Vec::new()
            }),
            false => Vec::new(),
        };
        let now = now();
        let mut bytes = record(&header(old.first().map_or(now, |s| s.wall_time)));
        // One event per step, its scalars in the order given.
        let mut steps: Vec<u64> = kept.iter().map(|(_, step, _)| *step).collect();
        steps.sort_unstable();
        steps.dedup();
        for step in steps {
            let scalars: Vec<(String, f32)> = kept
                .iter()
                .filter(|(_, s, _)| *s == step)
                .map(|(tag, _, v)| (tag.clone(), *v))
                .collect();
            let wall_time = old
                .iter()
                .find(|s| s.step == step as i64 && scalars.iter().any(|(t, _)| *t == s.tag))
                .map_or(now, |s| s.wall_time);
            bytes.extend(record(&scalars_event(step, wall_time, &scalars)));
        }
        crate::atomic_file::write_atomic(&path, &bytes)?;
        Self::append_to(&path)
    }

    /// The event file of `dir` open for appending, without the scalars whose tags start with
    /// `prefix` (what an earlier, interrupted writer of them left). A file that holds none is
    /// appended to as it is, so that a TensorBoard following it sees what comes next; one that
    /// holds some, or ends in a record a kill left torn, is rewritten without them first. A new
    /// file where there is none. `None`, with a warning, where the file fails its checksums: it
    /// holds only copies of the CSV logs, and is left as it is.
    pub fn replacing(dir: &Path, prefix: &str) -> Result<Option<EventLog>> {
        let path = dir.join(FILE_NAME);
        let Ok(bytes) = std::fs::read(&path) else {
            crate::atomic_file::write_atomic(&path, &record(&header(now())))?;
            return Self::append_to(&path).map(Some);
        };
        let (events, whole) = match parse_records(&bytes, &path) {
            Ok(parsed) => parsed,
            Err(e) => {
                eprintln!("warning: {e:#}; nothing more is added to it");
                return Ok(None);
            }
        };
        let stale = |v: &Value| v.tag.starts_with(prefix);
        let holds_stale = events.iter().any(|e| match &e.what {
            Some(What::Summary(summary)) => summary.value.iter().any(stale),
            _ => false,
        });
        if holds_stale || whole < bytes.len() {
            let mut kept = Vec::with_capacity(bytes.len());
            for mut event in events {
                if let Some(What::Summary(summary)) = &mut event.what {
                    summary.value.retain(|v| !stale(v));
                    if summary.value.is_empty() {
                        continue;
                    }
                }
                kept.extend(record(&event));
            }
            crate::atomic_file::write_atomic(&path, &kept)?;
        }
        Self::append_to(&path).map(Some)
    }

    fn append_to(path: &Path) -> Result<EventLog> {
        Ok(EventLog {
            path: path.to_path_buf(),
            file: crate::atomic_file::open_append(path)?,
        })
    }

    /// Appends the scalars of one step, stamped now.
    pub fn scalars(&mut self, step: u64, scalars: &[(String, f32)]) -> Result<()> {
        self.file
            .write_all(&record(&scalars_event(step, now(), scalars)))
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_record_checksums_are_tensorflows() {
        // CRC-32C's check value (RFC 3720), then the framing's length.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        let framed = record(&header(1.5));
        let length = u64::from_le_bytes(framed[..8].try_into().unwrap()) as usize;
        assert_eq!(framed.len(), 16 + length);
    }

    #[test]
    fn scalars_round_trip_and_resume_keeps_wall_times() {
        let tmp = tempfile::tempdir().unwrap();
        let mut log = EventLog::open(tmp.path(), &[]).unwrap();
        log.scalars(1, &[("train/loss".into(), 0.0), ("train/lr".into(), 0.1)])
            .unwrap();
        log.scalars(10, &[("train/loss".into(), 2.5)]).unwrap();
        drop(log);
        let path = tmp.path().join(FILE_NAME);
        let first = read_scalars(&path).unwrap();
        assert_eq!(first.len(), 3);
        assert_eq!((first[0].tag.as_str(), first[0].value), ("train/loss", 0.0));
        // A kill in the middle of a record: the cut record is dropped.
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.extend_from_slice(&record(&scalars_event(20, 0.0, &[("x".into(), 1.0)]))[..9]);
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read_scalars(&path).unwrap(), first);
        let kept = [
            ("train/loss".to_string(), 1, 0.0),
            ("train/lr".into(), 1, 0.1),
        ];
        drop(EventLog::open(tmp.path(), &kept).unwrap());
        assert_eq!(read_scalars(&path).unwrap(), first[..2]);
        // An evaluation's scalars are appended as they are, and replace an earlier one's.
        let eval = [("eval/rate".to_string(), 0.5)];
        let before = std::fs::read(&path).unwrap();
        EventLog::replacing(tmp.path(), "eval/")
            .unwrap()
            .unwrap()
            .scalars(2, &eval)
            .unwrap();
        assert!(std::fs::read(&path).unwrap().starts_with(&before));
        EventLog::replacing(tmp.path(), "eval/")
            .unwrap()
            .unwrap()
            .scalars(2, &eval)
            .unwrap();
        let tags: Vec<String> = read_scalars(&path)
            .unwrap()
            .into_iter()
            .map(|s| s.tag)
            .collect();
        assert_eq!(tags, ["train/loss", "train/lr", "eval/rate"]);
        // A flipped byte is an error that names the file.
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 6;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let err = format!("{:#}", read_scalars(&path).unwrap_err());
        assert!(err.contains(FILE_NAME), "{err}");
    }
}
