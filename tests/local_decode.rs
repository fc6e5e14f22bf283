//! Local decoding (DESIGN §4) against the full decode
//! (`EncodedVolume::approximation`) and the reference vectors in
//! tests/data/lifting_17x9x13_K3.json.

use std::cell::Cell;

use hashbrown::HashSet;
use tetralod::decode::local_decode::{CoefficientSource, LocalDecoder};
use tetralod::wavelet::lattice::Lattice;
use tetralod::{EncodedVolume, SampleType, Volume};
use tetralod_tests::{padded_points, reference_input, reference_vectors, Rng};

/// Random volumes: odd, even and prime dims, with and without padding, and
/// pads wider than the data (repeated reflection).
const CASES: &[([usize; 3], u32)] = &[
    ([17, 9, 13], 3),
    ([23, 18, 11], 2),
    ([33, 33, 33], 4),
    ([10, 7, 5], 1),
    ([13, 11, 7], 3),
    ([3, 5, 2], 3),
    ([41, 37, 29], 5),
];

fn random_volume(dims: [usize; 3], k: u32, seed: u64) -> EncodedVolume {
    let mut rng = Rng::new(seed);
    let data: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|_| rng.uniform() as f32 * 255.0)
        .collect();
    let volume = Volume::new(dims, SampleType::F32, data).unwrap();
    EncodedVolume::encode(&volume, Some(k)).unwrap()
}

fn all_vertices(lattice: &Lattice) -> Vec<[u32; 3]> {
    padded_points(lattice).collect()
}

fn random_vertex(rng: &mut Rng, lattice: &Lattice) -> [u32; 3] {
    rng.vertex(lattice)
}

fn random_vertex_up_to(rng: &mut Rng, lattice: &Lattice, level: u32) -> [u32; 3] {
    rng.vertex_up_to(lattice, level)
}

fn assert_close(got: f32, want: f32, what: &str) {
    let tol = 1e-4 * want.abs().max(1.0);
    assert!(
        (got - want).abs() <= tol,
        "{what}: local {got}, full decode {want}"
    );
}

#[test]
fn equals_the_full_decode_at_every_level() {
    for (case, &(dims, k)) in CASES.iter().enumerate() {
        let encoded = random_volume(dims, k, 100 + case as u64);
        let lattice = encoded.lattice;
        let small = lattice.padded_len() <= 40_000;
        let mut rng = Rng::new(case as u64);
        let mut max_err = 0.0f32;
        for level in 0..=lattice.finest_level() {
            let full = encoded.approximation(level);
            let mut decoder = LocalDecoder::new(&encoded);
            let vertices: Vec<[u32; 3]> = if small {
                all_vertices(&lattice)
                    .into_iter()
                    .filter(|&p| lattice.level_of(p) <= level)
                    .collect()
            } else {
                (0..3000)
                    .map(|_| random_vertex_up_to(&mut rng, &lattice, level))
                    .collect()
            };
            assert!(!vertices.is_empty());
            for p in vertices {
                let got = decoder.value(p, level);
                let want = full[lattice.index(p)];
                max_err = max_err.max((got - want).abs());
                assert_close(got, want, &format!("{dims:?} K={k} A_{level}({p:?})"));
            }
        }
        println!("{dims:?} K={k}: max abs difference to the full decode {max_err}");
        // Same arithmetic in the same order as the lifting code.
        assert!(max_err <= 1e-3, "{dims:?}: max error {max_err}");
    }
}

#[test]
fn mixed_levels_in_random_order_share_one_cache() {
    for (case, &(dims, k)) in CASES.iter().enumerate() {
        let encoded = random_volume(dims, k, 200 + case as u64);
        let lattice = encoded.lattice;
        let full: Vec<Vec<f32>> = (0..=lattice.finest_level())
            .map(|l| encoded.approximation(l))
            .collect();
        let mut decoder = LocalDecoder::new(&encoded);
        let mut rng = Rng::new(300 + case as u64);
        for _ in 0..20_000 {
            let p = random_vertex(&mut rng, &lattice);
            let lo = lattice.level_of(p);
            let level = lo + rng.below((lattice.finest_level() - lo + 1) as usize) as u32;
            let got = decoder.value(p, level);
            let want = full[level as usize][lattice.index(p)];
            assert_close(got, want, &format!("{dims:?} K={k} A_{level}({p:?})"));
        }
        // Coarse requests after fine ones reuse the chains.
        for _ in 0..2_000 {
            let level = rng.below(lattice.finest_level() as usize + 1) as u32;
            let p = random_vertex_up_to(&mut rng, &lattice, level);
            let got = decoder.value(p, level);
            assert_close(
                got,
                full[level as usize][lattice.index(p)],
                &format!("{dims:?} K={k} A_{level}({p:?})"),
            );
        }
        assert!(decoder.cache_len() > 0);
        assert!(decoder.cache_len() >= decoder.cached_vertices());
    }
}

#[test]
fn matches_the_reference_vectors() {
    let r = reference_vectors();
    let dims = [17usize, 9, 13];
    let volume = Volume::new(dims, SampleType::F32, reference_input(dims)).unwrap();
    let encoded = EncodedVolume::encode(&volume, Some(3)).unwrap();
    let lattice = encoded.lattice;
    assert_eq!(lattice.padded, [17, 9, 17]);
    let levels = r["approximation_at_level"].as_object().unwrap();
    for level in [1u32, 4, 8] {
        let want = levels[&level.to_string()].as_array().unwrap();
        assert_eq!(want.len(), lattice.padded_len());
        let mut decoder = LocalDecoder::new(&encoded);
        let mut checked = 0;
        for p in all_vertices(&lattice) {
            let w = want[lattice.index(p)].as_f64();
            if lattice.level_of(p) > level {
                assert!(
                    w.is_none(),
                    "reference has A_{level} at level-{} {p:?}",
                    lattice.level_of(p)
                );
                continue;
            }
            let w = w.unwrap();
            let got = decoder.value(p, level) as f64;
            assert!(
                (got - w).abs() < 2e-5,
                "A_{level}({p:?}) = {got}, reference {w}"
            );
            checked += 1;
        }
        assert_eq!(
            checked,
            (0..=level).map(|l| lattice.vertex_count(l)).sum::<usize>()
        );
    }
}

#[test]
fn a_deep_query_reads_few_coefficients() {
    let encoded = random_volume([65, 65, 65], 6, 7);
    let lattice = encoded.lattice;
    let finest = lattice.finest_level();
    let budget = lattice.padded_len() as u64 / 50; // 2 %
    let mut rng = Rng::new(8);
    let mut worst = 0;
    // Every kind of vertex, at full resolution: coarsest, each octave.
    let mut probes: Vec<[u32; 3]> = vec![[0, 0, 0], [32, 32, 32], [64, 64, 64], [31, 33, 35]];
    probes.extend((0..200).map(|_| random_vertex(&mut rng, &lattice)));
    let full = encoded.approximation(finest);
    for p in probes {
        let mut decoder = LocalDecoder::new(&encoded);
        let got = decoder.value(p, finest);
        assert_close(got, full[lattice.index(p)], &format!("A_{finest}({p:?})"));
        let reads = decoder.coefficient_reads();
        assert!(reads > 0);
        assert!(
            reads < budget,
            "A_{finest}({p:?}) read {reads} coefficients, more than 2 % of {}",
            lattice.padded_len()
        );
        assert_eq!(reads as usize, decoder.cached_coefficients());
        worst = worst.max(reads);
    }
    println!(
        "worst single full-resolution query on 65^3 K=6: {worst} reads ({:.2} % of {})",
        100.0 * worst as f64 / lattice.padded_len() as f64,
        lattice.padded_len()
    );
}

#[test]
fn reads_grow_with_the_queries_and_never_repeat() {
    let encoded = random_volume([33, 33, 33], 4, 9);
    let lattice = encoded.lattice;
    let mut decoder = LocalDecoder::new(&encoded);
    let mut last = 0;
    // Far-apart vertices: every new query needs new coefficients.
    for p in [
        [1u32, 1, 1],
        [31, 31, 31],
        [1, 31, 15],
        [31, 1, 17],
        [17, 15, 1],
    ] {
        decoder.value(p, lattice.finest_level());
        let reads = decoder.coefficient_reads();
        assert!(reads > last, "query {p:?} read nothing new");
        last = reads;
    }
    // A repeated query reads nothing.
    decoder.value([1, 1, 1], lattice.finest_level());
    assert_eq!(decoder.coefficient_reads(), last);
    // Every vertex at full resolution: each coefficient read exactly once.
    for p in all_vertices(&lattice) {
        decoder.value(p, lattice.finest_level());
        assert!(decoder.coefficient_reads() >= last);
        last = decoder.coefficient_reads();
    }
    assert_eq!(last as usize, lattice.padded_len());
}

/// A source that counts and records the reads it serves.
struct Recording<'a> {
    inner: &'a EncodedVolume,
    calls: Cell<u64>,
    seen: std::cell::RefCell<HashSet<[u32; 3]>>,
    repeated: Cell<u64>,
}

impl CoefficientSource for Recording<'_> {
    fn lattice(&self) -> &Lattice {
        &self.inner.lattice
    }

    fn coefficient(&self, p: [u32; 3]) -> f32 {
        self.calls.set(self.calls.get() + 1);
        if !self.seen.borrow_mut().insert(p) {
            self.repeated.set(self.repeated.get() + 1);
        }
        self.inner.coefficients[self.inner.lattice.index(p)]
    }
}

#[test]
fn the_read_count_is_the_number_of_source_reads() {
    let encoded = random_volume([23, 18, 11], 2, 10);
    let lattice = encoded.lattice;
    let source = Recording {
        inner: &encoded,
        calls: Cell::new(0),
        seen: Default::default(),
        repeated: Cell::new(0),
    };
    let mut decoder = LocalDecoder::new(source);
    // The in-memory decoder (bit marks instead of a value cache) must agree
    // on values and on the count.
    let mut in_memory = LocalDecoder::new(&encoded);
    let full: Vec<Vec<f32>> = (0..=lattice.finest_level())
        .map(|l| encoded.approximation(l))
        .collect();
    let mut rng = Rng::new(11);
    for _ in 0..5000 {
        let p = random_vertex(&mut rng, &lattice);
        let lo = lattice.level_of(p);
        let level = lo + rng.below((lattice.finest_level() - lo + 1) as usize) as u32;
        let got = decoder.value(p, level);
        assert_eq!(got.to_bits(), in_memory.value(p, level).to_bits());
        assert_close(
            got,
            full[level as usize][lattice.index(p)],
            &format!("A_{level}({p:?})"),
        );
        assert_eq!(decoder.coefficient_reads(), decoder.source().calls.get());
        assert_eq!(decoder.coefficient_reads(), in_memory.coefficient_reads());
    }
    assert_eq!(
        decoder.source().repeated.get(),
        0,
        "a coefficient was read twice"
    );
    assert_eq!(
        decoder.coefficient_reads() as usize,
        decoder.source().seen.borrow().len()
    );
    assert_eq!(
        decoder.cached_coefficients(),
        in_memory.cached_coefficients()
    );
    assert_eq!(decoder.cache_len(), in_memory.cache_len());
    // After a clear the source is asked again, once per coefficient.
    decoder.clear_cache();
    let before = decoder.source().calls.get();
    decoder.value([1, 1, 1], lattice.finest_level());
    decoder.value([1, 1, 1], lattice.finest_level());
    let again = decoder.source().calls.get() - before;
    assert!(again > 0);
    assert_eq!(decoder.coefficient_reads(), decoder.source().calls.get());
    assert_eq!(again as usize, decoder.cached_coefficients());
}

#[test]
fn clear_cache_keeps_the_results() {
    let encoded = random_volume([17, 9, 13], 3, 12);
    let lattice = encoded.lattice;
    let mut decoder = LocalDecoder::new(&encoded);
    let mut rng = Rng::new(13);
    let queries: Vec<([u32; 3], u32)> = (0..3000)
        .map(|_| {
            let p = random_vertex(&mut rng, &lattice);
            let lo = lattice.level_of(p);
            (
                p,
                lo + rng.below((lattice.finest_level() - lo + 1) as usize) as u32,
            )
        })
        .collect();
    let first: Vec<f32> = queries.iter().map(|&(p, l)| decoder.value(p, l)).collect();
    let reads = decoder.coefficient_reads();
    assert!(decoder.cache_len() > 0);
    decoder.clear_cache();
    assert_eq!(decoder.cache_len(), 0);
    assert_eq!(decoder.cached_vertices(), 0);
    assert_eq!(decoder.cached_coefficients(), 0);
    assert_eq!(
        decoder.coefficient_reads(),
        reads,
        "clearing keeps the count"
    );
    // Reverse order, and clear again half way.
    for (i, (&(p, l), &v)) in queries.iter().zip(&first).enumerate().rev() {
        if i == queries.len() / 2 {
            decoder.clear_cache();
        }
        assert_eq!(decoder.value(p, l).to_bits(), v.to_bits(), "A_{l}({p:?})");
    }
    assert!(
        decoder.coefficient_reads() > reads,
        "re-reads after a clear count"
    );
}

#[test]
#[should_panic(expected = "has level 9, so A_8 of it is undefined")]
fn a_level_below_the_vertex_level_panics() {
    let encoded = random_volume([17, 9, 13], 3, 14);
    let mut decoder = LocalDecoder::new(&encoded);
    decoder.value([1, 2, 2], 8);
}

#[test]
#[should_panic(expected = "exceeds the finest level 3K = 9")]
fn a_level_above_the_finest_panics() {
    let encoded = random_volume([17, 9, 13], 3, 15);
    let mut decoder = LocalDecoder::new(&encoded);
    decoder.value([0, 0, 0], 10);
}

#[test]
#[should_panic(expected = "lies outside the padded grid 17x9x17")]
fn a_vertex_outside_the_grid_panics() {
    let encoded = random_volume([17, 9, 13], 3, 16);
    let mut decoder = LocalDecoder::new(&encoded);
    decoder.value([0, 9, 0], 9);
}
