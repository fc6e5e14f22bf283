//! Writing the mixing layer does not hold the volume: the peak heap growth
//! while writing 64×64×512 (2 MiB) is the same as for 64×64×8, measured with
//! a counting global allocator. (Its own test binary, so that no other test
//! allocates meanwhile.)

use tetralod::input::mixing::{mixing_value, working_set_bytes, write_mixing_raw};
use tetralod_tests::CountingAllocator;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

/// Peak heap bytes above the level at the start of a write of `dims`.
fn peak_growth(dims: [usize; 3]) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.raw");
    let peak = ALLOC.peak_growth(|| write_mixing_raw(&path, dims, |_, _| {}).unwrap());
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
