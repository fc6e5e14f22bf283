//! The one shading formula both renderers use (the CPU ray caster here and
//! the GPU shader), so their images agree pixel for pixel up to rasterisation.
//!
//! Headlight Blinn–Phong, two-sided:
//!
//! ```text
//! v  = normalize(to_eye)                  // surface point → eye
//! n  = normalize(normal); if dot(n, v) < 0 { n = -n }   // two-sided
//! l  = v                                  // the light sits at the eye
//! h  = normalize(l + v) = v               // so the half vector is v too
//! d  = max(dot(n, v), 0)
//! colour = BASE_COLOR · (AMBIENT + DIFFUSE · d) + SPECULAR · d^SHININESS
//! ```
//!
//! clamped to `[0, 1]` per channel. Colours are display values: an image
//! stores `round(255 · c)` with no sRGB transfer applied, so a GPU renderer
//! must write them to a linear `Unorm` target (not an `…Srgb` one) to match.
//! Pixels no surface covers get [`BACKGROUND`].

use glam::Vec3;

/// The surface colour (a pale bone tone).
pub const BASE_COLOR: [f32; 3] = [0.86, 0.80, 0.70];
/// Ambient weight: the colour of a surface seen exactly edge-on.
pub const AMBIENT: f32 = 0.18;
/// Diffuse weight.
pub const DIFFUSE: f32 = 0.72;
/// Specular weight (white highlight).
pub const SPECULAR: f32 = 0.22;
/// Blinn–Phong exponent.
pub const SHININESS: f32 = 32.0;
/// The colour of pixels no surface covers. Darker than any shaded surface
/// in every channel (`BASE_COLOR · AMBIENT` is at least 0.126), so coverage
/// can be read off an image.
pub const BACKGROUND: [f32; 3] = [0.06, 0.07, 0.09];

/// The shaded colour of a surface point with normal `normal` seen from the
/// direction `to_eye` (both need not be unit length; a zero normal is
/// treated as facing the eye).
pub fn shade(normal: [f32; 3], to_eye: [f32; 3]) -> [f32; 3] {
    let v = normalize(to_eye.into());
    let n = normalize(normal.into());
    let d = if n == Vec3::ZERO {
        1.0
    } else {
        // Two-sided: |n·v| is n flipped toward the viewer.
        n.dot(v).abs().min(1.0)
    };
    let spec = SPECULAR * d.powf(SHININESS);
    BASE_COLOR.map(|b| (b * (AMBIENT + DIFFUSE * d) + spec).clamp(0.0, 1.0))
}

/// A colour in `[0, 1]` as opaque 8-bit RGBA.
pub fn to_rgba8(c: [f32; 3]) -> [u8; 4] {
    let q = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(c[0]), q(c[1]), q(c[2]), 255]
}

/// [`BACKGROUND`] as 8-bit RGB, for coverage masks.
pub fn background_rgb8() -> [u8; 3] {
    let c = to_rgba8(BACKGROUND);
    [c[0], c[1], c[2]]
}

/// `a / |a|`, or zero where `a` has no finite non-zero length.
fn normalize(a: Vec3) -> Vec3 {
    let l = a.dot(a).sqrt();
    if l > 0.0 && l.is_finite() {
        a / l
    } else {
        Vec3::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_sided_headlight() {
        let facing = shade([0.0, 0.0, 2.0], [0.0, 0.0, 5.0]);
        let back = shade([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]);
        assert_eq!(
            facing, back,
            "two-sided: the flipped normal shades the same"
        );
        // Facing the eye: ambient + diffuse + full highlight.
        for c in 0..3 {
            let want = (BASE_COLOR[c] * (AMBIENT + DIFFUSE) + SPECULAR).min(1.0);
            assert!((facing[c] - want).abs() < 1e-6);
        }
        // 60° off the view direction: d = 1/2.
        let tilted = shade([3f32.sqrt() / 2.0, 0.0, 0.5], [0.0, 0.0, 1.0]);
        for c in 0..3 {
            let want =
                BASE_COLOR[c] * (AMBIENT + DIFFUSE * 0.5) + SPECULAR * 0.5f32.powf(SHININESS);
            assert!((tilted[c] - want).abs() < 1e-6);
        }
        // Edge-on: ambient only, still brighter than the background.
        let edge = shade([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        for c in 0..3 {
            assert!((edge[c] - BASE_COLOR[c] * AMBIENT).abs() < 1e-6);
            assert!(to_rgba8(edge)[c] > background_rgb8()[c]);
        }
    }
}
