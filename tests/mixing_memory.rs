//! Writing the mixing layer does not hold the volume: the peak heap growth
//! while writing 64×64×512 (2 MiB) is the same as for 64×64×8, measured with
//! a counting global allocator. (Its own test binary, so that no other test
//! allocates meanwhile.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use tetralod::mixing::{mixing_value, working_set_bytes, write_mixing_raw};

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

/// Peak heap bytes above the level at the start of a write of `dims`.
fn peak_growth(dims: [usize; 3]) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.raw");
    let base = CURRENT.load(SeqCst);
    PEAK.store(base, SeqCst);
    write_mixing_raw(&path, dims, |_, _| {}).unwrap();
    let peak = PEAK.load(SeqCst) - base;
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        (dims[0] * dims[1] * dims[2]) as u64
    );
    peak
}

#[test]
fn peak_memory_does_not_grow_with_depth() {
    // Warm up: noise tables, the rayon pool.
    mixing_value([0.5; 3]);
    peak_growth([64, 64, 4]);
    let shallow = peak_growth([64, 64, 8]);
    let deep = peak_growth([64, 64, 512]);
    let volume = 64 * 64 * 512;
    assert!(
        deep < shallow + 64 * 1024,
        "peak heap growth {deep} B for depth 512 vs {shallow} B for depth 8"
    );
    assert!(deep < volume, "peak {deep} B is a full volume ({volume} B)");
    assert!(deep <= working_set_bytes([64, 64, 512]), "peak {deep} B");
}
