//! Shared helpers of the integration tests.

use std::path::PathBuf;

/// A fixture under tests/data.
pub fn data_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

/// The project's deterministic generator (SplitMix64).
pub use tetralod::input::rng::SplitMix64 as Rng;

/// Checks that a set of tetrahedra (padded coordinates) is a conforming
/// mesh of the padded box: every interior face shared by exactly two
/// tetrahedra, box faces by one, no vertex at the midpoint of an edge, and
/// the volumes add up to the box. Returns a description of the first
/// violation.
pub fn check_conforming(tets: &[[[u32; 3]; 4]], padded: [usize; 3]) -> Result<(), String> {
    use hashbrown::{HashMap, HashSet};
    let vertices: HashSet<[u32; 3]> = tets.iter().flatten().copied().collect();
    let mut faces: HashMap<[[u32; 3]; 3], usize> = HashMap::new();
    let mut volume6 = 0i64;
    for t in tets {
        let d = |j: usize| -> [i64; 3] { std::array::from_fn(|i| t[j][i] as i64 - t[0][i] as i64) };
        let (a, b, c) = (d(1), d(2), d(3));
        volume6 += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]))
            .abs();
        for skip in 0..4 {
            let mut f: Vec<[u32; 3]> = (0..4).filter(|&i| i != skip).map(|i| t[i]).collect();
            f.sort();
            *faces.entry([f[0], f[1], f[2]]).or_default() += 1;
        }
        for a in 0..4 {
            for b in a + 1..4 {
                let s: [u32; 3] = std::array::from_fn(|i| t[a][i] + t[b][i]);
                if s.iter().all(|c| c % 2 == 0) && vertices.contains(&s.map(|c| c / 2)) {
                    return Err(format!(
                        "hanging vertex {:?} on edge of {t:?}",
                        s.map(|c| c / 2)
                    ));
                }
            }
        }
    }
    for (f, n) in faces {
        let on_box = (0..3).any(|i| {
            let c = f[0][i];
            (c == 0 || c as usize == padded[i] - 1) && f.iter().all(|p| p[i] == c)
        });
        let want = if on_box { 1 } else { 2 };
        if n != want {
            return Err(format!("face {f:?} shared by {n} tetrahedra"));
        }
    }
    let box6 = 6 * (0..3).map(|i| (padded[i] - 1) as i64).product::<i64>();
    if volume6 != box6 {
        return Err(format!("volumes add to {volume6}/6, box is {box6}/6"));
    }
    Ok(())
}

/// A random camera around (or inside) the box `[lo, hi]`: eye at 0.2–3 box
/// radii from the centre, looking near the centre.
pub fn random_camera(rng: &mut Rng, lo: [f64; 3], hi: [f64; 3]) -> tetralod::camera::Camera {
    let centre: [f64; 3] = std::array::from_fn(|i| (lo[i] + hi[i]) / 2.0);
    let size: [f64; 3] = std::array::from_fn(|i| hi[i] - lo[i]);
    let radius = (size.iter().map(|h| h * h).sum::<f64>()).sqrt() / 2.0;
    let dir = loop {
        let d = [0, 1, 2].map(|_| 2.0 * rng.uniform() - 1.0);
        let l = (d.iter().map(|x| x * x).sum::<f64>()).sqrt();
        if l > 0.1 && l <= 1.0 {
            break d.map(|x| x / l);
        }
    };
    let dist = radius * (0.2 + 2.8 * rng.uniform());
    let eye = [0, 1, 2].map(|i| centre[i] + dir[i] * dist);
    let target = [0, 1, 2].map(|i| centre[i] + (rng.uniform() - 0.5) * 0.3 * size[i]);
    let up = if dir[2].abs() > 0.9 {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    tetralod::camera::Camera {
        eye,
        target,
        up,
        fovy_deg: 30.0 + 40.0 * rng.uniform(),
        width: 640 + rng.below(1280) as u32,
        height: 480 + rng.below(600) as u32,
    }
}

/// Small lattices with several root cubes and dims that need padding, used
/// by the brute-force bintree tests.
pub fn test_lattices() -> Vec<tetralod::wavelet::lattice::Lattice> {
    use tetralod::wavelet::lattice::Lattice;
    vec![
        Lattice::new([9, 9, 9], 2).unwrap(),   // 2×2×2 roots
        Lattice::new([17, 9, 13], 3).unwrap(), // 2×1×2 roots
        Lattice::new([13, 5, 9], 2).unwrap(),  // 3×1×2 roots
        Lattice::new([4, 3, 6], 1).unwrap(),   // 2×1×3 roots, K = 1
    ]
}

/// Every padded grid point, x fastest.
pub fn padded_points(
    l: &tetralod::wavelet::lattice::Lattice,
) -> impl Iterator<Item = [u32; 3]> + '_ {
    let [px, py, pz] = l.padded;
    (0..pz).flat_map(move |z| {
        (0..py).flat_map(move |y| (0..px).map(move |x| [x as u32, y as u32, z as u32]))
    })
}

/// The tetrahedra of the uniform level-`level` mesh of the padded box.
pub fn uniform_tets(l: &tetralod::wavelet::lattice::Lattice, level: u32) -> Vec<[[u32; 3]; 4]> {
    let mut out = Vec::new();
    tetralod::diamond::tetrahedra::for_each_padded_tet(l, level, |t| out.push(t));
    out
}

/// The independent reference values of tests/data/lifting_17x9x13_K3.json.
pub fn reference_vectors() -> serde_json::Value {
    let text = std::fs::read_to_string(data_path("lifting_17x9x13_K3.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The reference input `sin(0.7x + 0.3y) + cos(0.5z) + 0.01·x·y·z` (the
/// reference file's dims are 17×9×13), x fastest.
pub fn reference_input(dims: [usize; 3]) -> Vec<f32> {
    let mut out = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let (x, y, z) = (x as f64, y as f64, z as f64);
                let v = (0.7 * x + 0.3 * y).sin() + (0.5 * z).cos() + 0.01 * x * y * z;
                out.push(v as f32);
            }
        }
    }
    out
}

/// A global allocator that counts the bytes in use and their peak, for the
/// tests that bound a working set. A test binary installs it with
/// `#[global_allocator] static ALLOC: CountingAllocator = CountingAllocator::new();`
/// (its own binary, so no other test allocates meanwhile).
pub struct CountingAllocator {
    current: std::sync::atomic::AtomicUsize,
    peak: std::sync::atomic::AtomicUsize,
}

impl CountingAllocator {
    pub const fn new() -> Self {
        CountingAllocator {
            current: std::sync::atomic::AtomicUsize::new(0),
            peak: std::sync::atomic::AtomicUsize::new(0),
        }
    }

    /// Peak heap growth (bytes) while `f` runs, above the level before it.
    pub fn peak_growth(&self, f: impl FnOnce()) -> usize {
        use std::sync::atomic::Ordering::SeqCst;
        let base = self.current.load(SeqCst);
        self.peak.store(base, SeqCst);
        f();
        self.peak.load(SeqCst).saturating_sub(base)
    }
}

impl Default for CountingAllocator {
    fn default() -> Self {
        Self::new()
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator, which
// upholds the GlobalAlloc contract; the counters are plain atomics that do
// not allocate, so no re-entrancy arises.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        use std::sync::atomic::Ordering::SeqCst;
        // SAFETY: the caller's layout contract is passed on as is.
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() {
            let now = self.current.fetch_add(layout.size(), SeqCst) + layout.size();
            self.peak.fetch_max(now, SeqCst);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: `ptr` came from `alloc` above with this `layout`.
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        self.current
            .fetch_sub(layout.size(), std::sync::atomic::Ordering::SeqCst);
    }
}

/// The largest angle (radians) between the normals of `a`'s vertices and
/// those of `b`'s vertices at the same position (rounded to `quantum`);
/// panics when a position of `a` is not one of `b`'s.
pub fn max_normal_angle(a: &tetralod::Mesh, b: &tetralod::Mesh, quantum: f32) -> f64 {
    let key = |p: &[f32; 3]| p.map(|c| (f64::from(c) / f64::from(quantum)).round() as i64);
    let by_position: std::collections::HashMap<[i64; 3], [f32; 3]> = b
        .positions
        .iter()
        .zip(&b.normals)
        .map(|(p, n)| (key(p), *n))
        .collect();
    a.positions
        .iter()
        .zip(&a.normals)
        .map(|(p, n)| {
            let m = by_position
                .get(&key(p))
                .unwrap_or_else(|| panic!("no vertex at {p:?}"));
            let dot: f64 = (0..3).map(|i| f64::from(n[i]) * f64::from(m[i])).sum();
            dot.clamp(-1.0, 1.0).acos()
        })
        .fold(0.0, f64::max)
}

/// Cuts the store at `path` after level `level`, as an interrupted
/// download leaves it (finer chunks gone); the new length.
pub fn cut_store_after(path: &std::path::Path, level: u32) -> u64 {
    let end = tetralod::StoreReader::open(path)
        .unwrap()
        .header()
        .prefix_len(level);
    std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .unwrap()
        .set_len(end)
        .unwrap();
    end
}
