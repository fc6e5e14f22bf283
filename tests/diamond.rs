//! Diamonds of the tetrahedral bintree (DESIGN §3), checked by brute force
//! against the uniform meshes of `tetrahedra.rs`: a diamond's tetrahedra are
//! the level-(ℓ−1) tetrahedra split at its centre, parents and children are
//! the newest vertices and split vertices of those tetrahedra, and random
//! splits and merges of splittable diamonds keep the mesh conforming.

use hashbrown::{HashMap, HashSet};
use std::collections::BTreeSet;
use tetralod::diamond::{
    bisect, key, newest_vertex, root_tetrahedra, signed_volume6, sorted_tet, split_vertex,
    tet_level, unkey, Diamond, Point, Tet,
};
use tetralod::wavelet::lattice::Lattice;
use tetralod_tests::{padded_points, test_lattices, uniform_tets, Rng};

fn lattices() -> Vec<Lattice> {
    test_lattices()
}

fn points(l: &Lattice) -> impl Iterator<Item = [u32; 3]> + '_ {
    padded_points(l)
}

fn tets(l: &Lattice, level: u32) -> Vec<Tet> {
    uniform_tets(l, level)
}

fn sorted_set(ts: impl IntoIterator<Item = Tet>) -> HashSet<Tet> {
    ts.into_iter().map(|t| sorted_tet(&t)).collect()
}

fn strictly_inside(l: &Lattice, v: Point) -> bool {
    (0..3).all(|i| v[i] > 0 && (v[i] as usize) < l.padded[i] - 1)
}

fn box_volume6(l: &Lattice) -> i64 {
    6 * (0..3).map(|i| (l.padded[i] - 1) as i64).product::<i64>()
}

#[test]
fn keys_round_trip() {
    let mut rng = Rng::new(7);
    for _ in 0..10_000 {
        let p: Point = std::array::from_fn(|_| (rng.next_u64() % (1 << 21)) as u32);
        assert_eq!(unkey(key(p)), p);
    }
    assert_eq!(key([1, 0, 0]), 1);
    assert_eq!(key([0, 1, 0]), 1 << 21);
    assert_eq!(key([0, 0, 1]), 1 << 42);
}

#[test]
fn root_tetrahedra_are_the_level_0_mesh() {
    for l in lattices() {
        let roots = root_tetrahedra(&l);
        assert_eq!(roots.len(), 6 * l.roots.iter().product::<usize>());
        let set = sorted_set(roots.iter().copied());
        assert_eq!(set.len(), roots.len());
        assert_eq!(set, sorted_set(tets(&l, 0)), "{:?}", l.padded);
        for t in &roots {
            assert!(signed_volume6(t) > 0, "{t:?}");
            assert_eq!(tet_level(&l, t), 0);
        }
        assert_eq!(
            roots.iter().map(signed_volume6).sum::<i64>(),
            box_volume6(&l)
        );
    }
}

#[test]
fn diamonds_are_the_uniform_tetrahedra_split_at_their_centre() {
    for l in lattices() {
        for level in 1..=l.finest_level() {
            let coarse = tets(&l, level - 1);
            let fine = sorted_set(tets(&l, level));
            let mut groups: HashMap<Point, HashSet<Tet>> = HashMap::new();
            for t in &coarse {
                assert_eq!(tet_level(&l, t), level - 1);
                groups
                    .entry(split_vertex(t))
                    .or_default()
                    .insert(sorted_tet(t));
            }
            let mut covered = 0;
            let mut bisected = HashSet::new();
            let mut diamonds = 0;
            for v in points(&l).filter(|&v| l.level_of(v) == level) {
                let d = Diamond::new(&l, v).unwrap();
                diamonds += 1;
                assert_eq!(d.centre, v);
                assert_eq!(d.level, level);
                assert_eq!(d.split_edge, l.split_edge(v).unwrap());
                assert_eq!(d.odd_count, l.class_of(v).odd_count());
                let ts = d.tetrahedra();
                assert_eq!(ts.len(), d.tet_count());
                let set = sorted_set(ts.iter().copied());
                assert_eq!(set.len(), ts.len(), "repeated tetrahedron in {d:?}");
                assert_eq!(
                    Some(&set),
                    groups.get(&v),
                    "{:?} level {level}: {d:?}",
                    l.padded
                );
                covered += ts.len();
                let verts: HashSet<Point> = ts.iter().flatten().copied().collect();
                let listed = d.vertices();
                assert_eq!(listed.len(), d.ring.len() + 2);
                assert_eq!(listed.iter().copied().collect::<HashSet<_>>(), verts);
                if strictly_inside(&l, v) {
                    assert!(d.ring_closed, "{d:?}");
                }
                let full = [0, 8, 4, 6][d.odd_count as usize];
                if d.ring_closed {
                    assert_eq!(ts.len(), full, "{d:?}");
                } else {
                    assert!(ts.len() < full && d.odd_count != 3, "{d:?}");
                }
                for t in &ts {
                    assert!(signed_volume6(t) > 0, "{t:?}");
                    assert_eq!(split_vertex(t), v);
                    for c in bisect(t) {
                        assert!(signed_volume6(&c) > 0, "{c:?}");
                        assert_eq!(tet_level(&l, &c), level);
                        assert_eq!(newest_vertex(&l, &c), v);
                        assert!(bisected.insert(sorted_tet(&c)), "{c:?} twice");
                    }
                }
            }
            // Every coarse tetrahedron lies in exactly one level-ℓ diamond.
            assert_eq!(covered, coarse.len());
            assert_eq!(diamonds, groups.len());
            assert_eq!(diamonds, l.vertex_count(level));
            // The bisected diamonds are exactly the uniform level-ℓ mesh.
            assert_eq!(bisected, fine, "{:?} level {level}", l.padded);
        }
    }
}

#[test]
fn parents_and_children_are_newest_and_split_vertices() {
    for l in lattices() {
        for v in points(&l) {
            let level = l.level_of(v);
            let Some(d) = Diamond::new(&l, v) else {
                assert_eq!(level, 0);
                continue;
            };
            let ts = d.tetrahedra();
            let parents = d.parents(&l);
            let parent_set: HashSet<Point> = parents.iter().copied().collect();
            assert_eq!(parent_set.len(), parents.len(), "repeated parent {d:?}");
            let newest: HashSet<Point> = ts
                .iter()
                .filter(|t| tet_level(&l, t) >= 1)
                .map(|t| newest_vertex(&l, t))
                .collect();
            assert_eq!(parent_set, newest, "{d:?}");
            for &p in &parents {
                assert!(l.level_of(p) < level && l.level_of(p) >= 1);
                let pd = Diamond::new(&l, p).unwrap();
                assert!(pd.children(&l).contains(&v), "{v:?} not a child of {p:?}");
            }

            let children = d.children(&l);
            let child_set: HashSet<Point> = children.iter().copied().collect();
            assert_eq!(child_set.len(), children.len(), "repeated child {d:?}");
            if level == l.finest_level() {
                assert!(children.is_empty());
            } else {
                let split: HashSet<Point> = ts
                    .iter()
                    .flat_map(bisect)
                    .map(|c| split_vertex(&c))
                    .collect();
                assert_eq!(child_set, split, "{d:?}");
            }
            for &c in &children {
                assert!(l.level_of(c) > level);
                let cd = Diamond::new(&l, c).unwrap();
                assert!(cd.parents(&l).contains(&v), "{v:?} not a parent of {c:?}");
            }

            let (np, nc) = match d.odd_count {
                3 => (if level == 1 { 0 } else { 3 }, 6),
                2 => (2, 4),
                _ => (4, if level == l.finest_level() { 0 } else { 8 }),
            };
            if d.ring_closed {
                assert_eq!((parents.len(), children.len()), (np, nc), "{d:?}");
            } else {
                assert!(parents.len() < np || np == 0, "{d:?}");
                assert!(children.len() <= nc, "{d:?}");
            }
        }
    }
}

/// An adaptive bintree: leaf tetrahedra (sorted → as stored) and split
/// diamonds, with the splittable and mergeable diamonds kept up to date.
struct Bintree<'a> {
    l: &'a Lattice,
    leaves: HashMap<Tet, Tet>,
    split: BTreeSet<Point>,
    splittable: BTreeSet<Point>,
    mergeable: BTreeSet<Point>,
}

impl<'a> Bintree<'a> {
    fn new(l: &'a Lattice) -> Self {
        let leaves = root_tetrahedra(l)
            .into_iter()
            .map(|t| (sorted_tet(&t), t))
            .collect();
        let splittable = points(l).filter(|&p| l.level_of(p) == 1).collect();
        Bintree {
            l,
            leaves,
            split: BTreeSet::new(),
            splittable,
            mergeable: BTreeSet::new(),
        }
    }

    fn diamond(&self, v: Point) -> Diamond {
        Diamond::new(self.l, v).unwrap()
    }

    fn is_splittable(&self, v: Point) -> bool {
        !self.split.contains(&v)
            && self
                .diamond(v)
                .parents(self.l)
                .iter()
                .all(|p| self.split.contains(p))
    }

    fn is_mergeable(&self, v: Point) -> bool {
        self.split.contains(&v)
            && !self
                .diamond(v)
                .children(self.l)
                .iter()
                .any(|c| self.split.contains(c))
    }

    fn split(&mut self, v: Point) {
        assert!(self.is_splittable(v), "{v:?}");
        let d = self.diamond(v);
        for t in d.tetrahedra() {
            // Stored in its creator's vertex order, which may differ.
            let stored = self.leaves.remove(&sorted_tet(&t));
            assert!(stored.is_some(), "tetrahedron {t:?} of {v:?} is not a leaf");
            for c in bisect(&t) {
                assert!(self.leaves.insert(sorted_tet(&c), c).is_none());
            }
        }
        self.split.insert(v);
        self.splittable.remove(&v);
        self.mergeable.insert(v);
        for p in d.parents(self.l) {
            self.mergeable.remove(&p);
        }
        for c in d.children(self.l) {
            if self.is_splittable(c) {
                self.splittable.insert(c);
            }
        }
    }

    fn merge(&mut self, v: Point) {
        assert!(self.is_mergeable(v), "{v:?}");
        let d = self.diamond(v);
        for t in d.tetrahedra() {
            for c in bisect(&t) {
                let stored = self.leaves.remove(&sorted_tet(&c));
                assert!(stored.is_some(), "child {c:?} of {v:?} is not a leaf");
            }
            assert!(self.leaves.insert(sorted_tet(&t), t).is_none());
        }
        self.split.remove(&v);
        self.mergeable.remove(&v);
        self.splittable.insert(v);
        for c in d.children(self.l) {
            self.splittable.remove(&c);
        }
        for p in d.parents(self.l) {
            if self.is_mergeable(p) {
                self.mergeable.insert(p);
            }
        }
    }

    /// The incrementally kept candidate sets equal their definitions.
    fn check_candidates(&self) {
        let splittable: BTreeSet<Point> = points(self.l)
            .filter(|&p| self.l.level_of(p) >= 1 && self.is_splittable(p))
            .collect();
        assert_eq!(splittable, self.splittable);
        let mergeable: BTreeSet<Point> = self
            .split
            .iter()
            .copied()
            .filter(|&p| self.is_mergeable(p))
            .collect();
        assert_eq!(mergeable, self.mergeable);
    }

    /// Conforming: interior faces shared by two leaves, box faces by one, no
    /// leaf vertex at the midpoint of a leaf edge; positive leaves filling
    /// the box.
    fn check_conforming(&self) {
        let l = self.l;
        let mut faces: HashMap<[Point; 3], u32> = HashMap::new();
        let mut vertices: HashSet<Point> = HashSet::new();
        let mut volume = 0;
        for (s, t) in &self.leaves {
            let v6 = signed_volume6(t);
            assert!(v6 > 0, "{t:?}");
            volume += v6;
            vertices.extend(t.iter().copied());
            for skip in 0..4 {
                let mut f = [[0; 3]; 3];
                for (k, j) in (0..4).filter(|&j| j != skip).enumerate() {
                    f[k] = s[j];
                }
                *faces.entry(f).or_default() += 1;
            }
        }
        assert_eq!(volume, box_volume6(l));
        for (f, n) in faces {
            let on_box = (0..3).any(|i| {
                let c = f[0][i];
                (c == 0 || c as usize == l.padded[i] - 1) && f.iter().all(|p| p[i] == c)
            });
            assert_eq!(n, if on_box { 1 } else { 2 }, "face {f:?}");
        }
        for t in self.leaves.values() {
            for a in 0..4 {
                for b in a + 1..4 {
                    let s: [u32; 3] = std::array::from_fn(|i| t[a][i] + t[b][i]);
                    if s.iter().all(|c| c % 2 == 0) {
                        let m = s.map(|c| c / 2);
                        assert!(!vertices.contains(&m), "hanging vertex {m:?}");
                    }
                }
            }
        }
    }

    fn pick(set: &BTreeSet<Point>, rng: &mut Rng) -> Point {
        *set.iter().nth(rng.below(set.len())).unwrap()
    }
}

#[test]
fn random_splits_and_merges_keep_the_mesh_conforming() {
    for (seed, l) in lattices().iter().enumerate() {
        let mut rng = Rng::new(seed as u64 + 1);
        let mut tree = Bintree::new(l);
        tree.check_conforming();
        let (mut splits, mut merges, mut deepest) = (0, 0, 0);
        for step in 0..600 {
            let p_split = if step < 350 { 0.75 } else { 0.35 };
            let want_split = rng.uniform() < p_split;
            if (want_split || tree.mergeable.is_empty()) && !tree.splittable.is_empty() {
                let v = Bintree::pick(&tree.splittable, &mut rng);
                tree.split(v);
                splits += 1;
                deepest = deepest.max(l.level_of(v));
            } else if !tree.mergeable.is_empty() {
                let v = Bintree::pick(&tree.mergeable, &mut rng);
                tree.merge(v);
                merges += 1;
            }
            tree.check_conforming();
            if step % 100 == 0 {
                tree.check_candidates();
            }
        }
        tree.check_candidates();
        eprintln!(
            "{:?}: {splits} splits, {merges} merges, deepest level {deepest} of {}",
            l.padded,
            l.finest_level()
        );
        assert!(
            splits >= 300 && merges >= 100,
            "{splits} splits, {merges} merges"
        );
        assert!(deepest >= l.finest_level().min(6));
    }
}

#[test]
fn refining_everything_gives_the_finest_mesh_and_merging_everything_the_roots() {
    for (seed, l) in lattices().iter().enumerate() {
        let mut rng = Rng::new(100 + seed as u64);
        let mut tree = Bintree::new(l);
        let mut steps = 0;
        while !tree.splittable.is_empty() {
            let v = Bintree::pick(&tree.splittable, &mut rng);
            tree.split(v);
            steps += 1;
            if steps % 500 == 0 {
                tree.check_conforming();
            }
        }
        assert_eq!(tree.split.len(), l.padded_len() - l.vertex_count(0));
        let leaves: HashSet<Tet> = tree.leaves.keys().copied().collect();
        assert_eq!(leaves, sorted_set(tets(l, l.finest_level())));
        tree.check_conforming();
        tree.check_candidates();
        while !tree.mergeable.is_empty() {
            let v = Bintree::pick(&tree.mergeable, &mut rng);
            tree.merge(v);
        }
        assert!(tree.split.is_empty());
        let leaves: HashSet<Tet> = tree.leaves.keys().copied().collect();
        assert_eq!(leaves, sorted_set(root_tetrahedra(l)));
        tree.check_candidates();
    }
}

#[test]
fn arithmetic_parents_and_children_equal_the_diamonds() {
    for l in lattices() {
        for v in points(&l) {
            let Some(d) = Diamond::new(&l, v) else {
                assert!(tetralod::diamond::parents_of(&l, v).is_empty());
                continue;
            };
            let mut a: Vec<Point> = tetralod::diamond::parents_of(&l, v).to_vec();
            let mut b: Vec<Point> = d.parents(&l).to_vec();
            a.sort();
            b.sort();
            assert_eq!(a, b, "parents of {v:?}");
            let mut a: Vec<Point> = tetralod::diamond::children_of(&l, v).to_vec();
            let mut b: Vec<Point> = d.children(&l).to_vec();
            a.sort();
            b.sort();
            assert_eq!(a, b, "children of {v:?}");
        }
    }
}
