//! Wavefront OBJ output.
//!
//! Layout: a header comment `# tetralod mesh: N vertices, M triangles`, one
//! `v x y z` line per vertex (`v x y z r g b` when the mesh has colours, the
//! common vertex-colour extension), one `vn` line per vertex when the mesh
//! has normals, and one `f a//a b//b c//c` line per triangle (1-based; plain
//! `f a b c` without normals). Floats are written with the shortest decimal
//! that reads back to the same `f32` (exponent notation where shorter), so a
//! round trip is exact.

use super::Mesh;
use crate::error::{Error, Result};
use crate::store::atomic_write::write_atomically;
use std::io::{self, Write};
use std::path::Path;

/// Writes `mesh` to `path` as OBJ, replacing the file atomically.
pub fn write_obj(path: &Path, mesh: &Mesh) -> Result<()> {
    if let Some(problem) = mesh.inconsistency() {
        return Err(Error::invalid(format!(
            "{}: cannot write mesh: {problem}",
            path.display()
        )));
    }
    write_atomically(path, |w| write_obj_to(w, mesh))
}

/// Writes `mesh` as OBJ text to any writer (which should be buffered). The
/// mesh must be consistent (see [`Mesh::validate`]).
pub fn write_obj_to<W: Write>(w: &mut W, mesh: &Mesh) -> io::Result<()> {
    writeln!(
        w,
        "# tetralod mesh: {} vertices, {} triangles",
        mesh.positions.len(),
        mesh.triangles.len()
    )?;
    // Lines are assembled in one reused buffer: no allocation per line.
    let mut line: Vec<u8> = Vec::with_capacity(160);
    let mut put_line = |w: &mut W, tag: &[u8], values: &[f32]| -> io::Result<()> {
        line.clear();
        line.extend_from_slice(tag);
        for &x in values {
            line.push(b' ');
            push_float(&mut line, x)?;
        }
        line.push(b'\n');
        w.write_all(&line)
    };
    match &mesh.colors {
        Some(colors) => {
            for (p, c) in mesh.positions.iter().zip(colors) {
                put_line(w, b"v", &[p[0], p[1], p[2], c[0], c[1], c[2]])?;
            }
        }
        None => {
            for p in &mesh.positions {
                put_line(w, b"v", p)?;
            }
        }
    }
    for n in &mesh.normals {
        put_line(w, b"vn", n)?;
    }
    let with_normals = !mesh.normals.is_empty();
    // A face line is at most "f " + 3 * (" " + 10 digits + "//" + 10 digits) + "\n".
    let mut face = [0u8; 80];
    for t in &mesh.triangles {
        face[0] = b'f';
        let mut k = 1;
        for &i in t {
            face[k] = b' ';
            k += 1;
            k += put_decimal(&mut face[k..], u64::from(i) + 1);
            if with_normals {
                face[k] = b'/';
                face[k + 1] = b'/';
                k += 2;
                k += put_decimal(&mut face[k..], u64::from(i) + 1);
            }
        }
        face[k] = b'\n';
        w.write_all(&face[..=k])?;
    }
    Ok(())
}

/// Appends the shortest decimal that reads back as exactly `x` (`1`, `0.1`,
/// `1e-7`, `3.4028235e+38`...; `NaN`, `inf`, `-inf` for non-finite values).
fn push_float(line: &mut Vec<u8>, x: f32) -> io::Result<()> {
    if x.is_finite() {
        // serde_json's float formatter is shortest-round-trip and several
        // times faster than `Display`; it always writes a fraction or an
        // exponent, so drop a bare ".0".
        serde_json::to_writer(&mut *line, &x)?;
        if line.ends_with(b".0") {
            line.truncate(line.len() - 2);
        }
        Ok(())
    } else {
        write!(line, "{x}")
    }
}

/// Writes the decimal digits of `n` at the start of `out`; returns their
/// number.
fn put_decimal(out: &mut [u8], mut n: u64) -> usize {
    let mut digits = [0u8; 20];
    let mut len = 0;
    loop {
        digits[len] = b'0' + (n % 10) as u8;
        len += 1;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for (slot, &d) in out.iter_mut().zip(digits[..len].iter().rev()) {
        *slot = d;
    }
    len
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip() {
        let mut line = Vec::new();
        for x in [
            0.0f32,
            -0.0,
            1.0,
            -2.5,
            0.1,
            1.0 / 3.0,
            1e-7,
            1e-40,
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
            16777216.0,
            1e16,
            123456.79,
        ] {
            line.clear();
            push_float(&mut line, x).unwrap();
            let text = std::str::from_utf8(&line).unwrap();
            let back: f32 = text.parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{x} written as {text}");
        }
        for (x, expected) in [(1.0f32, "1"), (-0.0, "-0"), (0.25, "0.25"), (1e-7, "1e-7")] {
            line.clear();
            push_float(&mut line, x).unwrap();
            assert_eq!(std::str::from_utf8(&line).unwrap(), expected);
        }
        for (x, expected) in [
            (f32::NAN, "NaN"),
            (f32::INFINITY, "inf"),
            (f32::NEG_INFINITY, "-inf"),
        ] {
            line.clear();
            push_float(&mut line, x).unwrap();
            assert_eq!(std::str::from_utf8(&line).unwrap(), expected);
        }
    }

    #[test]
    fn decimal_digits() {
        let mut buf = [0u8; 20];
        for n in [0u64, 1, 9, 10, 99, 100, 4_294_967_296, u64::MAX] {
            let len = put_decimal(&mut buf, n);
            assert_eq!(std::str::from_utf8(&buf[..len]).unwrap(), n.to_string());
        }
    }
}
