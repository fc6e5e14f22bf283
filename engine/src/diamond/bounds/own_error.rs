//! The own error of a diamond (DESIGN §5): the detail of its split over the
//! coarser field's gradient at its centre, capped by its sphere radius.
//! Shared by the in-memory and the streamed bounds pass, so both give the
//! same bits.

use crate::diamond::{odd_axes, Point};

/// The own error `e_own(v) = min(R(v), |d_v| / g(v))` of the level-`ℓ`
/// diamond centred at `v` (half stride `h`, sphere radius `radius_index` in
/// index units) with detail `detail`, from the level-`(ℓ−1)` field `value`
/// (see [`crate::diamond::bounds`]).
pub(crate) fn diamond_own_error(
    value: &impl Fn([i64; 3]) -> Option<f32>,
    v: Point,
    h: u32,
    detail: f32,
    radius_index: f64,
    spacing: [f64; 3],
) -> f32 {
    let detail = detail.abs() as f64;
    if detail == 0.0 {
        return 0.0f32;
    }
    let max_spacing = spacing.iter().cloned().fold(0.0, f64::max);
    let odd = odd_axes(v, h);
    let r = radius_index * max_spacing;
    let g = centre_gradient(value, v, h, odd, spacing);
    (if g > 0.0 { (detail / g).min(r) } else { r }) as f32
}

/// Central-difference gradient magnitude (world units) of the level-(ℓ−1)
/// field at the centre `v` of a diamond, from its own vertices: for each axis
/// the difference of the two vertices at `±h` along it (averaged over the
/// four parallel cell edges for a cube centre, the two face edges for an odd
/// axis of a face centre); an axis whose pair the box cuts off is left out.
///
/// `value(p)` is the field at padded point `p`, `None` outside the box.
fn centre_gradient(
    value: &impl Fn([i64; 3]) -> Option<f32>,
    v: Point,
    h: u32,
    odd: u8,
    spacing: [f64; 3],
) -> f64 {
    let get = |d: [i64; 3]| -> Option<f64> {
        let p = [0, 1, 2].map(|i| v[i] as i64 + d[i] * h as i64);
        value(p).map(|x| x as f64)
    };
    let mut g2 = 0.0;
    for axis in 0..3 {
        // The offsets on the other axes to average over: the odd ones (a
        // cube's or face's corners lie at ±h there), none for an edge.
        // No allocation: this runs once per axis of every vertex.
        let mut others = [0usize; 2];
        let mut count = 0;
        if odd >> axis & 1 == 1 {
            for i in (0..3).filter(|&i| i != axis && odd >> i & 1 == 1) {
                others[count] = i;
                count += 1;
            }
        }
        let others = &others[..count];
        let mut sum = 0.0;
        let mut n = 0;
        for combo in 0..(1 << others.len()) {
            let mut d = [0i64; 3];
            for (k, &i) in others.iter().enumerate() {
                d[i] = if combo >> k & 1 == 1 { 1 } else { -1 };
            }
            let mut hi = d;
            hi[axis] = 1;
            let mut lo = d;
            lo[axis] = -1;
            if let (Some(a), Some(b)) = (get(hi), get(lo)) {
                sum += (a - b) / 2.0;
                n += 1;
            }
        }
        if n > 0 {
            let gi = sum / n as f64 / (h as f64 * spacing[axis]);
            g2 += gi * gi;
        }
    }
    g2.sqrt()
}
