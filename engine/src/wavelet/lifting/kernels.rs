//! The row kernels of the lifting steps: one predict or update of a row
//! written in place from its neighbour rows, on row slices. `n` is the last
//! sample index of a row (even), `s` the memory stride between samples;
//! every row slice has `n·s + 1` elements (asserted on entry, after which
//! all indices below are in bounds by the loop bounds). Sums run in the
//! order of the per-step reference (DESIGN §2 masks: x outermost for
//! predicts; masks x, y, z with z outermost for updates), in the vector
//! lanes as in the scalar loops, so results match it exactly. The vector
//! loops (unit stride only) compute whole vectors and keep the other
//! parity's lanes unchanged; the scalar loops finish the row.
//!
//! # Safety (every kernel)
//! `V`'s instructions are available, and `V::N == 0` unless `s == 1`.

use super::lanes::Vector;

/// Asserts that every row has the `n·s + 1` elements the kernels index.
#[inline(always)]
fn check_rows(rows: &[&[f32]], n: usize, s: usize) {
    assert!(rows.iter().all(|r| r.len() == n * s + 1));
}

/// `*v.get(i)` without the check: `i` is below the asserted row length.
#[inline(always)]
unsafe fn at(v: &[f32], i: usize) -> f32 {
    debug_assert!(i < v.len());
    // SAFETY: caller.
    unsafe { *v.get_unchecked(i) }
}

/// `v[i] += x` without the check, as [`at`].
#[inline(always)]
unsafe fn add_at(v: &mut [f32], i: usize, x: f32) {
    debug_assert!(i < v.len());
    // SAFETY: caller.
    unsafe { *v.get_unchecked_mut(i) += x }
}

/// x-edges: `v[k] += w·(v[k−1] + v[k+1])` for odd `k`.
#[inline(always)]
pub(super) unsafe fn predict_x<V: Vector>(v: &mut [f32], n: usize, s: usize, w: f32) {
    check_rows(&[v], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n (loop bound).
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = v.as_mut_ptr();
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let sum = V::load(p.add(k - 1)).add(V::load(p.add(k + 1)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let x = w * (at(v, (k - 1) * s) + at(v, (k + 1) * s));
            add_at(v, k * s, x);
            k += 2;
        }
    }
}

/// y- and z-edges: `out[k] += w·(a[k] + b[k])` for even `k`.
#[inline(always)]
pub(super) unsafe fn predict_2_even<V: Vector>(
    out: &mut [f32],
    [a, b]: [&[f32]; 2],
    n: usize,
    s: usize,
    w: f32,
) {
    check_rows(&[out, a, b], n, s);
    let mut k = 0;
    // SAFETY: vector accesses cover samples k … k+N−1 ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n + 1 {
                let o = V::load(p.add(k));
                let sum = V::load(a.as_ptr().add(k)).add(V::load(b.as_ptr().add(k)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k <= n {
            let x = w * (at(a, k * s) + at(b, k * s));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// xy- and xz-faces: `out[k] += w·(a[k−1] + b[k−1] + a[k+1] + b[k+1])` for
/// odd `k`.
#[inline(always)]
pub(super) unsafe fn predict_4_odd<V: Vector>(
    out: &mut [f32],
    [a, b]: [&[f32]; 2],
    n: usize,
    s: usize,
    w: f32,
) {
    check_rows(&[out, a, b], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let (pa, pb) = (a.as_ptr(), b.as_ptr());
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let sum = V::load(pa.add(k - 1))
                    .add(V::load(pb.add(k - 1)))
                    .add(V::load(pa.add(k + 1)))
                    .add(V::load(pb.add(k + 1)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let (l, h) = ((k - 1) * s, (k + 1) * s);
            let x = w * (at(a, l) + at(b, l) + at(a, h) + at(b, h));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// yz-faces: `out[k] += w·Σ rows[i][k]` for even `k`; rows `(y−,z−),
/// (y−,z+), (y+,z−), (y+,z+)`.
#[inline(always)]
pub(super) unsafe fn predict_4_even<V: Vector>(
    out: &mut [f32],
    rows: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [a, b, c, d] = rows;
    check_rows(&[out, a, b, c, d], n, s);
    let mut k = 0;
    // SAFETY: vector accesses cover samples k … k+N−1 ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n + 1 {
                let o = V::load(p.add(k));
                let sum = V::load(a.as_ptr().add(k))
                    .add(V::load(b.as_ptr().add(k)))
                    .add(V::load(c.as_ptr().add(k)))
                    .add(V::load(d.as_ptr().add(k)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k <= n {
            let i = k * s;
            let x = w * (at(a, i) + at(b, i) + at(c, i) + at(d, i));
            add_at(out, i, x);
            k += 2;
        }
    }
}

/// Cube centres: `out[k] += w·Σ` of the 8 corners for odd `k`; rows as
/// [`predict_4_even`], x outermost.
#[inline(always)]
pub(super) unsafe fn predict_8_odd<V: Vector>(
    out: &mut [f32],
    rows: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [a, b, c, d] = rows;
    check_rows(&[out, a, b, c, d], n, s);
    let mut k = 1;
    // SAFETY: vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let (pa, pb, pc, pd) = (a.as_ptr(), b.as_ptr(), c.as_ptr(), d.as_ptr());
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let (l, h) = (k - 1, k + 1);
                let sum = V::load(pa.add(l))
                    .add(V::load(pb.add(l)))
                    .add(V::load(pc.add(l)))
                    .add(V::load(pd.add(l)))
                    .add(V::load(pa.add(h)))
                    .add(V::load(pb.add(h)))
                    .add(V::load(pc.add(h)))
                    .add(V::load(pd.add(h)));
                o.add(wv.mul(sum)).even_from(o).store(p.add(k));
                k += V::N;
            }
        }
        while k < n {
            let (l, h) = ((k - 1) * s, (k + 1) * s);
            let x = w
                * (at(a, l)
                    + at(b, l)
                    + at(c, l)
                    + at(d, l)
                    + at(a, h)
                    + at(b, h)
                    + at(c, h)
                    + at(d, h));
            add_at(out, k * s, x);
            k += 2;
        }
    }
}

/// The corner loop of the updates: `corner(k, k−1, k+1)` (sample indices)
/// for the even `k` from `k0` to `n − 2`, then the mirrored end `k = n`. The
/// start `k = 0` is the caller's (before its vector loop).
#[inline(always)]
fn corners_from(k0: usize, n: usize, mut corner: impl FnMut(usize, usize, usize)) {
    let mut k = k0;
    while k < n {
        corner(k, k - 1, k + 1);
        k += 2;
    }
    corner(n, n - 1, n - 1);
}

/// Edge update of a corner row: `out[k] += w·(out[k−1] + out[k+1] + y−[k] +
/// y+[k] + z−[k] + z+[k])` for even `k`, x mirrored at the ends; rows `y−,
/// y+, z−, z+` (already mirrored).
#[inline(always)]
pub(super) unsafe fn update_edge<V: Vector>(
    out: &mut [f32],
    rows: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [ym, yp, zm, zp] = rows;
    check_rows(&[out, ym, yp, zm, zp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |out: &[f32], k: usize, l: usize, h: usize| {
            let (k, l, h) = (k * s, l * s, h * s);
            at(out, l) + at(out, h) + at(ym, k) + at(yp, k) + at(zm, k) + at(zp, k)
        };
        let x = w * sum(out, 0, 1, 1);
        add_at(out, 0, x);
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            while k + V::N <= n {
                let o = V::load(p.add(k));
                let t = V::load(p.add(k - 1))
                    .add(V::load(p.add(k + 1)))
                    .add(V::load(ym.as_ptr().add(k)))
                    .add(V::load(yp.as_ptr().add(k)))
                    .add(V::load(zm.as_ptr().add(k)))
                    .add(V::load(zp.as_ptr().add(k)));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| {
            let x = w * sum(out, k, l, h);
            add_at(out, k * s, x);
        });
    }
}

/// Face update of a corner row: `axis` rows `y−, y+, z−, z+` (xy faces at
/// `k ± 1` of the y-rows, xz at `k ± 1` of the z-rows) and `diagonal` rows
/// `(y−,z−), (y+,z−), (y−,z+), (y+,z+)` (yz faces at `k`), all mirrored.
#[inline(always)]
pub(super) unsafe fn update_face<V: Vector>(
    out: &mut [f32],
    axis: [&[f32]; 4],
    diagonal: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [ym, yp, zm, zp] = axis;
    let [mm, pm, mp, pp] = diagonal;
    check_rows(&[out, ym, yp, zm, zp, mm, pm, mp, pp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |k: usize, l: usize, h: usize| {
            let (k, l, h) = (k * s, l * s, h * s);
            at(ym, l)
                + at(ym, h)
                + at(yp, l)
                + at(yp, h)
                + at(zm, l)
                + at(zm, h)
                + at(zp, l)
                + at(zp, h)
                + at(mm, k)
                + at(pm, k)
                + at(mp, k)
                + at(pp, k)
        };
        add_at(out, 0, w * sum(0, 1, 1));
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let ld = |r: &[f32], i: usize| V::load(r.as_ptr().add(i));
            while k + V::N <= n {
                let (l, h) = (k - 1, k + 1);
                let o = V::load(p.add(k));
                let t = ld(ym, l)
                    .add(ld(ym, h))
                    .add(ld(yp, l))
                    .add(ld(yp, h))
                    .add(ld(zm, l))
                    .add(ld(zm, h))
                    .add(ld(zp, l))
                    .add(ld(zp, h))
                    .add(ld(mm, k))
                    .add(ld(pm, k))
                    .add(ld(mp, k))
                    .add(ld(pp, k));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| add_at(out, k * s, w * sum(k, l, h)));
    }
}

/// Volume update of a corner row: rows `(y−,z−), (y+,z−), (y−,z+), (y+,z+)`
/// (mirrored), cube centres at `k ± 1`, z outermost.
#[inline(always)]
pub(super) unsafe fn update_volume<V: Vector>(
    out: &mut [f32],
    rows: [&[f32]; 4],
    n: usize,
    s: usize,
    w: f32,
) {
    let [mm, pm, mp, pp] = rows;
    check_rows(&[out, mm, pm, mp, pp], n, s);
    // SAFETY: indices ≤ n·s; vector accesses cover samples k−1 … k+N ≤ n.
    unsafe {
        let sum = |l: usize, h: usize| {
            let (l, h) = (l * s, h * s);
            at(mm, l)
                + at(mm, h)
                + at(pm, l)
                + at(pm, h)
                + at(mp, l)
                + at(mp, h)
                + at(pp, l)
                + at(pp, h)
        };
        add_at(out, 0, w * sum(1, 1));
        let mut k = 1;
        if V::N > 0 {
            let wv = V::splat(w);
            let p = out.as_mut_ptr();
            let ld = |r: &[f32], i: usize| V::load(r.as_ptr().add(i));
            while k + V::N <= n {
                let (l, h) = (k - 1, k + 1);
                let o = V::load(p.add(k));
                let t = ld(mm, l)
                    .add(ld(mm, h))
                    .add(ld(pm, l))
                    .add(ld(pm, h))
                    .add(ld(mp, l))
                    .add(ld(mp, h))
                    .add(ld(pp, l))
                    .add(ld(pp, h));
                o.add(wv.mul(t)).odd_from(o).store(p.add(k));
                k += V::N;
            }
        }
        corners_from(k + 1, n, |k, l, h| add_at(out, k * s, w * sum(l, h)));
    }
}
