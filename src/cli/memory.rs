//! The pre-render memory check: a frame that cannot fit in the memory available is refused
//! before the render, not found out by the OOM killer hours into it.

use anyhow::Result;

use crate::cli::BadInput;
use crate::scene::Passes;

/// Bytes a frame of `pixels` needs at its peak, when it is written: the film's sums, their means
/// and the EXR's channel buffers (the PNG's bytes are few beside them).
pub(crate) fn frame_bytes(pixels: u64, passes: Passes, cryptomatte: bool, light_passes: bool) -> u64 {
    let film = std::mem::size_of::<crate::image::film::PixelSum>() as u64;
    // The ID mattes: each pixel's counts, and 24 channels of 4 bytes, gathered and written.
    let ids =
        if cryptomatte { std::mem::size_of::<crate::image::cryptomatte::IdCounts>() as u64 + 2 * 24 * 4 } else { 0 };
    // The light passes: each pixel's sums, their means and their channels, gathered and written.
    let lights = if light_passes {
        2 * std::mem::size_of::<crate::image::light_passes::LightSums>() as u64
            + 2 * 3 * crate::image::light_passes::COUNT as u64 * 4
    } else {
        0
    };
    // The kept channels and the sample count (`spp.Y`, under adaptive sampling), f32 each.
    let kept = match passes {
        Passes::All => crate::output::exr::EXR_CHANNELS.len(),
        Passes::Beauty => 4,
    };
    pixels * (2 * film + 2 * (kept as u64 + 1) * 4 + ids + lights)
}

/// Bytes of memory available, from the text of `/proc/meminfo` (`MemAvailable`) and of a cgroup
/// v2's `memory.max` and `memory.current` (a container's limit, which meminfo does not show; "max"
/// is no limit): the lesser of the two where both are known.
pub(crate) fn available_memory(
    meminfo: Option<&str>,
    cgroup_max: Option<&str>,
    cgroup_current: Option<&str>,
) -> Option<u64> {
    let meminfo = meminfo.and_then(|m| {
        m.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let number = |v: Option<&str>| v.and_then(|v| v.trim().parse::<u64>().ok());
    let cgroup = number(cgroup_max).map(|max| max.saturating_sub(number(cgroup_current).unwrap_or(0)));
    [meminfo, cgroup].into_iter().flatten().min()
}

/// Refuse a frame that cannot fit in the memory available now (Linux's `MemAvailable`, or what
/// a container's cgroup limit leaves, whichever is less): it would end in an allocation failure
/// or the OOM killer hours into the render, not an error. Where neither figure can be read,
/// nothing is checked.
pub(crate) fn check_frame_memory(
    width: u32,
    height: u32,
    pixels: u64,
    passes: Passes,
    cryptomatte: bool,
    light_passes: bool,
) -> Result<()> {
    let read = |f: &str| std::fs::read_to_string(f).ok();
    let Some(available) = available_memory(
        read("/proc/meminfo").as_deref(),
        read("/sys/fs/cgroup/memory.max").as_deref(),
        read("/sys/fs/cgroup/memory.current").as_deref(),
    ) else {
        return Ok(());
    };
    let need = frame_bytes(pixels, passes, cryptomatte, light_passes);
    if need > available {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(BadInput(format!(
            "a {width}x{height} frame needs about {:.1} GiB for its film and EXR, more than the {:.1} GiB of memory available: \
             render it in parts with --region, or smaller",
            gib(need),
            gib(available)
        ))
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Available memory is the lesser of meminfo's figure and what a cgroup limit leaves.
    #[test]
    fn available_memory_takes_the_tighter_of_meminfo_and_the_cgroup() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(available_memory(Some(meminfo), None, None), Some(20_000_000 * 1024));
        assert_eq!(available_memory(Some(meminfo), Some("max\n"), Some("123\n")), Some(20_000_000 * 1024));
        assert_eq!(available_memory(Some(meminfo), Some("8589934592\n"), Some("1073741824\n")), Some(7 << 30));
        assert_eq!(available_memory(None, Some("8589934592\n"), None), Some(8 << 30));
        assert_eq!(available_memory(None, None, None), None);
        assert_eq!(available_memory(Some("garbage"), Some("max"), None), None);
    }
}
