//! The adaptive engine's output mesh, kept from frame to frame and edited in
//! place: a frame replaces the surfaces of the few blocks its splits and
//! merges touched, so its cost follows the change, not the mesh.
//!
//! The mesh is made of *block surfaces* (see [`crate::surface::extraction_blocks`]),
//! each owned by a block id. A vertex that carries an edge key (a crossing
//! of a lattice edge) is one mesh vertex for every block that produces it,
//! so the mesh stays indexed and watertight across block seams. Every block
//! producing a vertex gives it the same position and normal (both are
//! functions of the vertex: [`crate::surface::gradient`]), so the mesh takes
//! them from whichever block was marched last.
//!
//! Storage:
//! - vertices live in slots; a slot freed when no block uses it any more is
//!   reused by a later vertex, so between frames `mesh.positions` may hold
//!   vertices no triangle uses (they are compacted away once they exceed a
//!   quarter of the slots);
//! - triangles are dense: a block's removed triangles are filled by moving
//!   the last ones (swap-remove), so a renderer that compares buffers block
//!   by block re-uploads about what changed.

use crate::mesh::Mesh;
use crate::surface::isosurface::EdgeKey;
use hashbrown::HashMap;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// The surface one block contributes: positions in padded index units,
/// unnormalised normal sums, local triangles, and each vertex's edge key
/// (`None`: a vertex only this block has, e.g. made by clipping).
#[derive(Clone, Debug, Default)]
pub struct BlockSurface {
    /// Edge key of each vertex; `None` for a vertex of this block only.
    pub(crate) keys: Vec<Option<EdgeKey>>,
    /// Per vertex, whether another block may make it too (its edge lies on
    /// this block's boundary); empty: any keyed vertex may.
    pub(crate) seam: Vec<bool>,
    /// Vertex positions, padded index units.
    pub(crate) positions: Vec<[f32; 3]>,
    /// Unnormalised normals `−∇f`, world units.
    pub(crate) normals: Vec<[f32; 3]>,
    /// Triangles as indices into this block's vertices.
    pub(crate) triangles: Vec<[u32; 3]>,
}

impl BlockSurface {
    /// Whether vertex `l` may be another block's too: it has a key and
    /// lies on the seam (every keyed vertex when the seam is not told).
    #[inline]
    fn may_share(&self, l: usize) -> bool {
        self.keys[l].is_some() && self.seam.get(l).copied().unwrap_or(true)
    }

    /// At least as many as the vertices that [`BlockSurface::may_share`]:
    /// the seam flags told, else the keyed vertices (without reading both).
    fn shared_bound(&self) -> usize {
        match self.seam.is_empty() {
            true => self.keys.iter().filter(|k| k.is_some()).count(),
            false => self.seam.iter().filter(|&&b| b).count(),
        }
    }
}

/// What the mesh remembers of a block: its vertices' slots and the
/// positions of its triangles in the mesh.
#[derive(Clone, Debug, Default)]
struct BlockEntry {
    slots: Vec<u32>,
    triangles: Vec<u32>,
}

/// See the module documentation.
#[derive(Debug)]
pub struct LiveMesh {
    mesh: Mesh,
    spacing: [f64; 3],
    origin: [f64; 3],
    /// The slot of every key another block may make too (a block's own
    /// vertices are found through its own slots).
    slot_of_key: KeyIndex,
    key_of_slot: Vec<Option<EdgeKey>>,
    /// Blocks using each slot.
    refs: Vec<u32>,
    free: Vec<u32>,
    /// Owner block and index in the owner's list of every triangle.
    triangle_owner: Vec<(u32, u32)>,
    blocks: HashMap<u32, BlockEntry>,
    /// Slots whose last user left this frame.
    released: Vec<u32>,
    /// After a rebuild, what the edits' bookkeeping is built from until
    /// the first edit needs it ([`LiveMesh::rebuild`]).
    unindexed: Option<Unindexed>,
}

/// What [`LiveMesh::rebuild`] leaves for the edits' bookkeeping: the
/// surfaces, their vertices' flat numbering, the slots of the vertices
/// that own one (and, for the others, their first use), each first use's
/// users, the seam maps by first use, and the old arrays to refill.
#[derive(Debug)]
struct Unindexed {
    surfaces: Vec<(u32, BlockSurface)>,
    offsets: Vec<usize>,
    slot_offsets: Vec<usize>,
    firsts: Vec<usize>,
    slot_of: Vec<u32>,
    first_use: Vec<u32>,
    users: Vec<AtomicU32>,
    maps: Vec<HashMap<EdgeKey, u32>>,
    reuse: Reuse,
}

impl Unindexed {
    /// Whether flat vertex `f` is the first use of its vertex (owns a slot).
    #[inline]
    fn owns(&self, f: usize) -> bool {
        owns_slot(&self.first_use, f)
    }

    /// The slot of flat vertex `f`: its own, or its first use's.
    #[inline]
    fn slot(&self, f: usize) -> u32 {
        let owner = if self.owns(f) {
            f
        } else {
            self.first_use[f] as usize
        };
        self.slot_of[owner]
    }
}

/// Arrays of an earlier mesh, refilled by the next one.
#[derive(Debug, Default)]
struct Reuse {
    keys: Vec<Option<EdgeKey>>,
    refs: Vec<u32>,
    owner: Vec<(u32, u32)>,
}

impl LiveMesh {
    /// An empty mesh placed in the world by `spacing` and `origin`.
    pub fn new(spacing: [f64; 3], origin: [f64; 3]) -> Self {
        LiveMesh {
            mesh: Mesh::default(),
            spacing,
            origin,
            slot_of_key: KeyIndex::default(),
            key_of_slot: Vec::new(),
            refs: Vec::new(),
            free: Vec::new(),
            triangle_owner: Vec::new(),
            blocks: HashMap::new(),
            released: Vec::new(),
            unindexed: None,
        }
    }

    /// The mesh (world units, unit normals), valid after
    /// [`LiveMesh::finish_frame`].
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// Vertices some block uses.
    pub fn live_vertices(&self) -> usize {
        // (Every slot has its position, users or not.)
        self.mesh.positions.len() - self.free.len()
    }

    /// Sets a slot's position (padded index units, placed in the world)
    /// and its normal (unnormalised).
    fn set_vertex(&mut self, slot: u32, position: [f32; 3], normal: [f32; 3]) {
        self.mesh.positions[slot as usize] = self.world(position);
        self.mesh.normals[slot as usize] = unit(normal);
    }

    fn world(&self, p: [f32; 3]) -> [f32; 3] {
        // The arithmetic of `SurfaceBuilder::finish_placed`.
        [0, 1, 2].map(|i| (self.origin[i] + self.spacing[i] * p[i] as f64) as f32)
    }

    /// A slot for a new vertex with `key`, indexed by it when `shared` (a
    /// vertex only its block makes is found through the block's own slots).
    fn allocate(&mut self, key: Option<EdgeKey>, shared: bool) -> u32 {
        let slot = if let Some(s) = self.free.pop() {
            self.key_of_slot[s as usize] = key;
            s
        } else {
            self.mesh.positions.push([0.0; 3]);
            self.mesh.normals.push([0.0; 3]);
            self.key_of_slot.push(key);
            self.refs.push(0);
            (self.refs.len() - 1) as u32
        };
        if let Some(k) = key.filter(|_| shared) {
            self.slot_of_key.insert(k, slot);
        }
        slot
    }

    fn remove_triangle(&mut self, at: u32) {
        let last = self.mesh.triangles.len() - 1;
        let at = at as usize;
        if at != last {
            self.mesh.triangles[at] = self.mesh.triangles[last];
            let (owner, index) = self.triangle_owner[last];
            self.triangle_owner[at] = (owner, index);
            if let Some(b) = self.blocks.get_mut(&owner) {
                b.triangles[index as usize] = at as u32;
            }
        }
        self.mesh.triangles.pop();
        self.triangle_owner.pop();
    }

    /// Replaces the surface of `block` (an empty surface removes it).
    ///
    /// A re-marched block mostly produces the vertices and as many
    /// triangles as before: its old vertices are matched by key and kept in
    /// their slots, and its old triangle positions are overwritten, so the
    /// global key index and the other blocks' bookkeeping are touched only
    /// for what really changed.
    pub fn replace(&mut self, block: u32, surface: &BlockSurface) {
        self.index();
        let old = self.blocks.remove(&block).unwrap_or_default();
        let old_index: HashMap<EdgeKey, usize> = old
            .slots
            .iter()
            .enumerate()
            .filter_map(|(j, &s)| self.key_of_slot[s as usize].map(|k| (k, j)))
            .collect();
        let mut kept = vec![false; old.slots.len()];
        let mut slots = Vec::with_capacity(surface.keys.len());
        for (i, key) in surface.keys.iter().enumerate() {
            let slot = match key.and_then(|k| old_index.get(&k)) {
                Some(&j) => {
                    kept[j] = true;
                    old.slots[j]
                }
                None => {
                    let shared = surface.may_share(i);
                    let found = key.filter(|_| shared);
                    let s = match found.and_then(|k| self.slot_of_key.get(k)) {
                        Some(s) => s,
                        None => self.allocate(*key, shared),
                    };
                    self.refs[s as usize] += 1;
                    s
                }
            };
            // Every block producing a key this frame computes the same
            // position and normal (the same edge, levels and values); those
            // of an earlier frame are replaced, since a changed value or
            // level re-marches every block around the vertex.
            self.set_vertex(slot, surface.positions[i], surface.normals[i]);
            slots.push(slot);
        }
        for (j, &s) in old.slots.iter().enumerate() {
            if kept[j] {
                continue;
            }
            let i = s as usize;
            self.refs[i] -= 1;
            if self.refs[i] == 0 {
                self.released.push(s);
            }
        }
        // Keep the lowest old positions, overwritten; remove the surplus
        // highest first (the triangle moved into a hole is then never this
        // block's: its own higher ones are gone, the kept ones are lower).
        let mut positions = old.triangles;
        positions.sort_unstable();
        let surplus = positions.split_off(positions.len().min(surface.triangles.len()));
        for &p in surplus.iter().rev() {
            self.remove_triangle(p);
        }
        for (index, t) in surface.triangles.iter().enumerate() {
            let t = t.map(|v| slots[v as usize]);
            match positions.get(index) {
                Some(&p) => {
                    self.mesh.triangles[p as usize] = t;
                    self.triangle_owner[p as usize] = (block, index as u32);
                }
                None => {
                    positions.push(self.mesh.triangles.len() as u32);
                    self.mesh.triangles.push(t);
                    self.triangle_owner.push((block, index as u32));
                }
            }
        }
        if !surface.triangles.is_empty() {
            self.blocks.insert(
                block,
                BlockEntry {
                    slots,
                    triangles: positions,
                },
            );
        }
    }

    /// Replaces everything by the given block surfaces (distinct ids): the
    /// state [`LiveMesh::replace`] would reach from an empty mesh replacing
    /// them in order (slots in order of first use), built in bulk for
    /// frames that rebuild every block. Only the vertices on a block's seam
    /// are matched by key, in a few maps, each for a share of the keys and
    /// filled by its own thread; a block's other vertices are its own.
    ///
    /// The mesh is complete on return; what only edits need (each slot's
    /// key and users, the key index, each block's slots and triangles) is
    /// built by the first edit ([`LiveMesh::replace`]), from the surfaces
    /// kept until then: a rebuild that another rebuild follows (an
    /// isovalue drag) never builds it.
    pub fn rebuild(&mut self, surfaces: Vec<(u32, BlockSurface)>) {
        // The old mesh's arrays are refilled in place (no fresh pages to
        // fault in, no old ones to unmap).
        let mut old = std::mem::replace(self, LiveMesh::new(self.spacing, self.origin));
        let mut arrays = std::mem::take(&mut old.mesh);
        // The old index's arrays and maps (or, never built, what it would
        // have been built into), emptied, lend their allocations.
        let (reuse, mut maps) = match old.unindexed.take() {
            Some(u) => {
                // Its surfaces freed by every thread.
                u.surfaces.into_par_iter().for_each(drop);
                (u.reuse, u.maps)
            }
            None => (
                Reuse {
                    keys: std::mem::take(&mut old.key_of_slot),
                    refs: std::mem::take(&mut old.refs),
                    owner: std::mem::take(&mut old.triangle_owner),
                },
                std::mem::take(&mut old.slot_of_key.shards),
            ),
        };
        // The blocks' lists (tens of thousands) freed by every thread.
        old.blocks.into_par_iter().for_each(drop);
        // Each surface's first vertex in one flat numbering.
        let offsets = prefix_sums(surfaces.iter().map(|(_, s)| s.keys.len()));
        let vertices = offsets[surfaces.len()];
        let (first_use, users) = match_seams(&surfaces, &offsets, &mut maps);
        let owns = |f: usize| owns_slot(&first_use, f);
        // The vertices each surface uses first take the next slots, in
        // surface order.
        let owned: Vec<usize> = (0..surfaces.len())
            .into_par_iter()
            .map(|si| (offsets[si]..offsets[si + 1]).filter(|&f| owns(f)).count())
            .collect();
        let slot_offsets = prefix_sums(owned.iter().copied());
        let slots = slot_offsets[surfaces.len()];
        let mut positions = refilled(std::mem::take(&mut arrays.positions), slots, [0.0f32; 3]);
        let mut normals = refilled(std::mem::take(&mut arrays.normals), slots, [0.0f32; 3]);
        let mut slot_of = vec![u32::MAX; vertices];
        let world = |p| self.world(p);
        (parts(&mut slot_of, &offsets).into_par_iter())
            .zip(parts(&mut positions, &slot_offsets))
            .zip(parts(&mut normals, &slot_offsets))
            .enumerate()
            .for_each(|(si, ((slot_of, position), normal))| {
                let s = &surfaces[si].1;
                let mut k = 0;
                for (l, slot) in slot_of.iter_mut().enumerate() {
                    if !owns(offsets[si] + l) {
                        continue;
                    }
                    *slot = (slot_offsets[si] + k) as u32;
                    position[k] = world(s.positions[l]);
                    normal[k] = unit(s.normals[l]);
                    k += 1;
                }
            });
        self.mesh.positions = positions;
        self.mesh.normals = normals;
        let firsts = prefix_sums(surfaces.iter().map(|(_, s)| s.triangles.len()));
        let u = Unindexed {
            surfaces,
            offsets,
            slot_offsets,
            firsts,
            slot_of,
            first_use,
            users,
            maps,
            reuse,
        };
        let triangles = u.firsts[u.surfaces.len()];
        self.mesh.triangles = refilled(std::mem::take(&mut arrays.triangles), triangles, [0; 3]);
        par_fill(&mut self.mesh.triangles, &u.firsts, |si, part| {
            for (out, t) in part.iter_mut().zip(&u.surfaces[si].1.triangles) {
                *out = t.map(|v| u.slot(u.offsets[si] + v as usize));
            }
        });
        self.unindexed = Some(u);
    }

    /// Builds what edits need after a rebuild (see [`LiveMesh::rebuild`]),
    /// if not built yet.
    fn index(&mut self) {
        let Some(mut u) = self.unindexed.take() else {
            return;
        };
        let slots = self.mesh.positions.len();
        let reuse = std::mem::take(&mut u.reuse);
        let mut key_of_slot = refilled(reuse.keys, slots, None);
        let mut refs = refilled(reuse.refs, slots, 1);
        let (surfaces, offsets) = (&u.surfaces, &u.offsets);
        (parts(&mut key_of_slot, &u.slot_offsets).into_par_iter())
            .zip(parts(&mut refs, &u.slot_offsets))
            .enumerate()
            .for_each(|(si, (key, refs))| {
                let s = &surfaces[si].1;
                let owned = (0..s.keys.len()).filter(|&l| u.owns(offsets[si] + l));
                for (k, l) in owned.enumerate() {
                    key[k] = s.keys[l];
                    refs[k] = u.users[offsets[si] + l].load(Ordering::Relaxed);
                }
            });
        (self.key_of_slot, self.refs) = (key_of_slot, refs);
        // The maps become the key index: each key's first use names its slot.
        let mut maps = std::mem::take(&mut u.maps);
        maps.par_iter_mut().for_each(|m| {
            for v in m.values_mut() {
                *v = u.slot_of[*v as usize];
            }
        });
        self.slot_of_key = KeyIndex { shards: maps };
        let firsts = &u.firsts;
        self.triangle_owner = refilled(reuse.owner, firsts[surfaces.len()], (0, 0));
        par_fill(&mut self.triangle_owner, firsts, |si, part| {
            let block = surfaces[si].0;
            for (i, out) in part.iter_mut().enumerate() {
                *out = (block, i as u32);
            }
        });
        self.blocks = surfaces
            .par_iter()
            .enumerate()
            .filter(|(_, (_, s))| !s.triangles.is_empty())
            .map(|(si, (block, _))| {
                let entry = BlockEntry {
                    slots: (offsets[si]..offsets[si + 1]).map(|f| u.slot(f)).collect(),
                    triangles: (firsts[si] as u32..firsts[si + 1] as u32).collect(),
                };
                (*block, entry)
            })
            .collect();
        // Tens of thousands of block surfaces, freed by every thread.
        u.surfaces.into_par_iter().for_each(drop);
    }

    /// Frees the slots no block uses and compacts the slots when too many
    /// are free.
    pub fn finish_frame(&mut self) {
        if self.unindexed.is_some() {
            // A rebuild released and freed nothing.
            return;
        }
        let mut released = std::mem::take(&mut self.released);
        // A slot can be released, used again and released again in a frame.
        released.sort_unstable();
        released.dedup();
        for s in released {
            let i = s as usize;
            if self.refs[i] != 0 {
                continue;
            }
            if let Some(k) = self.key_of_slot[i].take() {
                // The index may name another slot of the key: within a
                // frame, a block making the vertex as its own and a coarser
                // leaf making it as shared may replace each other.
                self.slot_of_key.remove_if(k, s);
            }
            self.mesh.normals[i] = [0.0; 3];
            self.free.push(s);
        }
        if self.free.len() > 1024 && 4 * self.free.len() > self.refs.len() {
            self.compact();
        }
    }

    /// Renumbers the used slots densely, keeping their order.
    fn compact(&mut self) {
        let n = self.refs.len();
        let mut remap = vec![u32::MAX; n];
        let mut next = 0u32;
        for i in 0..n {
            if self.refs[i] > 0 {
                remap[i] = next;
                next += 1;
            }
        }
        let mut w = 0;
        for i in 0..n {
            if self.refs[i] == 0 {
                continue;
            }
            self.mesh.positions[w] = self.mesh.positions[i];
            self.mesh.normals[w] = self.mesh.normals[i];
            self.key_of_slot[w] = self.key_of_slot[i];
            self.refs[w] = self.refs[i];
            w += 1;
        }
        self.mesh.positions.truncate(w);
        self.mesh.normals.truncate(w);
        self.key_of_slot.truncate(w);
        self.refs.truncate(w);
        self.free.clear();
        self.slot_of_key.renumber(&remap);
        for t in &mut self.mesh.triangles {
            *t = t.map(|v| remap[v as usize]);
        }
        for b in self.blocks.values_mut() {
            for s in &mut b.slots {
                *s = remap[*s as usize];
            }
        }
    }
}

/// A flat vertex's entry in [`match_seams`]' first uses when it is the
/// first use of its vertex.
const FIRST_USE: u32 = u32::MAX;

/// Whether flat vertex `f` is the first use of its vertex (owns a slot),
/// by the first uses of [`match_seams`].
#[inline]
fn owns_slot(first_use: &[u32], f: usize) -> bool {
    first_use[f] == FIRST_USE
}

/// Matches the seam vertices of `surfaces` (flat numbering by `offsets`)
/// by key, in `maps` (one per thread, each for a share of the keys and
/// filled in surface order, left mapping every key to its first use):
/// per vertex, the first use of its key if an earlier surface has it
/// ([`FIRST_USE`] otherwise), and per first use the number of users.
fn match_seams(
    surfaces: &[(u32, BlockSurface)],
    offsets: &[usize],
    maps: &mut Vec<HashMap<EdgeKey, u32>>,
) -> (Vec<u32>, Vec<AtomicU32>) {
    let vertices = offsets[surfaces.len()];
    let first_use: Vec<AtomicU32> = (0..vertices)
        .into_par_iter()
        .map(|_| AtomicU32::new(FIRST_USE))
        .collect();
    let users: Vec<AtomicU32> = (0..vertices)
        .into_par_iter()
        .map(|_| AtomicU32::new(1))
        .collect();
    let seam: usize = (surfaces.par_iter()).map(|(_, s)| s.shared_bound()).sum();
    let shards = rayon::current_num_threads().max(1);
    maps.resize_with(shards, HashMap::new);
    maps.truncate(shards);
    maps.par_iter_mut().enumerate().for_each(|(shard, first)| {
        first.clear();
        first.reserve(seam / shards * 5 / 4);
        for (si, (_, s)) in surfaces.iter().enumerate() {
            for (l, key) in s.keys.iter().enumerate() {
                let Some(k) = *key else { continue };
                if shard_of(k, shards) != shard || !s.may_share(l) {
                    continue;
                }
                let f = (offsets[si] + l) as u32;
                match first.entry(k) {
                    hashbrown::hash_map::Entry::Vacant(e) => {
                        e.insert(f);
                    }
                    hashbrown::hash_map::Entry::Occupied(e) => {
                        let owner = *e.get();
                        first_use[f as usize].store(owner, Ordering::Relaxed);
                        users[owner as usize].fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    });
    let first_use = first_use.into_iter().map(AtomicU32::into_inner).collect();
    (first_use, users)
}

/// `v` holding `n` copies of `value`, in `v`'s allocation where it is large
/// enough, written by every thread.
fn refilled<T: Clone + Send + Sync>(mut v: Vec<T>, n: usize, value: T) -> Vec<T> {
    v.clear();
    v.par_extend(rayon::iter::repeat_n(value, n));
    v
}

/// `[0, a₀, a₀ + a₁, …]`: the running sums of `counts`, one more than
/// there are counts.
fn prefix_sums(counts: impl Iterator<Item = usize>) -> Vec<usize> {
    let mut sums = vec![0];
    for c in counts {
        sums.push(sums[sums.len() - 1] + c);
    }
    sums
}

/// `out` cut into its parts `offsets[i]..offsets[i + 1]`.
fn parts<'a, T>(out: &'a mut [T], offsets: &[usize]) -> Vec<&'a mut [T]> {
    let mut parts = Vec::with_capacity(offsets.len().saturating_sub(1));
    let mut rest = out;
    for w in offsets.windows(2) {
        let (part, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        parts.push(part);
        rest = tail;
    }
    parts
}

/// Fills `out` in parallel: part `i`, `offsets[i]..offsets[i + 1]`, by
/// `fill(i, part)`.
fn par_fill<T: Send>(out: &mut [T], offsets: &[usize], fill: impl Fn(usize, &mut [T]) + Sync) {
    parts(out, offsets)
        .into_par_iter()
        .enumerate()
        .for_each(|(i, part)| fill(i, part));
}

/// Slots by key, in maps each holding a share of the keys (as many as the
/// rebuild that made them had threads, so that each filled its own).
#[derive(Debug, Default)]
struct KeyIndex {
    shards: Vec<HashMap<EdgeKey, u32>>,
}

impl KeyIndex {
    /// The map holding `k` (the first one made when there is none).
    fn map(&mut self, k: EdgeKey) -> &mut HashMap<EdgeKey, u32> {
        if self.shards.is_empty() {
            self.shards.push(HashMap::new());
        }
        let n = self.shards.len();
        &mut self.shards[shard_of(k, n)]
    }

    fn get(&self, k: EdgeKey) -> Option<u32> {
        let n = self.shards.len();
        (n > 0).then(|| self.shards[shard_of(k, n)].get(&k).copied())?
    }

    fn insert(&mut self, k: EdgeKey, slot: u32) {
        self.map(k).insert(k, slot);
    }

    /// Forgets `k` if it names `slot`.
    fn remove_if(&mut self, k: EdgeKey, slot: u32) {
        let map = self.map(k);
        if map.get(&k) == Some(&slot) {
            map.remove(&k);
        }
    }

    /// Every slot `s` becomes `remap[s]`.
    fn renumber(&mut self, remap: &[u32]) {
        for s in self.shards.iter_mut().flat_map(|m| m.values_mut()) {
            *s = remap[*s as usize];
        }
    }
}

/// The map of [`LiveMesh::rebuild`] among `shards` that holds key `k`.
#[inline]
fn shard_of((i, j): EdgeKey, shards: usize) -> usize {
    let h = (i ^ j.rotate_left(32)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    ((h >> 32) as usize * shards) >> 32
}

/// `n / |n|`, or zero.
fn unit(n: [f32; 3]) -> [f32; 3] {
    glam::Vec3::from(n).normalize_or_zero().into()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of `n` triangles along x, vertices keyed by their x.
    fn strip(x0: u64, n: u64) -> BlockSurface {
        let mut s = BlockSurface::default();
        for x in x0..=x0 + n + 1 {
            s.keys.push(Some((x, x + 1)));
            s.positions.push([x as f32, (x % 2) as f32, 0.0]);
            s.normals.push([0.0, 0.0, 1.0]);
        }
        for i in 0..n as u32 {
            s.triangles.push([i, i + 1, i + 2]);
        }
        s
    }

    /// The mesh's triangles as position triples, sorted.
    fn triangles(m: &LiveMesh) -> Vec<[[u32; 3]; 3]> {
        let mesh = m.mesh();
        let mut t: Vec<_> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|v| mesh.positions[v as usize].map(f32::to_bits)))
            .collect();
        t.sort_unstable();
        t
    }

    #[test]
    fn replacing_blocks_matches_building_the_final_set() {
        let mut live = LiveMesh::new([1.0; 3], [0.0; 3]);
        // Overlapping strips share their keyed vertices.
        for b in 0..6u32 {
            live.replace(b, &strip(3 * b as u64, 4));
        }
        live.finish_frame();
        let shared = live.live_vertices();
        assert_eq!(shared, 6 * 3 + 3, "strips overlap by 3 vertices");
        // Remove some, replace others, several frames.
        live.replace(2, &BlockSurface::default());
        live.replace(4, &strip(100, 2));
        live.finish_frame();
        live.replace(0, &strip(50, 5));
        live.replace(2, &strip(6, 4));
        live.finish_frame();
        let mut fresh = LiveMesh::new([1.0; 3], [0.0; 3]);
        for (b, s) in [
            (0, strip(50, 5)),
            (1, strip(3, 4)),
            (2, strip(6, 4)),
            (3, strip(9, 4)),
            (4, strip(100, 2)),
            (5, strip(15, 4)),
        ] {
            fresh.replace(b, &s);
        }
        fresh.finish_frame();
        assert_eq!(triangles(&live), triangles(&fresh));
        assert_eq!(live.live_vertices(), fresh.live_vertices());
        // Every triangle refers to a used vertex with a unit normal.
        let m = live.mesh();
        for t in &m.triangles {
            for &v in t {
                let n = m.normals[v as usize];
                assert!((n[2] - 1.0).abs() < 1e-6, "{n:?}");
            }
        }
    }

    /// The corners of every triangle with their normals, sorted: the
    /// surface whatever the slot and triangle order.
    fn surface(m: &LiveMesh) -> Vec<[([u32; 3], [u32; 3]); 3]> {
        let mesh = m.mesh();
        let mut t: Vec<_> = mesh
            .triangles
            .iter()
            .map(|t| {
                t.map(|v| {
                    let i = v as usize;
                    (
                        mesh.positions[i].map(f32::to_bits),
                        mesh.normals[i].map(f32::to_bits),
                    )
                })
            })
            .collect();
        t.sort_unstable();
        t
    }

    /// A strip whose normals vary along it, each a function of its
    /// vertex's key (as the engine's are).
    fn tilted_strip(x0: u64, n: u64) -> BlockSurface {
        let mut s = strip(x0, n);
        for (v, k) in s.normals.iter_mut().zip(&s.keys) {
            let x = k.expect("strips are keyed").0;
            *v = [(x % 5) as f32 * 0.25, 0.0, 1.0];
        }
        s
    }

    #[test]
    fn random_replacements_equal_building_the_final_set() {
        let mut rng = crate::input::rng::SplitMix64::new(11);
        let mut live = LiveMesh::new([0.5, 1.0, 2.0], [1.0, 0.0, -1.0]);
        let mut state: Vec<Option<(u64, u64)>> = vec![None; 30];
        for _frame in 0..40 {
            for _ in 0..rng.below(8) {
                let b = rng.below(state.len());
                state[b] = if rng.below(4) == 0 {
                    None
                } else {
                    Some((rng.below(60) as u64, 1 + rng.below(12) as u64))
                };
                let s = state[b].map_or_else(BlockSurface::default, |(x, n)| tilted_strip(x, n));
                live.replace(b as u32, &s);
            }
            live.finish_frame();
            let mut fresh = LiveMesh::new([0.5, 1.0, 2.0], [1.0, 0.0, -1.0]);
            for (b, st) in state.iter().enumerate() {
                if let Some((x, n)) = *st {
                    fresh.replace(b as u32, &tilted_strip(x, n));
                }
            }
            fresh.finish_frame();
            assert_eq!(surface(&live), surface(&fresh));
            assert_eq!(live.live_vertices(), fresh.live_vertices());
            live.mesh().validate().unwrap();
        }
    }

    /// The bulk rebuild builds the same mesh, slot for slot and triangle
    /// for triangle, whatever the number of threads (and so of key maps).
    #[test]
    fn rebuilds_do_not_depend_on_the_threads() {
        let mut rng = crate::input::rng::SplitMix64::new(17);
        for _ in 0..20 {
            let surfaces: Vec<(u32, BlockSurface)> = (0..1 + rng.below(12) as u32)
                .map(|b| {
                    let mut s = tilted_strip(rng.below(40) as u64, 1 + rng.below(9) as u64);
                    for k in s.keys.iter_mut() {
                        match rng.below(6) {
                            0 => *k = None,
                            1 => *k = Some((u64::MAX, rng.below(5) as u64)),
                            // Keys sharing their first index.
                            2 => {
                                let d = 2 + rng.below(20) as u64;
                                *k = k.map(|(i, _)| (i, i + d))
                            }
                            _ => {}
                        }
                    }
                    // Blocks in no particular order.
                    (7 * (12 - b) + rng.below(5) as u32, s)
                })
                .collect();
            let rebuilt = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("a thread pool");
                let mut m = LiveMesh::new([0.5; 3], [1.0; 3]);
                pool.install(|| {
                    m.rebuild(surfaces.clone());
                    m.index();
                });
                bits(&mut m)
            };
            assert_eq!(rebuilt(1), rebuilt(3));
        }
    }

    /// A mesh's arrays as bits: positions, normals, triangles, the key and
    /// the users of every slot (the bookkeeping built first).
    #[allow(clippy::type_complexity)]
    fn bits(
        m: &mut LiveMesh,
    ) -> (
        Vec<[u32; 3]>,
        Vec<[u32; 3]>,
        Vec<[u32; 3]>,
        Vec<Option<EdgeKey>>,
        Vec<u32>,
    ) {
        m.index();
        let mesh = m.mesh();
        let p: Vec<_> = mesh.positions.iter().map(|p| p.map(f32::to_bits)).collect();
        let n: Vec<_> = mesh.normals.iter().map(|n| n.map(f32::to_bits)).collect();
        (
            p,
            n,
            mesh.triangles.clone(),
            m.key_of_slot.clone(),
            m.refs.clone(),
        )
    }

    #[test]
    fn a_bulk_rebuild_equals_replacing_block_by_block() {
        let mut rng = crate::input::rng::SplitMix64::new(5);
        for _ in 0..20 {
            let mut surfaces: Vec<(u32, BlockSurface)> = (0..rng.below(12) as u32)
                .map(|b| {
                    let mut s = tilted_strip(rng.below(40) as u64, 1 + rng.below(9) as u64);
                    // Some vertices without a key (as clipping makes).
                    if rng.below(3) == 0 {
                        s.keys[0] = None;
                    }
                    (3 * b + rng.below(3) as u32, s)
                })
                .collect();
            // Some surfaces tell their seam: every vertex another surface
            // also has, and some that no other has.
            let mut uses: HashMap<EdgeKey, usize> = HashMap::new();
            for k in surfaces.iter().flat_map(|(_, s)| s.keys.iter().flatten()) {
                *uses.entry(*k).or_default() += 1;
            }
            for (_, s) in surfaces.iter_mut() {
                if rng.below(2) == 0 {
                    s.seam = (s.keys.iter())
                        .map(|k| k.is_some_and(|k| uses[&k] > 1) || rng.below(4) == 0)
                        .collect();
                }
            }
            let mut one = LiveMesh::new([0.5; 3], [1.0; 3]);
            // A stale mesh first, larger than the new one and edited since
            // its rebuild: the next rebuild forgets it (its arrays reused).
            let stale: Vec<(u32, BlockSurface)> = (0..16)
                .map(|b| (b, tilted_strip(100 * b as u64, 9)))
                .collect();
            one.rebuild(stale.clone());
            one.replace(99, &strip(7, 3));
            one.finish_frame();
            // And a rebuild never edited: its bookkeeping is never built.
            one.rebuild(stale[3..].to_vec());
            one.finish_frame();
            one.rebuild(surfaces.clone());
            one.finish_frame();
            let mut by_block = LiveMesh::new([0.5; 3], [1.0; 3]);
            for (b, s) in &surfaces {
                by_block.replace(*b, s);
            }
            by_block.finish_frame();
            // The mesh is whole before its bookkeeping is built.
            assert!(one.unindexed.is_some());
            assert_eq!(one.mesh().triangles, by_block.mesh().triangles);
            assert_eq!(one.live_vertices(), by_block.live_vertices());
            // Slot for slot: the rebuild numbers vertices in order of first
            // use, as replacing from an empty mesh does.
            assert_eq!(bits(&mut one), bits(&mut by_block));
            assert_eq!(one.live_vertices(), by_block.live_vertices());
            // Editing after a rebuild works as after replacing: a block
            // removed, one marched again, new ones.
            for m in [&mut one, &mut by_block] {
                m.replace(1, &BlockSurface::default());
                if let Some((b, s)) = surfaces.last() {
                    m.replace(*b, s);
                }
                m.replace(200, &tilted_strip(1000, 4));
                // One sharing vertices through the key index (the rebuild's
                // maps, in `one`).
                m.replace(300, &tilted_strip(20, 4));
                m.finish_frame();
            }
            assert_eq!(surface(&one), surface(&by_block));
            assert_eq!(one.live_vertices(), by_block.live_vertices());
        }
    }

    /// A block's own vertex, replaced within a frame by a coarser leaf
    /// making it as shared, stays found by key for the next blocks sharing
    /// it (the leaving block's slot does not unindex the leaf's).
    #[test]
    fn an_own_vertex_handed_to_a_shared_one_stays_indexed() {
        let mut own = tilted_strip(0, 6);
        own.seam = vec![false; own.keys.len()];
        for order in [[0, 1], [1, 0]] {
            let mut live = LiveMesh::new([1.0; 3], [0.0; 3]);
            live.replace(1, &own);
            live.finish_frame();
            for step in order {
                match step {
                    0 => live.replace(2, &tilted_strip(0, 6)),
                    _ => live.replace(1, &BlockSurface::default()),
                }
            }
            live.finish_frame();
            live.replace(3, &tilted_strip(3, 6));
            live.finish_frame();
            let mut fresh = LiveMesh::new([1.0; 3], [0.0; 3]);
            fresh.replace(2, &tilted_strip(0, 6));
            fresh.replace(3, &tilted_strip(3, 6));
            fresh.finish_frame();
            assert_eq!(surface(&live), surface(&fresh), "{order:?}");
            assert_eq!(live.live_vertices(), fresh.live_vertices(), "{order:?}");
        }
    }

    #[test]
    fn free_slots_are_compacted() {
        let mut live = LiveMesh::new([1.0; 3], [0.0; 3]);
        for b in 0..100u32 {
            live.replace(b, &strip(1000 * b as u64, 40));
        }
        live.finish_frame();
        let before = triangles(&live);
        for b in 0..90u32 {
            live.replace(b, &BlockSurface::default());
        }
        live.finish_frame();
        // 90 of 100 blocks gone: far more than a quarter of the slots.
        assert_eq!(live.mesh().positions.len(), live.live_vertices());
        assert_eq!(live.live_vertices(), 10 * 42);
        let kept: Vec<_> = before
            .into_iter()
            .filter(|t| t[0][0] >= f32::to_bits(90_000.0))
            .collect();
        assert_eq!(triangles(&live), kept);
        for b in 0..90u32 {
            live.replace(b, &strip(1000 * b as u64, 40));
        }
        live.finish_frame();
        assert_eq!(live.mesh().triangles.len(), 100 * 40);
    }
}
