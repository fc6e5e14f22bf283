//! Opening a store for refinement from disk allocates far less than the
//! dense per-vertex state the in-memory engine holds, measured with a
//! counting global allocator. (Its own test binary, so that no other test
//! allocates meanwhile.) The first frame's growth is printed: it is the
//! frame's working set (decoder caches, surface, mesh), not the store.

use tetralod::adaptive::AdaptiveEngine;
use tetralod::camera::{Camera, View};
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::selection::SelectionParams;
use tetralod::EncodedVolume;
use tetralod_tests::CountingAllocator;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

#[test]
fn opening_allocates_a_fraction_of_the_dense_state() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("g.tlod");
    let encoded = EncodedVolume::encode(&generate(Synthetic::MarschnerLobb, 129), None).unwrap();
    let padded = encoded.lattice.padded_len();
    tetralod::store::write_store(&path, &encoded, &DiamondMeta::compute(&encoded)).unwrap();
    let (lo, hi) = encoded.world_box();
    drop(encoded);
    let params = SelectionParams {
        iso: Synthetic::MarschnerLobb.default_iso(),
        tau: 4.0,
        budget: None,
    };
    let cache = 1 << 20;
    // Warm up: the rayon pool, thread-locals.
    AdaptiveEngine::open(&path, params, cache).unwrap();
    let mut engine = None;
    let open =
        ALLOC.peak_growth(|| engine = Some(AdaptiveEngine::open(&path, params, cache).unwrap()));
    let mut engine = engine.unwrap();
    // What the in-memory engine holds per padded vertex: the coefficient
    // (4 B), the metadata (5 B), the display level (1 B) and the shown value
    // (8 B).
    let dense = 18 * padded;
    eprintln!("open: {open} B; dense in-memory state {dense} B for {padded} vertices");
    assert!(open * 50 < dense, "opening allocated {open} B");
    let cam = Camera::fit(lo, hi, View::Iso, 640, 480, 45.0);
    let frame = ALLOC.peak_growth(|| {
        let (_, s) = engine.try_update(&cam).unwrap();
        eprintln!("{} triangles", s.triangles);
        assert!(s.triangles > 1000);
    });
    eprintln!("first frame: {frame} B");
}
