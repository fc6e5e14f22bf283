//! The 2D scheme: the bilinear B-spline lifting against a direct
//! implementation of its masks, perfect reconstruction, zero details on
//! linear fields, and the triangle bintree's adaptive height fields
//! (conforming, watertight, full refinement equal to the input grid).

use hashbrown::HashMap;
use tetralod::paper::planar::bintree::{
    root_triangles, signed_area2, split_vertex, vertex_levels, Diamond2, Selection2, Triangle,
};
use tetralod::paper::planar::height_field::HeightField;
use tetralod::paper::planar::{lifting, pad, PlanarGrid};
use tetralod_tests::Rng;

use crate::planar_reference::direct_encode;

fn random_field(dims: [usize; 2], seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    (0..dims[0] * dims[1]).map(|_| rng.uniform()).collect()
}

/// A smooth bumpy field with a sharp ridge, so that errors vary.
fn bumpy(dims: [usize; 2]) -> Vec<f64> {
    let mut out = Vec::new();
    for y in 0..dims[1] {
        for x in 0..dims[0] {
            let (fx, fy) = (x as f64 / 7.0, y as f64 / 5.0);
            out.push((fx.sin() * fy.cos()) + (-(fx - 2.0).powi(2) * 4.0).exp() * 3.0);
        }
    }
    out
}

#[test]
fn lifting_matches_the_masks_and_reconstructs_exactly() {
    for (dims, k) in [([19, 13], 2), ([17, 17], 4), ([10, 23], 3)] {
        let grid = PlanarGrid::new(dims, k).unwrap();
        let padded = pad(&grid, &random_field(dims, 7 + k as u64));
        let mut coeffs = padded.clone();
        lifting::encode(&grid, &mut coeffs);
        let direct = direct_encode(grid.padded, k, &padded);
        for (i, (a, b)) in coeffs.iter().zip(&direct).enumerate() {
            assert!(
                (a - b).abs() < 1e-12,
                "{dims:?} K={k} index {i}: {a} vs {b}"
            );
        }
        let mut back = coeffs.clone();
        lifting::decode(&grid, &mut back);
        let err = back
            .iter()
            .zip(&padded)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "{dims:?}: reconstruction error {err}");
    }
}

#[test]
fn linear_fields_have_zero_details_and_unchanged_coarse_values() {
    // 17 x 25 = (m·2^3+1) on both axes: no padding, so the field stays linear.
    let dims = [17, 25];
    let grid = PlanarGrid::new(dims, 3).unwrap();
    let field: Vec<f64> = (0..dims[1])
        .flat_map(|y| (0..dims[0]).map(move |x| 0.3 + 1.7 * x as f64 - 0.9 * y as f64))
        .collect();
    let mut c = pad(&grid, &field);
    lifting::encode(&grid, &mut c);
    for y in 0..dims[1] as u32 {
        for x in 0..dims[0] as u32 {
            let i = grid.index([x, y]);
            if grid.level_of([x, y]) == 0 {
                assert!((c[i] - field[i]).abs() < 1e-10, "coarse ({x},{y})");
            } else {
                assert!(c[i].abs() < 1e-10, "detail at ({x},{y}) = {}", c[i]);
            }
        }
    }
}

#[test]
fn diamonds_are_the_triangles_sharing_the_split_edge() {
    let grid = PlanarGrid::new([17, 9], 3).unwrap();
    for level in 1..=grid.finest_level() {
        // The uniform level-(ℓ−1) leaves grouped by their split vertex must be
        // exactly the diamonds of the level-ℓ vertices.
        let leaves = Selection2::uniform(&grid, level - 1).leaves();
        let mut groups: HashMap<[u32; 2], Vec<Triangle>> = HashMap::new();
        for t in &leaves {
            let m = split_vertex(t).expect("not the finest level");
            assert_eq!(grid.level_of(m), level);
            let mut s = *t;
            s.sort();
            groups.entry(m).or_default().push(s);
        }
        for (v, mut tris) in groups {
            let d = Diamond2::new(&grid, v).unwrap();
            let mut want: Vec<Triangle> = d
                .triangles()
                .iter()
                .map(|t| {
                    let mut s = *t;
                    s.sort();
                    s
                })
                .collect();
            tris.sort();
            want.sort();
            assert_eq!(tris, want, "diamond {v:?}");
            let interior = (0..2).all(|i| v[i] > 0 && (v[i] as usize) < grid.padded[i] - 1);
            if interior && level >= 2 {
                assert_eq!(d.parents(&grid).len(), 2, "{v:?}");
            }
            if interior && level < grid.finest_level() {
                assert_eq!(d.children(&grid).len(), 4, "{v:?}");
            }
            for c in d.children(&grid) {
                assert_eq!(grid.level_of(c), level + 1);
                let cd = Diamond2::new(&grid, c).unwrap();
                assert!(cd.parents(&grid).contains(&v), "{c:?} lacks parent {v:?}");
            }
        }
    }
}

/// Conformity by brute force: positive areas summing to the box, every
/// edge shared by two triangles in opposite directions or on the box
/// boundary, and no vertex inside another triangle's edge.
fn check_conforming(grid: &PlanarGrid, tris: &[Triangle]) {
    let area: i64 = tris.iter().map(signed_area2).sum();
    assert!(tris.iter().all(|t| signed_area2(t) > 0));
    let [px, py] = grid.padded.map(|n| (n - 1) as i64);
    assert_eq!(area, 2 * px * py);
    let mut edges: HashMap<([u32; 2], [u32; 2]), usize> = HashMap::new();
    for t in tris {
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        assert_eq!(n, 1, "edge {a:?}-{b:?} used {n} times in one direction");
        if !edges.contains_key(&(b, a)) {
            let on_side = (a[0] == b[0] && (a[0] == 0 || a[0] as i64 == px))
                || (a[1] == b[1] && (a[1] == 0 || a[1] as i64 == py));
            assert!(on_side, "unshared edge {a:?}-{b:?} inside the box");
        }
    }
    let vertices: hashbrown::HashSet<[u32; 2]> = tris.iter().flatten().copied().collect();
    for &(a, b) in edges.keys() {
        for v in &vertices {
            if *v == a || *v == b {
                continue;
            }
            let cross = (i64::from(b[0]) - i64::from(a[0])) * (i64::from(v[1]) - i64::from(a[1]))
                - (i64::from(b[1]) - i64::from(a[1])) * (i64::from(v[0]) - i64::from(a[0]));
            let within = (0..2).all(|i| v[i] >= a[i].min(b[i]) && v[i] <= a[i].max(b[i]));
            assert!(
                !(cross == 0 && within),
                "hanging vertex {v:?} on {a:?}-{b:?}"
            );
        }
    }
}

#[test]
fn adaptive_height_fields_conform_and_are_watertight() {
    let dims = [30, 21]; // padded to 33 x 25 with K = 3
    let hf = HeightField::encode(dims, &bumpy(dims), 3).unwrap();
    let grid = hf.grid;
    // Nested errors: no child above a parent.
    for y in 0..grid.padded[1] as u32 {
        for x in 0..grid.padded[0] as u32 {
            if let Some(d) = Diamond2::new(&grid, [x, y]) {
                for c in d.children(&grid) {
                    assert!(hf.errors.get(c) <= hf.errors.get([x, y]));
                }
            }
        }
    }
    let mut split_counts = Vec::new();
    for tau in [10.0, 0.3, 0.1, 0.03, 0.01, 0.0] {
        let sel = hf.select(tau);
        split_counts.push(sel.split_count());
        let leaves = sel.leaves();
        check_conforming(&grid, &leaves);
        // Closed under parents.
        for y in 0..grid.padded[1] as u32 {
            for x in 0..grid.padded[0] as u32 {
                if sel.is_split([x, y]) {
                    for p in Diamond2::new(&grid, [x, y]).unwrap().parents(&grid) {
                        assert!(sel.is_split(p));
                    }
                }
            }
        }
        // The clipped mesh: watertight inside the original box, which it
        // covers exactly.
        let mesh = hf.mesh(&sel);
        let [nx, ny] = dims.map(|n| (n - 1) as f32);
        let mut area = 0.0f64;
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            area += 0.5 * f64::from((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]));
            for k in 0..3 {
                let (u, v) = (t[k], t[(k + 1) % 3]);
                *edges.entry((u.min(v), u.max(v))).or_default() += 1;
            }
        }
        assert!(
            (area - f64::from(nx * ny)).abs() < 1e-3,
            "tau {tau}: area {area}"
        );
        for (&(u, v), &n) in &edges {
            let (a, b) = (mesh.positions[u as usize], mesh.positions[v as usize]);
            assert!(n <= 2, "edge used {n} times");
            if n == 1 {
                let side = |i: usize, lim: f32| a[i] == b[i] && (a[i] == 0.0 || a[i] == lim);
                assert!(
                    side(0, nx) || side(1, ny),
                    "tau {tau}: open edge {a:?}-{b:?}"
                );
            }
        }
        // One value per vertex: A_λ(x) at the vertex's finest incident level.
        let levels = vertex_levels(&grid, &leaves);
        let mut checked = 0;
        for (p, z) in mesh.positions.iter().map(|p| (p, p[2])) {
            // (Integer points that are not leaf vertices are clip crossings.)
            let q = [p[0] as u32, p[1] as u32];
            if p[0].fract() == 0.0 && p[1].fract() == 0.0 {
                if let Some(&l) = levels.get(&grid.index(q)) {
                    assert_eq!(z, hf.approx.value(l, q) as f32, "{q:?}");
                    checked += 1;
                }
            }
        }
        let inside = levels
            .keys()
            .filter(|&&i| i % grid.padded[0] < dims[0] && i / grid.padded[0] < dims[1])
            .count();
        assert_eq!(
            checked, inside,
            "tau {tau}: every leaf vertex in the box is a mesh vertex"
        );
    }
    // Smaller tolerances split more.
    assert!(
        split_counts.windows(2).all(|w| w[0] <= w[1]),
        "{split_counts:?}"
    );
    assert!(split_counts[0] < split_counts[5]);
}

#[test]
fn full_refinement_is_the_original_grid() {
    let dims = [22, 13];
    let field = random_field(dims, 99);
    let hf = HeightField::encode(dims, &field, 2).unwrap();
    let sel = hf.select(-1.0);
    let leaves = sel.leaves();
    let [px, py] = hf.grid.padded;
    assert_eq!(leaves.len(), 2 * (px - 1) * (py - 1));
    let mesh = hf.mesh(&sel);
    assert_eq!(mesh.vertex_count(), dims[0] * dims[1]);
    assert_eq!(mesh.triangle_count(), 2 * (dims[0] - 1) * (dims[1] - 1));
    for p in &mesh.positions {
        let (x, y) = (p[0] as usize, p[1] as usize);
        assert_eq!((x as f32, y as f32), (p[0], p[1]));
        let want = field[x + dims[0] * y] as f32;
        assert!((p[2] - want).abs() < 1e-6, "({x},{y}): {} vs {want}", p[2]);
    }
}

#[test]
fn uniform_levels_show_the_level_approximation() {
    let dims = [17, 17];
    let hf = HeightField::encode(dims, &random_field(dims, 5), 3).unwrap();
    let grid = hf.grid;
    for level in 0..=grid.finest_level() {
        let leaves = Selection2::uniform(&grid, level).leaves();
        assert_eq!(leaves.len(), 8 << level, "level {level}");
        let vertices: hashbrown::HashSet<[u32; 2]> = leaves.iter().flatten().copied().collect();
        let want = (0..17u32)
            .flat_map(|y| (0..17u32).map(move |x| [x, y]))
            .filter(|&p| grid.level_of(p) <= level)
            .count();
        assert_eq!(vertices.len(), want);
        let levels = vertex_levels(&grid, &leaves);
        assert!(levels.values().all(|&l| l == level));
    }
    assert_eq!(root_triangles(&grid).len(), 2 * 4);
}

#[test]
fn forced_splits_keep_any_selection_conforming() {
    // A predicate that is not monotone (random diamonds) still gives a
    // conforming mesh: splitting a diamond forces its ancestors.
    let grid = PlanarGrid::new([33, 17], 3).unwrap();
    let mut rng = Rng::new(3);
    for p in [0.02, 0.1, 0.4] {
        let mut asked = Vec::new();
        let sel = Selection2::new(&grid, |v| {
            let s = rng.uniform() < p;
            if s {
                asked.push(v);
            }
            s
        });
        assert!(asked.iter().all(|&v| sel.is_split(v)));
        check_conforming(&grid, &sel.leaves());
    }
}

#[test]
fn view_dependent_height_fields_conform_and_follow_the_error_bound() {
    use tetralod::camera::Camera;
    let dims = [41, 33];
    let mut hf = HeightField::encode(dims, &bumpy(dims), 3).unwrap();
    hf.spacing = [0.5, 0.75]; // anisotropic, to exercise the spheres
    let grid = hf.grid;
    let (lo, hi) = hf.approx.value_range();
    let eye_at = |x: f64, y: f64| Camera {
        eye: [x, y, 6.0],
        target: [10.0, 12.0, 0.0],
        up: [0.0, 0.0, 1.0],
        fovy_deg: 60.0,
        width: 800,
        height: 600,
    };
    let mut counts = Vec::new();
    for (cam, tau) in [
        (eye_at(-5.0, -5.0), 2.0),
        (eye_at(-5.0, -5.0), 0.5),
        (eye_at(-40.0, -40.0), 0.5),
        (eye_at(30.0, 2.0), 1.0),
    ] {
        let sel = hf.select_for_view(&cam, tau);
        check_conforming(&grid, &sel.leaves());
        // Every diamond the bound asks for is split (the projected error
        // recomputed from its formula here); others are forced ancestors.
        let view = cam.view_params();
        let asks = |v: [u32; 2]| {
            let (c, r) = hf.diamond_sphere(v, (lo, hi));
            // ρ = λ_px · e / (|c − eye| − r), written out.
            let d = (c - glam::DVec3::from(cam.eye)).length() - r;
            let rho = if d <= 0.0 {
                f64::INFINITY
            } else {
                view.lambda_px * hf.errors.get(v) / d
            };
            view.sphere_visible(c, r) && rho > tau
        };
        for y in 0..grid.padded[1] as u32 {
            for x in 0..grid.padded[0] as u32 {
                if grid.level_of([x, y]) == 0 {
                    continue;
                }
                if asks([x, y]) {
                    assert!(sel.is_split([x, y]), "{x},{y} asked but not split");
                }
            }
        }
        // The sphere holds the diamond's footprint: its 4 corners.
        for y in 0..grid.padded[1] as u32 {
            for x in 0..grid.padded[0] as u32 {
                if let Some(d) = Diamond2::new(&grid, [x, y]) {
                    let (c, r) = hf.diamond_sphere([x, y], (lo, hi));
                    for t in d.triangles() {
                        for p in t {
                            let w = glam::DVec3::new(
                                hf.spacing[0] * f64::from(p[0]),
                                hf.spacing[1] * f64::from(p[1]),
                                hi,
                            );
                            assert!((w - c).length() <= r + 1e-9);
                        }
                    }
                }
            }
        }
        counts.push(sel.split_count());
    }
    // A tighter bound splits more; a farther eye fewer.
    assert!(counts[1] > counts[0], "{counts:?}");
    assert!(counts[2] < counts[1], "{counts:?}");
}
