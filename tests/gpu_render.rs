//! The wgpu renderer, headless: its images are not blank, cover the same
//! pixels as the CPU ray caster's for the same camera, and its incremental
//! mesh uploads give the same image as a fresh upload.
//!
//! CI installs Mesa's lavapipe (software Vulkan) so these run there. On a
//! machine with no adapter at all they print a loud SKIPPED line and pass,
//! unless `TETRALOD_REQUIRE_GPU=1` (set by `.ci/run` once lavapipe is
//! installed), which turns a missing adapter into a failure.

use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::image::RgbaImage;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::selection::SelectionParams;
use tetralod::{image::raycast, image::shading, EncodedVolume, Mesh};
use tetralod_render::{Headless, RenderError, RenderOptions};

fn gpu(width: u32, height: u32) -> Option<Headless> {
    match Headless::new(width, height) {
        Ok(h) => Some(h),
        Err(RenderError::NoAdapter(e))
            if std::env::var("TETRALOD_REQUIRE_GPU").as_deref() != Ok("1") =>
        {
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}); install mesa-vulkan-drivers for lavapipe ***\n");
            None
        }
        Err(e) => panic!("headless wgpu failed: {e}"),
    }
}

fn render(h: &mut Headless, mesh: &Mesh, camera: &Camera, options: &RenderOptions) -> RgbaImage {
    let (pixels, _) = h.render(mesh, camera, options).unwrap();
    RgbaImage {
        width: camera.width,
        height: camera.height,
        pixels,
    }
}

/// Coverage tolerance: a pixel counts as covered when a channel differs from
/// the background by more than half the smallest gap between the background
/// and any shaded colour (the ambient-only, edge-on colour). MSAA blends
/// edge pixels toward the background in proportion to their coverage, so
/// this counts a GPU edge pixel as covered when about half of it is —
/// the CPU ray caster's one ray through the pixel centre decides the same way.
fn tolerance() -> u8 {
    let bg = shading::background_rgb8();
    let dark = shading::to_rgba8(shading::BASE_COLOR.map(|b| b * shading::AMBIENT));
    let gap = (0..3).map(|c| dark[c].abs_diff(bg[c])).max().unwrap();
    gap / 2
}

fn agree(h: &mut Headless, mesh: &Mesh, camera: &Camera, what: &str) {
    let gpu_image = render(h, mesh, camera, &RenderOptions::default());
    let cpu_image = raycast::render(mesh, camera);
    let bg = shading::background_rgb8();
    let g = gpu_image.coverage(bg, tolerance());
    let c = cpu_image.coverage(bg, tolerance());
    let pixels = (camera.width * camera.height) as usize;
    assert!(
        g.count() > pixels / 50,
        "{what}: the GPU image is (nearly) blank: {} px",
        g.count()
    );
    let iou = g.iou(&c).unwrap();
    eprintln!(
        "{what}: GPU {} px, CPU {} px, IoU {iou:.4}",
        g.count(),
        c.count()
    );
    assert!(iou >= 0.98, "{what}: coverage IoU {iou:.4} < 0.98");
}

fn sphere() -> (EncodedVolume, Mesh) {
    let enc = EncodedVolume::encode(&generate(Synthetic::Sphere, 33), None).unwrap();
    let (mesh, _) =
        tetralod::surface::uniform::extract_uniform(&enc, enc.lattice.finest_level(), 0.5);
    (enc, mesh)
}

#[test]
fn gpu_images_cover_what_the_cpu_ray_caster_covers() {
    let Some(mut h) = gpu(320, 180) else { return };
    let (enc, mesh) = sphere();
    let (lo, hi) = enc.world_box();
    for view in [View::Iso, View::Front, View::Top] {
        let camera = Camera::fit(lo, hi, view, 320, 180, 45.0);
        agree(&mut h, &mesh, &camera, &format!("sphere {view:?}"));
    }
    // A close, off-centre view: the surface runs off the image edges.
    let camera = Camera {
        eye: [40.0, -8.0, 20.0],
        target: [16.0, 20.0, 12.0],
        up: [0.0, 0.0, 1.0],
        fovy_deg: 50.0,
        width: 200,
        height: 240,
    };
    agree(&mut h, &mesh, &camera, "sphere close-up");

    // The MNI template's adaptive surface: thin, convoluted features.
    let volume = tetralod::input::open_volume(
        &tetralod_tests::data_path("mni152_t1_2009a_1mm.nii.gz"),
        None,
    )
    .unwrap();
    let enc = EncodedVolume::encode(&volume, None).unwrap();
    let (lo, hi) = enc.world_box();
    let camera = Camera::fit(lo, hi, View::Side, 320, 240, 45.0);
    let params = SelectionParams {
        iso: 80.0,
        tau: 2.0,
        budget: None,
    };
    let mut engine = AdaptiveEngine::from_encoded(enc, params);
    let (mesh, _) = engine.update(&camera);
    agree(&mut h, mesh, &camera, "MNI side, τ = 2");
}

#[test]
fn incremental_uploads_draw_what_a_fresh_upload_draws() {
    let Some(mut h) = gpu(160, 120) else { return };
    let (enc, mut mesh) = sphere();
    let (lo, hi) = enc.world_box();
    let camera = Camera::fit(lo, hi, View::Iso, 160, 120, 45.0);
    let options = RenderOptions::default();
    let (first, full) = h.render(&mesh, &camera, &options).unwrap();
    assert!(full.reallocated && full.bytes_written == full.bytes_total);
    let (again, none) = h.render(&mesh, &camera, &options).unwrap();
    assert_eq!(none.bytes_written, 0, "an unchanged mesh uploads nothing");
    assert_eq!(first, again);

    // Move one vertex: only its block of the vertex buffer goes up (two
    // when the vertex straddles a block boundary), and the image equals the
    // one a fresh renderer draws.
    let i = mesh.positions.len() / 2;
    mesh.positions[i][2] += 3.0;
    let (changed, some) = h.render(&mesh, &camera, &options).unwrap();
    assert!(
        some.bytes_written > 0 && some.bytes_written <= 2 * tetralod_render::gpu_mesh::BLOCK,
        "{some:?}"
    );
    let mut fresh = gpu(160, 120).unwrap();
    let (expected, _) = fresh.render(&mesh, &camera, &options).unwrap();
    assert_eq!(changed, expected);

    // Fewer triangles (a smaller mesh): the buffers are reused, the tail
    // is simply not drawn.
    mesh.triangles.truncate(mesh.triangles.len() / 3);
    let (smaller, stats) = h.render(&mesh, &camera, &options).unwrap();
    assert!(!stats.reallocated);
    let (expected, _) = fresh.render(&mesh, &camera, &options).unwrap();
    assert_eq!(smaller, expected);
}

#[test]
fn wireframe_overlay_draws_edges_over_the_surface() {
    let Some(mut h) = gpu(320, 180) else { return };
    // A coarse level, so triangles are several pixels wide.
    let (enc, _) = sphere();
    let (mesh, _) =
        tetralod::surface::uniform::extract_uniform(&enc, enc.lattice.finest_level() - 3, 0.5);
    let (lo, hi) = enc.world_box();
    let camera = Camera::fit(lo, hi, View::Iso, 320, 180, 45.0);
    let plain = render(&mut h, &mesh, &camera, &RenderOptions::default());
    let wire = render(
        &mut h,
        &mesh,
        &camera,
        &RenderOptions {
            wireframe: true,
            ..Default::default()
        },
    );
    let bg = shading::background_rgb8();
    // The surface stays covered (lines lie on it; at the silhouette they
    // add up to a line width) ...
    let (p, w) = (
        plain.coverage(bg, tolerance()),
        wire.coverage(bg, tolerance()),
    );
    let kept = p
        .covered
        .iter()
        .zip(&w.covered)
        .filter(|(a, b)| **a && **b)
        .count();
    assert!(
        kept as f64 >= 0.98 * p.count() as f64,
        "{kept} of {}",
        p.count()
    );
    assert!(w.count() <= p.count() + p.count() / 5);
    // ... but many surface pixels darkened by the edges.
    let darker = plain
        .pixels
        .chunks(4)
        .zip(wire.pixels.chunks(4))
        .filter(|(p, w)| (w[0] as i32) < p[0] as i32 - 30)
        .count();
    assert!(darker > 500, "only {darker} pixels show edges");
}
