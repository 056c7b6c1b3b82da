//! What the operating system says about this process and machine: the
//! memory a run may use, and the resident set (Linux `/proc`). A base
//! module: every stage may ask it, it asks nobody.

/// The memory a run may plan for: 75% of `MemTotal` from `/proc/meminfo`,
/// or less when the process's address space is limited (`ulimit -v`).
pub fn default_memory_limit() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb = proc_kb(&info, "MemTotal:")?;
    let machine = kb * 1024 / 4 * 3;
    let limits = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
    Some(match address_space_limit(&limits) {
        Some(bytes) => machine.min(bytes / 4 * 3),
        None => machine,
    })
}

/// The limit of [`default_memory_limit`] when `need` bytes exceed it
/// (for an error that names both); None when they fit or it is unknown.
pub fn exceeds_memory_limit(need: u64) -> Option<u64> {
    default_memory_limit().filter(|&limit| need > limit)
}

/// The soft `Max address space` of `/proc/self/limits`, in bytes; None
/// when unlimited or absent.
fn address_space_limit(limits: &str) -> Option<u64> {
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    line["Max address space".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn proc_kb(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Resident set now and its peak (`VmRSS`, `VmHWM`) in bytes.
pub fn rss() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    (
        proc_kb(&s, "VmRSS:").unwrap_or(0) * 1024,
        proc_kb(&s, "VmHWM:").unwrap_or(0) * 1024,
    )
}

/// Resets `VmHWM` to the current RSS (Linux >= 4.0); false if refused.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", b"5").is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn address_space_limit_is_read_in_bytes() {
        let limits = "Max stack size            8388608              unlimited            bytes\n\
                      Max address space         8192000000           unlimited            bytes\n";
        assert_eq!(address_space_limit(limits), Some(8_192_000_000));
        let unlimited =
            "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_limit(unlimited), None);
    }

    #[test]
    fn proc_fields_are_read_in_kilobytes() {
        let text = "MemTotal:       24576000 kB\nVmRSS:\t  1234 kB\n";
        assert_eq!(proc_kb(text, "MemTotal:"), Some(24_576_000));
        assert_eq!(proc_kb(text, "VmRSS:"), Some(1234));
        assert_eq!(proc_kb(text, "VmHWM:"), None);
    }
}
