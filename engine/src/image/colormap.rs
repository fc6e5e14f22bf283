//! Images of scalar fields: a value → colour map (grey or a blue-to-yellow
//! ramp) and the opaque [`RgbaImage`] of a field through it.

use crate::image::RgbaImage;

/// How values become colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColourMap {
    /// Black (low) to white (high).
    Grey,
    /// A perceptually ordered ramp: dark blue, teal, green, yellow.
    Ramp,
}

impl ColourMap {
    /// The colour of `t ∈ [0, 1]` (clamped).
    pub fn colour(self, t: f64) -> [u8; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self {
            ColourMap::Grey => {
                let g = (t * 255.0).round() as u8;
                [g, g, g]
            }
            ColourMap::Ramp => {
                // Piecewise-linear through viridis-like stops.
                const STOPS: [[f64; 3]; 5] = [
                    [68.0, 1.0, 84.0],
                    [59.0, 82.0, 139.0],
                    [33.0, 145.0, 140.0],
                    [94.0, 201.0, 98.0],
                    [253.0, 231.0, 37.0],
                ];
                let s = t * (STOPS.len() - 1) as f64;
                let i = (s.floor() as usize).min(STOPS.len() - 2);
                let f = s - i as f64;
                std::array::from_fn(|k| {
                    (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8
                })
            }
        }
    }
}

/// The image of a field of `width·height` values (x fastest, `y = 0` at the
/// bottom, as in plots) mapped through `map` with `lo ↦ 0`, `hi ↦ 1`; opaque.
pub fn field_image(
    width: u32,
    height: u32,
    values: &[f64],
    (lo, hi): (f64, f64),
    map: ColourMap,
) -> RgbaImage {
    let mut img = RgbaImage::filled(width, height, [0, 0, 0, 255]);
    let span = if hi > lo { hi - lo } else { 1.0 };
    for y in 0..height {
        for x in 0..width {
            let t = (values[x as usize + width as usize * y as usize] - lo) / span;
            img.set_rgb(x, height - 1 - y, map.colour(t));
        }
    }
    img
}
