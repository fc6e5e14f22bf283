//! JPEG Lossless frames (process 14, ITU T.81 Annex H) decoded by the
//! `jpeg-decoder` crate, after a walk over the stream's markers up to its
//! scan that refuses what that crate does not decode right: restart
//! intervals and point transforms (it predicts from unshifted neighbours
//! and does not reset the prediction at restarts), and more than one
//! component.

use super::parse::Frame;

/// Decodes the JPEG Lossless frame `data` of `frame`'s size into `out`,
/// little-endian; otherwise says what is wrong.
pub(super) fn decode(data: &[u8], frame: Frame, out: &mut Vec<u8>) -> Result<(), String> {
    let precision = check_stream(data, frame)?;
    let mut decoder = jpeg_decoder::Decoder::new(data);
    decoder.set_max_decoding_buffer_size(2 * frame.columns * frame.rows);
    let decoded = decoder
        .decode()
        .map_err(|e| format!("JPEG Lossless pixel data: {e}"))?;
    let pixels = frame.columns * frame.rows;
    // The crate gives one byte a sample at 8 bits of precision, else two
    // in native byte order.
    let wide = precision != 8;
    if decoded.len() != pixels * if wide { 2 } else { 1 } {
        return Err(format!(
            "JPEG Lossless pixel data decode to {} bytes for {pixels} samples",
            decoded.len()
        ));
    }
    out.clear();
    match (wide, frame.bytes) {
        (false, 1) => out.extend_from_slice(&decoded),
        (false, _) => out.extend(decoded.iter().flat_map(|&b| [b, 0])),
        (true, 2) => out.extend(
            decoded
                .chunks_exact(2)
                .flat_map(|b| u16::from_ne_bytes([b[0], b[1]]).to_le_bytes()),
        ),
        (true, _) => {
            return Err(format!(
                "a JPEG precision of {precision} bits for an image of 8 bits allocated"
            ))
        }
    }
    Ok(())
}

/// Walks the markers of `data` up to its first scan: a lossless frame
/// (SOF3) of `frame`'s size and one component, no restart interval, one
/// component scanned without point transform. Returns the precision.
fn check_stream(data: &[u8], frame: Frame) -> Result<u8, String> {
    if !data.starts_with(&[0xFF, 0xD8]) {
        return Err("JPEG Lossless pixel data without a start of image (FFD8)".into());
    }
    let truncated = |i: usize| format!("JPEG Lossless pixel data truncated at byte {i}");
    let mut precision = None;
    let mut i = 2;
    loop {
        if data.get(i) != Some(&0xFF) {
            return Err(match data.get(i) {
                None => truncated(i),
                Some(b) => format!(
                    "JPEG Lossless pixel data hold {b:02X} at byte {i} where a marker was \
                     expected"
                ),
            });
        }
        while data.get(i) == Some(&0xFF) {
            i += 1;
        }
        let marker = *data.get(i).ok_or_else(|| truncated(i))?;
        i += 1;
        if marker == 0x01 || (0xD0..=0xD7).contains(&marker) {
            continue;
        }
        if marker == 0xD9 {
            return Err("JPEG Lossless pixel data end (FFD9) before any scan".into());
        }
        let len = match data.get(i..i + 2) {
            Some(b) => u16::from_be_bytes([b[0], b[1]]) as usize,
            None => return Err(truncated(i)),
        };
        if len < 2 {
            return Err(format!("JPEG marker FF{marker:02X} of length {len}"));
        }
        let segment = data
            .get(i + 2..i + len)
            .ok_or_else(|| truncated(data.len()))?;
        let short = || format!("JPEG marker FF{marker:02X} of {len} bytes is too short");
        match marker {
            0xC3 => {
                if segment.len() < 6 {
                    return Err(short());
                }
                let rows = u16::from_be_bytes([segment[1], segment[2]]) as usize;
                let columns = u16::from_be_bytes([segment[3], segment[4]]) as usize;
                if (columns, rows) != (frame.columns, frame.rows) {
                    return Err(format!(
                        "the JPEG frame is {columns}x{rows} pixels, the image {}x{}",
                        frame.columns, frame.rows
                    ));
                }
                if segment[5] != 1 {
                    return Err(format!(
                        "a JPEG frame of {} components; only greyscale (one) is read",
                        segment[5]
                    ));
                }
                precision = Some(segment[0]);
            }
            0xC0..=0xCF if !matches!(marker, 0xC4 | 0xC8 | 0xCC) => {
                return Err(format!(
                    "the JPEG frame (marker FF{marker:02X}) is not lossless (process 14, \
                     FFC3), although the transfer syntax is JPEG Lossless"
                ));
            }
            0xDD => {
                if segment.len() < 2 {
                    return Err(short());
                }
                let interval = u16::from_be_bytes([segment[0], segment[1]]);
                if interval != 0 {
                    return Err(format!(
                        "a JPEG restart interval ({interval} pixels) is not decoded correctly \
                         by the JPEG decoder used; decompress the series first"
                    ));
                }
            }
            0xDA => {
                let precision = precision
                    .ok_or_else(|| "a JPEG scan before its frame header (SOF3)".to_string())?;
                let components = *segment.first().ok_or_else(short)? as usize;
                let Some(&transform) = segment.get(3 + 2 * components) else {
                    return Err(short());
                };
                if components != 1 {
                    return Err(format!("a JPEG scan of {components} components"));
                }
                if transform & 0x0F != 0 {
                    return Err(format!(
                        "a JPEG point transform of {} bits is not decoded correctly by the \
                         JPEG decoder used; decompress the series first",
                        transform & 0x0F
                    ));
                }
                return Ok(precision);
            }
            _ => {}
        }
        i += len;
    }
}
