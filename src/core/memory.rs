//! How many bytes this process may still allocate: Linux's `MemAvailable`, what a cgroup v2
//! limit leaves (a container's or a farm's, which meminfo does not show), and what an
//! address-space limit (`ulimit -v`) leaves of the process's own mappings, whichever is least.
//! Loaders and the film check sizes taken from files or the command line against it before
//! allocating, so that an impossible allocation is an error, not an abort.

/// Bytes available from the texts of `/proc/meminfo`, the cgroup's `memory.max` and
/// `memory.current` ("max" is no limit), `/proc/self/limits` and `/proc/self/status`: the least
/// of the figures that can be read, `None` where none can.
pub fn available_from(
    meminfo: Option<&str>,
    cgroup_max: Option<&str>,
    cgroup_current: Option<&str>,
    limits: Option<&str>,
    status: Option<&str>,
) -> Option<u64> {
    let kib_field = |text: Option<&str>, key: &str| {
        text?
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    };
    let meminfo = kib_field(meminfo, "MemAvailable:");
    let number = |v: Option<&str>| v.and_then(|v| v.trim().parse::<u64>().ok());
    let cgroup = number(cgroup_max).map(|max| max.saturating_sub(number(cgroup_current).unwrap_or(0)));
    // "Max address space   <soft>   <hard>   bytes"; the soft limit is the one enforced.
    let address_limit = limits
        .and_then(|l| l.lines().find_map(|l| l.strip_prefix("Max address space")))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|soft| soft.parse::<u64>().ok());
    let address = address_limit.map(|limit| limit.saturating_sub(kib_field(status, "VmSize:").unwrap_or(0)));
    [meminfo, cgroup, address].into_iter().flatten().min()
}

/// Bytes this process may still allocate now (see [`available_from`]), read from `/proc` and
/// `/sys/fs/cgroup`.
pub fn available() -> Option<u64> {
    let read = |f: &str| std::fs::read_to_string(f).ok();
    available_from(
        read("/proc/meminfo").as_deref(),
        read("/sys/fs/cgroup/memory.max").as_deref(),
        read("/sys/fs/cgroup/memory.current").as_deref(),
        read("/proc/self/limits").as_deref(),
        read("/proc/self/status").as_deref(),
    )
}

/// `bytes` for messages, to one decimal in the largest binary unit (KiB to TiB) it fills.
pub fn size_text(bytes: u64) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let power = (1..units.len()).rev().find(|&p| bytes >= 1u64 << (10 * p)).unwrap_or(0);
    if power == 0 {
        return format!("{bytes} bytes");
    }
    format!("{:.1} {}", bytes as f64 / (1u64 << (10 * power)) as f64, units[power])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The least of meminfo's figure, what a cgroup limit leaves and what an address-space
    /// limit leaves of the mappings; unreadable figures do not count.
    #[test]
    fn available_takes_the_tightest_of_the_limits() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n";
        let at = |m, cm, cc, l, s| available_from(m, cm, cc, l, s);
        assert_eq!(at(Some(meminfo), None, None, None, None), Some(20_000_000 * 1024));
        assert_eq!(at(Some(meminfo), Some("max\n"), Some("123\n"), None, None), Some(20_000_000 * 1024));
        assert_eq!(at(Some(meminfo), Some("8589934592\n"), Some("1073741824\n"), None, None), Some(7 << 30));
        assert_eq!(at(None, Some("8589934592\n"), None, None, None), Some(8 << 30));
        let limits = "Limit                     Soft Limit           Hard Limit           Units\n\
                      Max cpu time              unlimited            unlimited            seconds\n\
                      Max address space         6144000000           unlimited            bytes\n";
        let status = "Name:\tlightdepth\nVmPeak:\t  100000 kB\nVmSize:\t   50000 kB\n";
        assert_eq!(at(Some(meminfo), None, None, Some(limits), Some(status)), Some(6_144_000_000 - 50_000 * 1024));
        let unlimited = "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(at(Some(meminfo), None, None, Some(unlimited), Some(status)), Some(20_000_000 * 1024));
        assert_eq!(at(None, None, None, None, None), None);
        assert_eq!(at(Some("garbage"), Some("max"), None, Some("garbage"), None), None);
    }

    #[test]
    fn sizes_are_written_in_the_unit_they_fill() {
        assert_eq!(size_text(512), "512 bytes");
        assert_eq!(size_text(64 * 1024), "64.0 KiB");
        assert_eq!(size_text(3 << 29), "1.5 GiB");
        assert_eq!(size_text(u64::MAX), "16777216.0 TiB");
    }
}
