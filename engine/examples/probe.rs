//! Timing probe for uniform extraction (development aid).
use tetralod::*;
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(256);
    let vol = synthetic::generate(synthetic::Synthetic::MarschnerLobb, n);
    let enc = EncodedVolume::encode(&vol, Some(3)).unwrap();
    let c = enc.approximation(enc.lattice.finest_level());
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let (m, s) = uniform::extract_from_values(&enc, &c, enc.lattice.finest_level(), 0.5);
        println!(
            "ML {n}: {} tris {} verts active {} in {:?}",
            m.triangle_count(),
            m.vertex_count(),
            s.active_cells,
            t.elapsed()
        );
    }
}
