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

/// Refuse a frame that cannot fit in the memory available now ([`crate::core::memory`]): it would end in an allocation failure
/// or the OOM killer hours into the render, not an error. Where no figure can be read,
/// nothing is checked.
pub(crate) fn check_frame_memory(
    width: u32,
    height: u32,
    pixels: u64,
    passes: Passes,
    cryptomatte: bool,
    light_passes: bool,
) -> Result<()> {
    let Some(available) = crate::core::memory::available() else {
        return Ok(());
    };
    let need = frame_bytes(pixels, passes, cryptomatte, light_passes);
    if need > available {
        use crate::core::memory::size_text as gib;
        return Err(BadInput(format!(
            "a {width}x{height} frame needs about {} for its film and EXR, more than the {} of memory available: \
             render it in parts with --region, or smaller",
            gib(need),
            gib(available)
        ))
        .into());
    }
    Ok(())
}
