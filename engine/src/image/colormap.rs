//! Images of scalar fields: a value → colour map (grey or a blue-to-yellow
//! ramp) and an 8-bit PNG writer (written atomically).

use crate::error::{Error, Result};
use std::path::Path;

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

/// An RGB image, 8 bits per channel, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    /// `width·height·3` bytes.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: usize, height: usize) -> Self {
        RgbImage {
            width,
            height,
            pixels: vec![0; width * height * 3],
        }
    }

    pub fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        let i = 3 * (x + self.width * y);
        self.pixels[i..i + 3].copy_from_slice(&c);
    }

    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (x + self.width * y);
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// A field of `width·height` values (x fastest, `y = 0` at the bottom,
    /// as in plots) mapped through `map` with `lo ↦ 0`, `hi ↦ 1`.
    pub fn from_field(
        width: usize,
        height: usize,
        values: &[f64],
        (lo, hi): (f64, f64),
        map: ColourMap,
    ) -> Self {
        let mut img = RgbImage::new(width, height);
        let span = if hi > lo { hi - lo } else { 1.0 };
        for y in 0..height {
            for x in 0..width {
                let t = (values[x + width * y] - lo) / span;
                img.set(x, height - 1 - y, map.colour(t));
            }
        }
        img
    }

    /// Images side by side, `gap` pixels of white between them (heights
    /// may differ; the shorter ones are padded with white).
    pub fn side_by_side(images: &[RgbImage], gap: usize) -> Self {
        let height = images.iter().map(|i| i.height).max().unwrap_or(0);
        let width =
            images.iter().map(|i| i.width).sum::<usize>() + gap * images.len().saturating_sub(1);
        let mut out = RgbImage {
            width,
            height,
            pixels: vec![255; width * height * 3],
        };
        let mut x0 = 0;
        for img in images {
            for y in 0..img.height {
                for x in 0..img.width {
                    out.set(x0 + x, y, img.get(x, y));
                }
            }
            x0 += img.width + gap;
        }
        out
    }

    /// Each pixel repeated `factor` times in x and y.
    pub fn upscaled(&self, factor: usize) -> Self {
        let mut out = RgbImage::new(self.width * factor, self.height * factor);
        for y in 0..out.height {
            for x in 0..out.width {
                out.set(x, y, self.get(x / factor, y / factor));
            }
        }
        out
    }
}

/// Writes `img` as an 8-bit RGB PNG, replacing `path` atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    if img.width == 0 || img.height == 0 || img.pixels.len() != img.width * img.height * 3 {
        return Err(Error::invalid(format!(
            "{}: cannot write an empty or inconsistent {}x{} image",
            path.display(),
            img.width,
            img.height
        )));
    }
    crate::image::write_png_bytes(
        path,
        img.width as u32,
        img.height as u32,
        png::ColorType::Rgb,
        &img.pixels,
    )
}

/// Reads an 8-bit PNG back as RGB (for tests and tools; alpha is dropped).
pub fn read_png(path: &Path) -> Result<RgbImage> {
    let rgba = crate::image::RgbaImage::read_png(path)?;
    Ok(RgbImage {
        width: rgba.width as usize,
        height: rgba.height as usize,
        pixels: rgba
            .pixels
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
    })
}
