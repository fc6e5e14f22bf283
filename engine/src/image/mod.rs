//! 8-bit RGBA images, the crate's one image type: what the renderers
//! produce, what slices and colour maps are drawn into, what tests compare.
//!
//! Row 0 is the top of the image, pixels are `[r, g, b, a]` bytes, rows
//! stored top to bottom without padding. Rendered images are written as RGBA
//! PNGs, opaque pictures (slices, colour maps) as RGB PNGs, all through
//! [`crate::store::atomic_write`] (an interrupted write never leaves half a PNG).

pub mod colormap;
pub mod raycast;
pub mod screen_error;
pub mod shading;

use crate::error::{Error, Result};
use crate::store::atomic_write::write_atomically;
use std::path::Path;

/// An 8-bit RGBA image, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbaImage {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `4·width·height` bytes, row 0 first.
    pub pixels: Vec<u8>,
}

impl RgbaImage {
    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, rgba: [u8; 4]) -> RgbaImage {
        let n = width as usize * height as usize;
        RgbaImage {
            width,
            height,
            pixels: rgba.repeat(n),
        }
    }

    /// Images side by side, `gap` columns of opaque white between them
    /// (heights may differ; the shorter ones are padded with white).
    pub fn side_by_side(images: &[RgbaImage], gap: u32) -> RgbaImage {
        let height = images.iter().map(|i| i.height).max().unwrap_or(0);
        let width = images.iter().map(|i| i.width).sum::<u32>()
            + gap * images.len().saturating_sub(1) as u32;
        let mut out = RgbaImage::filled(width, height, [255; 4]);
        let mut x0 = 0;
        for img in images {
            for y in 0..img.height {
                for x in 0..img.width {
                    out.set_pixel(x0 + x, y, img.pixel(x, y));
                }
            }
            x0 += img.width + gap;
        }
        out
    }

    /// Each pixel repeated `factor` times in x and y.
    pub fn upscaled(&self, factor: u32) -> RgbaImage {
        let mut out = RgbaImage::filled(self.width * factor, self.height * factor, [0; 4]);
        for y in 0..out.height {
            for x in 0..out.width {
                out.set_pixel(x, y, self.pixel(x / factor, y / factor));
            }
        }
        out
    }

    /// The `[r, g, b, a]` bytes of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = 4 * (y as usize * self.width as usize + x as usize);
        [
            self.pixels[i],
            self.pixels[i + 1],
            self.pixels[i + 2],
            self.pixels[i + 3],
        ]
    }

    /// The colour of pixel `(x, y)` without its alpha.
    pub fn rgb(&self, x: u32, y: u32) -> [u8; 3] {
        let [r, g, b, _] = self.pixel(x, y);
        [r, g, b]
    }

    /// Sets pixel `(x, y)` to `rgba`.
    pub fn set_pixel(&mut self, x: u32, y: u32, rgba: [u8; 4]) {
        let i = 4 * (y as usize * self.width as usize + x as usize);
        self.pixels[i..i + 4].copy_from_slice(&rgba);
    }

    /// Sets pixel `(x, y)` to the opaque colour `rgb`.
    pub fn set_rgb(&mut self, x: u32, y: u32, [r, g, b]: [u8; 3]) {
        self.set_pixel(x, y, [r, g, b, 255]);
    }

    /// Writes the image as an 8-bit RGBA PNG, atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        self.check_size()?;
        write_png_bytes(
            path,
            self.width,
            self.height,
            png::ColorType::Rgba,
            &self.pixels,
        )
    }

    /// Writes the colour channels as an 8-bit RGB PNG (alpha dropped: for
    /// opaque pictures such as slices and colour maps), atomically.
    pub fn write_rgb_png(&self, path: &Path) -> Result<()> {
        self.check_size()?;
        let rgb: Vec<u8> = self
            .pixels
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        write_png_bytes(path, self.width, self.height, png::ColorType::Rgb, &rgb)
    }

    /// Reads an 8-bit RGB or RGBA PNG (RGB gets alpha 255; palette and
    /// 16-bit images are expanded/stripped to 8-bit RGBA).
    pub fn read_png(path: &Path) -> Result<RgbaImage> {
        let file = crate::regular_file::open(path)?;
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder
            .read_info()
            .map_err(|e| Error::format(path, format!("PNG: {e}")))?;
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader
            .next_frame(&mut buf)
            .map_err(|e| Error::format(path, format!("PNG: {e}")))?;
        buf.truncate(info.buffer_size());
        let pixels = match info.color_type {
            png::ColorType::Rgba => buf,
            png::ColorType::Rgb => buf
                .chunks_exact(3)
                .flat_map(|c| [c[0], c[1], c[2], 255])
                .collect(),
            png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g, 255]).collect(),
            png::ColorType::GrayscaleAlpha => buf
                .chunks_exact(2)
                .flat_map(|c| [c[0], c[0], c[0], c[1]])
                .collect(),
            png::ColorType::Indexed => {
                return Err(Error::format(path, "PNG: unexpanded palette image"))
            }
        };
        let image = RgbaImage {
            width: info.width,
            height: info.height,
            pixels,
        };
        image
            .check_size()
            .map_err(|e| Error::format(path, e.to_string()))?;
        Ok(image)
    }

    fn check_size(&self) -> Result<()> {
        let want = 4 * self.width as usize * self.height as usize;
        if self.width == 0 || self.height == 0 || self.pixels.len() != want {
            return Err(Error::invalid(format!(
                "image {}×{} has {} bytes, expected {want} (and a positive size)",
                self.width,
                self.height,
                self.pixels.len()
            )));
        }
        Ok(())
    }

    /// Which pixels show something other than `background`: a pixel is
    /// covered when any of its r, g, b bytes differs from the background's
    /// by more than `tolerance` (anti-aliased edges blend toward the
    /// background, so a renderer comparison picks a tolerance that counts a
    /// half-covered pixel either way consistently; alpha is ignored).
    pub fn coverage(&self, background: [u8; 3], tolerance: u8) -> CoverageMask {
        let covered = self
            .pixels
            .chunks_exact(4)
            .map(|p| (0..3).any(|c| p[c].abs_diff(background[c]) > tolerance))
            .collect();
        CoverageMask {
            width: self.width,
            height: self.height,
            covered,
        }
    }
}

/// Which pixels of an image a surface covers, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CoverageMask {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// One flag per pixel, row 0 first.
    pub covered: Vec<bool>,
}

impl CoverageMask {
    /// The number of covered pixels.
    pub fn count(&self) -> usize {
        self.covered.iter().filter(|&&c| c).count()
    }

    /// Intersection over union of two masks of the same size: 1 when both
    /// are empty (they agree), `None` when the sizes differ.
    pub fn iou(&self, other: &CoverageMask) -> Option<f64> {
        if (self.width, self.height) != (other.width, other.height) {
            return None;
        }
        let (mut both, mut either) = (0usize, 0usize);
        for (&a, &b) in self.covered.iter().zip(&other.covered) {
            both += (a && b) as usize;
            either += (a || b) as usize;
        }
        Some(if either == 0 {
            1.0
        } else {
            both as f64 / either as f64
        })
    }
}

/// The one PNG encoder of the crate: 8-bit samples of `color` type, rows top
/// to bottom, written atomically.
fn write_png_bytes(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    data: &[u8],
) -> Result<()> {
    write_atomically(path, |w| {
        let mut encoder = png::Encoder::new(w, width, height);
        encoder.set_color(color);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(data)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = RgbaImage::filled(5, 3, [10, 20, 30, 255]);
        img.set_pixel(4, 0, [200, 100, 50, 128]);
        img.set_pixel(0, 2, [1, 2, 3, 4]);
        let path = dir.path().join("a.png");
        img.write_png(&path).unwrap();
        let back = RgbaImage::read_png(&path).unwrap();
        assert_eq!(back, img);
        assert_eq!(back.pixel(4, 0), [200, 100, 50, 128]);
        std::fs::write(dir.path().join("bad.png"), b"not a png").unwrap();
        let err = RgbaImage::read_png(&dir.path().join("bad.png")).unwrap_err();
        assert!(err.to_string().contains("bad.png"), "{err}");
        let wrong = RgbaImage {
            width: 2,
            height: 2,
            pixels: vec![0; 3],
        };
        assert!(wrong.write_png(&dir.path().join("w.png")).is_err());
        assert!(wrong.write_rgb_png(&dir.path().join("w.png")).is_err());
        // RGB: the colours come back opaque.
        let rgb = dir.path().join("rgb.png");
        img.write_rgb_png(&rgb).unwrap();
        let back = RgbaImage::read_png(&rgb).unwrap();
        assert_eq!(back.rgb(4, 0), [200, 100, 50]);
        assert_eq!(back.pixel(0, 2), [1, 2, 3, 255]);
    }

    #[test]
    fn side_by_side_and_upscaled() {
        let mut a = RgbaImage::filled(2, 1, [0; 4]);
        a.set_rgb(1, 0, [9, 8, 7]);
        let b = RgbaImage::filled(1, 2, [5; 4]);
        let both = RgbaImage::side_by_side(&[a.clone(), b], 1);
        assert_eq!((both.width, both.height), (4, 2));
        assert_eq!(both.pixel(1, 0), [9, 8, 7, 255]);
        assert_eq!(both.pixel(2, 0), [255; 4], "the gap is white");
        assert_eq!(both.pixel(0, 1), [255; 4], "the shorter image is padded");
        assert_eq!(both.pixel(3, 1), [5; 4]);
        let big = a.upscaled(2);
        assert_eq!((big.width, big.height), (4, 2));
        assert_eq!(big.pixel(3, 1), [9, 8, 7, 255]);
        assert_eq!(big.pixel(1, 1), [0; 4]);
    }

    #[test]
    fn coverage_and_iou() {
        let bg = [20, 20, 20];
        let mut a = RgbaImage::filled(4, 2, [20, 20, 20, 255]);
        let mut b = a.clone();
        assert_eq!(a.coverage(bg, 0).iou(&b.coverage(bg, 0)), Some(1.0));
        a.set_pixel(0, 0, [200, 20, 20, 255]);
        a.set_pixel(1, 0, [200, 20, 20, 255]);
        b.set_pixel(1, 0, [20, 90, 20, 255]);
        b.set_pixel(2, 1, [20, 20, 23, 255]); // within tolerance 3: not covered
        let (ma, mb) = (a.coverage(bg, 3), b.coverage(bg, 3));
        assert_eq!((ma.count(), mb.count()), (2, 1));
        assert_eq!(ma.iou(&mb), Some(0.5));
        assert_eq!(
            ma.iou(&RgbaImage::filled(2, 2, [0; 4]).coverage(bg, 3)),
            None
        );
    }
}
