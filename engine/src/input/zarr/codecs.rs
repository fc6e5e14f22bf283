//! Chunk decoding: a chunk file, or an inner chunk of a shard found by the
//! shard's index, decompressed (zlib, gzip, zstd, Blosc, in a chain) to
//! exactly the bytes of its chunk, and its axes brought to C order.

use super::metadata::{ArrayMeta, Compressor, Shard, MAX_CHUNK_BYTES};
use crate::error::{Error, Result};
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The shard indices read for one slab, by shard file (`None`: the shard
/// is not stored), so that each is read once however many of its chunks
/// the slab needs.
#[derive(Default)]
pub(super) struct ShardIndices(Mutex<HashMap<PathBuf, Option<Arc<Vec<u64>>>>>);

/// Reads the chunk at grid index `key` of `meta` (an inner chunk of a
/// shard for a sharded array): the file that holds it, and `None` when it
/// is not stored (its samples are the fill value), else its decoded bytes,
/// exactly [`ArrayMeta::chunk_bytes`] of them, in C order (the byte order
/// of each sample still that of the array).
pub(super) fn read_chunk(
    meta: &ArrayMeta,
    key: &[u64],
    shards: &ShardIndices,
) -> Result<(PathBuf, Option<Vec<u8>>)> {
    let Some(shard) = &meta.shard else {
        let file = meta.dir.join(meta.key.name(key));
        let chunk = read_chunk_file(meta, &file)?;
        return Ok((file, chunk));
    };
    let outer: Vec<u64> = key
        .iter()
        .zip(&shard.per_shard)
        .map(|(k, n)| k / n)
        .collect();
    let file = meta.dir.join(meta.key.name(&outer));
    let cached = shards.0.lock().expect("no panics").get(&file).cloned();
    let index = match cached {
        Some(index) => index,
        None => {
            let index = read_shard_index(shard, &file)?.map(Arc::new);
            let mut map = shards.0.lock().expect("no panics");
            map.insert(file.clone(), index.clone());
            index
        }
    };
    let Some(index) = index else {
        return Ok((file, None));
    };
    // The chunk's place in its shard, C order.
    let at = key
        .iter()
        .zip(&shard.per_shard)
        .fold(0u64, |acc, (k, n)| acc * n + k % n) as usize;
    let (offset, len) = (index[2 * at], index[2 * at + 1]);
    if (offset, len) == (u64::MAX, u64::MAX) {
        return Ok((file, None));
    }
    let inner = |e: Error| match e {
        Error::Format { path, message } => Error::Format {
            path,
            message: format!("inner chunk {key:?}: {message}"),
        },
        other => other,
    };
    let mut f = std::fs::File::open(&file).map_err(|e| Error::io(&file, e))?;
    f.seek(SeekFrom::Start(offset))
        .map_err(|e| Error::io(&file, e))?;
    let mut data = Vec::new();
    data.try_reserve_exact(len as usize)
        .map_err(|_| Error::format(&file, format!("inner chunk {key:?}: {len} bytes")))?;
    f.take(len)
        .read_to_end(&mut data)
        .map_err(|e| Error::io(&file, e))?;
    if data.len() as u64 != len {
        return Err(Error::format(
            &file,
            format!(
                "inner chunk {key:?}: the shard ends before the chunk's {len} bytes at {offset}"
            ),
        ));
    }
    let chunk = decode_stored(meta, &file, data).map_err(inner)?;
    Ok((file, Some(chunk)))
}

/// The index of the shard file `file`: `(offset, length)` of each chunk,
/// checked to lie in the file (and against its CRC-32C); `None` when the
/// shard is not stored.
fn read_shard_index(shard: &Shard, file: &Path) -> Result<Option<Vec<u64>>> {
    let Some(size) = stored_len(file)? else {
        return Ok(None);
    };
    let bytes = shard.index_bytes();
    if size < bytes {
        return Err(Error::format(
            file,
            format!(
                "shard is truncated: its index of {} chunks takes {bytes} bytes, the file holds \
                 {size}",
                shard.chunks()
            ),
        ));
    }
    let mut f = std::fs::File::open(file).map_err(|e| Error::io(file, e))?;
    let start = if shard.index_at_end { size - bytes } else { 0 };
    f.seek(SeekFrom::Start(start))
        .map_err(|e| Error::io(file, e))?;
    let mut raw = vec![0u8; bytes as usize];
    f.read_exact(&mut raw).map_err(|e| Error::io(file, e))?;
    let entries = (shard.chunks() * 16) as usize;
    if shard.index_crc {
        let stored = u32::from_le_bytes(raw[entries..].try_into().expect("4 bytes"));
        if crc32c::crc32c(&raw[..entries]) != stored {
            return Err(Error::format(
                file,
                "shard index is damaged: its CRC-32C does not match",
            ));
        }
    }
    let index: Vec<u64> = raw[..entries]
        .chunks_exact(8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    for (i, pair) in index.chunks_exact(2).enumerate() {
        let (offset, len) = (pair[0], pair[1]);
        if (offset, len) == (u64::MAX, u64::MAX) {
            continue;
        }
        let inside = offset.checked_add(len).is_some_and(|end| end <= size);
        if !inside || len > MAX_CHUNK_BYTES {
            return Err(Error::format(
                file,
                format!(
                    "shard index is damaged: chunk {i} of the shard is {len} bytes at {offset}, \
                     past the file's {size} bytes"
                ),
            ));
        }
    }
    Ok(Some(index))
}

/// The length of the chunk or shard file `file`, `None` when it is not
/// stored (its samples are the fill value); refused unless a regular file.
fn stored_len(file: &Path) -> Result<Option<u64>> {
    match std::fs::metadata(file) {
        Ok(info) if info.is_file() => Ok(Some(info.len())),
        Ok(_) => crate::regular_file::check(file).map(|_| None),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(file, e)),
    }
}

/// Reads the chunk file `file` of `meta` (see [`read_chunk`]).
fn read_chunk_file(meta: &ArrayMeta, file: &Path) -> Result<Option<Vec<u8>>> {
    let Some(len) = stored_len(file)? else {
        return Ok(None);
    };
    let want = meta.chunk_bytes();
    if meta.compressors.is_empty() && len != want as u64 {
        // Uncompressed: the size is known before anything is read.
        return Err(Error::format(file, wrong_size(meta, want, len)));
    }
    let data = std::fs::read(file).map_err(|e| Error::io(file, e))?;
    decode_stored(meta, file, data).map(Some)
}

/// The stored bytes `data` of a chunk (from `file`) decoded to the chunk's
/// bytes, in C order.
fn decode_stored(meta: &ArrayMeta, file: &Path, data: Vec<u8>) -> Result<Vec<u8>> {
    let want = meta.chunk_bytes();
    let bytes = if meta.compressors.is_empty() {
        data
    } else {
        decompress(meta, file, data, want)?
    };
    if bytes.len() != want {
        return Err(Error::format(
            file,
            wrong_size(meta, want, bytes.len() as u64),
        ));
    }
    Ok(match &meta.order {
        None => bytes,
        Some(order) => to_c_order(&bytes, &meta.chunks, order, meta.dtype.bytes()),
    })
}

/// "chunk is truncated / too long: a chunk of … is exactly N bytes, the
/// file holds M" (or "it decompresses to M", "to more").
fn wrong_size(meta: &ArrayMeta, want: usize, got: u64) -> String {
    let verdict = if got < want as u64 {
        "truncated"
    } else {
        "too long"
    };
    let found = match (meta.compressors.is_empty(), got > want as u64) {
        (true, _) => format!("the file holds {got}"),
        (false, false) => format!("it decompresses to {got}"),
        (false, true) => "it decompresses to more".to_string(),
    };
    let shape: Vec<String> = meta.chunks.iter().map(u64::to_string).collect();
    format!(
        "chunk is {verdict}: a chunk of {} samples of {} is exactly {want} bytes, {found}",
        shape.join("x"),
        meta.dtype.name(),
    )
}

/// Decompresses `file` through the compressors of `meta` (the last applied
/// undone first), reading at most `want + 1` decoded bytes: a chunk that
/// decodes to more is refused without inflating the rest. A Blosc frame's
/// header gives its decoded size, checked before it is decoded.
fn decompress(meta: &ArrayMeta, file: &Path, mut data: Vec<u8>, want: usize) -> Result<Vec<u8>> {
    let len = data.len() as u64;
    let mut end = meta.compressors.len();
    while end > 0 {
        // The innermost stage decodes to the chunk; an outer one to the
        // input of the next (bounded by the largest chunk).
        if meta.compressors[end - 1] == Compressor::Blosc {
            let limit = if end == 1 {
                want
            } else {
                MAX_CHUNK_BYTES as usize
            };
            data = super::blosc::decode(&data, limit).map_err(|reason| {
                Error::format(
                    file,
                    format!("chunk cannot be decompressed (blosc): {reason}"),
                )
            })?;
            end -= 1;
            continue;
        }
        // A run of streamed compressors.
        let mut start = end - 1;
        while start > 0 && meta.compressors[start - 1] != Compressor::Blosc {
            start -= 1;
        }
        let run = &meta.compressors[start..end];
        let limit = if start == 0 {
            want
        } else {
            MAX_CHUNK_BYTES as usize
        };
        data = stream_decompress(meta, file, &data, run, len, limit)?;
        end = start;
    }
    if data.len() != want {
        return Err(Error::format(
            file,
            wrong_size(meta, want, data.len() as u64),
        ));
    }
    Ok(data)
}

/// Decodes `stored` through the streamed compressors `run` (the last
/// applied undone first), at most `limit + 1` bytes of it.
fn stream_decompress(
    meta: &ArrayMeta,
    file: &Path,
    stored: &[u8],
    run: &[Compressor],
    len: u64,
    limit: usize,
) -> Result<Vec<u8>> {
    let mut reader: Box<dyn Read + '_> = Box::new(stored);
    for c in run.iter().rev() {
        let input = std::io::BufReader::new(reader);
        reader = match c {
            Compressor::Zlib => Box::new(flate2::bufread::ZlibDecoder::new(input)),
            Compressor::Gzip => Box::new(flate2::bufread::GzDecoder::new(input)),
            Compressor::Zstd => Box::new(
                zstd::stream::read::Decoder::with_buffer(input).map_err(|e| Error::io(file, e))?,
            ),
            Compressor::Blosc => unreachable!("Blosc frames are decoded whole"),
        };
    }
    // Grown as data arrive: a small file claiming a large chunk allocates
    // only what it decodes to.
    let mut out = Vec::with_capacity(limit.min(len.saturating_mul(64) as usize) + 1);
    reader
        .take(limit as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| {
            let names: Vec<&str> = meta.compressors.iter().map(|c| c.name()).collect();
            let reason = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                "it ends early".to_string()
            } else {
                e.to_string()
            };
            Error::format(
                file,
                format!(
                    "chunk cannot be decompressed ({}): {reason}",
                    names.join(", then ")
                ),
            )
        })?;
    Ok(out)
}

/// The samples of a chunk stored with its axes in `order` (`order[k]` is
/// the array axis of stored axis k), rearranged in C order of `shape`.
pub(super) fn to_c_order(src: &[u8], shape: &[u64], order: &[usize], size: usize) -> Vec<u8> {
    let n = shape.len();
    // C strides of the array's axes, in samples.
    let mut stride = vec![1usize; n];
    for a in (0..n.saturating_sub(1)).rev() {
        stride[a] = stride[a + 1] * shape[a + 1] as usize;
    }
    // The stored shape, and the destination stride of each stored axis.
    let stored: Vec<usize> = order.iter().map(|&a| shape[a] as usize).collect();
    let step: Vec<usize> = order.iter().map(|&a| stride[a]).collect();
    let mut out = vec![0u8; src.len()];
    let mut index = vec![0usize; n];
    let mut at = 0usize;
    for sample in src.chunks_exact(size) {
        out[at * size..(at + 1) * size].copy_from_slice(sample);
        // The next stored index, last axis fastest.
        for k in (0..n).rev() {
            index[k] += 1;
            at += step[k];
            if index[k] < stored[k] {
                break;
            }
            at -= step[k] * stored[k];
            index[k] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::to_c_order;

    #[test]
    fn fortran_order_and_transposes_come_back_to_c_order() {
        // A 2x3x4 array, values = C index.
        let shape = [2u64, 3, 4];
        let c: Vec<u8> = (0..24).collect();
        // Stored in F order: the first axis fastest.
        let mut f = Vec::new();
        for x in 0..4 {
            for y in 0..3 {
                for z in 0..2 {
                    f.push(c[z * 12 + y * 4 + x]);
                }
            }
        }
        assert_eq!(to_c_order(&f, &shape, &[2, 1, 0], 1), c);
        // Stored as (y, x, z).
        let mut t = Vec::new();
        for y in 0..3 {
            for x in 0..4 {
                for z in 0..2 {
                    t.push(c[z * 12 + y * 4 + x]);
                }
            }
        }
        assert_eq!(to_c_order(&t, &shape, &[1, 2, 0], 1), c);
        // Two-byte samples move whole.
        let wide: Vec<u8> = f.iter().flat_map(|&v| [v, 100 + v]).collect();
        let back = to_c_order(&wide, &shape, &[2, 1, 0], 2);
        let want: Vec<u8> = c.iter().flat_map(|&v| [v, 100 + v]).collect();
        assert_eq!(back, want);
    }
}
