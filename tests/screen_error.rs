//! Measured screen-space error: exact on planes whose distance is known,
//! and at τ = 1 the adaptive surfaces of a sphere and of the MNI template
//! stay within a pixel of the full-resolution surface (p99 ≤ 1 px).
//!
//! Image sizes are part of each test: the error in pixels scales with the
//! resolution (λ_px is proportional to the height), and the selection is
//! made for the same camera, so τ means the same thing at any size.

use glam::DVec3;
use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::image::raycast::{Pinhole, Scene};
use tetralod::image::screen_error::{
    full_resolution_mesh, measure, percentile, pixel_errors, ScreenError,
};
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::mesh::Mesh;
use tetralod::selection::SelectionParams;
use tetralod::{EncodedVolume, Volume};
use tetralod_tests::data_path;

/// A square centred at `c` spanned by the unit vectors `a`, `b`, side `2·half`.
fn square(c: DVec3, a: DVec3, b: DVec3, half: f64) -> Mesh {
    let corner = |s: f64, t: f64| (c + a * s * half + b * t * half).as_vec3().to_array();
    let n = a.cross(b).as_vec3().to_array();
    Mesh {
        positions: vec![
            corner(-1., -1.),
            corner(1., -1.),
            corner(1., 1.),
            corner(-1., 1.),
        ],
        normals: vec![n; 4],
        colors: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

fn cam(eye: [f64; 3], target: [f64; 3], w: u32, h: u32) -> Camera {
    Camera {
        eye,
        target,
        up: [0.0, 1.0, 0.0],
        fovy_deg: 50.0,
        width: w,
        height: h,
    }
}

#[test]
fn parallel_planes_measure_their_separation_in_pixels() {
    // Seen head-on: every pixel is λ·δ/(H − δ) (the nearer plane's depth).
    let (h, delta) = (5.0, 0.01);
    let near = square(DVec3::new(0.0, 0.0, delta), DVec3::X, DVec3::Y, 20.0);
    let far = square(DVec3::ZERO, DVec3::X, DVec3::Y, 20.0);
    let c = cam([0.0, 0.0, h], [0.0, 0.0, 0.0], 64, 48);
    let want = Pinhole::new(&c).lambda_px() * delta / (h - delta);
    let e = measure(&Scene::new(&near), &Scene::new(&far), &c);
    assert_eq!((e.both_pixels, e.one_sided_pixels), (64 * 48, 0));
    for v in [e.p50_px, e.p99_px, e.max_px] {
        assert!((v - want).abs() < 1e-3 * want, "{v} vs {want}");
    }
    // Swapping the roles gives the same two-sided distance.
    let back = measure(&Scene::new(&far), &Scene::new(&near), &c);
    assert!((back.max_px - want).abs() < 1e-3 * want);
}

#[test]
fn tilted_planes_use_the_nearest_point_not_the_depth_along_the_ray() {
    // Planes at 60° to the view: the rays cross the gap over δ/cos 60° = 2δ,
    // but the surfaces are δ apart; per pixel the error is λ·δ/z with z the
    // view depth of the nearer hit.
    let delta = 0.02;
    let tilt = 60f64.to_radians();
    let n = DVec3::new(0.0, tilt.sin(), tilt.cos());
    let a = DVec3::X;
    let b = n.cross(a);
    let far = square(DVec3::ZERO, a, b, 30.0);
    let near = square(n * delta, a, b, 30.0);
    let c = cam([0.0, 0.0, 6.0], [0.0, 0.0, 0.0], 40, 30);
    let pin = Pinhole::new(&c);
    let (got, one) = pixel_errors(&Scene::new(&near), &Scene::new(&far), &c);
    assert_eq!(one, 0);
    let mut want = Vec::new();
    for j in 0..c.height {
        for i in 0..c.width {
            let d = DVec3::from(pin.direction(i as f64 + 0.5, j as f64 + 0.5));
            let o = DVec3::from(c.eye);
            // The nearer plane n·x = δ.
            let t = (delta - n.dot(o)) / n.dot(d);
            let z = pin.depth((o + d * t).to_array());
            want.push(pin.lambda_px() * delta / z);
        }
    }
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 2e-3 * w, "{g} vs {w}");
    }
}

#[test]
fn one_sided_pixels_are_counted_over_the_covered_pixels() {
    // A 2×2 square inside a 4×4 one, both at depth 5 (δ = 0): the outer ring
    // is one-sided; the fraction is the analytic ray count.
    let big = square(DVec3::ZERO, DVec3::X, DVec3::Y, 2.0);
    let small = square(DVec3::ZERO, DVec3::X, DVec3::Y, 1.0);
    let c = cam([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 80, 60);
    let pin = Pinhole::new(&c);
    let (mut inner, mut outer) = (0usize, 0usize);
    for j in 0..c.height {
        for i in 0..c.width {
            let d = DVec3::from(pin.direction(i as f64 + 0.5, j as f64 + 0.5));
            let p = DVec3::from(c.eye) + d * (5.0 / -d.z);
            let m = p.x.abs().max(p.y.abs());
            inner += (m < 1.0) as usize;
            outer += (m < 2.0) as usize;
        }
    }
    let e = measure(&Scene::new(&small), &Scene::new(&big), &c);
    assert_eq!(e.both_pixels, inner);
    assert_eq!(e.one_sided_pixels, outer - inner);
    assert!((e.one_sided_fraction - (outer - inner) as f64 / outer as f64).abs() < 1e-12);
    assert!(e.max_px < 1e-6, "coplanar: no distance, {}", e.max_px);
}

fn measured_at(volume: &Volume, iso: f32, tau: f64, cameras: &[Camera]) -> Vec<ScreenError> {
    let encoded = EncodedVolume::encode(volume, None).unwrap();
    let full = Scene::new(&full_resolution_mesh(&encoded, iso));
    let mut engine = AdaptiveEngine::from_encoded(
        encoded,
        SelectionParams {
            iso,
            tau,
            budget: None,
        },
    );
    cameras
        .iter()
        .map(|c| {
            let (mesh, stats) = engine.update(c);
            assert!(!stats.selection.budget_hit);
            measure(&Scene::new(mesh), &full, c)
        })
        .collect()
}

fn views(lo: [f64; 3], hi: [f64; 3], w: u32, h: u32) -> Vec<Camera> {
    let mut v: Vec<Camera> = [View::Iso, View::Front, View::Top]
        .map(|view| Camera::fit(lo, hi, view, w, h, 45.0))
        .to_vec();
    // A closer view, the eye at a third of the fitted distance.
    let fit = v[0];
    let close: [f64; 3] =
        std::array::from_fn(|k| fit.target[k] + (fit.eye[k] - fit.target[k]) / 3.0);
    v.push(Camera { eye: close, ..fit });
    v
}

#[test]
fn sphere_at_one_pixel_is_within_a_pixel() {
    let volume = generate(Synthetic::Sphere, 65);
    let (lo, hi) = ([0.0; 3], [64.0; 3]);
    for e in measured_at(&volume, 0.5, 1.0, &views(lo, hi, 320, 180)) {
        assert!(e.both_pixels > 1000);
        assert!(e.p99_px <= 1.0, "{e:?}");
    }
}

#[test]
fn mni_template_at_one_pixel_is_within_a_pixel() {
    let volume =
        tetralod::input::open_volume(&data_path("mni152_t1_2009a_1mm.nii.gz"), None).unwrap();
    let encoded_box = {
        let e = EncodedVolume::encode(&volume, Some(1)).unwrap();
        e.world_box()
    };
    for e in measured_at(
        &volume,
        80.0,
        1.0,
        &views(encoded_box.0, encoded_box.1, 320, 180),
    ) {
        assert!(e.both_pixels > 2000);
        assert!(e.p99_px <= 1.0, "{e:?}");
    }
}

#[test]
fn percentiles_are_nearest_rank() {
    let v: Vec<f64> = (1..=200).map(f64::from).collect();
    assert_eq!(percentile(&v, 0.5), 100.0);
    assert_eq!(percentile(&v, 0.99), 198.0);
    assert_eq!(percentile(&v, 1.0), 200.0);
    assert_eq!(percentile(&v[..1], 0.99), 1.0);
    assert_eq!(percentile(&[], 0.5), 0.0);
}
