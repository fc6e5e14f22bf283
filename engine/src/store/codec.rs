//! How a chunk's values become bytes (the `encoding` of a store section).
//!
//! Every chunk is encoded on its own, so that a reader can fetch and decode
//! any one chunk (the diamonds being split need only theirs). The
//! compressed encodings first split the values into byte planes (all first
//! bytes, then all second bytes, …): wavelet details are mostly small, so
//! their high planes are nearly constant and zstd squeezes them to almost
//! nothing, where interleaved bytes would hide that regularity.
//!
//! | encoding | values | bytes |
//! |---|---|---|
//! | `f32le` | coefficients | 4 bytes a vertex, f32 little endian |
//! | `f32-planes-zstd` | coefficients | zstd of the 4 byte planes of the f32 bits |
//! | `zigzag-planes-zstd` | integer coefficients | zstd of: one byte `P` (0…4), then the `P` low byte planes of the zigzag codes (`2v` for `v ≥ 0`, `−2v − 1` below) |
//! | `q5` | diamond metadata | 5 bytes a vertex: u8 error code, u16 lo and hi codes (little endian) |
//! | `q5-planes-zstd` | diamond metadata | zstd of the 5 byte planes of the `q5` records |
//! | `q5-based-planes-zstd` | diamond metadata | the u16 base `B`, then three zstd frames, the first two after their u32 length: the error plane; the two planes of the lo codes less `B` (mod 2^16); those of the hi codes less `B` |
//!
//! `P` is the fewest planes that hold every code of the chunk (0 when all
//! are zero). Each zstd chunk is one zstd frame holding the content size.

/// Raw f32 coefficients.
pub const F32LE: &str = "f32le";
/// Byte planes of f32 coefficients, zstd.
pub const F32_PLANES_ZSTD: &str = "f32-planes-zstd";
/// Byte planes of zigzag-coded integer coefficients, zstd.
pub const ZIGZAG_PLANES_ZSTD: &str = "zigzag-planes-zstd";
/// Raw quantized diamond metadata.
pub const Q5: &str = "q5";
/// Byte planes of quantized diamond metadata, zstd.
pub const Q5_PLANES_ZSTD: &str = "q5-planes-zstd";
/// Byte planes of quantized diamond metadata relative to the chunk's least
/// lo code, zstd.
pub const Q5_BASED_PLANES_ZSTD: &str = "q5-based-planes-zstd";

use super::meta_planes::MetaPlanes;
use crate::diamond::bounds::unpack;

/// Bytes of one metadata record.
const Q5_BYTES: usize = 5;

/// The coefficient encodings this tetralod reads.
pub const COEFFICIENT_ENCODINGS: [&str; 3] = [F32LE, F32_PLANES_ZSTD, ZIGZAG_PLANES_ZSTD];
/// The diamond metadata encodings this tetralod reads.
pub const DIAMOND_ENCODINGS: [&str; 3] = [Q5, Q5_PLANES_ZSTD, Q5_BASED_PLANES_ZSTD];

/// The zstd level of compressed stores unless told otherwise.
pub const DEFAULT_ZSTD_LEVEL: i32 = 3;

/// Whether chunks of `encoding` have a fixed size (`bytes_per_vertex` each
/// vertex), so the layout alone fixes their lengths.
pub fn fixed_vertex_bytes(encoding: &str) -> Option<u64> {
    match encoding {
        F32LE => Some(4),
        Q5 => Some(Q5_BYTES as u64),
        _ => None,
    }
}

/// Whether `encoding` holds only integer coefficients.
pub fn is_integer(encoding: &str) -> bool {
    encoding == ZIGZAG_PLANES_ZSTD
}

/// The bytes of coefficient chunk `values` in `encoding` (one of
/// [`COEFFICIENT_ENCODINGS`]; for [`ZIGZAG_PLANES_ZSTD`] the values must be
/// integers of at most 31 bits, which the caller guarantees).
pub fn encode_coefficients(encoding: &str, values: &[f32], zstd_level: i32) -> Vec<u8> {
    match encoding {
        F32LE => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        F32_PLANES_ZSTD => {
            let words: Vec<u32> = values.iter().map(|v| v.to_bits()).collect();
            compress(&planes(&words, 4), zstd_level)
        }
        ZIGZAG_PLANES_ZSTD => {
            let codes: Vec<u32> = values.iter().map(|&v| zigzag(v as i32)).collect();
            let max = codes.iter().copied().max().unwrap_or(0);
            let p = (32 - max.leading_zeros()).div_ceil(8) as usize;
            let mut buf = Vec::with_capacity(1 + p * codes.len());
            buf.push(p as u8);
            buf.extend_from_slice(&planes(&codes, p));
            compress(&buf, zstd_level)
        }
        _ => unreachable!("unknown coefficient encoding {encoding:?}"),
    }
}

/// The `vertices` coefficients of a chunk stored in `encoding`; a message
/// saying what is wrong when the bytes do not decode to that many.
pub fn decode_coefficients(
    encoding: &str,
    bytes: &[u8],
    vertices: usize,
) -> Result<Vec<f32>, String> {
    match encoding {
        F32LE => {
            check_len(bytes.len(), 4 * vertices)?;
            Ok(bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect())
        }
        F32_PLANES_ZSTD => decompress_scratch(bytes, 4 * vertices, |raw| {
            check_len(raw.len(), 4 * vertices)?;
            Ok(unplanes(raw, 4, vertices, f32::from_bits))
        }),
        ZIGZAG_PLANES_ZSTD => decompress_scratch(bytes, 1 + 4 * vertices, |raw| {
            let Some((&p, planes)) = raw.split_first() else {
                return Err("the chunk is empty".into());
            };
            if p > 4 {
                return Err(format!("{p} byte planes (at most 4)"));
            }
            check_len(planes.len(), p as usize * vertices)?;
            Ok(unplanes(planes, p as usize, vertices, |c| {
                unzigzag(c) as f32
            }))
        }),
        _ => Err(format!("unknown coefficient encoding {encoding:?}")),
    }
}

/// The bytes of a metadata chunk of `records` in `encoding` (one of
/// [`DIAMOND_ENCODINGS`]).
pub fn encode_meta(encoding: &str, records: &[[u8; Q5_BYTES]], zstd_level: i32) -> Vec<u8> {
    let flat = records.iter().flatten().copied();
    match encoding {
        Q5 => flat.collect(),
        Q5_PLANES_ZSTD => compress(&meta_planes_of(records), zstd_level),
        Q5_BASED_PLANES_ZSTD => {
            let n = records.len();
            let base = records
                .iter()
                .map(|&r| unpack(r))
                .filter(|(_, lo, hi)| lo <= hi)
                .map(|(_, lo, _)| lo)
                .min()
                .unwrap_or(0);
            let mut planes = meta_planes_of(records);
            shift_range_planes(&mut planes, n, base.wrapping_neg());
            let mut bytes = base.to_le_bytes().to_vec();
            let fields = [&planes[..n], &planes[n..3 * n], &planes[3 * n..]];
            for (k, field) in fields.into_iter().enumerate() {
                let frame = compress(field, zstd_level);
                if k < 2 {
                    bytes.extend_from_slice(&(frame.len() as u32).to_le_bytes());
                }
                bytes.extend_from_slice(&frame);
            }
            bytes
        }
        _ => unreachable!("unknown diamond encoding {encoding:?}"),
    }
}

/// The `vertices` metadata records of a chunk stored in `encoding`.
pub fn decode_meta(
    encoding: &str,
    bytes: &[u8],
    vertices: usize,
) -> Result<Vec<[u8; Q5_BYTES]>, String> {
    let planes = decode_meta_planes(encoding, bytes, vertices)?;
    Ok(MetaPlanes::from_planes(planes).records())
}

/// The byte planes of metadata `records`: byte `b` of record `i` at
/// `b·n + i` (the order of `q5-planes-zstd` and of [`MetaPlanes`]).
pub fn meta_planes_of(records: &[[u8; Q5_BYTES]]) -> Vec<u8> {
    let n = records.len();
    let mut planes = vec![0u8; Q5_BYTES * n];
    for (i, r) in records.iter().enumerate() {
        for (b, &v) in r.iter().enumerate() {
            planes[b * n + i] = v;
        }
    }
    planes
}

/// The `vertices` metadata records of a chunk stored in `encoding`, in byte
/// planes (byte `b` of record `i` at `b·vertices + i`): the compressed
/// encoding's own order, so decoding it is decompressing only.
pub fn decode_meta_planes(
    encoding: &str,
    bytes: &[u8],
    vertices: usize,
) -> Result<Vec<u8>, String> {
    let n = vertices;
    match encoding {
        Q5 => {
            check_len(bytes.len(), Q5_BYTES * n)?;
            let records: Vec<[u8; Q5_BYTES]> = bytes
                .chunks_exact(Q5_BYTES)
                .map(|r| r.try_into().expect("chunks of Q5_BYTES"))
                .collect();
            Ok(meta_planes_of(&records))
        }
        Q5_PLANES_ZSTD => {
            let raw = decompress(bytes, Q5_BYTES * n)?;
            check_len(raw.len(), Q5_BYTES * n)?;
            Ok(raw)
        }
        Q5_BASED_PLANES_ZSTD => {
            let (base, mut rest) = split_prefix(bytes, 2)?;
            let base = u16::from_le_bytes([base[0], base[1]]);
            let mut planes = Vec::with_capacity(Q5_BYTES * n);
            for (k, width) in [1, 2, 2].into_iter().enumerate() {
                let frame = if k < 2 {
                    let (len, after) = split_prefix(rest, 4)?;
                    let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
                    let (frame, after) = split_prefix(after, len)?;
                    rest = after;
                    frame
                } else {
                    rest
                };
                let field = decompress(frame, width * n)?;
                check_len(field.len(), width * n)?;
                planes.extend_from_slice(&field);
            }
            shift_range_planes(&mut planes, n, base);
            Ok(planes)
        }
        _ => Err(format!("unknown diamond encoding {encoding:?}")),
    }
}

/// Adds `d` (mod 2^16) to the lo and hi codes of `n` records in byte
/// planes (planes 1–2 and 3–4 are the low and high bytes of lo and hi).
fn shift_range_planes(planes: &mut [u8], n: usize, d: u16) {
    for first in [1, 3] {
        let (low, high) = planes[first * n..(first + 2) * n].split_at_mut(n);
        for (l, h) in low.iter_mut().zip(high.iter_mut()) {
            let [a, b] = u16::from_le_bytes([*l, *h]).wrapping_add(d).to_le_bytes();
            (*l, *h) = (a, b);
        }
    }
}

/// The first `len` bytes of `bytes` and the rest, or an error when it is
/// shorter.
fn split_prefix(bytes: &[u8], len: usize) -> Result<(&[u8], &[u8]), String> {
    if bytes.len() < len {
        return Err(format!("{} bytes where a field needs {len}", bytes.len()));
    }
    Ok(bytes.split_at(len))
}

fn check_len(have: usize, want: usize) -> Result<(), String> {
    if have == want {
        Ok(())
    } else {
        Err(format!("{have} bytes where the layout needs {want}"))
    }
}

#[inline]
fn zigzag(v: i32) -> u32 {
    ((v << 1) ^ (v >> 31)) as u32
}

#[inline]
fn unzigzag(c: u32) -> i32 {
    ((c >> 1) as i32) ^ -((c & 1) as i32)
}

/// The `p` low byte planes of `words`: plane `b` holds byte `b` of every word.
fn planes(words: &[u32], p: usize) -> Vec<u8> {
    let n = words.len();
    let mut out = vec![0u8; p * n];
    for (i, &w) in words.iter().enumerate() {
        for b in 0..p {
            out[b * n + i] = (w >> (8 * b)) as u8;
        }
    }
    out
}

/// The inverse of [`planes`] (missing high bytes are 0), each word mapped
/// by `f`.
///
/// The output is written once, in order, never read before: a fresh
/// allocation's pages are then mapped by their first (write) access. Or-ing
/// the planes into a zeroed vector read every page first, which maps the
/// shared zero page and then copies it on the write, with a TLB shootdown
/// of the other threads: 9% of a cold 1024³ frame's time.
fn unplanes<T>(bytes: &[u8], p: usize, n: usize, f: impl Fn(u32) -> T) -> Vec<T> {
    let plane = |b: usize| &bytes[b * n..(b + 1) * n];
    match p {
        0 => (0..n).map(|_| f(0)).collect(),
        1 => plane(0).iter().map(|&a| f(a as u32)).collect(),
        2 => (plane(0).iter().zip(plane(1)))
            .map(|(&a, &b)| f(a as u32 | (b as u32) << 8))
            .collect(),
        3 => (plane(0).iter().zip(plane(1)).zip(plane(2)))
            .map(|((&a, &b), &c)| f(a as u32 | (b as u32) << 8 | (c as u32) << 16))
            .collect(),
        _ => (plane(0).iter().zip(plane(1)).zip(plane(2)).zip(plane(3)))
            .map(|(((&a, &b), &c), &d)| {
                f(a as u32 | (b as u32) << 8 | (c as u32) << 16 | (d as u32) << 24)
            })
            .collect(),
    }
}

/// One zstd frame of `bytes` at `level`, with the thread's compression
/// context (the same frame a fresh context gives: zstd's output depends on
/// the parameters only).
fn compress(bytes: &[u8], level: i32) -> Vec<u8> {
    COMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        let stale = slot.as_ref().is_none_or(|(l, _)| *l != level);
        if stale {
            let c = zstd::bulk::Compressor::new(level).expect("a zstd context for a valid level");
            *slot = Some((level, c));
        }
        let (_, c) = slot.as_mut().expect("created above");
        c.compress(bytes)
            .expect("zstd compresses any input held in memory")
    })
}

thread_local! {
    /// One zstd compression context per thread and its level, reused across
    /// the small chunks of a store instead of one allocated per chunk.
    static COMPRESSOR: std::cell::RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> =
        const { std::cell::RefCell::new(None) };
    /// One zstd decompression context per thread, reused: creating one per
    /// chunk cost 3% of a first frame read from disk (chunks are small).
    static DECOMPRESSOR: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
        const { std::cell::RefCell::new(None) };
    /// Each thread's buffer for the byte planes of a coefficient chunk,
    /// which live only until they are turned into values: one buffer reused
    /// instead of an allocation per chunk, whose fresh pages fault in and
    /// whose release unmaps them (a TLB shootdown of the other threads).
    static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` with the thread's decompression context.
fn with_decompressor<R>(
    f: impl FnOnce(&mut zstd::bulk::Decompressor<'static>) -> Result<R, String>,
) -> Result<R, String> {
    DECOMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?);
        }
        f(slot.as_mut().expect("created above"))
    })
}

/// Decompresses one frame of at most `capacity` bytes.
fn decompress(bytes: &[u8], capacity: usize) -> Result<Vec<u8>, String> {
    with_decompressor(|d| {
        d.decompress(bytes, capacity)
            .map_err(|e| format!("zstd: {e}"))
    })
}

/// Decompresses one frame of at most `capacity` bytes into the thread's
/// scratch buffer and passes the bytes to `f`.
fn decompress_scratch<R>(
    bytes: &[u8],
    capacity: usize,
    f: impl FnOnce(&[u8]) -> Result<R, String>,
) -> Result<R, String> {
    SCRATCH.with(|cell| {
        let mut buf = cell.borrow_mut();
        buf.clear();
        buf.reserve(capacity);
        with_decompressor(|d| {
            d.decompress_to_buffer(bytes, &mut *buf)
                .map_err(|e| format!("zstd: {e}"))
        })?;
        f(&buf)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zigzag_round_trips() {
        for v in [0, 1, -1, 2, -2, 255, -256, i32::MAX, i32::MIN] {
            assert_eq!(unzigzag(zigzag(v)), v);
        }
        assert_eq!(zigzag(-1), 1);
        assert_eq!(zigzag(1), 2);
    }

    #[test]
    fn every_encoding_round_trips() {
        let ints: Vec<f32> = (0..1000).map(|i| ((i * 37) % 601 - 300) as f32).collect();
        let floats: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin() * 1e3).collect();
        for enc in COEFFICIENT_ENCODINGS {
            let values = if is_integer(enc) { &ints } else { &floats };
            let bytes = encode_coefficients(enc, values, DEFAULT_ZSTD_LEVEL);
            let back = decode_coefficients(enc, &bytes, values.len()).unwrap();
            assert_eq!(
                back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{enc}"
            );
            assert!(decode_coefficients(enc, &bytes, values.len() + 1).is_err());
        }
        // All-zero chunks need no plane at all.
        let zeros = vec![0.0f32; 4096];
        let z = encode_coefficients(ZIGZAG_PLANES_ZSTD, &zeros, DEFAULT_ZSTD_LEVEL);
        assert!(z.len() < 32, "{} bytes for zeros", z.len());
        assert_eq!(
            decode_coefficients(ZIGZAG_PLANES_ZSTD, &z, 4096).unwrap(),
            zeros
        );
        let records: Vec<[u8; 5]> = (0..500u32)
            .map(|i| [(i % 7) as u8, i as u8, (i >> 8) as u8, 3, (i % 3) as u8])
            .collect();
        for enc in DIAMOND_ENCODINGS {
            let bytes = encode_meta(enc, &records, DEFAULT_ZSTD_LEVEL);
            assert_eq!(decode_meta(enc, &bytes, records.len()).unwrap(), records);
            assert!(decode_meta(enc, &bytes, 499).is_err());
            // The planes the cache keeps hold the same records.
            let planes = decode_meta_planes(enc, &bytes, records.len()).unwrap();
            let kept = crate::store::meta_planes::MetaPlanes::from_planes(planes);
            assert_eq!(kept.len(), records.len());
            for (i, r) in records.iter().enumerate() {
                assert_eq!(kept.get(i), Some(*r), "{enc} record {i}");
            }
            assert_eq!(kept.get(records.len()), None);
            assert_eq!(kept.records(), records);
            assert_eq!(
                crate::store::meta_planes::MetaPlanes::from_records(&records),
                kept
            );
        }
    }

    #[test]
    fn based_metadata_codes_need_only_their_low_bytes() {
        // A chunk's ranges high on the grid but within 256 codes of each
        // other: relative to the least lo, the high planes are constant.
        let mut rng = crate::input::rng::SplitMix64::new(9);
        let records: Vec<[u8; 5]> = (0..4096)
            .map(|_| {
                let lo = 40_000 + rng.below(200) as u16;
                let hi = lo + rng.below(50) as u16;
                let [l0, l1] = lo.to_le_bytes();
                let [h0, h1] = hi.to_le_bytes();
                [rng.below(256) as u8, l0, l1, h0, h1]
            })
            .collect();
        let plain = encode_meta(Q5_PLANES_ZSTD, &records, DEFAULT_ZSTD_LEVEL);
        let based = encode_meta(Q5_BASED_PLANES_ZSTD, &records, DEFAULT_ZSTD_LEVEL);
        assert_eq!(
            decode_meta(Q5_BASED_PLANES_ZSTD, &based, 4096).unwrap(),
            records
        );
        // The error plane and the two low planes are incompressible noise
        // here: about 3 bytes a record, where the plain planes carry the
        // varying high bytes too.
        assert!(based.len() < 3 * 4096 + 256, "{} bytes", based.len());
        assert!(
            based.len() < plain.len(),
            "{} against {}",
            based.len(),
            plain.len()
        );
    }

    #[test]
    fn every_plane_count_round_trips_through_the_reused_buffer() {
        // Magnitudes needing 0 to 4 zigzag bytes, in decreasing chunk sizes
        // (the thread's scratch buffer is reused, never shrunk), then
        // increasing.
        let widths = [0u32, 7, 15, 23, 30];
        for (round, &bits) in widths.iter().chain(widths.iter().rev()).enumerate() {
            let n = 5000 - 400 * round;
            let values: Vec<f32> = (0..n as i64)
                .map(|i| {
                    let m = if bits == 0 {
                        0
                    } else {
                        (i * 7919) % (1 << bits)
                    };
                    (if i % 2 == 0 { m } else { -m }) as f32
                })
                .collect();
            let bytes = encode_coefficients(ZIGZAG_PLANES_ZSTD, &values, DEFAULT_ZSTD_LEVEL);
            let back = decode_coefficients(ZIGZAG_PLANES_ZSTD, &bytes, n).unwrap();
            assert_eq!(back, values, "{bits}-bit magnitudes, {n} values");
            let words: Vec<u32> = values.iter().map(|v| v.to_bits()).collect();
            let floats = encode_coefficients(F32_PLANES_ZSTD, &values, DEFAULT_ZSTD_LEVEL);
            let back = decode_coefficients(F32_PLANES_ZSTD, &floats, n).unwrap();
            assert_eq!(back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), words);
        }
        for p in 0..=4 {
            let mask = ((1u64 << (8 * p)) - 1) as u32;
            let words: Vec<u32> = (0..999u32)
                .map(|i| i.wrapping_mul(2654435761) & mask)
                .collect();
            assert_eq!(
                unplanes(&planes(&words, p), p, words.len(), |w| w),
                words,
                "{p} planes"
            );
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for enc in COEFFICIENT_ENCODINGS {
            assert!(
                decode_coefficients(enc, &[1, 2, 3, 4, 5], 7).is_err(),
                "{enc}"
            );
        }
        for enc in DIAMOND_ENCODINGS {
            assert!(decode_meta(enc, &[9; 11], 3).is_err(), "{enc}");
        }
        // The thread's reused decompression context still works afterwards.
        let values: Vec<f32> = (0..300).map(|i| (i % 17) as f32 - 8.0).collect();
        let bytes = encode_coefficients(ZIGZAG_PLANES_ZSTD, &values, DEFAULT_ZSTD_LEVEL);
        assert_eq!(
            decode_coefficients(ZIGZAG_PLANES_ZSTD, &bytes, 300).unwrap(),
            values
        );
    }
}
