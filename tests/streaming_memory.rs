//! The streamed encoder's working set does not grow with the depth: the
//! peak heap growth while encoding a volume 8× deeper is at most 1.5× as
//! large (and well below one copy of the volume), measured with a counting
//! global allocator. (Its own test binary, so that no other test allocates
//! meanwhile.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use tetralod::streaming::{encode_to_store, VolumeSlices, DEFAULT_MEMORY_LIMIT};
use tetralod::{SampleType, Volume};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), SeqCst) + layout.size();
            PEAK.fetch_max(now, SeqCst);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), SeqCst);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// A field with structure at every scale, as u8.
fn volume(dims: [usize; 3]) -> Volume {
    Volume::from_fn(dims, SampleType::U8, |x, y, z| {
        let (x, y, z) = (x as f32, y as f32, z as f32);
        (127.0 + 60.0 * (0.21 * x).sin() * (0.13 * y + 0.05 * z).cos() + (x * y + z) % 7.0).round()
    })
    .unwrap()
}

/// Peak heap bytes above the level at the start of a streamed encode (the
/// input volume itself is allocated before).
fn peak_growth(v: &Volume) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.tlod");
    let base = CURRENT.load(SeqCst);
    PEAK.store(base, SeqCst);
    encode_to_store(
        &mut VolumeSlices::new(v),
        Some(3),
        &out,
        DEFAULT_MEMORY_LIMIT,
        &mut |_, _| {},
    )
    .unwrap();
    let peak = PEAK.load(SeqCst) - base;
    assert!(std::fs::metadata(&out).unwrap().len() > v.len() as u64);
    peak
}

#[test]
fn peak_memory_of_streamed_encoding_does_not_grow_with_depth() {
    let shallow_volume = volume([96, 80, 40]);
    let deep_volume = volume([96, 80, 320]);
    // Warm up: the rayon pool, thread-locals.
    peak_growth(&shallow_volume);
    let shallow = peak_growth(&shallow_volume);
    let deep = peak_growth(&deep_volume);
    eprintln!("peak heap growth: depth 40 {shallow} B, depth 320 {deep} B");
    assert!(
        deep as f64 <= 1.5 * shallow as f64,
        "peak heap growth {deep} B at depth 320 vs {shallow} B at depth 40"
    );
    // Far below the in-memory encoder (f32 coefficients alone are 4 B a
    // voxel).
    let voxels = deep_volume.len();
    assert!(deep < voxels, "peak {deep} B for {voxels} voxels");
}
