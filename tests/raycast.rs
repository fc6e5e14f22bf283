//! The CPU ray caster against analytic ray–sphere and ray–plane
//! intersections and against a brute-force loop over every triangle (a
//! second intersection routine), axis-aligned rays with `-0.0` direction
//! components, the pinhole model against the camera's matrices, and
//! closest-point queries against brute force.

use glam::{DVec3, DVec4};
use tetralod::camera::Camera;
use tetralod::image::raycast::{Pinhole, Scene};
use tetralod::image::shading::{background_rgb8, shade, to_rgba8};
use tetralod::mesh::Mesh;
use tetralod_tests::Rng;

/// A UV sphere of radius `r` at `c` with outward unit normals.
fn uv_sphere(c: [f32; 3], r: f32, rings: usize, segments: usize) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let ph = std::f32::consts::TAU * j as f32 / segments as f32;
            let n = [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()];
            m.positions.push(std::array::from_fn(|k| c[k] + r * n[k]));
            m.normals.push(n);
        }
    }
    let id = |i: usize, j: usize| (i * segments + j % segments) as u32;
    for i in 0..rings {
        for j in 0..segments {
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    m
}

/// A square in the plane `z = z0`, side `2·half`, as two triangles.
fn square(z0: f32, half: f32) -> Mesh {
    Mesh {
        positions: vec![
            [-half, -half, z0],
            [half, -half, z0],
            [half, half, z0],
            [-half, half, z0],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        colors: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

fn ray_sphere(o: DVec3, d: DVec3, c: DVec3, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.length_squared() - r * r);
    (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|&t| t > 0.0)
}

/// Second code path: intersect the triangle's plane, then test the point
/// against the three edges (signed areas), over every triangle.
fn brute_force(mesh: &Mesh, o: [f32; 3], d: [f32; 3]) -> Option<(f64, u32)> {
    let (o, d) = (DVec3::from(o.map(f64::from)), DVec3::from(d.map(f64::from)));
    let mut best: Option<(f64, u32)> = None;
    for (ti, t) in mesh.triangles.iter().enumerate() {
        let p = t.map(|i| DVec3::from(mesh.positions[i as usize].map(f64::from)));
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        let denom = n.dot(d);
        if denom.abs() < 1e-300 {
            continue;
        }
        let s = n.dot(p[0] - o) / denom;
        if s <= 0.0 {
            continue;
        }
        let x = o + d * s;
        let inside = (0..3).all(|k| {
            let (a, b) = (p[k], p[(k + 1) % 3]);
            (b - a).cross(x - a).dot(n) >= -1e-9 * n.length_squared()
        });
        if inside && best.is_none_or(|(bs, _)| s < bs) {
            best = Some((s, ti as u32));
        }
    }
    best
}

fn camera(eye: [f64; 3], target: [f64; 3], w: u32, h: u32) -> Camera {
    Camera {
        eye,
        target,
        up: [0.0, 0.0, 1.0],
        fovy_deg: 40.0,
        width: w,
        height: h,
    }
}

#[test]
fn sphere_hits_match_the_analytic_sphere_and_brute_force() {
    let (c, r) = ([0.3f32, -0.2, 0.1], 1.5f32);
    let mesh = uv_sphere(c, r, 48, 96);
    let scene = Scene::new(&mesh);
    // The largest gap between the sphere and its chords: the sagitta of the
    // longest edge (an equator segment), r·(1 − cos(π/96)).
    let sagitta = r as f64 * (1.0 - (std::f64::consts::PI / 48.0).cos());
    let cam = camera([4.0, -3.0, 2.0], [0.3, -0.2, 0.1], 96, 64);
    let pin = Pinhole::new(&cam);
    let (cd, rd) = (DVec3::from(c.map(f64::from)), r as f64);
    let (mut hits, mut checked) = (0, 0);
    for j in 0..cam.height {
        for i in 0..cam.width {
            let d = pin.direction(i as f64 + 0.5, j as f64 + 0.5);
            let o = DVec3::from(pin.eye);
            let analytic = ray_sphere(o, DVec3::from(d), cd, rd);
            let d32 = d.map(|x| x as f32);
            let got = scene.intersect(pin.eye.map(|x| x as f32), d32);
            let brute = brute_force(&mesh, pin.eye.map(|x| x as f32), d32);
            assert_eq!(
                got.is_some(),
                brute.is_some(),
                "pixel ({i}, {j}): BVH vs brute force"
            );
            if let (Some(g), Some((bt, _))) = (got, brute) {
                assert!(
                    (g.t as f64 - bt).abs() < 1e-4 * bt,
                    "pixel ({i}, {j}): t {} vs {bt}",
                    g.t
                );
                let p = DVec3::from(g.point.map(f64::from));
                assert!((p - cd).length() <= rd + 1e-4 && (p - cd).length() >= rd - sagitta - 1e-4);
                hits += 1;
            }
            // Away from the silhouette the analytic sphere decides hit or miss.
            let closest = (cd - o).cross(DVec3::from(d)).length();
            if (closest - rd).abs() > 2.0 * sagitta {
                checked += 1;
                assert_eq!(analytic.is_some(), got.is_some(), "pixel ({i}, {j})");
                if let (Some(ta), Some(g)) = (analytic, got) {
                    // The chord surface lies inside the sphere by at most the
                    // sagitta; along a ray at angle θ to the normal that is
                    // sagitta / cos θ.
                    let x = DVec3::from(pin.eye) + DVec3::from(d) * ta;
                    let cos = ((cd - x).normalize().dot(DVec3::from(d))).abs();
                    let slack = sagitta / cos.max(0.05) + 1e-4;
                    assert!(g.t as f64 >= ta - 1e-4 && (g.t as f64) <= ta + slack);
                    let n = DVec3::from(g.normal.map(f64::from));
                    assert!(n.dot((x - cd).normalize()) > 0.99, "normal at ({i}, {j})");
                }
            }
        }
    }
    assert!(
        hits > 1000 && checked > 4000,
        "{hits} hits, {checked} checked"
    );
}

#[test]
fn plane_hits_are_exact_and_axis_aligned_rays_with_negative_zero_hit() {
    let mesh = square(-2.0, 10.0);
    let scene = Scene::new(&mesh);
    let mut rng = Rng::new(7);
    for _ in 0..500 {
        let o = [rng.uniform() * 4.0 - 2.0, rng.uniform() * 4.0 - 2.0, 3.0];
        let d = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, -1.0).normalize();
        let t = (-2.0 - o[2]) / d.z;
        let o32 = o.map(|x| x as f32);
        let h = scene
            .intersect(o32, d.to_array().map(|x| x as f32))
            .expect("hits the plane");
        assert!((h.t as f64 - t).abs() < 1e-5 * t, "t {} vs {t}", h.t);
        assert!((h.point[2] + 2.0).abs() < 1e-5);
    }
    // Straight down, with every sign of zero in x and y: obvhs' wide BVH
    // takes the octant from sign bits, so -0.0 must not lose the hit.
    let sphere = uv_sphere([0.0, 0.0, 0.0], 1.0, 16, 32);
    let both = Mesh {
        positions: [sphere.positions.clone(), mesh.positions.clone()].concat(),
        normals: [sphere.normals.clone(), mesh.normals.clone()].concat(),
        colors: None,
        triangles: sphere
            .triangles
            .iter()
            .copied()
            .chain(
                mesh.triangles
                    .iter()
                    .map(|t| t.map(|i| i + sphere.positions.len() as u32)),
            )
            .collect(),
    };
    let scene = Scene::new(&both);
    for (x, y) in [(0.0f32, 0.0f32), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0)] {
        // The sphere's top (t ≈ 4, within the tessellation) and the plane (t = 7).
        for (ox, oy, want, tol) in [(0.1f32, 0.2f32, 4.0f32, 0.05f32), (3.0, -4.0, 7.0, 1e-5)] {
            let o = [ox, oy, 5.0];
            let h = scene
                .intersect(o, [x, y, -1.0])
                .expect("axis-aligned ray hits");
            let bt = brute_force(&both, o, [x, y, -1.0]).unwrap().0;
            assert!(
                (h.t as f64 - bt).abs() < 1e-5,
                "dir ({x}, {y}, -1): t {} vs {bt}",
                h.t
            );
            assert!((h.t - want).abs() < tol, "t {} vs {want}", h.t);
        }
        // Sideways along -x with zero y and z components.
        let h = scene
            .intersect([5.0, 0.05, -0.05], [-1.0, y, x])
            .expect("hits the sphere side");
        assert!((h.t - 4.0).abs() < 0.05, "t {}", h.t);
    }
    // A camera looking straight down the axis: its centre ray has exact
    // zeros, built as +0.0.
    let cam = camera([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 33, 33);
    let cam = Camera {
        up: [0.0, 1.0, 0.0],
        ..cam
    };
    let d = Pinhole::new(&cam).direction(16.5, 16.5);
    assert!(
        d.iter().all(|c| c.to_bits() != (-0.0f64).to_bits()),
        "{d:?}"
    );
    let hit = scene.pick(&cam, 16.5, 16.5).expect("centre pick");
    assert!((hit.point[2] - 1.0).abs() < 0.02 && hit.point[0].abs() < 1e-6);
}

#[test]
fn pinhole_agrees_with_the_camera_matrices() {
    let mut rng = Rng::new(11);
    for _ in 0..50 {
        let cam = Camera {
            eye: [
                rng.uniform() * 10.0 - 5.0,
                rng.uniform() * 10.0 - 5.0,
                rng.uniform() * 4.0 + 1.0,
            ],
            target: [
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            ],
            up: [0.0, 0.0, 1.0],
            fovy_deg: 20.0 + 60.0 * rng.uniform(),
            width: 200 + rng.below(400) as u32,
            height: 100 + rng.below(300) as u32,
        };
        let pin = Pinhole::new(&cam);
        let m = cam.projection_matrix(0.01, 100.0) * cam.view_matrix();
        for _ in 0..20 {
            let p = DVec3::new(
                rng.uniform() * 2.0 - 1.0,
                rng.uniform() * 2.0 - 1.0,
                rng.uniform() * 2.0 - 1.0,
            );
            let clip = m * DVec4::new(p.x, p.y, p.z, 1.0);
            let ndc = clip.truncate() / clip.w;
            let want = [
                (ndc.x + 1.0) / 2.0 * cam.width as f64,
                (1.0 - ndc.y) / 2.0 * cam.height as f64,
            ];
            let got = pin.project(p.to_array()).unwrap();
            assert!((got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6);
            // The ray through that image point passes through p.
            let d = DVec3::from(pin.direction(got[0], got[1]));
            let to_p = (p - DVec3::from(cam.eye)).normalize();
            assert!(d.dot(to_p) > 1.0 - 1e-12);
        }
    }
}

#[test]
fn render_covers_the_analytic_disc_and_shades_with_the_shared_formula() {
    let (c, r) = ([0.0f32, 0.0, 0.0], 1.0f32);
    let mesh = uv_sphere(c, r, 64, 128);
    let cam = camera([0.0, -5.0, 0.0], [0.0, 0.0, 0.0], 120, 80);
    let image = Scene::new(&mesh).render(&cam);
    let pin = Pinhole::new(&cam);
    let mut disagree = 0;
    let mut covered = 0;
    for j in 0..cam.height {
        for i in 0..cam.width {
            let d = pin.direction(i as f64 + 0.5, j as f64 + 0.5);
            let hit = ray_sphere(DVec3::from(cam.eye), DVec3::from(d), DVec3::ZERO, r as f64);
            let px = image.pixel(i, j);
            let is_bg = px[..3] == background_rgb8();
            covered += hit.is_some() as usize;
            if hit.is_some() == is_bg {
                disagree += 1;
            }
            if let Some(t) = hit {
                // Interior pixels: the shared formula with the sphere's normal.
                let x = DVec3::from(cam.eye) + DVec3::from(d) * t;
                if x.normalize().dot(-DVec3::from(d)) > 0.3 {
                    let want =
                        to_rgba8(shade(x.to_array().map(|c| c as f32), d.map(|c| -c as f32)));
                    for k in 0..3 {
                        assert!(
                            px[k].abs_diff(want[k]) <= 3,
                            "pixel ({i}, {j}): {px:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }
    // Only silhouette pixels may disagree (the polygon lies inside the disc).
    assert!(covered > 1000);
    assert!(
        (disagree as f64) < 0.02 * covered as f64,
        "{disagree} of {covered}"
    );
    let centre = tetralod::image::raycast::pick(&mesh, &cam, 60.0, 40.0).unwrap();
    assert!((centre[1] + 1.0).abs() < 1e-3 && centre[0].abs() < 1e-3 && centre[2].abs() < 1e-3);
    assert!(tetralod::image::raycast::pick(&mesh, &cam, 1.0, 1.0).is_none());
}

/// Distance from p to a triangle by brute force: inside the plane
/// projection, or the nearest of the three edges.
fn point_triangle_distance(p: DVec3, v: [DVec3; 3]) -> f64 {
    let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
    let q = p - n * n.dot(p - v[0]);
    let inside = (0..3).all(|k| (v[(k + 1) % 3] - v[k]).cross(q - v[k]).dot(n) >= 0.0);
    if inside {
        return (p - q).length();
    }
    (0..3)
        .map(|k| {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let s = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            (p - (a + (b - a) * s)).length()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn nearest_points_match_brute_force() {
    let mesh = uv_sphere([0.5, 0.0, -0.5], 2.0, 12, 24);
    let scene = Scene::new(&mesh);
    let mut rng = Rng::new(3);
    for _ in 0..300 {
        let p = [0, 1, 2].map(|_| (rng.uniform() * 8.0 - 4.0) as f32);
        let pd = DVec3::from(p.map(f64::from));
        let want = mesh
            .triangles
            .iter()
            .map(|t| {
                point_triangle_distance(
                    pd,
                    t.map(|i| DVec3::from(mesh.positions[i as usize].map(f64::from))),
                )
            })
            .fold(f64::INFINITY, f64::min);
        let (q, d) = scene.nearest(p, 100.0).expect("something within 100");
        assert!((d as f64 - want).abs() < 1e-4, "{d} vs {want}");
        assert!(((DVec3::from(q.map(f64::from)) - pd).length() - want).abs() < 1e-4);
        // A search radius below the distance finds nothing.
        assert!(scene.nearest(p, (want * 0.99) as f32).is_none() || want < 1e-3);
    }
    assert!(Scene::new(&Mesh::default())
        .nearest([0.0; 3], 1e9)
        .is_none());
    assert!(Scene::new(&Mesh::default())
        .intersect([0.0; 3], [0.0, 0.0, 1.0])
        .is_none());
}
