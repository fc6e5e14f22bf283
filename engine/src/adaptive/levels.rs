//! The display levels `λ(x)` of DESIGN §4: the finest level among the leaf
//! tetrahedra around each vertex, kept per padded vertex from frame to
//! frame and recomputed only at the points of the diamonds a frame split
//! or merged (all of them after a rebuild).

use super::{AdaptiveEngine, VolumeSource};
use crate::diamond::Point;
use crate::diamond::{odd_axes, vertex_offsets};
use hashbrown::HashSet;
use rayon::prelude::*;
use std::sync::atomic::Ordering as AtomicOrdering;

impl<V: VolumeSource> AdaptiveEngine<V> {
    /// `λ(x)` from the split set: the largest level among the split
    /// diamonds having `x` as their centre or a vertex (0 when none). Tries
    /// the levels from the finest down to `x`'s own (a diamond's vertices
    /// are of coarser levels than its centre), each level's centres at the
    /// offsets `−h·d` of its vertex offsets `d`.
    fn display_level_at(&self, x: Point) -> u8 {
        let lattice = &self.lattice;
        for level in (lattice.level_of(x).max(1)..=lattice.finest_level()).rev() {
            let ls = lattice.level_step(level);
            let h = ls.half_stride();
            for &odd in ls.step.masks() {
                let centre = std::iter::once(&[0i8; 3]).chain(vertex_offsets(odd));
                for d in centre {
                    let c = [0, 1, 2].map(|i| x[i] as i64 - d[i] as i64 * h as i64);
                    if !lattice.contains(c) {
                        continue;
                    }
                    let c = c.map(|v| v as u32);
                    if lattice.level_of(c) == level
                        && odd_axes(c, h) == odd
                        && self.selection.is_split(c)
                    {
                        return level as u8;
                    }
                }
            }
        }
        0
    }

    /// The points of the diamond centred at `c`: its centre and vertices.
    fn diamond_points(&self, c: Point) -> impl Iterator<Item = Point> + '_ {
        let lattice = &self.lattice;
        let h = lattice.level_step(lattice.level_of(c)).half_stride();
        std::iter::once(c).chain(vertex_offsets(odd_axes(c, h)).iter().filter_map(move |d| {
            let p = [0, 1, 2].map(|i| c[i] as i64 + d[i] as i64 * h as i64);
            lattice.contains(p).then(|| p.map(|x| x as u32))
        }))
    }

    /// `λ(x)` for every vertex of the leaf mesh: the largest level among the
    /// split diamonds whose children contain `x` (the centre and the
    /// vertices of its tetrahedra). That equals the finest leaf level around
    /// `x`: every leaf was created by splitting its newest vertex's diamond,
    /// and every child of a split diamond that holds `x` has a leaf
    /// descendant holding `x`.
    ///
    /// Every split diamond sets its points at once after a rebuild (`every`,
    /// on fresh zero pages); otherwise only the points of the diamonds split
    /// or merged since the last frame can have changed, and each is
    /// recomputed from the split set. Returns the points whose level did
    /// change (none after a rebuild).
    pub(super) fn compute_display_levels(&self, changes: &[Point], every: bool) -> Vec<Point> {
        if every {
            // In key order (z slabs, then y rows): neighbouring diamonds
            // share points and pages.
            let centres = self.selection.split_points_in_order();
            centres.par_iter().for_each(|&c| {
                let lv = self.lattice.level_of(c) as u8;
                for p in self.diamond_points(c) {
                    self.display_level
                        .entry(p)
                        .fetch_max(lv, AtomicOrdering::Relaxed);
                }
            });
            return Vec::new();
        }
        let mut points: HashSet<Point> = HashSet::new();
        for &c in changes {
            points.extend(self.diamond_points(c));
        }
        points
            .par_iter()
            .filter(|&&p| {
                let lv = self.display_level_at(p);
                self.display_level
                    .entry(p)
                    .swap(lv, AtomicOrdering::Relaxed)
                    != lv
            })
            .copied()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use crate::camera::{Camera, View};
    use crate::input::synthetic::{generate, Synthetic};
    use crate::selection::SelectionParams;
    use crate::wavelet::encoded::EncodedVolume;

    /// At every padded point, after frames refined to different depths in
    /// different places, `display_level_at` equals the largest level among
    /// the split diamonds whose points (centre and vertices) hold it, found
    /// by visiting every split diamond.
    #[test]
    fn a_points_display_level_is_its_finest_split_diamonds() {
        let volume = generate(Synthetic::Torus, 33);
        let encoded = EncodedVolume::encode(&volume, Some(3)).unwrap();
        let params = SelectionParams {
            iso: Synthetic::Torus.default_iso(),
            tau: 0.7,
            budget: None,
        };
        let (lo, hi) = encoded.world_box();
        let mut engine = crate::adaptive::AdaptiveEngine::from_encoded(encoded, params);
        let mut camera = Camera::fit(lo, hi, View::Iso, 320, 240, 45.0);
        camera.eye = camera.eye.map(|c| c * 0.6);
        engine.update(&camera);
        let lattice = *engine.lattice();
        let mut want = vec![0u8; lattice.padded_len()];
        for c in engine.selection.split_diamonds() {
            let level = lattice.level_of(c) as u8;
            for p in engine.diamond_points(c) {
                let w = &mut want[lattice.index(p)];
                *w = (*w).max(level);
            }
        }
        assert!(want.iter().filter(|&&l| l > 0).count() > 1000);
        let [nx, ny, nz] = lattice.padded.map(|n| n as u32);
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let p = [x, y, z];
                    assert_eq!(engine.display_level_at(p), want[lattice.index(p)], "{p:?}");
                }
            }
        }
    }
}
