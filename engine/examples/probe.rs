//! Timing probe for uniform extraction (development aid): prints CPU
//! seconds of the extraction alone, which other load on the machine does
//! not inflate as much as wall time.
use tetralod::*;
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(256);
    let iso: f32 = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.5);
    let vol = synthetic::generate(synthetic::Synthetic::MarschnerLobb, n);
    let enc = EncodedVolume::encode(&vol, Some(3)).unwrap();
    let c = enc.approximation(enc.lattice.finest_level());
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let c0 = cpu();
        let (m, s) = uniform::extract_from_values(&enc, &c, enc.lattice.finest_level(), iso);
        println!(
            "ML {n}: {} tris {} verts active {} in {:?} cpu {:.3}",
            m.triangle_count(),
            m.vertex_count(),
            s.active_cells,
            t.elapsed(),
            cpu() - c0
        );
    }
}
