//! Test support: two engines over the same volume stepped through the same
//! frames, which must agree on every one.

use super::{AdaptiveEngine, FrameStats};
use crate::camera::Camera;
use crate::diamond::bounds::DiamondMeta;
use crate::input::synthetic::{generate, Synthetic};
use crate::mesh::topology::exact_surface;
use crate::selection::SelectionParams;
use crate::wavelet::encoded::EncodedVolume;
use std::sync::Arc;

/// Two engines over the built-in field `kind` of `size` samples a side
/// (`octaves` octaves, or the default), at its default isovalue and `tau`.
pub(super) fn twin_engines(
    kind: Synthetic,
    size: usize,
    octaves: Option<u32>,
    tau: f64,
) -> (AdaptiveEngine, AdaptiveEngine) {
    let encoded = Arc::new(EncodedVolume::encode(&generate(kind, size), octaves).unwrap());
    let meta = Arc::new(DiamondMeta::compute(&encoded));
    let params = SelectionParams {
        iso: kind.default_iso(),
        tau,
        budget: None,
    };
    (
        AdaptiveEngine::new(encoded.clone(), meta.clone(), params),
        AdaptiveEngine::new(encoded, meta, params),
    )
}

/// Steps `a` and `b` through `frames` frames of an orbit around the volume
/// (640×480, 45°), `change(frame, params, camera)` editing a frame's
/// parameters or camera, and asserts after each that both marched the same
/// leaves and made the same surface (triangles, positions and normals, bit
/// for bit; rebuilds order the arrays alike, edits follow the order of the
/// changed points, so the surfaces are compared as sets). `inspect` then
/// sees the frame's statistics of both and the engine `a`.
pub(super) fn assert_twins_agree(
    what: &str,
    a: &mut AdaptiveEngine,
    b: &mut AdaptiveEngine,
    frames: usize,
    change: impl Fn(usize, &mut SelectionParams, &mut Camera),
    mut inspect: impl FnMut(usize, &FrameStats, &FrameStats, &AdaptiveEngine),
) {
    let (lo, hi) = a.encoded().world_box();
    for frame in 0..frames {
        let mut p = a.params();
        let mut cam = Camera::orbit(lo, hi, frame, frames, 640, 480, 45.0);
        change(frame, &mut p, &mut cam);
        a.set_params(p);
        b.set_params(p);
        let (mesh_a, sa) = a.update(&cam);
        let mesh_a = mesh_a.clone();
        let (mesh_b, sb) = b.update(&cam);
        let what = format!("{what} frame {frame}");
        assert_eq!(sa.active_leaves, sb.active_leaves, "{what}");
        assert_eq!(sa.triangles, sb.triangles, "{what}");
        assert!(sa.triangles > 0, "{what}");
        assert!(
            exact_surface(&mesh_a) == exact_surface(mesh_b),
            "{what}: surfaces"
        );
        inspect(frame, &sa, &sb, a);
    }
}
