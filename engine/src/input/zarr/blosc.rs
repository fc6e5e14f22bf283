//! Blosc chunks, decoded in Rust: the Blosc1 frame that numcodecs and
//! c-blosc 1.x write, its blocks compressed with lz4 (or lz4hc), zstd or
//! zlib, byte-shuffled, bit-shuffled or neither. blosclz and snappy blocks
//! are refused, naming the compressor.
//!
//! A frame is a 16-byte header (format version, compressor version, flags,
//! typesize, then little-endian u32 `nbytes` decoded, `blocksize` and
//! `cbytes` stored), then (unless the frame is stored raw) the start of
//! each block, then the blocks. A block is one compressed stream, or
//! `typesize` streams of equal decoded size ("split"), each a u32 stored
//! size and its bytes (stored raw when the size equals the decoded size);
//! the decoded streams are then unshuffled.

/// The header's length.
const HEADER: usize = 16;
/// Flag bits.
const BYTE_SHUFFLE: u8 = 0x01;
const MEMCPYED: u8 = 0x02;
const BIT_SHUFFLE: u8 = 0x04;
const RESERVED: u8 = 0x08;
const NO_SPLIT: u8 = 0x10;
/// c-blosc 1.x splits blocks of at most 16-byte elements holding at least
/// 128 elements (frames written before the `NO_SPLIT` flag follow this
/// rule; later ones set the flag where they do not split).
const MAX_SPLITS: usize = 16;
const MIN_SPLIT_ELEMENTS: usize = 128;

/// The compressor of a frame's blocks (flag bits 5 to 7).
fn compressor_name(code: u8) -> &'static str {
    match code {
        0 => "blosclz",
        1 => "lz4",
        2 => "snappy",
        3 => "zlib",
        4 => "zstd",
        _ => "unknown",
    }
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}

/// Decodes the Blosc frame `frame`, which must decode to at most `limit`
/// bytes (checked in its header before anything is allocated). The error
/// is the reason, for a message naming the chunk file.
pub(super) fn decode(frame: &[u8], limit: usize) -> Result<Vec<u8>, String> {
    if frame.len() < HEADER {
        return Err(format!(
            "it ends early: a Blosc frame starts with a {HEADER}-byte header, the file holds {}",
            frame.len()
        ));
    }
    let version = frame[0];
    let flags = frame[2];
    let typesize = frame[3] as usize;
    let nbytes = u32_at(frame, 4) as usize;
    let blocksize = u32_at(frame, 8) as usize;
    let cbytes = u32_at(frame, 12) as usize;
    if !(1..=2).contains(&version) {
        return Err(format!(
            "Blosc format version {version} is not supported (Blosc1 frames are versions 1 and 2)"
        ));
    }
    if cbytes > frame.len() {
        return Err(format!(
            "it ends early: its Blosc header gives {cbytes} bytes, the file holds {}",
            frame.len()
        ));
    }
    if cbytes < frame.len() {
        return Err(format!(
            "its Blosc header gives {cbytes} bytes, the file holds {} (trailing bytes)",
            frame.len()
        ));
    }
    if nbytes > limit {
        return Err(format!(
            "its Blosc header claims {nbytes} decoded bytes, more than the {limit} of a chunk"
        ));
    }
    if flags & RESERVED != 0 {
        return Err("its Blosc header sets reserved flag bit 3".to_string());
    }
    if flags & MEMCPYED != 0 {
        // Stored raw, unshuffled.
        if cbytes != HEADER + nbytes {
            return Err(format!(
                "a Blosc frame stored raw holds {HEADER} + {nbytes} bytes, the file holds {cbytes}"
            ));
        }
        return Ok(frame[HEADER..].to_vec());
    }
    if nbytes == 0 {
        return Ok(Vec::new());
    }
    let code = flags >> 5;
    let name = compressor_name(code);
    match code {
        1 | 3 | 4 => {}
        0 | 2 => {
            return Err(format!(
                "the Blosc compressor {name} is not supported; supported inside Blosc are \
                 lz4, lz4hc, zstd and zlib"
            ))
        }
        _ => {
            return Err(format!(
                "its Blosc header names compressor code {code}, unknown"
            ))
        }
    }
    if typesize == 0 {
        return Err("its Blosc header gives a typesize of 0".to_string());
    }
    if blocksize == 0 || blocksize > nbytes {
        return Err(format!(
            "its Blosc header gives a blocksize of {blocksize} for {nbytes} bytes"
        ));
    }
    let nblocks = nbytes.div_ceil(blocksize);
    let data_start = HEADER + 4 * nblocks;
    if data_start > cbytes {
        return Err(format!(
            "it ends early: {nblocks} Blosc blocks need {data_start} bytes of header and \
             block starts, the file holds {cbytes}"
        ));
    }
    let leftover = nbytes % blocksize;
    let shuffled = flags & (BYTE_SHUFFLE | BIT_SHUFFLE) != 0;
    let mut out = vec![0u8; nbytes];
    let mut tmp = if shuffled {
        vec![0u8; blocksize]
    } else {
        Vec::new()
    };
    for j in 0..nblocks {
        let last_leftover = j == nblocks - 1 && leftover > 0;
        let bsize = if last_leftover { leftover } else { blocksize };
        let start = u32_at(frame, HEADER + 4 * j) as usize;
        if start < data_start || start >= cbytes {
            return Err(format!(
                "Blosc block {j} starts at byte {start}, outside the blocks ({data_start} to {cbytes})"
            ));
        }
        let split = flags & NO_SPLIT == 0
            && !last_leftover
            && typesize <= MAX_SPLITS
            && bsize / typesize >= MIN_SPLIT_ELEMENTS;
        let nsplits = if split { typesize } else { 1 };
        if !bsize.is_multiple_of(nsplits) {
            return Err(format!(
                "Blosc block {j} of {bsize} bytes cannot be split into {nsplits} streams"
            ));
        }
        let dest = &mut out[j * blocksize..j * blocksize + bsize];
        let decoded: &mut [u8] = if shuffled { &mut tmp[..bsize] } else { dest };
        let neblock = bsize / nsplits;
        let mut at = start;
        for stream in decoded.chunks_exact_mut(neblock) {
            if at + 4 > cbytes {
                return Err(format!("it ends early, in Blosc block {j}"));
            }
            let size = u32_at(frame, at) as i32;
            at += 4;
            if size <= 0 || at + size as usize > cbytes {
                return Err(if size <= 0 {
                    format!("Blosc block {j} holds a stream of {size} bytes")
                } else {
                    format!("it ends early, in Blosc block {j}")
                });
            }
            let src = &frame[at..at + size as usize];
            at += size as usize;
            if src.len() == neblock {
                stream.copy_from_slice(src);
            } else {
                inflate(code, src, stream)
                    .map_err(|e| format!("Blosc block {j} cannot be decompressed ({name}): {e}"))?;
            }
        }
        if shuffled {
            let dest = &mut out[j * blocksize..j * blocksize + bsize];
            if flags & BYTE_SHUFFLE != 0 {
                byte_unshuffle(&tmp[..bsize], dest, typesize);
            } else if bsize >= typesize {
                bit_unshuffle(&tmp[..bsize], dest, typesize);
            } else {
                dest.copy_from_slice(&tmp[..bsize]);
            }
        }
    }
    Ok(out)
}

/// Decompresses one stream into `dest`, which it must fill exactly.
fn inflate(code: u8, src: &[u8], dest: &mut [u8]) -> Result<(), String> {
    let got = match code {
        1 => lz4_flex::block::decompress_into(src, dest).map_err(|e| e.to_string())?,
        3 => {
            use std::io::Read;
            let mut z = flate2::read::ZlibDecoder::new(src);
            z.read_exact(dest).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    "it decodes to fewer bytes than the block".to_string()
                } else {
                    e.to_string()
                }
            })?;
            let mut more = [0u8; 1];
            match z.read(&mut more) {
                Ok(0) => dest.len(),
                Ok(_) => dest.len() + 1,
                Err(e) => return Err(e.to_string()),
            }
        }
        4 => zstd::bulk::decompress_to_buffer(src, dest).map_err(|e| e.to_string())?,
        _ => unreachable!("compressor checked by decode"),
    };
    if got != dest.len() {
        return Err(format!(
            "it decodes to {} bytes, the stream is {}",
            if got > dest.len() {
                "more".to_string()
            } else {
                got.to_string()
            },
            dest.len()
        ));
    }
    Ok(())
}

/// Undoes Blosc's byte shuffle of one block: byte k of every element was
/// stored in the k-th run; bytes past the last whole element stay put.
fn byte_unshuffle(src: &[u8], dest: &mut [u8], typesize: usize) {
    let n = src.len() / typesize;
    if typesize <= 1 || n == 0 {
        dest.copy_from_slice(src);
        return;
    }
    for (k, run) in src[..n * typesize].chunks_exact(n).enumerate() {
        for (i, &b) in run.iter().enumerate() {
            dest[i * typesize + k] = b;
        }
    }
    dest[n * typesize..].copy_from_slice(&src[n * typesize..]);
}

/// Transposes an 8x8 bit matrix held in a u64 (bit 8r + c to bit 8c + r).
fn transpose8(mut x: u64) -> u64 {
    let mut t = (x ^ (x >> 7)) & 0x00AA_00AA_00AA_00AA;
    x ^= t ^ (t << 7);
    t = (x ^ (x >> 14)) & 0x0000_CCCC_0000_CCCC;
    x ^= t ^ (t << 14);
    t = (x ^ (x >> 28)) & 0x0000_0000_F0F0_F0F0;
    x ^= t ^ (t << 28);
    x
}

/// Undoes Blosc's bit shuffle of one block (the bitshuffle library's
/// layout): the elements, a multiple of 8 of them, were stored as
/// 8 x typesize rows of one bit per element, row 8k + b holding bit b of
/// byte k of each element (element i at bit i % 8 of byte i / 8). Blosc1
/// frames (format version 2) bit-shuffle only blocks of a multiple of 8
/// elements and leave the others as they are.
fn bit_unshuffle(src: &[u8], dest: &mut [u8], typesize: usize) {
    let n = src.len() / typesize;
    if !n.is_multiple_of(8) {
        dest.copy_from_slice(src);
        return;
    }
    let n8 = n;
    let row = n8 / 8;
    for k in 0..typesize {
        for g in 0..row {
            let mut x = 0u64;
            for b in 0..8 {
                x |= (src[(k * 8 + b) * row + g] as u64) << (8 * b);
            }
            let x = transpose8(x);
            for m in 0..8 {
                dest[(g * 8 + m) * typesize + k] = (x >> (8 * m)) as u8;
            }
        }
    }
    dest[n8 * typesize..].copy_from_slice(&src[n8 * typesize..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bit_transpose_moves_row_bits_to_columns() {
        // Row 0 all ones: bit 0 of every byte.
        assert_eq!(transpose8(0xFF), 0x0101_0101_0101_0101);
        assert_eq!(
            transpose8(transpose8(0x0123_4567_89AB_CDEF)),
            0x0123_4567_89AB_CDEF
        );
    }

    #[test]
    fn byte_unshuffle_keeps_the_remainder() {
        let src = [0, 1, 2, 10, 11, 12, 99];
        let mut dest = [0u8; 7];
        byte_unshuffle(&src, &mut dest, 2);
        // 3 elements: bytes 0 (0, 1, 2) and bytes 1 (10, 11, 12).
        assert_eq!(dest, [0, 10, 1, 11, 2, 12, 99]);
    }

    /// The elements of benches/blosc_fixtures.py, little-endian.
    fn fixture_values(n: u64, typesize: u64) -> Vec<u8> {
        (0..n)
            .flat_map(|i| match typesize {
                1 => vec![(i * 7 % 251) as u8],
                2 => ((i * 3 % 4099 + (i % 5) * 8192) as u16)
                    .to_le_bytes()
                    .to_vec(),
                _ => ((i * i % 1000003 + (i % 3) * 16777216) as u32)
                    .to_le_bytes()
                    .to_vec(),
            })
            .collect()
    }

    #[test]
    fn frames_written_by_numcodecs_decode_to_their_values() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/blosc");
        let cases: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("cases.json")).unwrap()).unwrap();
        let cases = cases.as_array().unwrap();
        assert!(cases.len() > 60);
        let (mut split, mut memcpyed, mut blocks) = (0, 0, 0);
        for case in cases {
            let file = case["file"].as_str().unwrap();
            let frame = std::fs::read(dir.join(file)).unwrap();
            let n = case["n"].as_u64().unwrap();
            let typesize = case["typesize"].as_u64().unwrap();
            let want = fixture_values(n, typesize);
            let got = decode(&frame, want.len()).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert!(got == want, "{file}: decodes to other bytes");
            let flags = frame[2];
            memcpyed += (flags & MEMCPYED != 0) as usize;
            split += (flags & (NO_SPLIT | MEMCPYED) == 0 && typesize > 1) as usize;
            blocks += (u32_at(&frame, 8) < u32_at(&frame, 4)) as usize;
            // One byte short of its chunk: refused before decoding.
            assert!(decode(&frame, want.len() - 1).is_err());
            // Truncated anywhere: refused, never a panic.
            for cut in [0, 15, 16, frame.len() / 2, frame.len() - 1] {
                assert!(
                    decode(&frame[..cut], want.len()).is_err(),
                    "{file} cut {cut}"
                );
            }
        }
        assert!(
            split >= 10 && memcpyed >= 3 && blocks >= 10,
            "{split} {memcpyed} {blocks}"
        );
    }

    #[test]
    fn frames_stored_raw_and_refusals() {
        let mut f = vec![2, 1, MEMCPYED | (1 << 5), 1];
        f.extend(3u32.to_le_bytes());
        f.extend(3u32.to_le_bytes());
        f.extend(19u32.to_le_bytes());
        f.extend([7, 8, 9]);
        assert_eq!(decode(&f, 3).unwrap(), [7, 8, 9]);
        assert!(decode(&f, 2).unwrap_err().contains("more than the 2"));
        assert!(decode(&f[..18], 3).unwrap_err().contains("ends early"));
        let mut snappy = f.clone();
        snappy[2] = 2 << 5;
        assert!(decode(&snappy, 3).unwrap_err().contains("snappy"));
        snappy[2] = 7 << 5;
        assert!(decode(&snappy, 3).unwrap_err().contains("code 7"));
    }
}
