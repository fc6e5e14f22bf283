//! Direct, array-of-rows implementations of the 2D schemes, written from
//! the specification and independent of `tetralod::paper::planar`: the reference
//! the planar and Figure 7 tests compare against.
#![allow(dead_code)]

/// Whole-sample mirror of a possibly negative index into `0..n`.
pub fn m(j: i64, n: usize) -> usize {
    let j = j.unsigned_abs() as usize;
    let p = 2 * (n - 1);
    let r = j % p;
    if r < n {
        r
    } else {
        p - r
    }
}

/// The lifting written directly from the masks on a `[y][x]` array with an
/// explicit mirror, octave by octave (an independent second code path).
pub fn direct_encode(dims: [usize; 2], octaves: u32, padded: &[f64]) -> Vec<f64> {
    let [px, py] = dims;
    let mut a: Vec<Vec<f64>> = (0..py).map(|y| padded[px * y..][..px].to_vec()).collect();
    for o in 0..octaves {
        let h = 1usize << o;
        let hi = h as i64;
        for y in (0..py).step_by(h) {
            for x in (0..px).step_by(h) {
                let (ox, oy) = ((x / h) % 2, (y / h) % 2);
                if ox == 1 && oy == 0 {
                    a[y][x] -= 0.5 * (a[y][x - h] + a[y][x + h]);
                } else if ox == 0 && oy == 1 {
                    a[y][x] -= 0.5 * (a[y - h][x] + a[y + h][x]);
                }
            }
        }
        for y in (0..py).step_by(2 * h) {
            for x in (0..px).step_by(2 * h) {
                let (xi, yi) = (x as i64, y as i64);
                let s = a[y][m(xi - hi, px)]
                    + a[y][m(xi + hi, px)]
                    + a[m(yi - hi, py)][x]
                    + a[m(yi + hi, py)][x];
                a[y][x] += 0.25 * s;
            }
        }
        for y in (h..py).step_by(2 * h) {
            for x in (h..px).step_by(2 * h) {
                a[y][x] -=
                    0.25 * (a[y - h][x - h] + a[y - h][x + h] + a[y + h][x - h] + a[y + h][x + h]);
            }
        }
        for y in (0..py).step_by(2 * h) {
            for x in (0..px).step_by(2 * h) {
                let (xi, yi) = (x as i64, y as i64);
                let mut s = 0.0;
                for (dx, dy) in [(-hi, -hi), (hi, -hi), (-hi, hi), (hi, hi)] {
                    s += a[m(yi + dy, py)][m(xi + dx, px)];
                }
                a[y][x] += s / 16.0;
            }
        }
    }
    a.concat()
}

/// The points of the stride-`h` grid whose coordinates are odd multiples of
/// `h` on `odd` axes (0: corners of the stride-`2h` grid, 1: edges, 2: faces).
fn points(px: usize, py: usize, h: usize, odd: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for y in (0..py).step_by(h) {
        for x in (0..px).step_by(h) {
            if (x / h) % 2 + (y / h) % 2 == odd {
                out.push((x, y));
            }
        }
    }
    out
}

/// √2-subdivision wavelets, straight from the description: `face` steps
/// use the 4 diagonal neighbours, edge steps the 4 axial ones.
fn quad(face: bool, h: i64) -> [(i64, i64); 4] {
    if face {
        [(-h, -h), (h, -h), (-h, h), (h, h)]
    } else {
        [(-h, 0), (h, 0), (0, -h), (0, h)]
    }
}

fn mean4(a: &[Vec<f64>], x: usize, y: usize, q: [(i64, i64); 4]) -> f64 {
    let (px, py) = (a[0].len(), a.len());
    q.iter()
        .map(|&(dx, dy)| a[m(y as i64 + dy, py)][m(x as i64 + dx, px)])
        .sum::<f64>()
        / 4.0
}

/// Old vertices of a step: corners, plus face centres for an edge step.
fn old_vertices(px: usize, py: usize, h: usize, face: bool) -> Vec<(usize, usize)> {
    let mut v = points(px, py, h, 0);
    if !face {
        v.extend(points(px, py, h, 2));
    }
    v
}

/// Encodes (`K` octaves), zeroes every detail, decodes: the level-0
/// reconstruction of the √2-subdivision wavelets with weight `alpha`.
pub fn sqrt2_coarsest(dims: [usize; 2], octaves: u32, alpha: f64, padded: &[f64]) -> Vec<f64> {
    let [px, py] = dims;
    let mut a: Vec<Vec<f64>> = (0..py).map(|y| padded[px * y..][..px].to_vec()).collect();
    for o in 0..octaves {
        let h = 1usize << o;
        for face in [false, true] {
            let q = quad(face, h as i64);
            for (x, y) in old_vertices(px, py, h, face) {
                let w = mean4(&a, x, y, q);
                a[y][x] = (a[y][x] - (1.0 - alpha) * w) / alpha;
            }
            for (x, y) in points(px, py, h, if face { 2 } else { 1 }) {
                let c = mean4(&a, x, y, q);
                a[y][x] -= c;
            }
        }
    }
    let s = 1usize << octaves;
    for y in 0..py {
        for x in 0..px {
            if x % s != 0 || y % s != 0 {
                a[y][x] = 0.0;
            }
        }
    }
    for o in (0..octaves).rev() {
        let h = 1usize << o;
        for face in [true, false] {
            let q = quad(face, h as i64);
            for (x, y) in points(px, py, h, if face { 2 } else { 1 }) {
                let c = mean4(&a, x, y, q);
                a[y][x] += c;
            }
            for (x, y) in old_vertices(px, py, h, face) {
                let w = mean4(&a, x, y, q);
                a[y][x] = alpha * a[y][x] + (1.0 - alpha) * w;
            }
        }
    }
    a.concat()
}

/// Bilinear interpolation of the stride-`s` values of `coarse` (a padded
/// array) at every padded point.
pub fn bilinear_from_coarse(dims: [usize; 2], s: usize, coarse: &[f64]) -> Vec<f64> {
    let [px, py] = dims;
    let at = |x: usize, y: usize| coarse[x + px * y];
    let mut out = Vec::with_capacity(px * py);
    for y in 0..py {
        for x in 0..px {
            let (x0, y0) = ((x / s * s).min(px - 1 - s), (y / s * s).min(py - 1 - s));
            let (tx, ty) = ((x - x0) as f64 / s as f64, (y - y0) as f64 / s as f64);
            let bottom = (1.0 - tx) * at(x0, y0) + tx * at(x0 + s, y0);
            let top = (1.0 - tx) * at(x0, y0 + s) + tx * at(x0 + s, y0 + s);
            out.push((1.0 - ty) * bottom + ty * top);
        }
    }
    out
}
