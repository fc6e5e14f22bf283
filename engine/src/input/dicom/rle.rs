//! RLE Lossless frames (DICOM PS3.5 Annex G): a header of 16 little-endian
//! u32 (the segment count, then up to 15 segment offsets), then one
//! PackBits segment for each byte of a sample, most significant first.

/// Decodes the RLE frame `data` of `pixels` samples of `bytes` bytes into
/// `out`, little-endian; otherwise says what is wrong.
pub(super) fn decode(
    data: &[u8],
    pixels: usize,
    bytes: usize,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    if data.len() < 64 {
        return Err(format!(
            "RLE Lossless pixel data of {} bytes, shorter than their 64-byte header",
            data.len()
        ));
    }
    let word = |i: usize| {
        u32::from_le_bytes([
            data[4 * i],
            data[4 * i + 1],
            data[4 * i + 2],
            data[4 * i + 3],
        ]) as usize
    };
    let segments = word(0);
    if segments != bytes {
        return Err(format!(
            "the RLE header declares {segments} segment(s), but a greyscale image of {} bits \
             allocated has {bytes}",
            8 * bytes
        ));
    }
    out.clear();
    out.resize(pixels * bytes, 0);
    let mut plane = Vec::with_capacity(pixels);
    for s in 0..segments {
        let start = word(1 + s);
        let end = if s + 1 < segments {
            word(2 + s)
        } else {
            data.len()
        };
        if start < 64 || start > end || end > data.len() {
            return Err(format!(
                "RLE segment {} spans bytes {start}..{end} of {} bytes of pixel data (out of \
                 range or out of order)",
                s + 1,
                data.len()
            ));
        }
        segment(&data[start..end], pixels, &mut plane)
            .map_err(|m| format!("RLE segment {} {m}", s + 1))?;
        // Segment s holds byte (bytes - 1 - s) of each little-endian sample.
        let byte = bytes - 1 - s;
        for (o, &b) in out.chunks_exact_mut(bytes).zip(&plane) {
            o[byte] = b;
        }
    }
    Ok(())
}

/// PackBits-decodes `src` into `plane`, which must come to `want` bytes;
/// one byte of padding may follow.
fn segment(src: &[u8], want: usize, plane: &mut Vec<u8>) -> Result<(), String> {
    plane.clear();
    let mut i = 0;
    let short = |got: usize| {
        format!("decodes to {got} bytes, fewer than the {want} of the image (truncated)")
    };
    while plane.len() < want {
        let Some(&n) = src.get(i) else {
            return Err(short(plane.len()));
        };
        i += 1;
        let n = n as i8;
        if n == -128 {
            continue;
        }
        // 0..=127: n + 1 bytes copied; -127..=-1: the next byte 1 - n times.
        let run = if n >= 0 {
            n as usize + 1
        } else {
            (1 - n as isize) as usize
        };
        if plane.len() + run > want {
            return Err(format!(
                "decodes to more than the {want} bytes of the image (a run of {run} at \
                 {} decoded)",
                plane.len()
            ));
        }
        if n >= 0 {
            let Some(literal) = src.get(i..i + run) else {
                return Err(short(plane.len() + src.len() - i));
            };
            plane.extend_from_slice(literal);
            i += run;
        } else {
            let Some(&b) = src.get(i) else {
                return Err(short(plane.len()));
            };
            plane.resize(plane.len() + run, b);
            i += 1;
        }
    }
    if src.len() - i > 1 {
        return Err(format!(
            "decodes to more than the {want} bytes of the image ({} bytes left after them)",
            src.len() - i
        ));
    }
    Ok(())
}
