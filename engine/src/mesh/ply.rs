//! PLY (Stanford polygon file) output and input.
//!
//! The writer produces `binary_little_endian 1.0` with vertex properties
//! `float x y z`, `float nx ny nz` (when the mesh has normals) and
//! `uchar red green blue` (when it has colours), and faces as
//! `property list uchar int vertex_indices`.
//!
//! The reader accepts `ascii`, `binary_little_endian` and
//! `binary_big_endian` files with scalar properties of any PLY type
//! (`char uchar short ushort int uint float double` and their `int8` ...
//! `float64` spellings). It takes `x y z`, `nx ny nz` and `red green blue`
//! (or `r g b`, `diffuse_red ...`) from the `vertex` element and
//! `vertex_indices` (or `vertex_index`) from the `face` element; polygons
//! with more than three corners are split into fans. Other elements and
//! properties are skipped.

use super::Mesh;
use crate::error::{Error, Result};
use crate::store::atomic_write::write_atomically;
use std::io::{self, Write};
use std::path::Path;

/// Writes `mesh` to `path` as binary little-endian PLY, replacing the file
/// atomically.
pub fn write_ply(path: &Path, mesh: &Mesh) -> Result<()> {
    if let Some(problem) = mesh.inconsistency() {
        return Err(Error::invalid(format!(
            "{}: cannot write mesh: {problem}",
            path.display()
        )));
    }
    if mesh.positions.len() > i32::MAX as usize {
        return Err(Error::invalid(format!(
            "{}: cannot write mesh: {} vertices do not fit PLY's int indices",
            path.display(),
            mesh.positions.len()
        )));
    }
    write_atomically(path, |w| write_ply_to(w, mesh))
}

/// Writes `mesh` as binary little-endian PLY to any writer (which should be
/// buffered). The mesh must be consistent (see [`Mesh::validate`]) and have
/// fewer than 2^31 vertices.
pub fn write_ply_to<W: Write>(w: &mut W, mesh: &Mesh) -> io::Result<()> {
    let with_normals = !mesh.normals.is_empty();
    let colors = mesh.colors.as_deref();
    let mut header = String::with_capacity(400);
    header.push_str("ply\nformat binary_little_endian 1.0\ncomment tetralod mesh\n");
    header.push_str(&format!("element vertex {}\n", mesh.positions.len()));
    header.push_str("property float x\nproperty float y\nproperty float z\n");
    if with_normals {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    header.push_str(&format!("element face {}\n", mesh.triangles.len()));
    header.push_str("property list uchar int vertex_indices\nend_header\n");
    w.write_all(header.as_bytes())?;

    let mut record = [0u8; 27];
    for (i, p) in mesh.positions.iter().enumerate() {
        let mut k = 0;
        for c in p {
            record[k..k + 4].copy_from_slice(&c.to_le_bytes());
            k += 4;
        }
        if with_normals {
            for c in &mesh.normals[i] {
                record[k..k + 4].copy_from_slice(&c.to_le_bytes());
                k += 4;
            }
        }
        if let Some(colors) = colors {
            for &c in &colors[i] {
                record[k] = color_byte(c);
                k += 1;
            }
        }
        w.write_all(&record[..k])?;
    }
    let mut face = [0u8; 13];
    face[0] = 3;
    for t in &mesh.triangles {
        for (j, &i) in t.iter().enumerate() {
            face[1 + 4 * j..5 + 4 * j].copy_from_slice(&(i as i32).to_le_bytes());
        }
        w.write_all(&face)?;
    }
    Ok(())
}

/// A colour component in `[0, 1]` as a byte (clamped, rounded).
fn color_byte(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Reads a PLY file (ascii or binary). Normals missing from the file are
/// computed from the triangles (area-weighted, unit length; zero for
/// vertices no triangle uses). Colours stored as integers are divided by the
/// type's maximum (255 for `uchar`), floating-point colours are taken as they
/// are.
pub fn read_ply(path: &Path) -> Result<Mesh> {
    let data = crate::regular_file::read(path)?;
    parse_ply(&data).map_err(|message| Error::format(path, message))
}

// ---------------------------------------------------------------------------
// Header

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// The value that means "full intensity" for a colour of this type.
    fn color_scale(self) -> f64 {
        match self {
            Scalar::I8 => 127.0,
            Scalar::U8 => 255.0,
            Scalar::I16 => 32767.0,
            Scalar::U16 => 65535.0,
            Scalar::I32 => 2147483647.0,
            Scalar::U32 => 4294967295.0,
            Scalar::F32 | Scalar::F64 => 1.0,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    /// Offset of the first body byte.
    body: usize,
}

fn parse_header(data: &[u8]) -> std::result::Result<Header, String> {
    let mut pos = 0;
    let mut next_line = || -> Option<&[u8]> {
        if pos >= data.len() {
            return None;
        }
        let rest = &data[pos..];
        let end = rest.iter().position(|&b| b == b'\n');
        let (line, advance) = match end {
            Some(e) => (&rest[..e], e + 1),
            None => (rest, rest.len()),
        };
        pos += advance;
        Some(line.strip_suffix(b"\r").unwrap_or(line))
    };
    if next_line() != Some(b"ply") {
        return Err("not a PLY file (bad magic: the first line must be 'ply')".into());
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_number = 1;
    loop {
        line_number += 1;
        let line = next_line().ok_or("header has no end_header line")?;
        let line = std::str::from_utf8(line)
            .map_err(|_| format!("header line {line_number} is not text"))?;
        let mut words = line.split_ascii_whitespace();
        let keyword = words.next().unwrap_or("");
        match keyword {
            "" | "comment" | "obj_info" => {}
            "format" => {
                let name = words.next().unwrap_or("");
                let version = words.next().unwrap_or("");
                format = Some(match name {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::BinaryLittleEndian,
                    "binary_big_endian" => Format::BinaryBigEndian,
                    _ => return Err(format!("unsupported PLY format '{name}'")),
                });
                if version != "1.0" && version != "1" {
                    return Err(format!("unsupported PLY version '{version}'"));
                }
            }
            "element" => {
                let name = words
                    .next()
                    .ok_or_else(|| format!("header line {line_number}: element without a name"))?;
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| {
                        format!("header line {line_number}: element '{name}' has no valid count")
                    })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let element = elements.last_mut().ok_or_else(|| {
                    format!("header line {line_number}: property before any element")
                })?;
                let bad = || format!("header line {line_number}: bad property '{line}'");
                let scalar = |name: Option<&str>| -> std::result::Result<Scalar, String> {
                    let name = name.ok_or_else(bad)?;
                    Scalar::from_name(name).ok_or_else(|| {
                        format!("header line {line_number}: unsupported property type '{name}'")
                    })
                };
                let first = words.next();
                let kind = if first == Some("list") {
                    let count = scalar(words.next())?;
                    let item = scalar(words.next())?;
                    if !count.is_integer() {
                        return Err(format!(
                            "header line {line_number}: list count type must be an integer type"
                        ));
                    }
                    Kind::List { count, item }
                } else {
                    Kind::Scalar(scalar(first)?)
                };
                let name = words.next().ok_or_else(bad)?;
                element.properties.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            "end_header" => break,
            other => {
                return Err(format!(
                    "header line {line_number}: unknown keyword '{other}'"
                ))
            }
        }
    }
    let format = format.ok_or("header has no format line")?;
    Ok(Header {
        format,
        elements,
        body: pos,
    })
}

// ---------------------------------------------------------------------------
// Body sources

/// Why a value could not be read.
enum ReadFailure {
    /// The body ended.
    End,
    /// An ascii token is not a number of the property's type.
    Bad(String),
}

trait Source {
    fn scalar(&mut self, t: Scalar) -> std::result::Result<f64, ReadFailure>;
}

struct Binary<'a> {
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
}

impl Binary<'_> {
    fn take<const N: usize>(&mut self) -> std::result::Result<[u8; N], ReadFailure> {
        let bytes = self
            .data
            .get(self.pos..self.pos + N)
            .ok_or(ReadFailure::End)?;
        self.pos += N;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }
}

impl Source for Binary<'_> {
    fn scalar(&mut self, t: Scalar) -> std::result::Result<f64, ReadFailure> {
        Ok(match t {
            Scalar::I8 => i8::from_le_bytes(self.take()?) as f64,
            Scalar::U8 => u8::from_le_bytes(self.take()?) as f64,
            Scalar::I16 => i16::from_le_bytes(self.take()?) as f64,
            Scalar::U16 => u16::from_le_bytes(self.take()?) as f64,
            Scalar::I32 => i32::from_le_bytes(self.take()?) as f64,
            Scalar::U32 => u32::from_le_bytes(self.take()?) as f64,
            Scalar::F32 => f32::from_le_bytes(self.take()?) as f64,
            Scalar::F64 => f64::from_le_bytes(self.take()?),
        })
    }
}

struct Ascii<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Source for Ascii<'_> {
    fn scalar(&mut self, t: Scalar) -> std::result::Result<f64, ReadFailure> {
        let rest = &self.data[self.pos..];
        let start = rest
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .ok_or(ReadFailure::End)?;
        let len = rest[start..]
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(rest.len() - start);
        self.pos += start + len;
        let token = &rest[start..start + len];
        let text = std::str::from_utf8(token).unwrap_or("");
        let bad = || ReadFailure::Bad(String::from_utf8_lossy(token).into_owned());
        if t.is_integer() {
            let v = text.parse::<i64>().map_err(|_| bad())?;
            let (lo, hi) = match t {
                Scalar::I8 => (i8::MIN as i64, i8::MAX as i64),
                Scalar::U8 => (0, u8::MAX as i64),
                Scalar::I16 => (i16::MIN as i64, i16::MAX as i64),
                Scalar::U16 => (0, u16::MAX as i64),
                Scalar::I32 => (i32::MIN as i64, i32::MAX as i64),
                _ => (0, u32::MAX as i64),
            };
            if v < lo || v > hi {
                return Err(bad());
            }
            Ok(v as f64)
        } else if t == Scalar::F32 {
            // Parse as f32 directly: going through f64 could round twice.
            text.parse::<f32>().map(f64::from).map_err(|_| bad())
        } else {
            text.parse::<f64>().map_err(|_| bad())
        }
    }
}

// ---------------------------------------------------------------------------
// Body

/// Where a vertex property goes.
#[derive(Clone, Copy)]
enum Slot {
    Position(usize),
    Normal(usize),
    Color(usize, f64),
    Skip,
}

fn parse_ply(data: &[u8]) -> std::result::Result<Mesh, String> {
    let header = parse_header(data)?;
    let body = &data[header.body..];
    match header.format {
        Format::Ascii => read_body(&header, body.len(), &mut Ascii { data: body, pos: 0 }),
        Format::BinaryLittleEndian | Format::BinaryBigEndian => read_body(
            &header,
            body.len(),
            &mut Binary {
                data: body,
                pos: 0,
                big_endian: header.format == Format::BinaryBigEndian,
            },
        ),
    }
}

fn find(props: &[Property], names: &[&str]) -> Option<usize> {
    names
        .iter()
        .find_map(|n| props.iter().position(|p| p.name == *n))
}

fn read_body<S: Source>(
    header: &Header,
    body_len: usize,
    src: &mut S,
) -> std::result::Result<Mesh, String> {
    let vertex = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or("header declares no vertex element")?;
    let vertex_count = vertex.count;
    if vertex_count > u32::MAX as usize {
        return Err(format!("{vertex_count} vertices are too many"));
    }

    // Vertex layout.
    let props = &vertex.properties;
    let scalar_at = |names: &[&str]| -> Option<(usize, Scalar)> {
        let i = find(props, names)?;
        match props[i].kind {
            Kind::Scalar(t) => Some((i, t)),
            Kind::List { .. } => None,
        }
    };
    let mut slots = vec![Slot::Skip; props.len()];
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let (i, _) = scalar_at(&[name])
            .ok_or_else(|| format!("vertex element has no scalar property '{name}'"))?;
        slots[i] = Slot::Position(axis);
    }
    let normal: Vec<_> = [["nx"], ["ny"], ["nz"]]
        .iter()
        .filter_map(|n| scalar_at(n))
        .collect();
    let has_normals = match normal.len() {
        0 => false,
        3 => {
            for (axis, &(i, _)) in normal.iter().enumerate() {
                slots[i] = Slot::Normal(axis);
            }
            true
        }
        _ => return Err("vertex element has some but not all of nx, ny, nz".into()),
    };
    let color: Vec<_> = [
        ["red", "r", "diffuse_red"],
        ["green", "g", "diffuse_green"],
        ["blue", "b", "diffuse_blue"],
    ]
    .iter()
    .filter_map(|n| scalar_at(n))
    .collect();
    let has_colors = color.len() == 3;
    if has_colors {
        for (channel, &(i, t)) in color.iter().enumerate() {
            slots[i] = Slot::Color(channel, t.color_scale());
        }
    }

    // Every record takes at least one byte: reserve no more than the body
    // could hold, so that a lying header cannot make us allocate too much.
    let budget = |n: usize| n.min(body_len);
    let mut mesh = Mesh {
        positions: Vec::with_capacity(budget(vertex_count)),
        normals: Vec::with_capacity(if has_normals { budget(vertex_count) } else { 0 }),
        colors: has_colors.then(|| Vec::with_capacity(budget(vertex_count))),
        triangles: Vec::new(),
    };
    let mut seen_vertices = false;
    let mut seen_faces = false;
    let mut polygon: Vec<u32> = Vec::new();

    for element in &header.elements {
        let truncated = |i: usize, failure: ReadFailure| match failure {
            ReadFailure::End => format!(
                "truncated body: element '{}' {} of {} ends early",
                element.name, i, element.count
            ),
            ReadFailure::Bad(token) => {
                format!("bad value '{}' in element '{}' {}", token, element.name, i)
            }
        };
        if element.name == "vertex" && !seen_vertices {
            seen_vertices = true;
            for i in 0..element.count {
                let mut p = [0f32; 3];
                let mut n = [0f32; 3];
                let mut c = [0f32; 3];
                for (prop, slot) in element.properties.iter().zip(&slots) {
                    match (prop.kind, *slot) {
                        (Kind::Scalar(t), Slot::Position(a)) => {
                            p[a] = src.scalar(t).map_err(|f| truncated(i, f))? as f32
                        }
                        (Kind::Scalar(t), Slot::Normal(a)) => {
                            n[a] = src.scalar(t).map_err(|f| truncated(i, f))? as f32
                        }
                        (Kind::Scalar(t), Slot::Color(a, scale)) => {
                            c[a] = (src.scalar(t).map_err(|f| truncated(i, f))? / scale) as f32
                        }
                        (kind, _) => skip(src, kind).map_err(|f| truncated(i, f))?,
                    }
                }
                if !p.iter().all(|x| x.is_finite()) {
                    return Err(format!(
                        "vertex {i} has a position that is not a finite number: {p:?}"
                    ));
                }
                mesh.positions.push(p);
                if has_normals {
                    mesh.normals.push(n);
                }
                if let Some(colors) = &mut mesh.colors {
                    colors.push(c);
                }
            }
        } else if element.name == "face" && !seen_faces {
            seen_faces = true;
            let list = find(&element.properties, &["vertex_indices", "vertex_index"])
                .filter(|&i| matches!(element.properties[i].kind, Kind::List { .. }))
                .ok_or("face element has no vertex_indices list")?;
            mesh.triangles.reserve(budget(element.count));
            for i in 0..element.count {
                for (j, prop) in element.properties.iter().enumerate() {
                    match prop.kind {
                        Kind::List { count, item } if j == list => {
                            let k = src.scalar(count).map_err(|f| truncated(i, f))?;
                            if k < 0.0 {
                                return Err(format!("face {i} has a negative corner count"));
                            }
                            polygon.clear();
                            for _ in 0..k as usize {
                                let v = src.scalar(item).map_err(|f| truncated(i, f))?;
                                if !(v >= 0.0 && v.fract() == 0.0 && (v as usize) < vertex_count) {
                                    return Err(format!(
                                        "face {i} refers to vertex {v} but the file has {vertex_count} vertices"
                                    ));
                                }
                                polygon.push(v as u32);
                            }
                            for q in 1..polygon.len().saturating_sub(1) {
                                mesh.triangles
                                    .push([polygon[0], polygon[q], polygon[q + 1]]);
                            }
                        }
                        kind => skip(src, kind).map_err(|f| truncated(i, f))?,
                    }
                }
            }
        } else {
            for i in 0..element.count {
                for prop in &element.properties {
                    skip(src, prop.kind).map_err(|f| truncated(i, f))?;
                }
            }
        }
    }
    if !has_normals {
        mesh.normals = super::area_weighted_normals(&mesh.positions, &mesh.triangles);
    }
    Ok(mesh)
}

fn skip<S: Source>(src: &mut S, kind: Kind) -> std::result::Result<(), ReadFailure> {
    match kind {
        Kind::Scalar(t) => {
            src.scalar(t)?;
        }
        Kind::List { count, item } => {
            let k = src.scalar(count)?.max(0.0) as usize;
            for _ in 0..k {
                src.scalar(item)?;
            }
        }
    }
    Ok(())
}
