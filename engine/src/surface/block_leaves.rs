//! A block's leaves kept for the isovalue slider: the leaves of an
//! extraction block whose *hold interval* meets a window of isovalues, in
//! the walk's order, over block-local vertex and edge ids. A new isovalue
//! inside the window re-marches these flat arrays (no bintree walk, no
//! split-set lookups, crossings found by edge slot instead of by hash) and
//! gives the block surface the walk would give, bit for bit.
//!
//! A leaf's hold interval `(lo, hi]` is the intersection of the hold
//! intervals ([`crate::selection::DiamondBounds::hold_interval`]) of the
//! split diamonds on its path from the block node and of its own split
//! diamond (below the finest level): the walk marches it for `iso` exactly
//! when `lo < iso ≤ hi`. A subtree whose interval misses the window is left
//! out, so no isovalue of the window marches any of its leaves.
//!
//! Values and gradients depend only on a vertex and its display level, not
//! on the isovalue: each is asked for once, on first use, and kept.

use crate::diamond::{Point, Tet};
use crate::selection::Selection;
use crate::surface::extraction_blocks::split_of;
use crate::surface::gradient::GradientStencil;
use crate::surface::isosurface::{crossed, EdgeIndex, EdgeKey, MarchedTet, SurfaceBuilder};
use crate::wavelet::lattice::Lattice;
use hashbrown::HashMap;

/// The pairs of a tetrahedron's vertices, in the order of a leaf's edge ids.
const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// The position in [`EDGES`] of the pair `a < b`.
#[inline]
fn edge_slot(a: usize, b: usize) -> usize {
    // (0,1)→0 (0,2)→1 (0,3)→2 (1,2)→3 (1,3)→4 (2,3)→5
    a + b - 1 + (a > 0) as usize
}

/// What a kept block's vertices show: `value(p, level)` is `A_level(p)`,
/// `gradient(p, level, value)` its gradient (both independent of the
/// isovalue).
pub trait VertexFields {
    /// `A_level(p)`.
    fn value(&mut self, p: Point, level: u32) -> f32;
    /// `∇A_level` at `p`, whose value is `value`.
    fn gradient(&mut self, p: Point, level: u32, value: f32) -> [f32; 3];
}

/// One kept leaf.
#[derive(Clone, Copy, Debug)]
struct KeptLeaf {
    /// Block-local vertex ids, in the leaf's vertex order.
    vertices: [u32; 4],
    /// Block-local edge ids, in the order of [`EDGES`].
    edges: [u32; 6],
    /// The hold interval `(lo, hi]`.
    hold: (f32, f32),
    /// The sign of the leaf's volume is negative.
    negative: bool,
}

/// One vertex of a kept block.
#[derive(Clone, Copy, Debug)]
struct KeptVertex {
    point: Point,
    /// The padded linear index.
    index: u64,
    value: f32,
    gradient: [f32; 3],
    /// The display level the value and gradient are of.
    level: u8,
    /// Bit 0: value known; bit 1: gradient known.
    known: u8,
}

const VALUE_KNOWN: u8 = 1;
const GRADIENT_KNOWN: u8 = 2;

/// The kept leaves of one block (see the module doc).
#[derive(Debug, Default)]
pub struct BlockLeaves {
    /// The isovalues `[a, b]` the leaves answer for.
    window: (f32, f32),
    leaves: Vec<KeptLeaf>,
    vertices: Vec<KeptVertex>,
    edge_count: u32,
}

/// The edge slots of one march: the vertex made for each block edge.
struct Slots<'a> {
    slots: &'a mut [u32],
    edges: &'a [u32; 6],
}

impl EdgeIndex for Slots<'_> {
    #[inline]
    fn vertex(&mut self, _: EdgeKey, a: usize, b: usize, next: u32) -> u32 {
        let slot = &mut self.slots[self.edges[edge_slot(a, b)] as usize];
        if *slot == u32::MAX {
            *slot = next;
        }
        *slot
    }
}

impl BlockLeaves {
    /// Whether the kept leaves answer for `iso`.
    pub fn answers(&self, iso: f32) -> bool {
        self.window.0 <= iso && iso <= self.window.1
    }

    /// Marks the leaves stale (their block changed): they answer for no
    /// isovalue, and their arrays can be reused by the next walk.
    pub fn stale(&mut self) {
        self.window = (f32::INFINITY, f32::NEG_INFINITY);
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.leaves.capacity() * std::mem::size_of::<KeptLeaf>()
            + self.vertices.capacity() * std::mem::size_of::<KeptVertex>()
    }

    /// A new display level for the vertex at padded index `index`, if the
    /// block has it: its value and gradient are asked for again.
    pub fn relevel(&mut self, index: u64, level: u8) {
        if let Some(v) = self.vertices.iter_mut().find(|v| v.index == index) {
            if v.level != level {
                v.level = level;
                v.known = 0;
            }
        }
    }

    /// Marches the leaves whose interval holds `iso` (`iso` in the window)
    /// into `out`, in their walk order; `fields` is asked for a vertex's
    /// value and gradient once, when first needed. `slots` is scratch.
    /// Returns the leaves marched.
    pub fn march(
        &mut self,
        iso: f32,
        out: &mut SurfaceBuilder,
        stencil: &GradientStencil,
        slots: &mut Vec<u32>,
        fields: &mut impl VertexFields,
    ) -> u32 {
        debug_assert!(self.answers(iso));
        slots.clear();
        slots.resize(self.edge_count as usize, u32::MAX);
        let vertices = &mut self.vertices;
        let mut marched = 0;
        for leaf in &self.leaves {
            if !(leaf.hold.0 < iso && iso <= leaf.hold.1) {
                continue;
            }
            marched += 1;
            let v = leaf.vertices.map(|l| {
                let x = &mut vertices[l as usize];
                if x.known & VALUE_KNOWN == 0 {
                    x.value = fields.value(x.point, x.level as u32);
                    x.known |= VALUE_KNOWN;
                }
                x.value
            });
            if !crossed(&v, iso) {
                continue;
            }
            let p = leaf.vertices.map(|l| vertices[l as usize].point);
            let ids = leaf.vertices.map(|l| vertices[l as usize].index);
            let tet = MarchedTet {
                p: &p,
                ids: &ids,
                v: &v,
                negative: leaf.negative,
            };
            let mut index = Slots {
                slots,
                edges: &leaf.edges,
            };
            out.add_crossed_tet(&mut index, tet, iso, stencil, |j| {
                let x = &mut vertices[leaf.vertices[j] as usize];
                if x.known & GRADIENT_KNOWN == 0 {
                    x.gradient = fields.gradient(x.point, x.level as u32, x.value);
                    x.known |= GRADIENT_KNOWN;
                }
                x.gradient
            });
        }
        marched
    }
}

/// Collects the leaves of one block at a time (its maps are kept as
/// scratch between blocks).
#[derive(Default)]
pub struct BlockLeavesBuilder {
    vertex_of: HashMap<u64, u32>,
    edge_of: HashMap<u64, u32>,
    current: BlockLeaves,
}

/// A node on the walk's stack: the tetrahedron, its level, its hold
/// interval so far, and its vertices' and edges' block-local ids.
type Node = (Tet, u32, (f32, f32), [u32; 4], [u32; 6]);

impl BlockLeavesBuilder {
    /// The kept leaves below the block node `t` (of level `level`) whose
    /// hold interval meets `window`, in the walk order of
    /// [`crate::surface::extraction_blocks::for_each_leaf`]: `interval(m)`
    /// is the hold interval of the diamond at `m`, `level_of(p)` a vertex's
    /// display level. Subtrees whose interval misses the window are
    /// skipped. A child shares three vertices and three edges with its
    /// parent, so only the new ones are looked up. `reuse` lends its
    /// arrays.
    #[allow(clippy::too_many_arguments)]
    pub fn walk(
        &mut self,
        reuse: Option<BlockLeaves>,
        lattice: &Lattice,
        selection: &Selection,
        t: Tet,
        level: u32,
        window: (f32, f32),
        interval: impl Fn(Point) -> (f32, f32),
        level_of: impl Fn(Point) -> u8,
    ) -> BlockLeaves {
        self.vertex_of.clear();
        self.edge_of.clear();
        self.current = reuse.unwrap_or_default();
        self.current.leaves.clear();
        self.current.vertices.clear();
        self.current.edge_count = 0;
        self.current.window = window;
        let finest = lattice.finest_level();
        let meets = |(lo, hi): (f32, f32)| lo < window.1 && hi >= window.0 && lo < hi;
        let within = |(lo, hi): (f32, f32), m: Point| {
            let (a, b) = interval(m);
            (lo.max(a), hi.min(b))
        };
        let vertices = t.map(|p| self.vertex(lattice, p, &level_of));
        let edges = EDGES.map(|(i, j)| self.edge(vertices[i], vertices[j]));
        let all = (f32::NEG_INFINITY, f32::INFINITY);
        let mut stack: smallvec::SmallVec<[Node; 32]> =
            smallvec::smallvec![(t, level, all, vertices, edges)];
        while let Some((t, level, hold, v, e)) = stack.pop() {
            match split_of(&t) {
                Some((a, b, m)) if selection.is_split(m) => {
                    let hold = within(hold, m);
                    if !meets(hold) {
                        continue;
                    }
                    let vm = self.vertex(lattice, m, &level_of);
                    // The halves of the split edge, and the new edges to
                    // the other two vertices (shared by both children).
                    let to_a = self.edge(vm, v[a]);
                    let to_b = self.edge(vm, v[b]);
                    let mut to = [0u32; 4];
                    for k in 0..4 {
                        if k != a && k != b {
                            to[k] = self.edge(vm, v[k]);
                        }
                    }
                    to[a] = to_a;
                    to[b] = to_b;
                    // The children of `bisect`, pushed in the same order:
                    // `first` replaces vertex `b` by `m`, `second` vertex `a`.
                    let child = |gone: usize| {
                        let mut ct = t;
                        ct[gone] = m;
                        let mut cv = v;
                        cv[gone] = vm;
                        let ce = std::array::from_fn(|k| {
                            let (i, j) = EDGES[k];
                            if i == gone {
                                to[j]
                            } else if j == gone {
                                to[i]
                            } else {
                                e[k]
                            }
                        });
                        (ct, level + 1, hold, cv, ce)
                    };
                    stack.push(child(b));
                    stack.push(child(a));
                }
                split => {
                    let hold = match split {
                        Some((_, _, m)) if level < finest => within(hold, m),
                        _ => hold,
                    };
                    if meets(hold) {
                        self.current.leaves.push(KeptLeaf {
                            vertices: v,
                            edges: e,
                            hold,
                            negative: crate::diamond::signed_volume6(&t) < 0,
                        });
                    }
                }
            }
        }
        std::mem::take(&mut self.current)
    }

    /// The block-local id of vertex `p`, given on first sight.
    fn vertex(&mut self, lattice: &Lattice, p: Point, level_of: impl Fn(Point) -> u8) -> u32 {
        let index = lattice.index(p) as u64;
        let b = &mut self.current;
        *self.vertex_of.entry(index).or_insert_with(|| {
            b.vertices.push(KeptVertex {
                point: p,
                index,
                value: 0.0,
                gradient: [0.0; 3],
                level: level_of(p),
                known: 0,
            });
            b.vertices.len() as u32 - 1
        })
    }

    /// The block-local id of the edge between local vertices `x` and `y`.
    fn edge(&mut self, x: u32, y: u32) -> u32 {
        let key = (x.min(y) as u64) << 32 | x.max(y) as u64;
        let b = &mut self.current;
        *self.edge_of.entry(key).or_insert_with(|| {
            b.edge_count += 1;
            b.edge_count - 1
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_slots_follow_the_edge_order() {
        for (k, &(a, b)) in EDGES.iter().enumerate() {
            assert_eq!(edge_slot(a, b), k);
        }
    }
}
