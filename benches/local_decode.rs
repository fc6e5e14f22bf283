//! Local decoding speed: `LocalDecoder::value` for 100k random queries on a
//! 128³ volume (K chosen automatically: 7, padded 129³).
//!
//! Run: `cargo bench -p tetralod-benches --bench local_decode`
//! (optional arguments: SIZE QUERIES).
//!
//! Query mixes (queries are generated before timing):
//! - `uniform-level`: level uniform in `0..=3K`, then a vertex uniform among
//!   the vertices of level ≤ that level;
//! - `uniform-vertex`: a vertex uniform over the padded grid, then a level
//!   uniform in `level(p)..=3K` (most vertices are fine, as in a mesh);
//! - `finest`: uniform vertex at level `3K` (the fully refined mesh).
//!
//! Each mix runs on one decoder whose cache fills over the run ("warm"), and
//! on a sample of isolated queries with the cache cleared before each one
//! ("cold": the cost and reads of a query that shares nothing). Times are
//! the best of three runs.

use std::time::Instant;

use tetralod::decode::local_decode::LocalDecoder;
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::wavelet::lattice::Lattice;
use tetralod::EncodedVolume;

/// Timings are the best of this many runs.
const REPEATS: usize = 3;

use tetralod::input::rng::SplitMix64 as Rng;

fn queries(mix: &str, rng: &mut Rng, lattice: &Lattice, n: usize) -> Vec<([u32; 3], u32)> {
    let finest = lattice.finest_level();
    (0..n)
        .map(|_| match mix {
            "uniform-level" => {
                let level = rng.below(finest as usize + 1) as u32;
                (rng.vertex_up_to(lattice, level), level)
            }
            "uniform-vertex" => {
                let p = rng.vertex(lattice);
                let lo = lattice.level_of(p);
                (p, lo + rng.below((finest - lo + 1) as usize) as u32)
            }
            _ => (rng.vertex(lattice), finest),
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let size: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(128);
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let volume = generate(Synthetic::MarschnerLobb, size);
    let t = Instant::now();
    let encoded = EncodedVolume::encode(&volume, None).expect("encodable");
    let encode_s = t.elapsed().as_secs_f64();
    let lattice = encoded.lattice;
    let finest = lattice.finest_level();
    let t = Instant::now();
    let full = encoded.approximation(finest);
    let full_s = t.elapsed().as_secs_f64();
    println!(
        "local_decode: {size}^3 marschner-lobb, K={}, padded {:?} ({} coefficients); \
         encode {:.3} s, full decode {:.3} s",
        lattice.octaves,
        lattice.padded,
        lattice.padded_len(),
        encode_s,
        full_s
    );
    let mut rng = Rng::new(42);
    for mix in ["uniform-level", "uniform-vertex", "finest"] {
        let qs = queries(mix, &mut rng, &lattice, n);
        // Warm: one decoder, cache shared by the whole run. Best of REPEATS
        // runs, each with a fresh decoder.
        let mut checksum = 0.0f64;
        let mut warm = f64::INFINITY;
        let mut decoder = LocalDecoder::new(&encoded);
        for _ in 0..REPEATS {
            decoder = LocalDecoder::new(&encoded);
            let t = Instant::now();
            for &(p, level) in &qs {
                checksum += decoder.value(p, level) as f64;
            }
            warm = warm.min(t.elapsed().as_secs_f64());
        }
        println!(
            "  {mix:>14} warm: {n} queries, {:8.1} ns/query, {:7.2} reads/query, \
             {} coefficients read ({:.1} % of the volume), {} cached values on {} vertices",
            warm * 1e9 / n as f64,
            decoder.coefficient_reads() as f64 / n as f64,
            decoder.coefficient_reads(),
            100.0 * decoder.coefficient_reads() as f64 / lattice.padded_len() as f64,
            decoder.cache_len(),
            decoder.cached_vertices(),
        );
        // Cold: isolated queries, the cache cleared before each one.
        let sample = &qs[..qs.len().min(10_000)];
        let mut cold = f64::INFINITY;
        let mut max_reads = 0;
        for _ in 0..REPEATS {
            decoder = LocalDecoder::new(&encoded);
            let mut last = 0;
            let t = Instant::now();
            for &(p, level) in sample {
                decoder.clear_cache();
                checksum += decoder.value(p, level) as f64;
                let reads = decoder.coefficient_reads();
                max_reads = max_reads.max(reads - last);
                last = reads;
            }
            cold = cold.min(t.elapsed().as_secs_f64());
        }
        println!(
            "  {mix:>14} cold: {} queries, {:8.1} ns/query, {:7.2} reads/query (max {max_reads})",
            sample.len(),
            cold * 1e9 / sample.len() as f64,
            decoder.coefficient_reads() as f64 / sample.len() as f64,
        );
        std::hint::black_box(checksum);
    }
    // Spot check against the full decode.
    let mut decoder = LocalDecoder::new(&encoded);
    let mut max_err = 0.0f32;
    for (p, level) in queries("finest", &mut rng, &lattice, 1000) {
        let err = (decoder.value(p, level) - full[lattice.index(p)]).abs();
        max_err = max_err.max(err);
    }
    println!("  check: max |local − full decode| over 1000 finest-level vertices = {max_err}");
    assert!(max_err <= 1e-4 * encoded.value_range.1.abs().max(1.0));
}
