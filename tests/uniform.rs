//! Uniform-level isosurfaces: watertight, consistently oriented, accurate,
//! clipped to the original box, and written/read back as OBJ and PLY.

use tetralod::input::synthetic::{generate, sphere_radius_voxels, Synthetic};
use tetralod::mesh::topology::{
    boundary_edges_off_box, canonical_triangles, edge_report, orientation_agrees_with_normals,
};
use tetralod::surface::gradient::{cube_spacing, GradientStencil};
use tetralod::surface::uniform::extract_uniform;
use tetralod::{EncodedVolume, Mesh, SampleType, Volume};

/// Watertight but for the box, inside it, and oriented as its normals
/// point over at least `agreement` of its area.
fn check_closed_or_box_bounded(mesh: &Mesh, encoded: &EncodedVolume, agreement: f64, what: &str) {
    let r = edge_report(mesh);
    assert_eq!(r.nonmanifold_edges, 0, "{what}: non-manifold edges");
    assert_eq!(
        r.inconsistent_edges, 0,
        "{what}: inconsistently oriented edges"
    );
    let lo = encoded.world([0.0; 3]);
    let hi = encoded.world(encoded.lattice.dims.map(|n| (n - 1) as f32));
    assert_eq!(
        boundary_edges_off_box(mesh, lo, hi, 1e-4),
        0,
        "{what}: open edges away from the box"
    );
    // The normals are central differences of the field, smoother than the
    // facets of its linear interpolant: on a smooth field the two agree
    // everywhere, on noise sampled near the grid's scale only mostly.
    assert!(
        orientation_agrees_with_normals(mesh) > agreement - 0.05,
        "{what}: normals disagree with orientation"
    );
    let agree = area_weighted_agreement(mesh);
    assert!(
        agree > agreement,
        "{what}: normals disagree with orientation over {:.3} of the area",
        1.0 - agree
    );
    for p in &mesh.positions {
        for i in 0..3 {
            assert!(
                p[i] >= lo[i] - 1e-4 && p[i] <= hi[i] + 1e-4,
                "{what}: vertex {p:?} outside the box"
            );
        }
    }
}

fn area_weighted_agreement(mesh: &Mesh) -> f64 {
    let (mut agree, mut total) = (0.0f64, 0.0f64);
    for t in &mesh.triangles {
        let p = t.map(|v| mesh.positions[v as usize].map(|c| c as f64));
        let u = [0, 1, 2].map(|i| p[1][i] - p[0][i]);
        let w = [0, 1, 2].map(|i| p[2][i] - p[0][i]);
        let n = [
            u[1] * w[2] - u[2] * w[1],
            u[2] * w[0] - u[0] * w[2],
            u[0] * w[1] - u[1] * w[0],
        ];
        let area = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let vn: f64 = (0..3)
            .map(|i| {
                t.iter()
                    .map(|&v| mesh.normals[v as usize][i] as f64)
                    .sum::<f64>()
                    * n[i]
            })
            .sum();
        total += area;
        if vn > 0.0 {
            agree += area;
        }
    }
    if total > 0.0 {
        agree / total
    } else {
        1.0
    }
}

#[test]
fn sphere_is_watertight_at_every_level_and_accurate_at_full_resolution() {
    let size = 48;
    let volume = generate(Synthetic::Sphere, size);
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let iso = 0.5;
    for level in 0..=encoded.lattice.finest_level() {
        let (mesh, stats) = extract_uniform(&encoded, level, iso);
        assert!(mesh.triangle_count() > 0);
        assert_eq!(stats.triangles, mesh.triangle_count());
        let r = edge_report(&mesh);
        assert_eq!(
            r.boundary_edges, 0,
            "level {level}: a sphere inside the box is closed"
        );
        check_closed_or_box_bounded(&mesh, &encoded, 0.999, &format!("sphere level {level}"));
    }
    let (mesh, _) = extract_uniform(&encoded, encoded.lattice.finest_level(), iso);
    let radius = sphere_radius_voxels(size, iso as f64);
    let centre = (size - 1) as f64 / 2.0;
    let worst = mesh
        .positions
        .iter()
        .map(|p| {
            let d: f64 = p
                .iter()
                .map(|&c| (c as f64 - centre).powi(2))
                .sum::<f64>()
                .sqrt();
            (d - radius).abs()
        })
        .fold(0.0, f64::max);
    assert!(
        worst < 0.5,
        "full-resolution sphere deviates {worst} voxels"
    );
    // Normals point outward (toward lower values) for this field.
    let outward = mesh
        .positions
        .iter()
        .zip(&mesh.normals)
        .filter(|(p, n)| {
            (0..3)
                .map(|i| (p[i] as f64 - centre) * n[i] as f64)
                .sum::<f64>()
                > 0.0
        })
        .count();
    assert_eq!(outward, mesh.vertex_count());
}

#[test]
fn surfaces_cut_by_the_box_are_open_only_on_the_box() {
    // Dims that need padding, anisotropic spacing and an origin.
    let mut volume = Volume::from_fn([37, 22, 29], SampleType::F32, |x, y, z| {
        let (x, y, z) = (x as f32, y as f32, z as f32);
        (0.31 * x).sin() + (0.23 * y).cos() * (0.17 * z).sin() + 0.02 * x
    })
    .unwrap();
    volume.spacing = [0.5, 1.25, 2.0];
    volume.origin = [10.0, -4.0, 3.0];
    let encoded = EncodedVolume::encode(&volume, Some(3)).unwrap();
    assert_ne!(encoded.lattice.padded, encoded.lattice.dims);
    for level in 0..=encoded.lattice.finest_level() {
        for iso in [0.1f32, 0.6] {
            let (mesh, _) = extract_uniform(&encoded, level, iso);
            assert!(mesh.triangle_count() > 0);
            assert!(
                edge_report(&mesh).boundary_edges > 0,
                "the surface meets the box"
            );
            check_closed_or_box_bounded(&mesh, &encoded, 0.8, &format!("level {level} iso {iso}"));
        }
    }
}

#[test]
fn noise_and_torus_meshes_are_watertight() {
    // Marschner–Lobb at 41³ is sampled near its own frequency.
    for (kind, size, agreement) in [
        (Synthetic::Noise, 33, 0.85),
        (Synthetic::Torus, 40, 0.999),
        (Synthetic::MarschnerLobb, 41, 0.65),
    ] {
        let volume = generate(kind, size);
        let encoded = EncodedVolume::encode(&volume, Some(2)).unwrap();
        for level in [0, 3, 4, 5, 6] {
            let (mesh, _) = extract_uniform(&encoded, level, kind.default_iso());
            let what = format!("{kind} level {level}");
            check_closed_or_box_bounded(&mesh, &encoded, agreement, &what);
        }
    }
}

#[test]
fn full_resolution_uses_the_original_samples() {
    // At level 3K every vertex value is the input; the mesh of the encoded
    // volume equals the mesh of the unencoded values.
    let volume = generate(Synthetic::Gaussian, 30);
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let finest = encoded.lattice.finest_level();
    let (mesh, _) = extract_uniform(&encoded, finest, 0.5);
    let padded = tetralod::wavelet::lattice::pad(&encoded.lattice, &volume.data);
    let (direct, _) =
        tetralod::surface::uniform::extract_from_values(&encoded, &padded, finest, 0.5);
    assert_eq!(mesh.triangle_count(), direct.triangle_count());
    assert_eq!(
        canonical_triangles(&mesh, 1e-3),
        canonical_triangles(&direct, 1e-3)
    );
}

#[test]
fn extracted_meshes_round_trip_through_obj_and_ply() {
    let volume = generate(Synthetic::Torus, 32);
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let (mesh, _) = extract_uniform(&encoded, encoded.lattice.finest_level(), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("t.obj");
    let ply = dir.path().join("t.ply");
    tetralod::mesh::write_mesh(&obj, &mesh).unwrap();
    tetralod::mesh::write_mesh(&ply, &mesh).unwrap();
    let back = tetralod::mesh::ply::read_ply(&ply).unwrap();
    assert_eq!(back.positions, mesh.positions);
    assert_eq!(back.triangles, mesh.triangles);
    let (models, _) = tobj::load_obj(
        &obj,
        &tobj::LoadOptions {
            single_index: true,
            triangulate: true,
            ..Default::default()
        },
    )
    .unwrap();
    let m = &models[0].mesh;
    assert_eq!(m.positions.len(), 3 * mesh.vertex_count());
    assert_eq!(m.indices.len(), 3 * mesh.triangle_count());
    // tobj renumbers vertices in order of use: compare triangle by triangle.
    for (i, t) in mesh.triangles.iter().enumerate() {
        for c in 0..3 {
            let j = m.indices[3 * i + c] as usize;
            let p = mesh.positions[t[c] as usize];
            assert_eq!(
                [
                    m.positions[3 * j],
                    m.positions[3 * j + 1],
                    m.positions[3 * j + 2]
                ],
                p
            );
            let n = mesh.normals[t[c] as usize];
            for k in 0..3 {
                assert!((m.normals[3 * j + k] - n[k]).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn tabulated_cell_marching_equals_per_tetrahedron_marching() {
    // Two code paths: the tabulated per-cell extractor and the generic
    // per-tetrahedron builder over the same uniform tetrahedra.
    let mut volume = generate(Synthetic::Noise, 21);
    volume.spacing = [1.0, 0.5, 2.0];
    let encoded = EncodedVolume::encode(&volume, Some(2)).unwrap();
    for level in 0..=encoded.lattice.finest_level() {
        let values = encoded.approximation(level);
        let (fast, _) =
            tetralod::surface::uniform::extract_from_values(&encoded, &values, level, 0.5);
        let mut builder = tetralod::surface::isosurface::SurfaceBuilder::new();
        let lattice = &encoded.lattice;
        let stencil = GradientStencil::new(lattice, encoded.spacing);
        let s = cube_spacing(lattice, level);
        tetralod::diamond::tetrahedra::for_each_uniform_tet(lattice, level, |t| {
            let v = t.map(|p| values[lattice.index(p)]);
            builder.add_tet(lattice, &t, &v, 0.5, &stencil, |j| {
                stencil.at(t[j], s, v[j], |q| values[lattice.index(q)])
            });
        });
        let slow = builder.finish(&encoded);
        assert_eq!(
            fast.triangle_count(),
            slow.triangle_count(),
            "level {level}"
        );
        assert!(
            canonical_triangles(&fast, 1e-4) == canonical_triangles(&slow, 1e-4),
            "level {level}: different triangles"
        );
        // Same vertex normals, matched by position.
        let mut a: Vec<_> = fast
            .positions
            .iter()
            .zip(&fast.normals)
            .map(|(p, n)| (p.map(f32::to_bits), *n))
            .collect();
        let mut b: Vec<_> = slow
            .positions
            .iter()
            .zip(&slow.normals)
            .map(|(p, n)| (p.map(f32::to_bits), *n))
            .collect();
        a.sort_by_key(|x| x.0);
        b.sort_by_key(|x| x.0);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.0, y.0);
            for k in 0..3 {
                assert!(
                    x.1[k] == y.1[k],
                    "level {level}: normals {:?} vs {:?}",
                    x.1,
                    y.1
                );
            }
        }
    }
}

/// The angle (radians) between `n` and `m`.
fn angle(n: [f64; 3], m: [f64; 3]) -> f64 {
    let dot: f64 = (0..3).map(|i| n[i] * m[i]).sum();
    let len = |v: [f64; 3]| v.iter().map(|c| c * c).sum::<f64>().sqrt();
    (dot / (len(n) * len(m))).clamp(-1.0, 1.0).acos()
}

#[test]
fn normals_of_a_linear_field_are_its_gradient_on_the_box_faces_too() {
    // f = a · world position: every central and one-sided difference is
    // exact. Dims 2^K·m + 1 keep every level's approximation linear; dims
    // with padding check, at full resolution, that no difference reaches
    // into the mirror padding (which would bend the normals on the far
    // faces).
    let a = [0.3f64, -0.2, 0.5];
    let spacing = [1.0, 0.5, 2.0];
    for (dims, all_levels) in [([13, 9, 17], true), ([12, 10, 15], false)] {
        let mut volume = Volume::from_fn(dims, SampleType::F32, |x, y, z| {
            let p = [x, y, z].map(|c| c as f64);
            (0..3).map(|i| a[i] * p[i] * spacing[i]).sum::<f64>() as f32
        })
        .unwrap();
        volume.spacing = spacing;
        let encoded = EncodedVolume::encode(&volume, Some(2)).unwrap();
        let finest = encoded.lattice.finest_level();
        let levels = if all_levels {
            0..=finest
        } else {
            finest..=finest
        };
        for level in levels {
            for iso in [2.0f32, 4.5] {
                let (mesh, _) = extract_uniform(&encoded, level, iso);
                assert!(mesh.vertex_count() > 0);
                let worst = mesh
                    .normals
                    .iter()
                    .map(|n| angle(n.map(f64::from), a.map(|c| -c)))
                    .fold(0.0, f64::max);
                assert!(
                    worst < 1e-4,
                    "{dims:?} level {level} iso {iso}: {worst} rad"
                );
            }
        }
    }
}

#[test]
fn gradient_normals_of_a_sphere_beat_its_facet_normals() {
    // The analytic normal of a sphere is radial. Vertex normals from the
    // field's central differences against the area-weighted facet normals
    // of the same mesh (what smooth shading of the triangles alone gives).
    let size = 40;
    let volume = generate(Synthetic::Sphere, size);
    let encoded = EncodedVolume::encode(&volume, None).unwrap();
    let (mesh, _) = extract_uniform(&encoded, encoded.lattice.finest_level(), 0.5);
    let centre = (size - 1) as f64 / 2.0;
    let facet = tetralod::mesh::area_weighted_normals(&mesh.positions, &mesh.triangles);
    let (mut gradient_sum, mut facet_sum, mut gradient_worst) = (0.0, 0.0, 0.0f64);
    for (v, p) in mesh.positions.iter().enumerate() {
        let radial = p.map(|c| c as f64 - centre);
        let g = angle(mesh.normals[v].map(f64::from), radial);
        gradient_sum += g;
        gradient_worst = gradient_worst.max(g);
        facet_sum += angle(facet[v].map(f64::from), radial);
    }
    let n = mesh.vertex_count() as f64;
    let (gradient_mean, facet_mean) = (gradient_sum / n, facet_sum / n);
    assert!(
        gradient_mean < 0.2 * facet_mean,
        "mean error: gradient {gradient_mean} rad, facets {facet_mean} rad"
    );
    assert!(
        gradient_worst < 0.02,
        "worst gradient normal {gradient_worst} rad off"
    );
}
