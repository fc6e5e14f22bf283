//! ParaView's parallel image data (`.pvti`), as `vtkXMLPImageDataWriter`
//! and parallel simulation codes write it: a header naming the pieces of
//! one image, each a `.vti` file ([`crate::input::vti`]) covering a
//! sub-extent, read as one volume.
//!
//! - `<VTKFile type="PImageData">`, `<PImageData WholeExtent Origin
//!   Spacing>` (the first sample at `Origin + x0·Spacing`), and its
//!   `<Piece Extent Source>` elements; `GhostLevel` is not needed: where
//!   pieces overlap (ghost points), the piece earlier in x gives the sample.
//! - Each `Source` is a regular file inside the header's folder (links
//!   resolved) unless `--data-anywhere`, as NRRD's data files; its image
//!   must have the piece's extent, the header's spacing, and the type and
//!   byte order of the other pieces. ASCII pieces are refused.
//! - The pieces are read row by row, each through its own stream, opened
//!   when the rows reach it and closed after its last: the streamed encoder
//!   holds a row of each piece a slice crosses, never a whole piece.
//!
//! A point no piece covers, a piece outside the whole extent, and pieces
//! that disagree are [`Error::Format`] errors naming the file.

use super::staged::{Blocks, Staged};
use super::vti::{image_attributes, six_integers, Attributes};
use super::{quoted, SampleStream};
use crate::error::{Error, Result};
use crate::input::volume::Volume;
use quick_xml::events::Event;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// Reads a `.pvti` image (its pieces beside it).
pub fn read_pvti(path: &Path, data_anywhere: bool) -> Result<Volume> {
    super::volume_from_stream(open_sample_stream(path, data_anywhere)?)
}

/// One piece: its extent and file.
#[derive(Clone, Debug, PartialEq)]
struct Piece {
    extent: [i64; 6],
    source: PathBuf,
}

/// What a `.pvti` header says.
#[derive(Debug, PartialEq)]
struct PvtiHeader {
    extent: [i64; 6],
    spacing: [f64; 3],
    origin: [f64; 3],
    pieces: Vec<Piece>,
}

/// Opens a `.pvti` image's samples as one stream (the pieces' rows in the
/// image's order), its pieces' headers read and checked.
pub(crate) fn open_sample_stream(path: &Path, data_anywhere: bool) -> Result<SampleStream> {
    let h = read_header(path, data_anywhere)?;
    let bad = |m: String| Error::format(path, m);
    let dims = extent_dims(&h.extent).ok_or_else(|| bad("the WholeExtent overflows".into()))?;
    // Every piece's header, checked against the others; the first opened
    // stream gives the type and the note.
    let mut first: Option<SampleStream> = None;
    let mut compressed = false;
    for p in &h.pieces {
        let inside = (0..3).all(|i| {
            h.extent[2 * i] <= p.extent[2 * i] && p.extent[2 * i + 1] <= h.extent[2 * i + 1]
        });
        if !inside {
            return Err(bad(format!(
                "the piece {} of extent {:?} reaches beyond the WholeExtent {:?}",
                p.source.display(),
                p.extent,
                h.extent
            )));
        }
        let s = open_piece(&p.source)?;
        let want = extent_dims(&p.extent).expect("inside the whole extent");
        if s.dims != want {
            return Err(bad(format!(
                "the piece {} holds {:?} samples, its Extent {:?} says {want:?}",
                p.source.display(),
                s.dims,
                p.extent
            )));
        }
        if s.spacing != h.spacing {
            return Err(bad(format!(
                "the piece {} has spacing {:?}, the image {:?}",
                p.source.display(),
                s.spacing,
                h.spacing
            )));
        }
        compressed |= s.compressed;
        if let Some(f) = &first {
            if (s.disk_type, s.big_endian) != (f.disk_type, f.big_endian) {
                return Err(bad(format!(
                    "the pieces' samples differ: {} holds {} ({}), {} holds {} ({})",
                    f.data_path.display(),
                    f.disk_type.name(),
                    endian(f.big_endian),
                    p.source.display(),
                    s.disk_type.name(),
                    endian(s.big_endian)
                )));
            }
        } else {
            first = Some(s);
        }
    }
    let first = first.ok_or_else(|| bad("no <Piece> elements".into()))?;
    let sample = first.disk_type.bytes();
    // In the order of their first rows (z, then y); a stable sort keeps the
    // header's order among pieces that start together.
    let mut pieces = h.pieces;
    pieces.sort_by_key(|p| (p.extent[4], p.extent[2]));
    let rows = Rows {
        path: path.to_path_buf(),
        extent: h.extent,
        pieces,
        open: Vec::new(),
        unopened: 0,
        sample,
        row: 0,
        rows: dims[1] as u64 * dims[2] as u64,
        width: dims[0] * sample,
        scratch: Vec::new(),
    };
    let origin = std::array::from_fn(|i| h.origin[i] + h.extent[2 * i] as f64 * h.spacing[i]);
    Ok(SampleStream {
        dims,
        disk_type: first.disk_type,
        volume_type: first.volume_type,
        conversion: first.conversion,
        big_endian: first.big_endian,
        spacing: h.spacing,
        origin,
        scale: None,
        data_path: path.to_path_buf(),
        reader: Box::new(Staged::new(rows)),
        compressed,
        what: "the pieces' data".into(),
    })
}

fn endian(big: bool) -> &'static str {
    if big {
        "big-endian"
    } else {
        "little-endian"
    }
}

/// A piece's samples as a stream; an ASCII piece is refused.
fn open_piece(source: &Path) -> Result<SampleStream> {
    super::vti::open_sample_stream(source)?.ok_or_else(|| {
        Error::format(
            source,
            "an ASCII piece of a .pvti image: tetralod reads binary or appended pieces",
        )
    })
}

/// Samples per axis of an extent, if they are addressable.
fn extent_dims(e: &[i64; 6]) -> Option<[usize; 3]> {
    let n = |i: usize| usize::try_from(e[2 * i + 1].checked_sub(e[2 * i])?.checked_add(1)?).ok();
    Some([n(0)?, n(1)?, n(2)?])
}

/// Parses the `.pvti` header: the image and its pieces' files.
fn read_header(path: &Path, data_anywhere: bool) -> Result<PvtiHeader> {
    let text = crate::regular_file::read(path)?;
    if text.len() > crate::limits::MAX_HEADER_BYTES {
        return Err(Error::format(
            path,
            format!(
                "{} bytes: too long for a .pvti header (the data are in its pieces)",
                text.len()
            ),
        ));
    }
    let mut xml = quick_xml::Reader::from_reader(BufReader::new(&text[..]));
    let malformed = |e: quick_xml::Error| Error::format(path, format!("malformed XML: {e}"));
    let bad = |m: String| Error::format(path, m);
    let mut file = false;
    let mut image: Option<([i64; 6], [f64; 3], [f64; 3])> = None;
    let mut pieces = Vec::new();
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let e = match xml.read_event_into(&mut buf).map_err(malformed)? {
            Event::Start(e) | Event::Empty(e) => e,
            Event::Eof => break,
            _ => continue,
        };
        let a = Attributes::of(path, &e)?;
        match e.local_name().as_ref() {
            b"VTKFile" => match a.get("type") {
                Some("PImageData") => file = true,
                other => {
                    return Err(bad(format!(
                        "a VTK XML file of type {}: a .pvti holds PImageData",
                        quoted(other.unwrap_or(""))
                    )))
                }
            },
            _ if !file => return Err(bad("not a VTK XML file (no <VTKFile>)".into())),
            b"PImageData" => image = Some(image_attributes(path, &a)?),
            b"Piece" => {
                let extent = a
                    .get("Extent")
                    .and_then(six_integers)
                    .filter(|e| (0..3).all(|i| e[2 * i] <= e[2 * i + 1]));
                let (Some(extent), Some(source)) = (extent, a.get("Source")) else {
                    return Err(bad(
                        "a <Piece> without an Extent of six integers x0 x1 y0 y1 z0 z1 or a \
                         Source"
                            .into(),
                    ));
                };
                let source = super::detached_data_file(path, source, data_anywhere)?;
                pieces.push(Piece { extent, source });
            }
            _ => {}
        }
    }
    if !file {
        return Err(bad("not a VTK XML file (no <VTKFile>)".into()));
    }
    let (extent, spacing, origin) = image.ok_or_else(|| bad("no <PImageData> element".into()))?;
    Ok(PvtiHeader {
        extent,
        spacing,
        origin,
        pieces,
    })
}

/// The image's rows (x fastest, then y, then z), each put together from
/// the rows of the pieces that cross it, in x order.
struct Rows {
    path: PathBuf,
    extent: [i64; 6],
    pieces: Vec<Piece>,
    /// The pieces' streams, opened at their first row and dropped after
    /// their last: (piece index, stream).
    open: Vec<(usize, Box<dyn Read + Send>)>,
    /// The first piece not yet opened.
    unopened: usize,
    /// Bytes of one sample.
    sample: usize,
    /// Rows put together, and their number.
    row: u64,
    rows: u64,
    /// Bytes of a row.
    width: usize,
    /// A piece's row.
    scratch: Vec<u8>,
}

impl Rows {
    fn fail(&self, m: String) -> std::io::Error {
        std::io::Error::other(Error::format(&self.path, m))
    }

    /// Puts the next row together in `row` (`width` bytes).
    fn assemble(&mut self, row: &mut [u8]) -> std::io::Result<()> {
        let ny = (self.extent[3] - self.extent[2] + 1) as u64;
        let y = self.extent[2] + (self.row % ny) as i64;
        let z = self.extent[4] + (self.row / ny) as i64;
        // Pieces whose rows start here are opened (the pieces are in the
        // order of their first rows); those past their last row closed.
        while let Some(p) = self.pieces.get(self.unopened) {
            if (p.extent[4], p.extent[2]) != (z, y) {
                break;
            }
            let s = open_piece(&p.source).map_err(std::io::Error::other)?;
            self.open.push((self.unopened, s.reader));
            self.unopened += 1;
        }
        let pieces = &self.pieces;
        self.open.retain(|(i, _)| {
            let e = &pieces[*i].extent;
            z < e[5] || (z == e[5] && y <= e[3])
        });
        // This row's pieces, in x order.
        self.open.sort_by_key(|(i, _)| pieces[*i].extent[0]);
        let mut next = self.extent[0];
        for (i, reader) in self.open.iter_mut() {
            let e = &pieces[*i].extent;
            if !(e[2] <= y && y <= e[3]) {
                continue;
            }
            if e[0] > next {
                break;
            }
            let width = (e[1] - e[0] + 1) as usize * self.sample;
            self.scratch.resize(width, 0);
            reader.read_exact(&mut self.scratch).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    std::io::Error::other(Error::format(
                        &pieces[*i].source,
                        "the piece's data end before its last row",
                    ))
                } else {
                    e
                }
            })?;
            // Ghost points: what an earlier piece gave is kept.
            if e[1] >= next {
                let from = ((next - e[0]) as usize) * self.sample;
                let to = ((next - self.extent[0]) as usize) * self.sample;
                let n = width - from;
                row[to..to + n].copy_from_slice(&self.scratch[from..]);
                next = e[1] + 1;
            }
        }
        if next <= self.extent[1] {
            return Err(self.fail(format!(
                "no piece covers x = {next} of the row y = {y}, z = {z}"
            )));
        }
        self.row += 1;
        Ok(())
    }
}

impl Blocks for Rows {
    fn next_block(&mut self, block: &mut Vec<u8>) -> std::io::Result<bool> {
        if self.row == self.rows {
            return Ok(false);
        }
        block.resize(self.width, 0);
        self.assemble(block)?;
        Ok(true)
    }
}
