//! The persistent cache of compiled executables, shared by every idx process on the machine.
//!
//! Compiling an exported graph takes seconds (more at 120 px and for the ResNet), and every
//! `idx` process used to pay it again. PJRT can serialize a compiled executable and load it back
//! without the compiler, so each one is kept under `$IDX_CACHE` (default `~/.cache/idx`):
//!
//! ```text
//! <cache>/executables/<key>.pjrt    magic, key, payload length, sha256 of payload, payload
//! ```
//! The key hashes everything that decides the compiled program: the StableHLO bytes, the compile
//! options, the plugin (file size and modification time, C API version, platform name and
//! version), the device (`cpu` or `cuda`, and the kind the plugin reports, such as the GPU's
//! model) and the host CPU (its model and feature flags, which XLA's CPU code is compiled for). So
//! a cache directory on a home shared by nodes of different hardware keeps one entry per kind of
//! node, and none loads code built for another. Entries are written atomically, so concurrent processes at worst
//! compile the same graph twice. An entry that fails any check (truncated, foreign, corrupt, or
//! refused by the plugin) is never trusted: the graph is compiled and the entry replaced.
//! `IDX_CACHE=off` turns the cache off.

use crate::atomic_file::{hex, write_atomic_shared};
use crate::runtime::{Client, Executable};
use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Bumped whenever the entry layout or the key's contents change.
const MAGIC: &[u8; 8] = b"IDXPJRT2";
const ENTRIES: &str = "executables";
const EXTENSION: &str = "pjrt";
/// Magic, key (32 bytes), payload length (u64 LE), payload sha256 (32 bytes).
const HEADER_LEN: usize = 8 + 32 + 8 + 32;

/// How an executable was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Origin {
    /// Loaded from a valid cache entry.
    Cached,
    /// Compiled, with no entry present (or the cache off).
    Compiled,
    /// Compiled because the entry failed a check; the entry was replaced.
    Replaced,
}

/// Where entries live; `None` when the cache is off.
#[derive(Clone, Debug)]
pub struct CompileCache {
    dir: Option<PathBuf>,
}

/// Size of the cache on disk.
#[derive(Debug, Default)]
pub struct CacheUsage {
    pub entries: usize,
    pub bytes: u64,
}

impl CompileCache {
    /// `$IDX_CACHE` (`off` disables it), else `$XDG_CACHE_HOME/idx`, else `~/.cache/idx`.
    pub fn from_env() -> CompileCache {
        let dir = match std::env::var_os("IDX_CACHE") {
            Some(value) if value == "off" => None,
            Some(value) if !value.is_empty() => Some(PathBuf::from(value)),
            _ => std::env::var_os("XDG_CACHE_HOME")
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
                .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
                .map(|base| base.join("idx")),
        };
        CompileCache { dir }
    }

    pub fn at(dir: impl Into<PathBuf>) -> CompileCache {
        CompileCache {
            dir: Some(dir.into()),
        }
    }

    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The executable for `module` on `client`: loaded from the cache when a valid entry exists,
    /// otherwise compiled and stored.
    pub fn compile(
        &self,
        client: &Client,
        module: &[u8],
        name: &str,
        options: Option<&[u8]>,
    ) -> Result<(Executable, Origin)> {
        let Some(dir) = &self.dir else {
            return Ok((client.compile(module, name, options)?, Origin::Compiled));
        };
        let key = entry_key(client, module, options)?;
        let path = dir.join(ENTRIES).join(format!("{}.{EXTENSION}", hex(&key)));
        let mut origin = Origin::Compiled;
        if let Ok(bytes) = std::fs::read(&path) {
            match read_entry(&bytes, &key).map(|payload| client.deserialize(payload, name)) {
                Some(Ok(executable)) => return Ok((executable, Origin::Cached)),
                Some(Err(_)) | None => origin = Origin::Replaced,
            }
        }
        let executable = client.compile(module, name, options)?;
        // A plugin that cannot serialize still runs, and so does a process that cannot keep the
        // entry (a full disk, a read-only cache): it only loses the warm start.
        if let Ok(payload) = executable.serialize() {
            if let Err(e) = store_entry(&path, &key, &payload) {
                eprintln!(
                    "warning: compile cache entry {} not kept ({e:#}); the graph runs compiled",
                    path.display()
                );
            }
        }
        Ok((executable, origin))
    }

    /// Where the cache is, or that it is off.
    pub fn location(&self) -> String {
        match &self.dir {
            Some(dir) => dir.display().to_string(),
            None => "cache off: IDX_CACHE=off".into(),
        }
    }

    /// `<location>: <entries> executables, <size> MB`, as `idx cache` and `idx doctor` print it.
    pub fn describe(&self) -> Result<String> {
        let usage = self.usage()?;
        Ok(format!(
            "{}: {} executables, {:.1} MB",
            self.location(),
            usage.entries,
            usage.bytes as f64 / 1e6
        ))
    }

    pub fn usage(&self) -> Result<CacheUsage> {
        let mut usage = CacheUsage::default();
        for path in self.entry_paths()? {
            usage.entries += 1;
            usage.bytes += std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        }
        Ok(usage)
    }

    /// Removes every entry; returns how many there were.
    pub fn clear(&self) -> Result<usize> {
        let paths = self.entry_paths()?;
        for path in &paths {
            std::fs::remove_file(path).with_context(|| format!("removing {}", path.display()))?;
        }
        Ok(paths.len())
    }

    pub(crate) fn entry_paths(&self) -> Result<Vec<PathBuf>> {
        let Some(dir) = &self.dir else {
            return Ok(Vec::new());
        };
        let entries = dir.join(ENTRIES);
        let listing = match std::fs::read_dir(&entries) {
            Ok(listing) => listing,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e).with_context(|| format!("listing {}", entries.display())),
        };
        Ok(listing
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == EXTENSION))
            .collect())
    }
}

/// What decides a compiled program besides the program itself: the plugin and the hardware.
#[derive(Clone, Debug)]
struct Target {
    /// The plugin file's size and modification time.
    plugin_file: String,
    api_version: String,
    platform: String,
    platform_version: String,
    device: &'static str,
    device_kind: String,
    /// The device description's attributes (a GPU's compute capability and core count).
    device_attributes: String,
    host_cpu: String,
}

impl Target {
    fn of(client: &Client) -> Result<Target> {
        let plugin = client.plugin();
        let file = std::fs::metadata(&plugin.path)
            .with_context(|| format!("reading {}", plugin.path.display()))?;
        let modified = file
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        let (platform, platform_version) = client.platform()?;
        Ok(Target {
            plugin_file: format!("{}:{modified}", file.len()),
            api_version: format!("{}.{}", plugin.version.0, plugin.version.1),
            platform,
            platform_version,
            device: client.device.name(),
            device_kind: client.device_kind()?,
            device_attributes: client.device_attributes()?.join(", "),
            host_cpu: host_cpu(),
        })
    }
}

/// sha256 over everything that decides the compiled program.
fn entry_key(client: &Client, module: &[u8], options: Option<&[u8]>) -> Result<[u8; 32]> {
    Ok(key_for(&Target::of(client)?, module, options))
}

fn key_for(target: &Target, module: &[u8], options: Option<&[u8]>) -> [u8; 32] {
    let mut digest = Sha256::new();
    let mut field = |bytes: &[u8]| {
        digest.update((bytes.len() as u64).to_le_bytes());
        digest.update(bytes);
    };
    field(MAGIC);
    field(module);
    field(options.unwrap_or_default());
    field(target.plugin_file.as_bytes());
    field(target.api_version.as_bytes());
    field(target.platform.as_bytes());
    field(target.platform_version.as_bytes());
    field(target.device.as_bytes());
    field(target.device_kind.as_bytes());
    field(target.device_attributes.as_bytes());
    field(target.host_cpu.as_bytes());
    digest.finalize().into()
}

/// The host CPU's model name and feature flags, as the kernel lists them for its first processor
/// (`/proc/cpuinfo`; empty where there is none, as off Linux).
pub fn host_cpu() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let first = info.split("\n\n").next().unwrap_or_default();
    (first.lines())
        .filter(|line| {
            let key = line.split(':').next().unwrap_or_default().trim();
            matches!(
                key,
                "vendor_id" | "model name" | "flags" | "Features" | "CPU part"
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The payload of a whole entry written for `key`, or None if any check fails.
pub(crate) fn read_entry<'a>(bytes: &'a [u8], key: &[u8; 32]) -> Option<&'a [u8]> {
    let header = bytes.get(..HEADER_LEN)?;
    let payload = &bytes[HEADER_LEN..];
    let length = u64::from_le_bytes(header[40..48].try_into().ok()?);
    let checksum: [u8; 32] = Sha256::digest(payload).into();
    let valid = &header[..8] == MAGIC
        && &header[8..40] == key
        && length == payload.len() as u64
        && header[48..80] == checksum;
    valid.then_some(payload)
}

fn store_entry(path: &Path, key: &[u8; 32], payload: &[u8]) -> Result<()> {
    std::fs::create_dir_all(path.parent().expect("entries have a directory"))?;
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(key);
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&Sha256::digest(payload));
    bytes.extend_from_slice(payload);
    write_atomic_shared(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(key: &[u8; 32], payload: &[u8]) -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.pjrt");
        store_entry(&path, key, payload).unwrap();
        std::fs::read(path).unwrap()
    }

    #[test]
    fn other_hardware_gets_another_key() {
        let h100 = Target {
            plugin_file: "1000:1".into(),
            api_version: "0.81".into(),
            platform: "cuda".into(),
            platform_version: "12.8".into(),
            device: "cuda",
            device_kind: "NVIDIA H100 80GB HBM3".into(),
            device_attributes: "compute_capability=9.0, core_count=132".into(),
            host_cpu: "model name: Intel Xeon Platinum 8480+\nflags: avx512f".into(),
        };
        let module = b"module";
        let key = key_for(&h100, module, None);
        assert_eq!(key, key_for(&h100.clone(), module, None));
        let a100 = Target {
            device_kind: "NVIDIA A100-SXM4-80GB".into(),
            ..h100.clone()
        };
        assert_ne!(key, key_for(&a100, module, None));
        let older_cpu = Target {
            host_cpu: "model name: Intel Xeon Gold 6130\nflags: avx2".into(),
            ..h100.clone()
        };
        assert_ne!(key, key_for(&older_cpu, module, None));
        // The same kind's text at another compute capability.
        let other_capability = Target {
            device_attributes: "compute_capability=8.0, core_count=132".into(),
            ..h100.clone()
        };
        assert_ne!(key, key_for(&other_capability, module, None));
        // An entry stored under one key is refused under the other.
        let stored = entry(&key, b"compiled program");
        assert_eq!(read_entry(&stored, &key_for(&a100, module, None)), None);
    }

    #[test]
    fn the_host_cpu_is_named_with_its_features() {
        let cpu = host_cpu();
        if cfg!(target_os = "linux") {
            assert!(cpu.contains("flags") || cpu.contains("Features"), "{cpu}");
            assert!(!cpu.contains("processor\t"), "{cpu}");
        }
    }

    #[test]
    fn a_whole_entry_reads_back() {
        let key = [7u8; 32];
        let bytes = entry(&key, b"compiled program");
        assert_eq!(read_entry(&bytes, &key), Some(&b"compiled program"[..]));
    }

    #[test]
    fn damaged_or_foreign_entries_are_refused() {
        let key = [7u8; 32];
        let bytes = entry(&key, b"compiled program");
        assert_eq!(read_entry(&bytes, &[8u8; 32]), None, "another key's entry");
        assert_eq!(
            read_entry(&bytes[..bytes.len() - 1], &key),
            None,
            "truncated"
        );
        assert_eq!(read_entry(&bytes[..20], &key), None, "header cut short");
        let mut flipped = bytes.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert_eq!(read_entry(&flipped, &key), None, "payload bit flip");
        let mut magic = bytes;
        magic[0] = b'X';
        assert_eq!(read_entry(&magic, &key), None, "older layout");
    }
}
