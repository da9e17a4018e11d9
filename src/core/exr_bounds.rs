//! Whether an OpenEXR file's header describes an image the file and the memory can hold, checked
//! before its pixels are read: the reader reserves the header's data window up front, so a
//! corrupt or hostile header (a few bytes claiming millions of lines) would otherwise become a
//! multi-gigabyte allocation, an abort under a memory limit; nor can it claim more pixels
//! (or larger tiles) than its bytes expand to under its compression. A tiled file's tiles are checked
//! too: each must say it is the tile its place in the offset table says it is, since the reader
//! chooses the tiles it reads by that place and then trusts what the tile says. Every EXR input
//! is checked (maps, textures, `compare` and `stitch` inputs).

use std::path::Path;

/// `Err` with the reason (a clause to follow the file's name and a colon) when the
/// header of the EXR at `path` cannot be right or its pixels cannot fit in `available` bytes
/// (`None`: no memory figure known, only the file is checked). `copies` is how many times the
/// decoded samples are held at once by the caller (the reader's plus its own conversion). A
/// header that does not parse passes: the reader then reports its own error.
pub fn check(path: &Path, copies: u64, available: Option<u64>) -> Result<(), String> {
    let Ok(file_len) = std::fs::metadata(path).map(|m| m.len()) else { return Ok(()) };
    let Ok(meta) = exr::meta::MetaData::read_from_file(path, false) else { return Ok(()) };
    // Every block has an 8-byte entry in the offset table that follows the headers, and at
    // least the 8 bytes of its own position and size, so a file of n bytes holds fewer than
    // n / 16 blocks (n / 8 counting the table alone, which is what is checked).
    let blocks: u64 = meta.headers.iter().map(|h| h.chunk_count as u64).sum();
    if blocks.saturating_mul(8) > file_len {
        let h = &meta.headers[0];
        return Err(format!(
            "the header cannot be right: its data window of {}x{} pixels is stored in {blocks} blocks, \
             whose offset table alone needs {} bytes, but the file has {file_len} (truncated, or a corrupt header)",
            h.layer_size.x(),
            h.layer_size.y(),
            blocks.saturating_mul(8)
        ));
    }
    let decoded: u64 = meta
        .headers
        .iter()
        .filter(|h| !h.deep)
        .map(|h| (h.layer_size.area() as u64).saturating_mul(h.channels.bytes_per_pixel as u64))
        .fold(0u64, u64::saturating_add);
    // No compression expands its bytes beyond a limit of its own, so a header whose image the
    // file's bytes cannot hold at that limit is corrupt (a kilobyte claiming a gigabyte).
    let expand = meta.headers.iter().map(|h| max_expansion(h.compression)).max().unwrap_or(1);
    if decoded > file_len.saturating_mul(expand).saturating_add(EXPANSION_SLACK) {
        let h = &meta.headers[0];
        return Err(format!(
            "the header cannot be right: its {}x{} pixels would be {} decoded from a file of {file_len} bytes, \
             more than {} expands to (at most {expand} times): a corrupt header",
            h.layer_size.x(),
            h.layer_size.y(),
            crate::core::memory::size_text(decoded),
            h.compression
        ));
    }
    // The reader sizes a tile's buffers by the tile's size, which may exceed the image's (a
    // 64x64 tile of an 8x4 image): held to the same limit.
    for h in &meta.headers {
        if let exr::meta::BlockDescription::Tiles(t) = &h.blocks {
            let bytes = (t.tile_size.area() as u64).saturating_mul(h.channels.bytes_per_pixel as u64);
            if bytes > file_len.saturating_mul(expand).saturating_add(EXPANSION_SLACK) {
                return Err(format!(
                    "the header cannot be right: its tiles of {}x{} pixels would be {} each decoded from a file \
                     of {file_len} bytes, more than {} expands to (at most {expand} times): a corrupt header",
                    t.tile_size.x(),
                    t.tile_size.y(),
                    crate::core::memory::size_text(bytes),
                    h.compression
                ));
            }
        }
    }
    let need = decoded.saturating_mul(copies.max(1));
    if let Some(available) = available.filter(|&a| need > a) {
        let h = &meta.headers[0];
        return Err(format!(
            "its {}x{} pixels need about {} to decode, more than the {} of memory available",
            h.layer_size.x(),
            h.layer_size.y(),
            crate::core::memory::size_text(need),
            crate::core::memory::size_text(available)
        ));
    }
    if meta.headers.iter().any(|h| matches!(h.blocks, exr::meta::BlockDescription::Tiles(_))) {
        check_tiles(path)?;
    }
    Ok(())
}

/// Decoded bytes allowed beyond the compression's limit, so that small images never meet it.
const EXPANSION_SLACK: u64 = 1 << 20;

/// The most a compression method can expand its bytes to, with some margin: what bounds the
/// image a file of a given size can hold.
fn max_expansion(c: exr::compression::Compression) -> u64 {
    use exr::compression::Compression::*;
    match c {
        Uncompressed => 1,
        // A run of up to 128 bytes in 2.
        RLE => 64,
        // Deflate's limit (258 bytes from a code of under two bits), of the bytes as stored, and
        // of 3 bytes stored for each 4 of a float.
        ZIP1 | ZIP16 => 1032,
        PXR24 => 1376,
        // Huffman codes of at least one bit for 16-bit values, with runs of up to 255 repeats
        // in a code and 8 bits: under 512.
        PIZ => 1024,
        // 32 bytes of a 4x4 block in 14, or in 3 where it is flat.
        B44 => 3,
        B44A => 11,
        // An 8x8 block of 64 values from one deflated DC value, and the wavelet codecs: the
        // most permissive.
        _ => 66048,
    }
}

/// `Err` when a tile of the full-resolution level, as the offset table places it, names another
/// level or layer in its own header. The reader selects full-resolution tiles by their place in
/// the table and decodes each where it says it belongs, so a damaged tile would be written into
/// the wrong level's pixels (the exr crate's debug builds stop at an assertion there).
fn check_tiles(path: &Path) -> Result<(), String> {
    use exr::block::chunk::CompressedBlock;
    use exr::math::Vec2;
    let Ok(file) = std::fs::File::open(path) else { return Ok(()) };
    let Ok(reader) = exr::block::read(std::io::BufReader::new(file), false) else { return Ok(()) };
    // The layers a tile may name: the file's headers; the level: the largest, (0, 0).
    let layers = reader.headers().len();
    let Ok(tiles) = reader.filter_chunks(false, |_, tile, _| tile.level_index == Vec2(0, 0)) else {
        return Ok(());
    };
    for (n, chunk) in tiles.enumerate() {
        // A tile that does not read is the reader's own error to report.
        let Ok(chunk) = chunk else { return Ok(()) };
        if chunk.layer_index >= layers {
            return Err(format!(
                "tile {n} of the full-resolution level names layer {} but the file has {layers} (a corrupt tile)",
                chunk.layer_index
            ));
        }
        if let CompressedBlock::Tile(tile) = &chunk.compressed_block {
            let level = tile.coordinates.level_index;
            if level != Vec2(0, 0) {
                return Err(format!(
                    "tile {n} of the full-resolution level says it belongs to level {}x{} (a corrupt tile)",
                    level.x(),
                    level.y()
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use exr::prelude::*;

    fn write(name: &str, w: usize, h: usize) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("lightdepth-exr-bounds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        write_rgba_file(&path, w, h, |_, _| (0.5f32, 0.5f32, 0.5f32, 1.0f32)).unwrap();
        path
    }

    /// A grey RGBA file of `size` in the given compression and blocks, checked to pass.
    fn encoded(name: &str, size: (usize, usize), compression: Compression, blocks: Blocks) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("lightdepth-exr-bounds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        let encoding = Encoding { compression, blocks, line_order: LineOrder::Increasing };
        let pixels = SpecificChannels::rgba(|_: Vec2<usize>| (0.5f32, 0.5f32, 0.5f32, 1.0f32));
        Image::from_layer(Layer::new(size, LayerAttributes::named("main"), encoding, pixels))
            .write()
            .to_file(&path)
            .unwrap();
        assert_eq!(check(&path, 2, None), Ok(()), "{name} is sound");
        path
    }

    /// A sound file passes with memory to spare and is refused with too little, naming sizes.
    #[test]
    fn the_decoded_size_is_checked_against_the_memory() {
        let path = write("ok.exr", 64, 32);
        assert_eq!(check(&path, 2, None), Ok(()));
        assert_eq!(check(&path, 2, Some(1 << 30)), Ok(()));
        // 64 x 32 pixels of four f32 channels, twice: 64 KiB.
        let e = check(&path, 2, Some(64 * 1024 - 1)).unwrap_err();
        assert!(e.contains("64x32") && e.contains("64.0 KiB") && e.contains("memory available"), "{e}");
        assert_eq!(check(&path, 2, Some(64 * 1024)), Ok(()));
    }

    /// A header whose data window is taller than the file can hold blocks for is refused
    /// before any allocation, whatever the memory.
    #[test]
    fn a_data_window_the_file_cannot_hold_is_refused() {
        let path = write("tall.exr", 8, 4);
        let mut bytes = std::fs::read(&path).unwrap();
        // The data window's box2i follows its name, type and size; make its yMax 10 million.
        let at = bytes.windows(10).position(|w| w == b"dataWindow").unwrap() + b"dataWindow\0box2i\0".len() + 4;
        bytes[at + 12..at + 16].copy_from_slice(&10_000_000i32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = check(&path, 2, None).unwrap_err();
        assert!(e.contains("8x10000001") && e.contains("offset table"), "{e}");
    }

    /// A header whose image is wider than its bytes could expand to (a kilobyte claiming 16
    /// million pixels a line) is refused, naming the sizes and the compression; so are tiles of
    /// a size no file of these bytes could fill.
    #[test]
    fn an_image_or_tile_beyond_what_the_bytes_expand_to_is_refused() {
        // Scan lines in blocks of 16: one block, whatever the width.
        let path = encoded("wide.exr", (8, 4), Compression::ZIP16, Blocks::ScanLines);
        let mut bytes = std::fs::read(&path).unwrap();
        let at = bytes.windows(10).position(|w| w == b"dataWindow").unwrap() + b"dataWindow\0box2i\0".len() + 4;
        bytes[at + 8..at + 12].copy_from_slice(&16_000_000i32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = check(&path, 2, None).unwrap_err();
        assert!(e.contains("16000001x4") && e.contains("zip") && e.contains("expands to"), "{e}");

        // A tile larger than the image is sound; one of 15 million by 64 pixels is not.
        let path = encoded("big-tiles.exr", (8, 4), Compression::RLE, Blocks::Tiles(Vec2(64, 64)));
        let mut bytes = std::fs::read(&path).unwrap();
        let at = bytes.windows(15).position(|w| w == b"tiles\0tiledesc\0").unwrap() + b"tiles\0tiledesc\0".len() + 4;
        assert_eq!(&bytes[at..at + 4], &64u32.to_le_bytes(), "the tile's width");
        bytes[at..at + 4].copy_from_slice(&15_000_000u32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = check(&path, 2, None).unwrap_err();
        assert!(e.contains("tiles of 15000000x64") && e.contains("rle"), "{e}");
    }

    /// A sound tiled file passes; the same file whose one tile says it belongs to level 1 is
    /// refused, naming the tile and the level.
    #[test]
    fn a_tile_that_names_another_level_is_refused() {
        let path = encoded("tiled.exr", (16, 16), Compression::Uncompressed, Blocks::Tiles(Vec2(16, 16)));
        // One tile, the file's last bytes: its x, y, level x, level y, size, then 16 x 16 RGBA f32.
        let mut bytes = std::fs::read(&path).unwrap();
        let tile = bytes.len() - 16 * 16 * 16 - 20;
        assert_eq!(&bytes[tile + 8..tile + 16], &[0u8; 8], "the tile's level is (0, 0)");
        bytes[tile + 8] = 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = check(&path, 2, None).unwrap_err();
        assert!(e.contains("tile 0") && e.contains("level 1x0"), "{e}");
    }
}
