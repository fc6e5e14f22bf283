//! The largest requests the library and the tools accept, in one place
//! (image side, frames, synthetic size, padding, f32 sample magnitude, text
//! header length, camera coordinates).
//! Each limit stops a request that would exhaust memory or never finish
//! (a typo in a size, a hostile file) with a clear error, and sits far
//! above what a real volume, image or flythrough needs.

use crate::error::{Error, Result};

/// Most pixels per side of a camera or image (the GPU renderer's cap too).
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Fails unless `width × height` is a size a camera or image may have:
/// 1 … [`MAX_IMAGE_SIDE`] pixels a side.
pub fn check_image_side(width: u32, height: u32) -> Result<()> {
    if (1..=MAX_IMAGE_SIDE).contains(&width) && (1..=MAX_IMAGE_SIDE).contains(&height) {
        Ok(())
    } else {
        Err(Error::invalid(format!(
            "{width}×{height} pixels: each side must be 1 … {MAX_IMAGE_SIDE}"
        )))
    }
}

/// Most frames of one flythrough (about 9 hours at 30 fps).
pub const MAX_FRAMES: usize = 1_000_000;

/// Largest built-in synthetic field per axis: `n³` f32 samples, 4 GiB at
/// 1024 (`tetralod synth mixing` streams larger test data to a file).
pub const MAX_SYNTHETIC_SIZE: usize = 1024;

/// The most a padded lattice may outgrow its volume (padded samples over
/// original samples), where it holds more than [`SMALL_PADDED_SAMPLES`];
/// the automatic octave rule pads by at most 1.15×.
pub const MAX_PADDING_RATIO: f64 = 64.0;

/// Padded lattices up to this many samples are accepted whatever their
/// padding ratio (small test volumes with many octaves).
pub const SMALL_PADDED_SAMPLES: usize = 1 << 21;

/// Largest sample magnitude the f32 transform encodes: its predict and
/// update sums stay finite up to about 1e37, and this keeps a margin.
pub const MAX_F32_SAMPLE: f32 = 1e36;

/// The largest magnitude of a camera's eye or target coordinates (world
/// units): far beyond any volume's box, and far enough from f64's range
/// that view directions and projections stay finite.
pub const MAX_CAMERA_COORDINATE: f64 = 1e15;

/// The longest text header a volume file may have (NRRD), bytes: the
/// readers refuse longer ones instead of scanning a huge file for its end.
pub const MAX_HEADER_BYTES: usize = 16 << 20;

/// Fails when a sample is past [`MAX_F32_SAMPLE`]; `at` says where.
pub fn check_f32_samples(samples: &[f32], at: &str) -> Result<()> {
    match samples.iter().find(|v| v.abs() > MAX_F32_SAMPLE) {
        Some(v) => Err(Error::invalid(format!(
            "the f32 transform encodes samples up to ±{MAX_F32_SAMPLE:e}, found {v:e}{at}; \
             rescale the data"
        ))),
        None => Ok(()),
    }
}

/// Fails when a flythrough of `frames` frames exceeds [`MAX_FRAMES`];
/// `what` says where the count came from.
pub fn check_frames(frames: f64, what: &str) -> Result<usize> {
    if frames.is_finite() && frames >= 0.0 && frames <= MAX_FRAMES as f64 {
        Ok(frames as usize)
    } else {
        Err(Error::invalid(format!(
            "{what}: {frames} frames; at most {MAX_FRAMES} are accepted"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_counts_up_to_the_limit_are_accepted() {
        assert_eq!(check_frames(MAX_FRAMES as f64, "f").unwrap(), MAX_FRAMES);
        assert_eq!(check_frames(0.0, "f").unwrap(), 0);
        for bad in [MAX_FRAMES as f64 + 1.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = check_frames(bad, "path.json").unwrap_err().to_string();
            assert!(
                e.contains("path.json") && e.contains("at most 1000000"),
                "{e}"
            );
        }
    }
}
