//! The triangle bintree of √2 subdivision: longest-edge bisection of right
//! isosceles triangles (DESIGN §3 with `n = 2`).
//!
//! - Roots: each `2^K` root square is split into 2 triangles along the
//!   diagonal the split-edge rule gives its centre (a level-1 face centre).
//! - Every vertex `v` of level ≥ 1 is the centre of one diamond: the (1 or 2)
//!   triangles whose hypotenuse is `v`'s split edge
//!   ([`split_edge_of`], shared with 3D). Their right-angle vertices
//!   (apexes) are `v ± ⊥(E2 − E1)/2`; an apex of level ≥ 1 is a parent
//!   diamond (the one whose split created that triangle); the hypotenuse
//!   midpoints of the bisected halves, `(E_i + apex)/2`, are the children.
//!   Interior diamonds: 2 parents, 4 children.
//! - A selection is a set of split diamonds closed under parents (a split
//!   forces its parents' splits, the 3D rule). Then bisecting a triangle
//!   exactly when its hypotenuse midpoint is split gives a conforming mesh.
//! - A triangle's level is the largest level of its vertices; a vertex of
//!   the mesh shows `A_{λ(x)}(x)`, `λ(x)` the finest level of its incident
//!   triangles (DESIGN §4): one value per vertex, hence crack-free.
//!
//! Nested error (documented as DESIGN §5 asks): the own error of diamond `v`
//! of level `ℓ` is `|A_ℓ(v) − ½(A_{ℓ−1}(E1) + A_{ℓ−1}(E2))|`, the jump that
//! inserting `v` makes in the shown height; the nested error is the max of
//! the own error and the children's nested errors, computed finest level
//! first, so a child never exceeds a parent and `{e > τ}` is closed under
//! parents by itself.

use super::PlanarGrid;
use crate::diamond::tetrahedra::longest_edge;
use crate::wavelet::lattice::{split_edge_of, VertexClass};
use smallvec::SmallVec;

/// A padded grid point `(x, y)`.
pub type Point2 = [u32; 2];
/// A triangle, counter-clockwise in `(x, y)`.
pub type Triangle = [Point2; 3];

/// Twice the signed area (positive for counter-clockwise).
pub fn signed_area2(t: &Triangle) -> i64 {
    let d = |j: usize, i: usize| i64::from(t[j][i]) - i64::from(t[0][i]);
    d(1, 0) * d(2, 1) - d(1, 1) * d(2, 0)
}

fn ccw(mut t: Triangle) -> Triangle {
    if signed_area2(&t) < 0 {
        t.swap(1, 2);
    }
    t
}

/// The midpoint of the longest edge, when it is a lattice point.
pub fn split_vertex(t: &Triangle) -> Option<Point2> {
    let (a, b) = longest_edge(t);
    let s = [t[a][0] + t[b][0], t[a][1] + t[b][1]];
    (s[0].is_multiple_of(2) && s[1].is_multiple_of(2)).then(|| [s[0] / 2, s[1] / 2])
}

/// Bisects `t` at its longest edge's midpoint `m`: the children keep `t`'s
/// vertex order (hence its orientation), `m` replacing one end each.
pub fn bisect(t: &Triangle, m: Point2) -> [Triangle; 2] {
    let (a, b) = longest_edge(t);
    let mut first = *t;
    first[b] = m;
    let mut second = *t;
    second[a] = m;
    [first, second]
}

/// The diamond of a vertex of level ≥ 1.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diamond2 {
    /// The vertex whose insertion the diamond is: its split edge's midpoint.
    pub(crate) centre: Point2,
    /// The split edge `(E1, E2)`.
    pub edge: (Point2, Point2),
    /// The right-angle vertices of its triangles inside the padded box.
    pub apexes: SmallVec<[Point2; 2]>,
}

impl Diamond2 {
    /// `None` for level-0 points.
    pub fn new(grid: &PlanarGrid, v: Point2) -> Option<Self> {
        let VertexClass::Detail { octave, odd_axes } = grid.class_of(v) else {
            return None;
        };
        let (e1, e2) = split_edge_of(v, 1 << octave, odd_axes);
        let u = [
            (i64::from(e2[0]) - i64::from(e1[0])) / 2,
            (i64::from(e2[1]) - i64::from(e1[1])) / 2,
        ];
        let mut apexes = SmallVec::new();
        for s in [1i64, -1] {
            let a = [i64::from(v[0]) - s * u[1], i64::from(v[1]) + s * u[0]];
            if (0..2).all(|i| a[i] >= 0 && (a[i] as usize) < grid.padded[i]) {
                apexes.push([a[0] as u32, a[1] as u32]);
            }
        }
        Some(Diamond2 {
            centre: v,
            edge: (e1, e2),
            apexes,
        })
    }

    /// Its triangles, counter-clockwise.
    pub fn triangles(&self) -> SmallVec<[Triangle; 2]> {
        self.apexes
            .iter()
            .map(|&a| ccw([self.edge.0, self.edge.1, a]))
            .collect()
    }

    /// The diamonds whose splitting created its triangles.
    pub fn parents(&self, grid: &PlanarGrid) -> SmallVec<[Point2; 2]> {
        self.apexes
            .iter()
            .copied()
            .filter(|&a| grid.level_of(a) >= 1)
            .collect()
    }

    /// The diamonds of the hypotenuses its bisection creates (none at the
    /// finest level).
    pub fn children(&self, grid: &PlanarGrid) -> SmallVec<[Point2; 4]> {
        let mut out = SmallVec::new();
        if grid.level_of(self.centre) >= grid.finest_level() {
            return out;
        }
        for &a in &self.apexes {
            for e in [self.edge.0, self.edge.1] {
                out.push([(e[0] + a[0]) / 2, (e[1] + a[1]) / 2]);
            }
        }
        out
    }
}

/// The 2 root triangles of every root square, counter-clockwise.
pub fn root_triangles(grid: &PlanarGrid) -> Vec<Triangle> {
    let half = 1u32 << (grid.octaves - 1);
    let mut out = Vec::with_capacity(2 * grid.roots[0] * grid.roots[1]);
    for ky in 0..grid.roots[1] as u32 {
        for kx in 0..grid.roots[0] as u32 {
            let centre = [(2 * kx + 1) * half, (2 * ky + 1) * half];
            let d = Diamond2::new(grid, centre).expect("root centres are level 1");
            out.extend(d.triangles());
        }
    }
    out
}

/// A conforming selection: which diamonds are split, one flag per padded
/// point (level-0 points are never split).
#[derive(Clone, Debug)]
pub struct Selection2 {
    /// The grid the flags are indexed on.
    pub(crate) grid: PlanarGrid,
    split: Vec<bool>,
}

impl Selection2 {
    /// The diamonds `wants_split` asks for, plus every ancestor they force
    /// (finest level first: marking a diamond marks its parents).
    pub fn new(grid: &PlanarGrid, mut wants_split: impl FnMut(Point2) -> bool) -> Self {
        let mut split = vec![false; grid.padded_len()];
        let mut by_level: Vec<Vec<Point2>> = vec![Vec::new(); grid.finest_level() as usize + 1];
        for y in 0..grid.padded[1] as u32 {
            for x in 0..grid.padded[0] as u32 {
                let level = grid.level_of([x, y]);
                if level >= 1 {
                    by_level[level as usize].push([x, y]);
                    if wants_split([x, y]) {
                        split[grid.index([x, y])] = true;
                    }
                }
            }
        }
        for level in (2..by_level.len()).rev() {
            for &v in &by_level[level] {
                if split[grid.index(v)] {
                    let d = Diamond2::new(grid, v).expect("level ≥ 1");
                    for p in d.parents(grid) {
                        split[grid.index(p)] = true;
                    }
                }
            }
        }
        Selection2 { grid: *grid, split }
    }

    /// The uniform level-`level` mesh: every diamond of level ≤ `level` split.
    pub fn uniform(grid: &PlanarGrid, level: u32) -> Self {
        Selection2::new(grid, |v| grid.level_of(v) <= level)
    }

    /// Diamonds whose nested error exceeds `tau` (`tau < 0`: all of them).
    pub fn with_error(errors: &NestedErrors, tau: f64) -> Self {
        let grid = errors.grid;
        Selection2::new(&grid, |v| errors.get(v) > tau)
    }

    /// Whether the diamond of `v` is split.
    pub fn is_split(&self, v: Point2) -> bool {
        self.split[self.grid.index(v)]
    }

    /// Number of split diamonds.
    pub fn split_count(&self) -> usize {
        self.split.iter().filter(|&&s| s).count()
    }

    /// The leaf triangles: the roots bisected while their split vertex is
    /// split.
    pub fn leaves(&self) -> Vec<Triangle> {
        let mut out = Vec::new();
        let mut stack = root_triangles(&self.grid);
        while let Some(t) = stack.pop() {
            match split_vertex(&t).filter(|&m| self.is_split(m)) {
                Some(m) => stack.extend(bisect(&t, m)),
                None => out.push(t),
            }
        }
        out
    }
}

/// The approximations `A_ℓ` of every level of a height field (full padded
/// arrays; height fields are small enough to hold all `2K+1` of them).
#[derive(Clone, Debug)]
pub struct Approximations {
    /// The grid the level arrays are indexed on.
    pub(crate) grid: PlanarGrid,
    levels: Vec<Vec<f64>>,
}

impl Approximations {
    /// From encoded coefficients: decoded one level at a time.
    pub fn from_coefficients(grid: &PlanarGrid, coefficients: &[f64]) -> Self {
        let mut levels = Vec::with_capacity(grid.finest_level() as usize + 1);
        let mut a = coefficients.to_vec();
        levels.push(a.clone());
        for level in 1..=grid.finest_level() {
            super::lifting::decode_levels(grid, &mut a, level - 1, level);
            levels.push(a.clone());
        }
        Approximations {
            grid: *grid,
            levels,
        }
    }

    /// The smallest and largest value any level shows anywhere.
    pub fn value_range(&self) -> (f64, f64) {
        self.levels
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// `A_level(v)`, valid for `level ≥ level_of(v)`.
    pub fn value(&self, level: u32, v: Point2) -> f64 {
        self.levels[level as usize][self.grid.index(v)]
    }
}

/// The nested object-space error of every diamond (see the module doc).
#[derive(Clone, Debug)]
pub struct NestedErrors {
    /// The grid the errors are indexed on.
    pub(crate) grid: PlanarGrid,
    error: Vec<f64>,
}

impl NestedErrors {
    /// Computes every diamond's error from the approximations, finest level
    /// first (each the max of its own and its children's).
    pub(crate) fn new(approx: &Approximations) -> Self {
        let grid = approx.grid;
        let mut error = vec![0.0f64; grid.padded_len()];
        let mut by_level: Vec<Vec<Point2>> = vec![Vec::new(); grid.finest_level() as usize + 1];
        for y in 0..grid.padded[1] as u32 {
            for x in 0..grid.padded[0] as u32 {
                by_level[grid.level_of([x, y]) as usize].push([x, y]);
            }
        }
        for level in (1..by_level.len()).rev() {
            for &v in &by_level[level] {
                let d = Diamond2::new(&grid, v).expect("level ≥ 1");
                let l = level as u32;
                let (e1, e2) = d.edge;
                let own = (approx.value(l, v)
                    - 0.5 * (approx.value(l - 1, e1) + approx.value(l - 1, e2)))
                .abs();
                let nested = d
                    .children(&grid)
                    .iter()
                    .map(|&c| error[grid.index(c)])
                    .fold(own, f64::max);
                error[grid.index(v)] = nested;
            }
        }
        NestedErrors { grid, error }
    }

    /// The nested error of the diamond of `v` (0 for level-0 points).
    pub fn get(&self, v: Point2) -> f64 {
        self.error[self.grid.index(v)]
    }
}

/// The level of a triangle: the largest level of its vertices.
pub fn triangle_level(grid: &PlanarGrid, t: &Triangle) -> u32 {
    t.iter().map(|&p| grid.level_of(p)).max().unwrap()
}

/// `λ(x)` for every vertex of `leaves`: the finest level of its incident
/// triangles (a map keyed by padded index).
pub fn vertex_levels(grid: &PlanarGrid, leaves: &[Triangle]) -> hashbrown::HashMap<usize, u32> {
    let mut out = hashbrown::HashMap::new();
    for t in leaves {
        let l = triangle_level(grid, t);
        for &p in t {
            let e = out.entry(grid.index(p)).or_insert(0);
            *e = (*e).max(l);
        }
    }
    out
}
