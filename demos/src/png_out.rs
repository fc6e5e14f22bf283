//! PNG output of RGBA frames (temporary: replaced by tetralod::image).

use std::path::Path;
use tetralod::Result;

pub fn write_rgba(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<()> {
    tetralod::atomic_write::write_atomically(path, |w| {
        let mut enc = png::Encoder::new(w, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(pixels).map_err(std::io::Error::other)?;
        w.finish().map_err(std::io::Error::other)
    })
}
