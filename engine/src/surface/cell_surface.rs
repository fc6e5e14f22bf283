//! Marching tetrahedra specialised to the cells of a uniform level: every
//! per-tetrahedron quantity that depends only on the cell's template (the
//! crossing polygons and their winding for each of the 16 inside/outside
//! cases, the cell's edge list) is tabulated once, so the per-cell work is loads, compares and the vertex
//! lookups. Produces exactly the surface of
//! [`SurfaceBuilder::add_tet`](crate::surface::isosurface::SurfaceBuilder::add_tet)
//! over the same tetrahedra (same vertices, positions and normals).

use crate::diamond::tetrahedra::{CellTemplates, TetTemplate};
use crate::surface::gradient::GradientStencil;
use crate::surface::isosurface::SurfaceBuilder;

/// A point of a cell in half-cell units, as `x + 3y + 9z`.
type Local = u8;

fn local_id(p: [u8; 3]) -> Local {
    p[0] + 3 * p[1] + 9 * p[2]
}

fn local_coords(id: Local) -> [u8; 3] {
    [id % 3, id / 3 % 3, id / 9]
}

/// The most edges a cell template has (phase 2 cells have fewer).
const MAX_CELL_EDGES: usize = 64;

/// The tet edges as vertex pairs; polygons refer to them by index.
const TET_EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

fn tet_edge(a: usize, b: usize) -> u8 {
    TET_EDGES
        .iter()
        .position(|&(x, y)| (x, y) == (a.min(b), a.max(b)))
        .unwrap() as u8
}

struct TetTable {
    vertices: [Local; 4],
    /// Cell-edge index of each tet edge.
    edges: [u8; 6],
    /// Per inside mask (bit j: vertex j inside): polygon length (0, 3, 4)
    /// and its tet edges, wound so the normal points to the outside.
    cases: [(u8, [u8; 4]); 16],
}

/// The tables of one cell template (orientation and phase).
pub struct CellTable {
    tets: Vec<TetTable>,
    /// Cell edges as pairs of local points.
    edges: Vec<(Local, Local)>,
    /// For cells whose points are corners only (phase 0): each edge's box,
    /// as its lower corner `(dx, dy, dz) ∈ {0, 1}³` in cells and the axes it
    /// spans (mask 1…7). A box holds one edge of each kind in a conforming
    /// mesh, so `(corner, mask)` names the edge.
    edge_boxes: Vec<([u8; 3], u8)>,
    /// The local points the tetrahedra use.
    pub used: Vec<Local>,
}

impl CellTable {
    fn new(templates: &[TetTemplate]) -> Self {
        let mut edges: Vec<(Local, Local)> = Vec::new();
        let mut used: Vec<Local> = Vec::new();
        let tets = templates
            .iter()
            .map(|t| {
                let vertices = t.map(local_id);
                for &v in &vertices {
                    if !used.contains(&v) {
                        used.push(v);
                    }
                }
                let edge_ids: [u8; 6] = TET_EDGES.map(|(a, b)| {
                    let e = (vertices[a].min(vertices[b]), vertices[a].max(vertices[b]));
                    match edges.iter().position(|&x| x == e) {
                        Some(i) => i as u8,
                        None => {
                            edges.push(e);
                            (edges.len() - 1) as u8
                        }
                    }
                });
                let p = t.map(|q| q.map(|c| c as f64));
                let cases = std::array::from_fn(|mask| polygon_case(&p, mask as u8));
                TetTable {
                    vertices,
                    edges: edge_ids,
                    cases,
                }
            })
            .collect();
        used.sort();
        assert!(
            edges.len() <= MAX_CELL_EDGES,
            "cell template with {} edges",
            edges.len()
        );
        let edge_boxes = edges
            .iter()
            .map(|&(a, b)| {
                let (pa, pb) = (local_coords(a), local_coords(b));
                let corner = [0, 1, 2].map(|i| pa[i].min(pb[i]) / 2);
                let mask = (0..3).fold(0u8, |m, i| m | ((pa[i] != pb[i]) as u8) << i);
                (corner, mask)
            })
            .collect();
        CellTable {
            tets,
            edges,
            edge_boxes,
            used,
        }
    }
}

/// The crossing polygon of a tetrahedron for an inside mask, wound so that
/// its normal points toward the outside vertices (lower values). The winding
/// does not depend on where along the edges the crossings fall, so it is
/// fixed here with crossings at the edge midpoints.
fn polygon_case(p: &[[f64; 3]; 4], mask: u8) -> (u8, [u8; 4]) {
    let inside: Vec<usize> = (0..4).filter(|&j| mask >> j & 1 == 1).collect();
    let outside: Vec<usize> = (0..4).filter(|&j| mask >> j & 1 == 0).collect();
    let mut poly: Vec<(usize, usize)> = match inside.len() {
        0 | 4 => return (0, [0; 4]),
        1 => outside.iter().map(|&o| (inside[0], o)).collect(),
        3 => inside.iter().map(|&i| (i, outside[0])).collect(),
        _ => vec![
            (inside[0], outside[0]),
            (inside[0], outside[1]),
            (inside[1], outside[1]),
            (inside[1], outside[0]),
        ],
    };
    let mid = |(a, b): (usize, usize)| [0, 1, 2].map(|i| 0.5 * (p[a][i] + p[b][i]));
    let (a, b, c) = (mid(poly[0]), mid(poly[1]), mid(poly[2]));
    let u = [0, 1, 2].map(|i| b[i] - a[i]);
    let w = [0, 1, 2].map(|i| c[i] - a[i]);
    let n = [
        u[1] * w[2] - u[2] * w[1],
        u[2] * w[0] - u[0] * w[2],
        u[0] * w[1] - u[1] * w[0],
    ];
    let o = p[outside[0]];
    if (0..3).map(|i| n[i] * (o[i] - a[i])).sum::<f64>() < 0.0 {
        // Keep the first vertex so a quad keeps its diagonal.
        poly[1..].reverse();
    }
    let mut edges = [0u8; 4];
    for (k, &(x, y)) in poly.iter().enumerate() {
        edges[k] = tet_edge(x, y);
    }
    (poly.len() as u8, edges)
}

/// For each inside mask, whether the crossing polygon built in the order of
/// [`SurfaceBuilder::add_tet`] (inside × outside vertices in ascending
/// order) must be reversed to face the outside, for a positively oriented
/// tetrahedron; a negatively oriented one needs the opposite.
pub fn positive_tet_flips() -> &'static [bool; 16] {
    static FLIPS: std::sync::OnceLock<[bool; 16]> = std::sync::OnceLock::new();
    FLIPS.get_or_init(|| {
        let reference = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        std::array::from_fn(|mask| {
            let (count, edges) = polygon_case(&reference, mask as u8);
            // Unreversed, the first three edges are (i0,o0), (i0,o1) … in
            // ascending order; compare with the case's winding.
            count > 0 && edges[1] != unreversed_second_edge(mask as u8)
        })
    })
}

/// The second polygon edge before any reversal (see [`polygon_case`]).
fn unreversed_second_edge(mask: u8) -> u8 {
    let inside: Vec<usize> = (0..4).filter(|&j| mask >> j & 1 == 1).collect();
    let outside: Vec<usize> = (0..4).filter(|&j| mask >> j & 1 == 0).collect();
    match inside.len() {
        1 => tet_edge(inside[0], outside[1]),
        3 => tet_edge(inside[1], outside[0]),
        _ => tet_edge(inside[0], outside[1]),
    }
}

/// Tables for every orientation and phase.
pub struct CellTables {
    tables: Vec<CellTable>,
}

impl CellTables {
    /// Builds the 8 × 3 tables from the cell templates.
    pub(crate) fn new() -> Self {
        let templates = CellTemplates::new();
        let tables = (0..8)
            .flat_map(|o| (0..3).map(move |phase| (o, phase)))
            .map(|(o, phase)| CellTable::new(templates.get(o, phase)))
            .collect();
        CellTables { tables }
    }

    /// The table of cell orientation `orientation` (0..8) and phase `phase` (0..3).
    pub(crate) fn get(&self, orientation: usize, phase: u32) -> &CellTable {
        &self.tables[orientation * 3 + phase as usize]
    }
}

impl Default for CellTables {
    fn default() -> Self {
        Self::new()
    }
}

/// One cell ready to be marched.
pub struct Cell<'a> {
    /// The table of the cell's orientation and phase.
    pub(crate) table: &'a CellTable,
    /// Values at the local points (indexed by local id; only `used` are set).
    pub values: &'a [f32; 27],
    /// Padded linear index of each local point.
    pub index: &'a [u64; 27],
    /// Padded coordinates of the cell's lower corner.
    pub corner: [u32; 3],
    /// The cell side.
    pub side: u32,
}

/// The field a uniform level's cells are marched in, for their normals:
/// `A_ℓ` on the padded lattice and the level's cube spacing.
pub struct LevelField<'a> {
    /// `A_ℓ` at every padded index of a level-`ℓ` vertex.
    pub values: &'a [f32],
    /// Padded points per axis.
    pub padded: [usize; 3],
    /// The level's cube spacing (its cell side).
    pub cube: u32,
    /// Central differences in world units.
    pub stencil: GradientStencil,
}

impl LevelField<'_> {
    /// Asks the cache for the value at linear index `at` and its interior
    /// stencil's (a hint: nothing is read).
    #[inline]
    pub(crate) fn prefetch(&self, at: usize) {
        let [px, py, _] = self.padded;
        let s = self.cube as usize;
        let prefetch = |i: usize| crate::prefetch::prefetch(self.values, i);
        prefetch(at);
        for stride in [px * s, px * py * s] {
            prefetch(at.wrapping_sub(stride));
            prefetch(at + stride);
        }
    }

    /// `∇f` at padded point `x` (linear index `at`) with value `fx`.
    #[inline]
    pub(crate) fn gradient(&self, x: [u32; 3], at: u64, fx: f32) -> [f32; 3] {
        let [px, py, _] = self.padded;
        if self.stencil.interior(x, self.cube) {
            let s = self.cube as isize;
            let strides = [1, px as isize, (px * py) as isize];
            return self.stencil.at_interior(self.cube, |i, d| {
                self.values[(at as isize + d * s * strides[i]) as usize]
            });
        }
        self.stencil.at(x, self.cube, fx, |q| {
            self.values[q[0] as usize + px * (q[1] as usize + py * q[2] as usize)]
        })
    }
}

/// Finds the vertex of a cell edge's crossing, or records a new one.
pub trait EdgeIndex {
    /// The vertex of edge `cell_edge` of the current cell (padded key
    /// `key`), or `next` after recording it as that edge's vertex.
    fn find_or_insert(
        &mut self,
        table: &CellTable,
        cell_edge: usize,
        key: (u64, u64),
        next: u32,
    ) -> u32;
}

/// Any cells: a hash map by edge key.
#[derive(Default)]
pub struct HashEdgeIndex(hashbrown::HashMap<(u64, u64), u32>);

impl EdgeIndex for HashEdgeIndex {
    fn find_or_insert(&mut self, _: &CellTable, _: usize, key: (u64, u64), next: u32) -> u32 {
        *self.0.entry(key).or_insert(next)
    }
}

/// Phase-0 cells visited layer by layer: slots for the edges whose box
/// starts in the current plane of cell corners (7 kinds) and the next one
/// (the 3 in-plane kinds), reset as the sweep moves up. No hashing.
pub struct PlaneEdgeIndex {
    planes: [Vec<u32>; 2],
    touched: [Vec<u32>; 2],
    /// Corner points per plane row (`cells_x + 1`).
    row: usize,
    bottom: usize,
    cell: usize,
}

impl PlaneEdgeIndex {
    /// Empty slots for a layer of `cells_x × cells_y` cells.
    pub(crate) fn new(cells_x: usize, cells_y: usize) -> Self {
        let n = (cells_x + 1) * (cells_y + 1) * 7;
        PlaneEdgeIndex {
            planes: [vec![u32::MAX; n], vec![u32::MAX; n]],
            touched: [Vec::new(), Vec::new()],
            row: cells_x + 1,
            bottom: 0,
            cell: 0,
        }
    }

    /// Selects the cell `(kx, ky)` of the current layer.
    #[inline]
    pub fn set_cell(&mut self, kx: usize, ky: usize) {
        self.cell = ky * self.row + kx;
    }

    /// Resets every slot (the sweep starts again at a new bottom plane).
    pub fn clear(&mut self) {
        self.next_layer();
        self.next_layer();
    }

    /// Moves the sweep one layer up: the top plane becomes the bottom one.
    pub fn next_layer(&mut self) {
        let b = self.bottom;
        for &slot in &self.touched[b] {
            self.planes[b][slot as usize] = u32::MAX;
        }
        self.touched[b].clear();
        self.bottom = 1 - b;
    }
}

impl EdgeIndex for PlaneEdgeIndex {
    #[inline]
    fn find_or_insert(
        &mut self,
        table: &CellTable,
        cell_edge: usize,
        _: (u64, u64),
        next: u32,
    ) -> u32 {
        let ([dx, dy, dz], mask) = table.edge_boxes[cell_edge];
        let plane = if dz == 0 {
            self.bottom
        } else {
            1 - self.bottom
        };
        let slot = (self.cell + dy as usize * self.row + dx as usize) * 7 + mask as usize - 1;
        let entry = &mut self.planes[plane][slot];
        if *entry == u32::MAX {
            *entry = next;
            self.touched[plane].push(slot as u32);
        }
        *entry
    }
}

impl SurfaceBuilder {
    /// Marches the tetrahedra of one cell; new crossings take their normals
    /// from `field`.
    pub fn march_cell(
        &mut self,
        cell: &Cell,
        iso: f32,
        field: &LevelField,
        index: &mut impl EdgeIndex,
    ) {
        let mut cell_vertex = [u32::MAX; MAX_CELL_EDGES];
        for tet in &cell.table.tets {
            let v = tet.vertices.map(|l| cell.values[l as usize]);
            let mask = (v[0] >= iso) as usize
                | ((v[1] >= iso) as usize) << 1
                | ((v[2] >= iso) as usize) << 2
                | ((v[3] >= iso) as usize) << 3;
            let (count, poly) = tet.cases[mask];
            if count == 0 {
                continue;
            }
            let mut ids = [0u32; 4];
            let mut keys = [(0u64, 0u64); 4];
            for k in 0..count as usize {
                let ce = tet.edges[poly[k] as usize] as usize;
                let (a, b) = cell.table.edges[ce];
                let (ia, ib) = (cell.index[a as usize], cell.index[b as usize]);
                keys[k] = (ia.min(ib), ia.max(ib));
                let mut id = cell_vertex[ce];
                if id == u32::MAX {
                    id = self.cell_crossing(cell, (ce, a, b), iso, field, index);
                    cell_vertex[ce] = id;
                }
                ids[k] = id;
            }
            self.push_polygon(&ids[..count as usize], &keys[..count as usize]);
        }
    }

    fn cell_crossing(
        &mut self,
        cell: &Cell,
        (ce, a, b): (usize, Local, Local),
        iso: f32,
        field: &LevelField,
        index: &mut impl EdgeIndex,
    ) -> u32 {
        let (ia, ib) = (cell.index[a as usize], cell.index[b as usize]);
        // Interpolate from the endpoint with the smaller index so that every
        // cell computes the same bits.
        let (lo, hi) = if ia < ib { (a, b) } else { (b, a) };
        let key = (ia.min(ib), ia.max(ib));
        let next = self.positions.len() as u32;
        let id = index.find_or_insert(cell.table, ce, key, next);
        if id == next {
            let (vl, vh) = (cell.values[lo as usize], cell.values[hi as usize]);
            let t = (iso - vl) / (vh - vl);
            let point = |l: Local| {
                let c = local_coords(l);
                std::array::from_fn(|i| cell.corner[i] + c[i] as u32 * cell.side / 2)
            };
            let (pl, ph): ([u32; 3], [u32; 3]) = (point(lo), point(hi));
            let pos = std::array::from_fn(|i| pl[i] as f32 + t * (ph[i] as f32 - pl[i] as f32));
            let normal = field.stencil.crossing_normal(
                (pl, vl, field.gradient(pl, cell.index[lo as usize], vl)),
                (ph, vh, field.gradient(ph, cell.index[hi as usize], vh)),
                t,
            );
            self.keys.push(key);
            self.positions.push(pos);
            self.normals.push(normal);
        }
        id
    }
}
