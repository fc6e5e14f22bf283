//! View-dependent refinement (DESIGN §3–§6): selections conform and meet τ,
//! adaptive isosurfaces are watertight, incremental updates equal
//! from-scratch selections, culling never removes surface, and local
//! decoding equals full decoding.

use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::diamond::{split_vertex, tet_level, try_split_vertex, unkey, Diamond};
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::mesh::topology::{
    boundary_edges_off_box, canonical_triangles, edge_report, exact_surface,
};
use tetralod::selection::{Refinement, Selection, SelectionParams, SelectionStats};
use tetralod::{EncodedVolume, Mesh, Volume};
use tetralod_tests::{check_conforming, data_path, max_normal_angle, random_camera, Rng};

fn engine(volume: &Volume, octaves: Option<u32>, iso: f32, tau: f64) -> AdaptiveEngine {
    let encoded = EncodedVolume::encode(volume, octaves).unwrap();
    AdaptiveEngine::from_encoded(
        encoded,
        SelectionParams {
            iso,
            tau,
            budget: None,
        },
    )
}

fn box_lo(e: &AdaptiveEngine) -> [f64; 3] {
    e.encoded().world_box().0
}

fn box_hi(e: &AdaptiveEngine) -> [f64; 3] {
    e.encoded().world_box().1
}

fn leaves(e: &AdaptiveEngine) -> Vec<[[u32; 3]; 4]> {
    let mut out = Vec::new();
    e.selection()
        .for_each_leaf(&e.encoded().lattice, |t| out.push(*t));
    out
}

fn assert_watertight(e: &AdaptiveEngine, mesh: &Mesh, what: &str) {
    let r = edge_report(mesh);
    assert_eq!(r.nonmanifold_edges, 0, "{what}: non-manifold edges");
    assert_eq!(r.inconsistent_edges, 0, "{what}: inconsistent orientation");
    let lo = e.encoded().world([0.0; 3]);
    let hi = e
        .encoded()
        .world(e.encoded().lattice.dims.map(|n| (n - 1) as f32));
    assert_eq!(
        boundary_edges_off_box(mesh, lo, hi, 1e-3),
        0,
        "{what}: cracks (open edges away from the box)"
    );
}

/// Every leaf that could still be split is culled or meets τ.
fn assert_meets_tau(e: &AdaptiveEngine, cam: &Camera, what: &str) {
    let view = cam.view_params();
    let r = Refinement::of(e.encoded(), e.meta());
    let p = e.params();
    for t in leaves(e) {
        if let Some(s) = try_split_vertex(&t) {
            assert!(
                !r.wants_split(s, &view, &p),
                "{what}: leaf split by {s:?} still exceeds τ"
            );
        }
    }
}

#[test]
fn zero_pixel_error_gives_the_full_resolution_surface_and_infinity_the_coarsest() {
    for (kind, size, k) in [
        (Synthetic::Torus, 33, Some(3)),
        (Synthetic::Noise, 25, Some(2)),
    ] {
        let mut volume = generate(kind, size);
        volume.spacing = [1.0, 1.5, 0.75];
        let iso = kind.default_iso();
        let mut e = engine(&volume, k, iso, 0.0);
        let cam = Camera::fit(box_lo(&e), box_hi(&e), View::Iso, 800, 600, 45.0);
        let (mesh, stats) = e.update(&cam);
        let mesh = mesh.clone();
        assert!(!stats.selection.budget_hit);
        let finest = e.encoded().lattice.finest_level();
        let (full, _) = tetralod::surface::uniform::extract_uniform(e.encoded(), finest, iso);
        assert_eq!(mesh.triangle_count(), full.triangle_count(), "{kind}");
        assert!(
            canonical_triangles(&mesh, 1e-3) == canonical_triangles(&full, 1e-3),
            "{kind}: τ = 0 differs from full resolution"
        );
        // The same gradient normals: local decoding against the full
        // inverse transform, central differences of spacing 1.
        let angle = max_normal_angle(&mesh, &full, 1e-3);
        assert!(angle < 1e-3, "{kind}: τ = 0 normals {angle} rad off");
        e.set_params(SelectionParams {
            iso,
            tau: f64::INFINITY,
            budget: None,
        });
        let (coarse, stats) = e.update(&cam);
        let coarse = coarse.clone();
        assert_eq!(stats.selection.split_diamonds, 0);
        let (level0, _) = tetralod::surface::uniform::extract_uniform(e.encoded(), 0, iso);
        assert!(
            canonical_triangles(&coarse, 1e-3) == canonical_triangles(&level0, 1e-3),
            "{kind}: τ = ∞ is not level 0"
        );
        // Level 0's normals: differences of spacing 2^K.
        let angle = max_normal_angle(&coarse, &level0, 1e-3);
        assert!(angle < 1e-3, "{kind}: τ = ∞ normals {angle} rad off");
    }
}

#[test]
fn triangle_count_is_monotone_in_tau() {
    let volume = generate(Synthetic::MarschnerLobb, 41);
    let mut e = engine(&volume, None, 0.5, 1.0);
    let cam = Camera::fit(box_lo(&e), box_hi(&e), View::Front, 1920, 1080, 45.0);
    let mut previous = usize::MAX;
    let mut previous_splits = usize::MAX;
    for tau in [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 64.0] {
        e.set_params(SelectionParams {
            iso: 0.5,
            tau,
            budget: None,
        });
        let (mesh, stats) = e.update_from_scratch(&cam);
        assert!(
            mesh.triangle_count() <= previous,
            "τ = {tau}: {} > {previous}",
            mesh.triangle_count()
        );
        assert!(stats.selection.split_diamonds <= previous_splits);
        assert!(stats.max_projected_error <= tau);
        previous = mesh.triangle_count();
        previous_splits = stats.selection.split_diamonds;
    }
}

#[test]
fn random_views_conform_meet_tau_and_are_watertight() {
    let mut rng = Rng::new(11);
    for (kind, size) in [
        (Synthetic::Sphere, 33),
        (Synthetic::Torus, 36),
        (Synthetic::Noise, 29),
        (Synthetic::MarschnerLobb, 33),
    ] {
        let volume = generate(kind, size);
        let mut e = engine(&volume, None, kind.default_iso(), 1.0);
        let hi = box_hi(&e);
        let e_lo = box_lo(&e);
        for i in 0..8 {
            let cam = random_camera(&mut rng, e_lo, hi);
            let tau = [0.5, 1.0, 2.0, 4.0][i % 4];
            e.set_params(SelectionParams {
                iso: kind.default_iso(),
                tau,
                budget: None,
            });
            let (mesh, _) = e.update(&cam);
            let mesh = mesh.clone();
            let what = format!("{kind} camera {i} τ {tau}");
            assert_watertight(&e, &mesh, &what);
            check_conforming(&leaves(&e), e.encoded().lattice.padded)
                .unwrap_or_else(|m| panic!("{what}: {m}"));
            assert_meets_tau(&e, &cam, &what);
        }
    }
}

#[test]
fn mni_template_adaptive_surfaces_are_watertight() {
    let volume =
        tetralod::input::open_volume(&data_path("mni152_t1_2009a_1mm.nii.gz"), None).unwrap();
    let mut e = engine(&volume, None, 80.0, 4.0);
    let hi = box_hi(&e);
    let e_lo = box_lo(&e);
    let mut rng = Rng::new(5);
    let mut total_triangles = 0;
    for i in 0..4 {
        let cam = random_camera(&mut rng, e_lo, hi);
        let tau = [2.0, 4.0, 8.0, 3.0][i];
        e.set_params(SelectionParams {
            iso: 80.0,
            tau,
            budget: None,
        });
        let (mesh, stats) = e.update(&cam);
        let mesh = mesh.clone();
        assert!(stats.triangles > 0 || stats.active_leaves == 0);
        total_triangles += stats.triangles;
        assert_watertight(&e, &mesh, &format!("MNI camera {i}"));
        assert_meets_tau(&e, &cam, &format!("MNI camera {i}"));
    }
    assert!(total_triangles > 10_000, "the cameras should see the head");
}

#[test]
fn incremental_updates_equal_from_scratch_selections() {
    let mut rng = Rng::new(23);
    // K = 2 on 49³ gives 12³ root cubes, so frames reuse the surfaces of
    // unchanged cubes and join them with re-marched ones.
    for (kind, size, k) in [
        (Synthetic::Noise, 33, None),
        (Synthetic::Torus, 40, None),
        (Synthetic::MarschnerLobb, 49, Some(2)),
    ] {
        let volume = generate(kind, size);
        let iso = kind.default_iso();
        let mut inc = engine(&volume, k, iso, 1.0);
        let mut fresh = engine(&volume, k, iso, 1.0);
        let hi = box_hi(&inc);
        let e_lo = box_lo(&inc);
        let mut cam = random_camera(&mut rng, e_lo, hi);
        for step in 0..20 {
            // Mostly small moves, sometimes a jump, sometimes a new τ or iso.
            if step % 7 == 6 {
                cam = random_camera(&mut rng, e_lo, hi);
            } else {
                for c in cam.eye.iter_mut() {
                    *c += (rng.uniform() - 0.5) * 4.0;
                }
            }
            let tau = [1.0, 2.0, 0.7][step % 3];
            let p = SelectionParams {
                iso: iso + if step % 5 == 4 { 0.05 } else { 0.0 },
                tau,
                budget: None,
            };
            inc.set_params(p);
            fresh.set_params(p);
            let (a, sa) = inc.update(&cam);
            let a = a.clone();
            let (b, sb) = fresh.update_from_scratch(&cam);
            let b = b.clone();
            assert!(sa.selection.incremental && !sb.selection.incremental);
            assert_eq!(
                inc.selection().sorted_keys(),
                fresh.selection().sorted_keys(),
                "{kind} step {step}"
            );
            assert_eq!(inc.selection().leaf_count(), fresh.selection().leaf_count());
            assert!(
                canonical_triangles(&a, 1e-3) == canonical_triangles(&b, 1e-3),
                "{kind} step {step}: meshes differ"
            );
        }
    }
}

/// The largest projected error of the splittable frontier, asked of the
/// bounds diamond by diamond (what the selection's own pass must match).
fn brute_force_frontier_error(
    sel: &Selection,
    r: &Refinement,
    view: &tetralod::camera::ViewParams,
    iso: f32,
) -> f64 {
    sel.splittable_keys()
        .iter()
        .map(|&k| r.priority(unkey(k), view, iso))
        .fold(0.0, f64::max)
}

/// Incremental updates through isovalue changes (and back to an earlier
/// isovalue), τ changes and budgeted frames keep no stale frontier: each
/// selection equals the from-scratch one, its split and merge counts are
/// the differences of the split sets, and the frontier's largest error it
/// reports equals a brute-force maximum, f64 for f64; so does the engine's.
#[test]
fn incremental_frontier_survives_isovalue_tau_and_budget_changes() {
    let mut rng = Rng::new(41);
    for (kind, size) in [(Synthetic::Torus, 33), (Synthetic::MarschnerLobb, 41)] {
        let volume = generate(kind, size);
        let encoded = EncodedVolume::encode(&volume, None).unwrap();
        let meta = DiamondMeta::compute(&encoded);
        let r = Refinement::of(&encoded, &meta);
        let (lo, hi) = encoded.world_box();
        let base = kind.default_iso();
        let mut sel = Selection::new(&encoded.lattice);
        let mut eng = engine(&volume, None, base, 1.0);
        let mut cam = random_camera(&mut rng, lo, hi);
        let (mut culled, mut merges, mut fallbacks) = (false, 0, 0);
        for step in 0..40 {
            if step % 9 == 8 {
                cam = random_camera(&mut rng, lo, hi);
            } else {
                for c in cam.eye.iter_mut() {
                    *c += (rng.uniform() - 0.5) * 3.0;
                }
            }
            // Isovalues change every few frames and come back.
            let iso = base + [0.0, 0.1, 0.0, -0.15, 0.1][(step / 4) % 5];
            let tau = [1.0, 0.5, 3.0, 1.0, 0.0, 2.0][(step / 3) % 6];
            let budget = (step % 11 == 10).then_some(2000);
            let p = SelectionParams { iso, tau, budget };
            let view = cam.view_params();
            let before = sel.sorted_keys();
            let stats = sel.update(&r, &view, &p);
            let mut fresh_stats = SelectionStats::default();
            let fresh = Selection::from_scratch(&r, &view, &p, &mut fresh_stats);
            let what = format!("{kind} step {step} iso {iso} τ {tau} budget {budget:?}");
            let after = sel.sorted_keys();
            let expected = fresh.sorted_keys();
            assert!(
                after == expected,
                "{what}: split sets differ ({} diamonds, {} from scratch)",
                after.len(),
                expected.len()
            );
            if stats.incremental {
                let gained = after.iter().filter(|k| before.binary_search(k).is_err());
                let lost = before.iter().filter(|k| after.binary_search(k).is_err());
                assert_eq!(stats.splits, gained.count(), "{what}: splits");
                assert_eq!(stats.merges, lost.count(), "{what}: merges");
                merges += stats.merges;
            } else {
                fallbacks += 1;
            }
            let brute = brute_force_frontier_error(&sel, &r, &view, iso);
            assert_eq!(sel.last_frontier_error(), brute, "{what}: frontier error");
            assert_eq!(fresh.last_frontier_error(), brute, "{what}: from scratch");
            culled |= sel
                .splittable_keys()
                .iter()
                .any(|&k| !r.range_holds(unkey(k), iso));

            eng.set_params(p);
            let (_, es) = eng.update(&cam);
            assert_eq!(eng.selection().sorted_keys(), after, "{what}: engine");
            let er = eng.refinement();
            let brute = brute_force_frontier_error(eng.selection(), &er, &view, iso);
            assert_eq!(
                es.max_projected_error, brute,
                "{what}: engine frontier error"
            );
        }
        // The sequence exercised what a stale frontier would get wrong.
        assert!(culled, "{kind}: some splittable diamond culled by range");
        assert!(merges > 0, "{kind}: some merges");
        assert!(fallbacks > 0, "{kind}: some budgeted fallback");
    }
}

#[test]
fn budget_stops_refinement_and_says_so() {
    let volume = generate(Synthetic::MarschnerLobb, 41);
    let mut e = engine(&volume, None, 0.5, 0.25);
    let cam = Camera::fit(box_lo(&e), box_hi(&e), View::Iso, 1920, 1080, 45.0);
    let (_, free) = e.update(&cam);
    let needed = free.selection.leaf_tetrahedra;
    assert!(!free.selection.budget_hit);
    let budget = needed / 3;
    e.set_params(SelectionParams {
        iso: 0.5,
        tau: 0.25,
        budget: Some(budget),
    });
    let (mesh, capped) = e.update(&cam);
    let mesh = mesh.clone();
    assert!(capped.selection.budget_hit);
    assert!(capped.selection.leaf_tetrahedra <= budget);
    assert!(capped.max_projected_error > 0.25);
    assert_watertight(&e, &mesh, "budgeted");
    check_conforming(&leaves(&e), e.encoded().lattice.padded).unwrap();
    // A budget that is large enough changes nothing.
    e.set_params(SelectionParams {
        iso: 0.5,
        tau: 0.25,
        budget: Some(needed),
    });
    let (_, roomy) = e.update(&cam);
    assert!(!roomy.selection.budget_hit);
    assert_eq!(roomy.selection.leaf_tetrahedra, needed);
}

#[test]
fn isovalue_culling_never_removes_surface() {
    // Every full-resolution surface triangle lies inside a leaf the
    // selection did not cull.
    let mut rng = Rng::new(3);
    for (kind, size) in [(Synthetic::Noise, 25), (Synthetic::Gaussian, 30)] {
        let volume = generate(kind, size);
        let iso = kind.default_iso();
        let mut e = engine(&volume, None, iso, 2.0);
        let hi = box_hi(&e);
        let e_lo = box_lo(&e);
        let finest = e.encoded().lattice.finest_level();
        let (full, _) = tetralod::surface::uniform::extract_uniform(e.encoded(), finest, iso);
        let mut culled_leaves = 0;
        for _ in 0..4 {
            let cam = random_camera(&mut rng, e_lo, hi);
            let stats = e.update(&cam).1;
            // The engine marches only the leaves whose range holds the
            // isovalue: some were culled, or the check below proves nothing.
            assert!(
                stats.active_leaves < stats.selection.leaf_tetrahedra,
                "{kind}: all {} leaves marched, none culled",
                stats.selection.leaf_tetrahedra
            );
            let lattice = e.encoded().lattice;
            let r = Refinement::of(e.encoded(), e.meta());
            let culled: Vec<[[f64; 3]; 4]> = leaves(&e)
                .into_iter()
                .filter(|t| tet_level(&lattice, t) < finest && !r.range_holds(split_vertex(t), iso))
                .map(|t| {
                    t.map(|p| {
                        [0, 1, 2]
                            .map(|i| e.encoded().origin[i] + e.encoded().spacing[i] * p[i] as f64)
                    })
                })
                .collect();
            culled_leaves += culled.len();
            for tri in &full.triangles {
                let c: [f64; 3] = [0, 1, 2].map(|i| {
                    tri.iter()
                        .map(|&v| full.positions[v as usize][i] as f64)
                        .sum::<f64>()
                        / 3.0
                });
                for t in &culled {
                    assert!(
                        !strictly_inside(t, c),
                        "{kind}: surface at {c:?} inside a culled leaf {t:?}"
                    );
                }
            }
        }
        assert!(
            culled_leaves > 0,
            "{kind}: the selection culled no leaf above the finest level"
        );
    }
}

fn strictly_inside(t: &[[f64; 3]; 4], p: [f64; 3]) -> bool {
    let vol = |a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]| {
        let u = [0, 1, 2].map(|i| b[i] - a[i]);
        let v = [0, 1, 2].map(|i| c[i] - a[i]);
        let w = [0, 1, 2].map(|i| d[i] - a[i]);
        u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0])
    };
    let total = vol(t[0], t[1], t[2], t[3]);
    let parts = [
        vol(p, t[1], t[2], t[3]),
        vol(t[0], p, t[2], t[3]),
        vol(t[0], t[1], p, t[3]),
        vol(t[0], t[1], t[2], p),
    ];
    let eps = 1e-9 * total.abs();
    parts.iter().all(|&x| x * total.signum() > eps)
}

#[test]
fn local_decoding_on_adaptive_meshes_equals_full_decoding() {
    let mut rng = Rng::new(17);
    let volume = generate(Synthetic::Noise, 27);
    let mut e = engine(&volume, Some(3), 0.5, 1.0);
    let hi = box_hi(&e);
    let e_lo = box_lo(&e);
    let encoded = e.encoded().clone();
    let full: Vec<Vec<f32>> = (0..=encoded.lattice.finest_level())
        .map(|l| encoded.approximation(l))
        .collect();
    for _ in 0..4 {
        let cam = random_camera(&mut rng, e_lo, hi);
        e.update(&cam);
        let levels = e.display_levels();
        assert!(!levels.is_empty());
        for (p, level) in levels {
            let local = e.vertex_value(p, level);
            let want = full[level as usize][encoded.lattice.index(p)];
            assert!(
                (local - want).abs() <= 1e-5 * want.abs().max(1.0),
                "A_{level}({p:?}) = {local}, full decoding {want}"
            );
        }
    }
}

#[test]
fn diamond_metadata_is_nested_and_bounds_every_value() {
    let volume = generate(Synthetic::Noise, 21);
    let encoded = EncodedVolume::encode(&volume, Some(2)).unwrap();
    let meta = DiamondMeta::compute(&encoded);
    let l = encoded.lattice;
    let full: Vec<Vec<f32>> = (0..=l.finest_level())
        .map(|lev| encoded.approximation(lev))
        .collect();
    let mut checked = 0;
    for z in 0..l.padded[2] as u32 {
        for y in 0..l.padded[1] as u32 {
            for x in 0..l.padded[0] as u32 {
                let v = [x, y, z];
                let Some(d) = Diamond::new(&l, v) else {
                    continue;
                };
                let iv = l.index(v);
                let (lo, hi) = meta.range(iv);
                assert!(!meta.range_is_empty(iv) && lo <= hi, "{v:?}");
                for c in d.children(&l) {
                    let ic = l.index(c);
                    assert!(
                        meta.error(ic) <= meta.error(iv),
                        "error of child {c:?} > parent {v:?}"
                    );
                    let (clo, chi) = meta.range(ic);
                    assert!(
                        clo >= lo && chi <= hi,
                        "decoded range of child {c:?} [{clo}, {chi}] not inside {v:?}'s [{lo}, {hi}]"
                    );
                    let cd = Diamond::new(&l, c).unwrap();
                    let dist = (0..3)
                        .map(|i| (c[i] as f64 - v[i] as f64).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        dist + meta.radius(&cd) as f64 <= meta.radius(&d) as f64 + 1e-9,
                        "sphere of {c:?} not inside {v:?}'s"
                    );
                }
                for u in d.vertices().into_iter().chain([v]) {
                    let lu = l.level_of(u);
                    let dist = (0..3)
                        .map(|i| (u[i] as f64 - v[i] as f64).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        dist <= meta.radius(&d) as f64 + 1e-9,
                        "vertex {u:?} of {v:?} (class {}, h {}) at {dist} > {}",
                        d.odd_count,
                        d.half_stride,
                        meta.radius(&d)
                    );
                    for lev in lu..=l.finest_level() {
                        let a = full[lev as usize][l.index(u)];
                        assert!(
                            a >= lo && a <= hi,
                            "A_{lev}({u:?}) = {a} outside the decoded range [{lo}, {hi}] of {v:?}"
                        );
                    }
                }
                // The quantized error may exceed the exact one (≤ R) by the
                // grid's rounding.
                assert!(meta.error(iv) >= 0.0 && meta.error(iv) <= meta.radius(&d) * 1.045 + 1e-6);
                checked += 1;
            }
        }
    }
    assert!(checked > 1000);
}

#[test]
fn a_frame_without_changes_keeps_the_mesh_and_a_step_matches_from_scratch() {
    let volume = generate(Synthetic::MarschnerLobb, 49);
    let mut e = engine(&volume, Some(2), 0.5, 1.0);
    let mut rng = Rng::new(5);
    let cam = random_camera(&mut rng, box_lo(&e), box_hi(&e));
    let first = e.update(&cam).0.clone();
    let (again, stats) = e.update(&cam);
    assert_eq!((stats.selection.splits, stats.selection.merges), (0, 0));
    assert_eq!(again, &first, "the same view gives the very same mesh");
    // A small step re-marches some cubes: the joined mesh equals a
    // from-scratch extraction.
    let mut near = cam;
    near.eye[0] += 0.5;
    let stepped = e.update(&near).0.clone();
    let mut fresh = engine(&volume, Some(2), 0.5, 1.0);
    let scratch = fresh.update_from_scratch(&near).0.clone();
    assert!(canonical_triangles(&stepped, 1e-3) == canonical_triangles(&scratch, 1e-3));
}

/// The mesh the engine edits in place, frame after frame, is exactly the
/// mesh a from-scratch frame builds (positions, normals, orientation, bits),
/// through small steps, jumps, changes of τ, of the budget and of the
/// isovalue (large and small), on volumes whose padding makes the surface
/// be clipped.
#[test]
fn the_mesh_edited_in_place_equals_the_mesh_built_from_scratch() {
    for (n, octaves) in [(43, Some(2)), (43, Some(3)), (30, None), (61, Some(4))] {
        let volume = generate(Synthetic::MarschnerLobb, n);
        let mut e = engine(&volume, octaves, 0.5, 1.0);
        let mut fresh = engine(&volume, octaves, 0.5, 1.0);
        let (lo, hi) = (box_lo(&e), box_hi(&e));
        let mut rng = Rng::new(n as u64 + octaves.unwrap_or(9) as u64);
        let mut cam = random_camera(&mut rng, lo, hi);
        for frame in 0..14 {
            let mut p = e.params();
            match frame {
                4 => p.tau = 0.5,
                7 => p.budget = Some(3000),
                8 => p.budget = None,
                10 => p.iso = 0.3,
                // Small isovalue steps with small camera steps: every
                // block re-marched, few display levels changed.
                12 => p.iso = 0.31,
                13 => p.iso = 0.305,
                _ => {}
            }
            e.set_params(p);
            fresh.set_params(p);
            if frame % 3 == 2 {
                cam = random_camera(&mut rng, lo, hi);
            } else {
                // A small step: a few splits and merges.
                for i in 0..3 {
                    cam.eye[i] += 0.01 * (hi[i] - lo[i]) * (rng.uniform() - 0.5);
                }
            }
            let (live, stats) = e.update(&cam);
            let live = live.clone();
            let (want, want_stats) = fresh.update_from_scratch(&cam);
            let what = format!("{n}³ K={octaves:?} frame {frame}");
            live.validate().unwrap();
            assert_eq!(live.triangle_count(), want.triangle_count(), "{what}");
            assert!(exact_surface(&live) == exact_surface(want), "{what}");
            let mut used = vec![false; live.positions.len()];
            for t in &live.triangles {
                for &v in t {
                    used[v as usize] = true;
                }
            }
            let used = used.iter().filter(|&&u| u).count();
            assert_eq!(stats.vertices, used, "{what}: live vertices");
            assert_eq!(want_stats.vertices, want.vertex_count(), "{what}");
            assert_eq!(stats.active_leaves, want_stats.active_leaves, "{what}");
            assert_watertight(&e, &live, &what);
        }
    }
}

/// The extraction's leaf walk lists the selection's leaves in the order of
/// `Selection::for_each_leaf_below`, each with its level and split vertex.
#[test]
fn the_extraction_leaf_walk_lists_the_leaves_with_level_and_split_vertex() {
    let volume = generate(Synthetic::MarschnerLobb, 33);
    let mut e = engine(&volume, Some(3), 0.5, 0.5);
    let mut rng = Rng::new(17);
    let cam = random_camera(&mut rng, box_lo(&e), box_hi(&e));
    e.update(&cam);
    let lattice = e.encoded().lattice;
    let sel = e.selection();
    assert!(sel.split_count() > 100);
    let mut leaves = 0;
    for root in sel.roots() {
        let mut want = Vec::new();
        sel.for_each_leaf_below(&[*root], |t| want.push(*t));
        let mut got = Vec::new();
        tetralod::surface::extraction_blocks::for_each_leaf(sel, *root, 0, |(t, level, split)| {
            assert_eq!(*level, tet_level(&lattice, t));
            assert_eq!(*split, try_split_vertex(t));
            got.push(*t);
        });
        assert_eq!(got, want);
        leaves += got.len();
    }
    assert_eq!(leaves, sel.leaf_count());
}
