//! Free space on the file system that holds a path, and what a write that ran out of it says.

use std::path::{Path, PathBuf};

/// The nearest existing ancestor of `path` (itself if it exists): a run's directory may not exist
/// yet.
pub fn existing_ancestor(path: &Path) -> PathBuf {
    let mut dir = path.to_path_buf();
    while !dir.exists() {
        dir = match dir.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent.to_path_buf(),
            _ => PathBuf::from("."),
        };
    }
    dir
}

/// Bytes an unprivileged writer may still use on the file system of `path` (or of its nearest
/// existing ancestor).
pub fn free_bytes(path: &Path) -> std::io::Result<u64> {
    let dir = existing_ancestor(path);
    let c_path = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())?;
    // SAFETY: statvfs fills the struct for a valid, NUL-terminated path.
    let mut stats: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c_path.as_ptr(), &mut stats) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(stats.f_bavail as u64 * stats.f_frsize as u64)
}

/// Whether `error` is a full disk or an exhausted quota.
pub fn is_full(error: &std::io::Error) -> bool {
    matches!(
        error.raw_os_error(),
        Some(libc::ENOSPC) | Some(libc::EDQUOT)
    )
}

/// For a write of `path` that failed because its file system is full: the free space left there,
/// and what to do.
pub fn full_disk_hint(path: &Path) -> String {
    let dir = existing_ancestor(path.parent().unwrap_or(Path::new(".")));
    let free = free_bytes(&dir).map_or("unknown".into(), |b| format!("{b} bytes"));
    format!(
        "the file system of {} is full ({free} free): free space or choose another directory, \
         then rerun (a stage resumes from its last whole checkpoint)",
        dir.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_not_yet_made_is_measured_at_its_ancestor() {
        let free = free_bytes(Path::new("runs/not/there/yet")).unwrap();
        assert!(free > 0);
        assert!(is_full(&std::io::Error::from_raw_os_error(libc::ENOSPC)));
        assert!(!is_full(&std::io::Error::from_raw_os_error(libc::EACCES)));
        assert!(full_disk_hint(Path::new("/dev/full")).contains("/dev"));
    }
}
