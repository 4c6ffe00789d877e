//! The host's memory, as Linux reports it in /proc: what is available to a new allocation, and
//! what this process holds.

/// `MemAvailable` of `/proc/meminfo`, in bytes.
pub fn available() -> Option<u64> {
    kilobytes("/proc/meminfo", "MemAvailable:").map(|kb| kb * 1024)
}

/// This process's resident bytes (`VmRSS` of `/proc/self/status`).
pub fn resident() -> Option<u64> {
    kilobytes("/proc/self/status", "VmRSS:").map(|kb| kb * 1024)
}

/// The kB figure of the line starting with `key` in a /proc file.
fn kilobytes(path: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn linux_reports_both() {
        assert!(super::available().unwrap() > 0);
        assert!(super::resident().unwrap() > 0);
    }
}
