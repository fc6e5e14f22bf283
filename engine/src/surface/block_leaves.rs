//! A block's leaves kept for re-marching: the leaves of an extraction
//! block that the walk marches for the isovalue, in the walk's order,
//! grouped in *units* (the subtrees [`unit_depth`] bisections below the
//! block node) over unit-local vertex and edge ids. A camera step that
//! touches the block again re-marches these flat arrays (no bintree walk,
//! no split-set or bounds lookups, a crossing looked up by key once per
//! unit) and gives the surface the walk would give, bit for bit: a split or
//! merge inside the block walks again only the units below the changed
//! diamond's tetrahedra, and a vertex whose display level changed has its
//! value and gradient asked for again.
//!
//! Values and gradients depend only on a vertex and its display level: each
//! is asked for once per unit, on first use, and kept.

use crate::diamond::{sorted_tet, Diamond, Point, Tet};
use crate::selection::Selection;
use crate::surface::extraction_blocks::{
    child_split_of, children, leaf_may_hold, other_two, split_of, tet_contains, Split,
};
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

/// The fewest bisections below the block node at which the kept leaves
/// are grouped into units (a leaf above that depth is a unit of its own).
const UNIT_DEPTH: u32 = 4;

/// The most levels a unit spans: at most `2^7` leaves, so that a change
/// walks little again, and unit-local vertex and edge ids fit 16 bits.
const UNIT_LEVELS: u32 = 7;

/// The depth of the units below block nodes `block_depth` bisections
/// below the roots of `lattice`.
pub fn unit_depth(lattice: &Lattice, block_depth: u32) -> u32 {
    UNIT_DEPTH.max(
        lattice
            .finest_level()
            .saturating_sub(block_depth + UNIT_LEVELS),
    )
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

/// How a block's leaves are walked: the bintree, the isovalue, which
/// diamonds may hold it and the display level of a vertex.
pub struct WalkContext<'a, H, L> {
    /// The lattice.
    pub lattice: &'a Lattice,
    /// The current selection.
    pub selection: &'a Selection,
    /// The isovalue.
    pub iso: f32,
    /// The depth of the units below the block node ([`unit_depth`]).
    pub unit_depth: u32,
    /// Whether the diamond centred at a point may hold the isovalue (the
    /// walk skips the subtrees of those that cannot).
    pub holds: H,
    /// The display level of a vertex.
    pub level_of: L,
}

/// A node of the walk above the units: tetrahedron, level, code, depth
/// below the block node.
type UnitNode = (Tet, u32, u64, u32);

/// One kept leaf.
#[derive(Clone, Copy, Debug)]
struct KeptLeaf {
    /// Unit-local vertex ids, in the leaf's vertex order.
    vertices: [u16; 4],
    /// Unit-local edge ids, in the order of [`EDGES`].
    edges: [u16; 6],
    /// The sign of the leaf's volume is negative.
    negative: bool,
}

/// One vertex of a unit.
#[derive(Clone, Copy, Debug)]
struct KeptVertex {
    point: Point,
    value: f32,
    gradient: [f32; 3],
    /// The display level the value and gradient are of.
    level: u8,
    /// Bit 0: value known; bit 1: gradient known.
    known: u8,
}

const VALUE_KNOWN: u8 = 1;
const GRADIENT_KNOWN: u8 = 2;

/// A unit: a subtree of the block, its leaves and vertices the next ones
/// in the block's arrays.
#[derive(Clone, Copy, Debug)]
struct Unit {
    /// The path from the block node, left-aligned (the child the walk
    /// visits first is bit 0), so that units in walk order have increasing
    /// codes and a subtree's units are a run.
    code: u64,
    leaves: u32,
    vertices: u32,
    edges: u32,
}

/// The kept leaves of one block (see the module doc).
#[derive(Debug, Default)]
pub struct BlockLeaves {
    /// The isovalue the leaves were walked for.
    iso: f32,
    units: Vec<Unit>,
    leaves: Vec<KeptLeaf>,
    vertices: Vec<KeptVertex>,
    /// Centres of diamonds split or merged in the block since its last
    /// march: their units are walked again first.
    pending: Vec<Point>,
    /// New display levels of the block's points since its last march:
    /// applied to its vertices before the next.
    pending_levels: Vec<(Point, u8)>,
    /// The subtrees walked again since the block was walked whole.
    rewalks: u32,
}

/// A unit's edge slots in one march: the vertex made for each edge, the
/// builder's map by key for an edge seen first in this unit.
struct Slots<'a> {
    slots: &'a mut [u32],
    edges: &'a [u16; 6],
    map: &'a mut HashMap<EdgeKey, u32>,
}

impl EdgeIndex for Slots<'_> {
    #[inline]
    fn vertex(&mut self, key: EdgeKey, a: usize, b: usize, next: u32) -> u32 {
        let slot = &mut self.slots[self.edges[edge_slot(a, b)] as usize];
        if *slot == u32::MAX {
            *slot = *self.map.entry(key).or_insert(next);
        }
        *slot
    }
}

impl BlockLeaves {
    /// Whether the kept leaves answer for `iso`.
    pub fn answers(&self, iso: f32) -> bool {
        self.iso == iso
    }

    /// Marks the leaves stale (the block itself changed): they answer for
    /// no isovalue, and their arrays can be reused by the next walk.
    pub fn stale(&mut self) {
        self.iso = f32::NAN;
    }

    /// Bytes of the arrays a walk fills (they change only while the block
    /// is walked or patched, so the engine's count of kept bytes stays
    /// exact; the few pending centres are left out).
    pub fn bytes(&self) -> usize {
        self.units.capacity() * std::mem::size_of::<Unit>()
            + self.leaves.capacity() * std::mem::size_of::<KeptLeaf>()
            + self.vertices.capacity() * std::mem::size_of::<KeptVertex>()
    }

    /// A diamond centred at `c` was split or merged: its tetrahedra in the
    /// block are walked again before the next march.
    pub fn changed(&mut self, c: Point) {
        self.pending.push(c);
    }

    /// The subtrees walked again since the block was walked whole.
    pub fn rewalks(&self) -> u32 {
        self.rewalks
    }

    /// New display levels `(point, level)` of points of the block: their
    /// vertices' values and gradients are asked for again at the next
    /// march (the levels are applied by [`BlockLeavesBuilder::patch`], on
    /// the thread that marches the block).
    pub fn relevelled(&mut self, levels: impl IntoIterator<Item = (Point, u8)>) {
        self.pending_levels.extend(levels);
    }

    /// Applies the pending display levels to the vertices that have them.
    fn relevel(&mut self) {
        if self.pending_levels.is_empty() {
            return;
        }
        let mut levels = std::mem::take(&mut self.pending_levels);
        levels.sort_unstable();
        for v in &mut self.vertices {
            if let Ok(i) = levels.binary_search_by(|e| e.0.cmp(&v.point)) {
                if v.level != levels[i].1 {
                    v.level = levels[i].1;
                    v.known = 0;
                }
            }
        }
        levels.clear();
        self.pending_levels = levels;
    }

    /// Marches the leaves (for their isovalue `iso`) into `out`, in their
    /// walk order; `fields` is asked for a vertex's
    /// value and gradient once, when first needed. `slots` is scratch.
    /// Returns the leaves marched.
    pub fn march(
        &mut self,
        lattice: &Lattice,
        iso: f32,
        out: &mut SurfaceBuilder,
        stencil: &GradientStencil,
        slots: &mut Vec<u32>,
        fields: &mut impl VertexFields,
    ) -> u32 {
        debug_assert!(self.answers(iso) && self.pending.is_empty());
        let mut map = out.take_edge_map();
        let mut marched = 0;
        let (mut first_leaf, mut first_vertex) = (0, 0);
        for unit in &self.units {
            let leaves = &self.leaves[first_leaf..first_leaf + unit.leaves as usize];
            let vertices = &mut self.vertices[first_vertex..first_vertex + unit.vertices as usize];
            first_leaf += unit.leaves as usize;
            first_vertex += unit.vertices as usize;
            slots.clear();
            slots.resize(unit.edges as usize, u32::MAX);
            marched += leaves.len() as u32;
            for leaf in leaves {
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
                let ids = p.map(|q| lattice.index(q) as u64);
                let tet = MarchedTet {
                    p: &p,
                    ids: &ids,
                    v: &v,
                    negative: leaf.negative,
                };
                let mut index = Slots {
                    slots,
                    edges: &leaf.edges,
                    map: &mut map,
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
        }
        out.put_edge_map(map);
        marched
    }
}

/// Walks blocks into kept leaves (its maps and arrays are scratch kept
/// between blocks).
#[derive(Default)]
pub struct BlockLeavesBuilder {
    vertex_of: HashMap<u64, u16>,
    edge_of: HashMap<u32, u16>,
    fresh: BlockLeaves,
    nodes: Vec<UnitNode>,
}

/// A node on a unit walk's stack: the tetrahedron, its level, and its
/// vertices' and edges' unit-local ids.
type Node = (Tet, u32, [u16; 4], [u16; 6], Option<Split>);

impl BlockLeavesBuilder {
    /// The leaves the walk marches below the block node `t` (of level
    /// `level`), in the walk order of
    /// [`crate::surface::extraction_blocks::for_each_leaf`]. `reuse` lends
    /// its arrays.
    pub fn walk<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        reuse: Option<Box<BlockLeaves>>,
        cx: &WalkContext<'_, H, L>,
        t: Tet,
        level: u32,
    ) -> Box<BlockLeaves> {
        let mut b = reuse.unwrap_or_default();
        b.units.clear();
        b.leaves.clear();
        b.vertices.clear();
        b.pending.clear();
        b.pending_levels.clear();
        b.rewalks = 0;
        b.iso = cx.iso;
        self.walk_units(cx, (t, level, 0, 0), &mut b);
        b
    }

    /// Walks again the units below the tetrahedra of the diamonds changed
    /// in `b` (block node `t` of level `level`), so that `b` holds what
    /// [`BlockLeavesBuilder::walk`] would give.
    pub fn patch<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        b: &mut BlockLeaves,
        cx: &WalkContext<'_, H, L>,
        t: Tet,
        level: u32,
    ) {
        b.relevel();
        if b.pending.is_empty() {
            return;
        }
        let mut pending = std::mem::take(&mut b.pending);
        pending.sort_unstable();
        pending.dedup();
        // The nodes to walk again, each once, none inside another.
        let mut nodes = std::mem::take(&mut self.nodes);
        nodes.clear();
        for &c in &pending {
            let Some(d) = Diamond::new(cx.lattice, c) else {
                continue;
            };
            for target in d.tetrahedra() {
                if target.iter().all(|&p| tet_contains(&t, p)) {
                    nodes.extend(self.unit_above(cx, (t, level, 0, 0), &target));
                }
            }
        }
        nodes.sort_unstable_by_key(|n| (n.2, n.3));
        let mut covered: Option<(u64, u32)> = None;
        for &node in &nodes {
            if covered.is_some_and(|(code, depth)| within_subtree(node.2, code, depth)) {
                continue;
            }
            covered = Some((node.2, node.3));
            self.rewalk(cx, node, b);
        }
        self.nodes = nodes;
        pending.clear();
        b.pending = pending;
    }

    /// The node whose units hold the bintree tetrahedron `target` (inside
    /// the block node `node`): `target` itself when above the unit depth,
    /// else its ancestor at the unit depth, or the leaf that holds it;
    /// `None` when a diamond on the way cannot hold the isovalue (nothing
    /// there was kept, nor would be).
    fn unit_above<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &self,
        cx: &WalkContext<'_, H, L>,
        mut node: UnitNode,
        target: &Tet,
    ) -> Option<UnitNode> {
        let target = sorted_tet(target);
        loop {
            let (t, level, code, depth) = node;
            if depth == cx.unit_depth || sorted_tet(&t) == target {
                return Some(node);
            }
            match split_of(&t) {
                Some((a, b, m)) if cx.selection.is_split(m) => {
                    if !(cx.holds)(m) {
                        return None;
                    }
                    let (first, second) = children(&t, a, b, m);
                    node = if target.iter().all(|&p| tet_contains(&second, p)) {
                        (second, level + 1, code, depth + 1)
                    } else {
                        (first, level + 1, code | bit(depth), depth + 1)
                    };
                }
                _ => return Some(node),
            }
        }
    }

    /// Replaces the units below `node` in `b` by a new walk of it.
    fn rewalk<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        cx: &WalkContext<'_, H, L>,
        node: UnitNode,
        b: &mut BlockLeaves,
    ) {
        let (code, depth) = (node.2, node.3);
        let last = code | subtree_mask(depth);
        let from = b.units.partition_point(|u| u.code < code);
        let to = b.units.partition_point(|u| u.code <= last);
        let count = |units: &[Unit]| {
            units.iter().fold((0, 0), |(l, v), u| {
                (l + u.leaves as usize, v + u.vertices as usize)
            })
        };
        let (l0, v0) = count(&b.units[..from]);
        let (ln, vn) = count(&b.units[from..to]);
        let mut fresh = std::mem::take(&mut self.fresh);
        fresh.units.clear();
        fresh.leaves.clear();
        fresh.vertices.clear();
        self.walk_units(cx, node, &mut fresh);
        b.rewalks += 1;
        b.units.splice(from..to, fresh.units.drain(..));
        b.leaves.splice(l0..l0 + ln, fresh.leaves.drain(..));
        b.vertices.splice(v0..v0 + vn, fresh.vertices.drain(..));
        self.fresh = fresh;
    }

    /// Appends to `b` the units below `node`.
    fn walk_units<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        cx: &WalkContext<'_, H, L>,
        node: UnitNode,
        b: &mut BlockLeaves,
    ) {
        let mut stack: smallvec::SmallVec<[UnitNode; 16]> = smallvec::smallvec![node];
        while let Some((t, level, code, depth)) = stack.pop() {
            if depth < cx.unit_depth {
                if let Some((a, bb, m)) = split_of(&t).filter(|s| cx.selection.is_split(s.2)) {
                    if (cx.holds)(m) {
                        // Pushed as the walk pushes them: the second child
                        // is visited first, and has bit 0.
                        let (first, second) = children(&t, a, bb, m);
                        stack.push((first, level + 1, code | bit(depth), depth + 1));
                        stack.push((second, level + 1, code, depth + 1));
                    }
                    continue;
                }
            }
            self.walk_unit(cx, t, level, code, b);
        }
    }

    /// Appends to `b` the unit of the node `t` (the leaves the walk
    /// marches, if any). A child shares three vertices and three edges with its
    /// parent, so only the new ones are looked up.
    fn walk_unit<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        cx: &WalkContext<'_, H, L>,
        t: Tet,
        level: u32,
        code: u64,
        b: &mut BlockLeaves,
    ) {
        self.vertex_of.clear();
        self.edge_of.clear();
        let (leaves0, vertices0) = (b.leaves.len(), b.vertices.len());
        let finest = cx.lattice.finest_level();
        let mut edge_count = 0u16;
        let vertices = t.map(|p| self.vertex(cx, p, b));
        let edges = EDGES.map(|(i, j)| self.edge(vertices[i], vertices[j], &mut edge_count));
        // A split node's second child is walked next, its first waits: the
        // order of a stack of both.
        let mut waiting: smallvec::SmallVec<[Node; 32]> = smallvec::SmallVec::new();
        let mut node: Node = (t, level, vertices, edges, split_of(&t));
        loop {
            let (t, level, v, e, split) = node;
            match split {
                Some((a, bb, m)) if cx.selection.is_split(m) => {
                    if (cx.holds)(m) {
                        let vm = self.vertex(cx, m, b);
                        // The new edges from `m` to every vertex (the halves
                        // of the split edge and the two shared by both
                        // children).
                        let mut to = [0u16; 4];
                        for (k, slot) in to.iter_mut().enumerate() {
                            *slot = self.edge(vm, v[k], &mut edge_count);
                        }
                        // The children of `bisect`: the first replaces vertex
                        // `bb` by `m`, the second `a`.
                        let others = other_two(a, bb);
                        let child = |gone: usize, kept: usize| {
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
                            (ct, level + 1, cv, ce, child_split_of(&ct, kept, others))
                        };
                        waiting.push(child(bb, a));
                        node = child(a, bb);
                        continue;
                    }
                }
                split => {
                    if leaf_may_hold(level, split.map(|s| s.2), finest, &cx.holds) {
                        b.leaves.push(KeptLeaf {
                            vertices: v,
                            edges: e,
                            negative: crate::diamond::signed_volume6(&t) < 0,
                        });
                    }
                }
            }
            let Some(next) = waiting.pop() else {
                break;
            };
            node = next;
        }
        if b.leaves.len() == leaves0 {
            b.vertices.truncate(vertices0);
            return;
        }
        b.units.push(Unit {
            code,
            leaves: (b.leaves.len() - leaves0) as u32,
            vertices: (b.vertices.len() - vertices0) as u32,
            edges: edge_count as u32,
        });
    }

    /// The unit-local id of vertex `p`, given on first sight.
    fn vertex<H: Fn(Point) -> bool, L: Fn(Point) -> u8>(
        &mut self,
        cx: &WalkContext<'_, H, L>,
        p: Point,
        b: &mut BlockLeaves,
    ) -> u16 {
        let index = cx.lattice.index(p) as u64;
        let base = b.vertices.len() - self.vertex_of.len();
        *self.vertex_of.entry(index).or_insert_with(|| {
            b.vertices.push(KeptVertex {
                point: p,
                value: 0.0,
                gradient: [0.0; 3],
                level: (cx.level_of)(p),
                known: 0,
            });
            u16::try_from(b.vertices.len() - 1 - base).expect("units span at most 2^7 leaves")
        })
    }

    /// The unit-local id of the edge between unit-local vertices `x` and
    /// `y`.
    fn edge(&mut self, x: u16, y: u16, count: &mut u16) -> u16 {
        let key = (x.min(y) as u32) << 16 | x.max(y) as u32;
        *self.edge_of.entry(key).or_insert_with(|| {
            *count = count.checked_add(1).expect("units span at most 2^7 leaves");
            *count - 1
        })
    }
}

/// The code bits below a node at `depth`.
fn subtree_mask(depth: u32) -> u64 {
    u64::MAX.checked_shr(depth).unwrap_or(0)
}

/// Whether the code `x` lies in the subtree of the node (`code`, `depth`).
fn within_subtree(x: u64, code: u64, depth: u32) -> bool {
    x & !subtree_mask(depth) == code
}

/// The path bit of a child at depth `depth + 1` below the block node.
fn bit(depth: u32) -> u64 {
    1u64 << (63 - depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_order_units_and_find_subtrees() {
        // Depth 1: bit 0 (visited first) then bit 1; a depth-2 node's
        // subtree holds its own code and those below it, nothing else.
        let (left, right) = (0, bit(0));
        assert!(left < right);
        let node = right | bit(1);
        assert!(within_subtree(node, node, 2));
        assert!(within_subtree(node | bit(5), node, 2));
        assert!(!within_subtree(right, node, 2));
        assert!(!within_subtree(left | bit(1), node, 2));
        assert!(within_subtree(node, right, 1) && within_subtree(node, 0, 0));
        assert_eq!(subtree_mask(0), u64::MAX);
        assert_eq!(subtree_mask(64), 0);
    }

    #[test]
    fn units_span_at_most_the_unit_levels() {
        for (dims, k, depth) in [
            ([17, 17, 17], 2, 0),
            ([197, 233, 189], 4, 3),
            ([1025, 1025, 1025], 10, 14),
        ] {
            let l = Lattice::new(dims, k).unwrap();
            let u = unit_depth(&l, depth);
            assert!(u >= UNIT_DEPTH);
            assert!(l.finest_level() <= depth + u + UNIT_LEVELS);
        }
    }

    #[test]
    fn edge_slots_follow_the_edge_order() {
        for (k, &(a, b)) in EDGES.iter().enumerate() {
            assert_eq!(edge_slot(a, b), k);
        }
    }
}
