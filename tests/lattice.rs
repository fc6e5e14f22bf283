//! The lattice and the tetrahedral bintree rules (DESIGN §1, §3), checked by
//! brute force: levels, counts, split edges, diamonds, conforming meshes.

use hashbrown::{HashMap, HashSet};
use tetralod::diamond::tetrahedra::longest_edge;
use tetralod::wavelet::lattice::Lattice;
use tetralod_tests::{padded_points, test_lattices, uniform_tets};

type Tet = [[u32; 3]; 4];

fn lattices() -> Vec<Lattice> {
    test_lattices()
}

fn points(l: &Lattice) -> impl Iterator<Item = [u32; 3]> + '_ {
    padded_points(l)
}

fn tets(l: &Lattice, level: u32) -> Vec<Tet> {
    uniform_tets(l, level)
}

fn volume6(t: &Tet) -> i64 {
    let d = |j: usize| -> [i64; 3] { std::array::from_fn(|i| t[j][i] as i64 - t[0][i] as i64) };
    let (a, b, c) = (d(1), d(2), d(3));
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

#[test]
fn vertex_counts_per_level_match_brute_force() {
    for l in lattices() {
        let mut counts = vec![0usize; l.finest_level() as usize + 1];
        for p in points(&l) {
            counts[l.level_of(p) as usize] += 1;
        }
        for (level, &c) in counts.iter().enumerate() {
            assert_eq!(
                c,
                l.vertex_count(level as u32),
                "{:?} level {level}",
                l.padded
            );
        }
        // Every level doubles the vertices asymptotically; the counts add up.
        assert_eq!(counts.iter().sum::<usize>(), l.padded_len());
    }
}

#[test]
fn padding_rule_and_automatic_octaves() {
    let l = Lattice::new([197, 233, 189], 5).unwrap();
    assert_eq!(l.roots, [7, 8, 6]);
    assert_eq!(l.padded, [225, 257, 193]);
    assert!(Lattice::new([1, 5, 5], 1).is_err());
    assert!(Lattice::new([5, 5, 5], 0).is_err());
    assert!(Lattice::new([5, 5, 5], 11).is_err());
    // Padding far past the volume is refused, naming the automatic choice;
    // small lattices may pad more.
    let e = Lattice::new([17, 17, 17], 10).unwrap_err().to_string();
    assert!(e.contains("1025x1025x1025") && e.contains("e.g. 4"), "{e}");
    assert!(Lattice::new([17, 17, 17], 6).is_ok());
    for dims in [
        [197usize, 233, 189],
        [100, 50, 20],
        [1025, 1025, 3],
        [2, 2, 2],
    ] {
        let k = Lattice::auto_octaves(dims);
        let n: f64 = dims.iter().map(|&d| d as f64).product();
        // A K whose padding is past the limits does not fit either.
        let ok = |k: u32| Lattice::new(dims, k).is_ok_and(|l| l.padded_len() as f64 <= 1.15 * n);
        assert!(k == 1 || ok(k), "{dims:?}: K = {k}");
        assert!(
            (k + 1..=10).all(|k2| !ok(k2)),
            "{dims:?}: a larger K also fits"
        );
    }
}

#[test]
fn split_edges_follow_the_rule_and_join_coarser_vertices() {
    for l in lattices() {
        for v in points(&l) {
            let level = l.level_of(v);
            let Some((e1, e2)) = l.split_edge(v) else {
                assert_eq!(level, 0);
                continue;
            };
            let h = match l.class_of(v) {
                tetralod::wavelet::lattice::VertexClass::Detail { octave, .. } => 1u32 << octave,
                _ => unreachable!(),
            };
            for i in 0..3 {
                assert_eq!(e1[i] + e2[i], 2 * v[i]);
                if e1[i] != v[i] {
                    assert_eq!(e1[i] % (4 * h), 0);
                }
            }
            assert!(l.level_of(e1) < level && l.level_of(e2) < level, "{v:?}");
        }
    }
}

/// The uniform level-ℓ mesh is the level-(ℓ−1) mesh with every tetrahedron
/// bisected at its longest edge, whose midpoints are exactly the level-ℓ
/// vertices, and each level-ℓ diamond (tetrahedra around the split edge)
/// has 6/4/8 tetrahedra in the interior.
#[test]
fn uniform_levels_are_longest_edge_bisections_with_diamonds_of_6_4_8() {
    for l in lattices() {
        for level in 1..=l.finest_level() {
            let coarse = tets(&l, level - 1);
            let fine: HashSet<[[u32; 3]; 4]> = tets(&l, level).into_iter().map(sorted).collect();
            let mut diamonds: HashMap<[u32; 3], usize> = HashMap::new();
            let mut bisected = HashSet::new();
            for t in &coarse {
                let (a, b) = longest_edge(t);
                let m: [u32; 3] = std::array::from_fn(|i| (t[a][i] + t[b][i]) / 2);
                assert_eq!(
                    l.level_of(m),
                    level,
                    "midpoint {m:?} of level-{} tet",
                    level - 1
                );
                let (e1, e2) = l.split_edge(m).unwrap();
                assert!((e1 == t[a] && e2 == t[b]) || (e1 == t[b] && e2 == t[a]));
                *diamonds.entry(m).or_default() += 1;
                let others: Vec<[u32; 3]> =
                    (0..4).filter(|&i| i != a && i != b).map(|i| t[i]).collect();
                bisected.insert(sorted([m, t[a], others[0], others[1]]));
                bisected.insert(sorted([m, t[b], others[0], others[1]]));
            }
            assert_eq!(bisected, fine, "{:?} level {level}", l.padded);
            assert_eq!(diamonds.len(), l.vertex_count(level));
            for (v, count) in diamonds {
                let interior = (0..3).all(|i| v[i] > 0 && (v[i] as usize) < l.padded[i] - 1);
                let c = l.class_of(v);
                let expected = match c.odd_count() {
                    3 => 6,
                    2 => 4,
                    _ => 8,
                };
                if interior {
                    assert_eq!(count, expected, "diamond of {v:?}");
                } else {
                    assert!(
                        count < expected || c.odd_count() == 3,
                        "boundary diamond of {v:?}: {count}"
                    );
                }
            }
        }
    }
}

fn sorted(mut t: Tet) -> Tet {
    t.sort();
    t
}

#[test]
fn uniform_meshes_are_conforming_and_fill_the_box() {
    for l in lattices() {
        for level in 0..=l.finest_level() {
            let ts = tets(&l, level);
            let box_volume6 = 6 * (0..3).map(|i| (l.padded[i] - 1) as i64).product::<i64>();
            assert_eq!(
                ts.iter().map(|t| volume6(t).abs()).sum::<i64>(),
                box_volume6
            );
            let vertices: HashSet<[u32; 3]> = ts.iter().flatten().copied().collect();
            // The mesh's vertices are exactly the vertices of level ≤ ℓ.
            let expected: HashSet<[u32; 3]> =
                points(&l).filter(|&p| l.level_of(p) <= level).collect();
            assert_eq!(vertices, expected, "{:?} level {level}", l.padded);
            // Faces: shared by exactly two tetrahedra inside, one on the box.
            let mut faces: HashMap<[[u32; 3]; 3], usize> = HashMap::new();
            for t in &ts {
                for skip in 0..4 {
                    let mut f: Vec<[u32; 3]> =
                        (0..4).filter(|&i| i != skip).map(|i| t[i]).collect();
                    f.sort();
                    *faces.entry([f[0], f[1], f[2]]).or_default() += 1;
                }
            }
            for (f, n) in faces {
                let on_box = (0..3).any(|i| {
                    let c = f[0][i];
                    (c == 0 || c as usize == l.padded[i] - 1) && f.iter().all(|p| p[i] == c)
                });
                assert_eq!(n, if on_box { 1 } else { 2 }, "face {f:?} at level {level}");
            }
            // No hanging vertex: no mesh vertex is the midpoint of a mesh edge.
            for t in &ts {
                for a in 0..4 {
                    for b in a + 1..4 {
                        let s: [u32; 3] = std::array::from_fn(|i| t[a][i] + t[b][i]);
                        if s.iter().all(|c| c % 2 == 0) {
                            let m = s.map(|c| c / 2);
                            assert!(
                                !vertices.contains(&m),
                                "hanging vertex {m:?} at level {level}"
                            );
                        }
                    }
                }
            }
        }
    }
}
