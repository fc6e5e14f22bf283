//! Timing of the in-place lifting transform (`lifting::encode` /
//! `lifting::decode`) on a 256³ Marschner–Lobb volume and on random
//! 197×233×189 data. Prints the median (and minimum) of 5 runs and voxels
//! per second of the median (original voxels; padded voxels in brackets).
//! Then the fused transform against the per-step reference
//! (`lifting::reference`) on random 256³ data, interleaved, 7 runs each.
//!
//! Run: `cargo bench -p tetralod-benches --bench lifting`.

use std::time::Instant;
use tetralod::input::rng::SplitMix64;
use tetralod::wavelet::lattice::{pad, Lattice};
use tetralod::wavelet::lifting::{self, reference};
use tetralod::{SampleType, Volume};

const RUNS: usize = 5;
/// Runs of each transform in the comparison with the per-step reference.
const REFERENCE_RUNS: usize = 7;

/// The Marschner–Lobb test signal on `[-1, 1]³` (`f_M = 6`, `α = 0.25`).
fn marschner_lobb(n: usize) -> Volume {
    let s = 2.0 / (n - 1) as f64;
    Volume::from_fn([n, n, n], SampleType::F32, |x, y, z| {
        let (x, y, z) = (x as f64 * s - 1.0, y as f64 * s - 1.0, z as f64 * s - 1.0);
        let (fm, alpha) = (6.0, 0.25);
        let pi = std::f64::consts::PI;
        let r = (x * x + y * y).sqrt();
        let rho = (2.0 * pi * fm * (pi * r / 2.0).cos()).cos();
        ((1.0 - (pi * z / 2.0).sin() + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha))) as f32
    })
    .expect("valid dims")
}

/// Random samples in `[0, 255)` from a SplitMix64 hash of the index.
fn random(dims: [usize; 3]) -> Volume {
    Volume::from_fn(dims, SampleType::F32, |x, y, z| {
        let mut h = (x + dims[0] * (y + dims[1] * z)) as u64 ^ 0x9E37_79B9_7F4A_7C15;
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
        ((h >> 40) as f64 / (1u64 << 24) as f64 * 255.0) as f32
    })
    .expect("valid dims")
}

/// The median and the minimum of `t`.
fn median_min(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (t[t.len() / 2], t[0])
}

fn time(input: &[f32], f: impl Fn(&mut [f32])) -> ((f64, f64), Vec<f32>) {
    let mut times = Vec::new();
    let mut out = Vec::new();
    for _ in 0..RUNS {
        let mut data = input.to_vec();
        let t = Instant::now();
        f(&mut data);
        times.push(t.elapsed().as_secs_f64());
        out = data;
    }
    (median_min(times), out)
}

fn bench(name: &str, volume: &Volume, octaves: u32) {
    let lattice = Lattice::new(volume.dims, octaves).expect("valid lattice");
    let padded = pad(&lattice, &volume.data);
    let voxels = volume.len() as f64;
    let ((te, te_min), coeffs) = time(&padded, |d| lifting::encode(&lattice, d));
    let ((td, td_min), back) = time(&coeffs, |d| lifting::decode(&lattice, d));
    let err = back
        .iter()
        .zip(&padded)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let [px, py, pz] = lattice.padded;
    println!(
        "{name} K={octaves} padded {px}x{py}x{pz}:\n  encode {:.1} ms (min {:.1}), {:.1} Mvox/s [{:.1}]\n  \
         decode {:.1} ms (min {:.1}), {:.1} Mvox/s [{:.1}]\n  round trip max error {err:.2e}",
        te * 1e3,
        te_min * 1e3,
        voxels / te / 1e6,
        lattice.padded_len() as f64 / te / 1e6,
        td * 1e3,
        td_min * 1e3,
        voxels / td / 1e6,
        lattice.padded_len() as f64 / td / 1e6,
    );
}

/// Uniform samples in `[-128, 128)` on the whole padded lattice from the
/// project's generator (seeded).
fn uniform_padded(lattice: &Lattice, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed);
    (0..lattice.padded_len())
        .map(|_| ((rng.next_u64() >> 40) as f64 / (1u64 << 24) as f64 * 256.0 - 128.0) as f32)
        .collect()
}

/// The per-step reference (`lifting::reference`) against the fused
/// wavefront on random 256³ data (`K = 3`), the four transforms interleaved
/// in one process so machine load hits them alike: median and minimum of
/// `REFERENCE_RUNS` runs each.
fn against_reference() {
    let lattice = Lattice::new([256, 256, 256], 3).expect("valid lattice");
    let input = uniform_padded(&lattice, 1);
    let mut coeffs = input.clone();
    lifting::encode(&lattice, &mut coeffs);
    type Transform = fn(&Lattice, &mut [f32]);
    let runs: [(&str, Transform, &[f32]); 4] = [
        ("per-step encode", reference::encode, &input),
        ("fused encode", lifting::encode, &input),
        ("per-step decode", reference::decode, &coeffs),
        ("fused decode", lifting::decode, &coeffs),
    ];
    let mut times = vec![Vec::new(); runs.len()];
    let mut data = input.clone();
    for _ in 0..REFERENCE_RUNS {
        for (i, (_, f, from)) in runs.iter().enumerate() {
            data.copy_from_slice(from);
            let t = Instant::now();
            f(&lattice, &mut data);
            times[i].push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!(
        "per-step reference against fused, random 256^3 K=3, {REFERENCE_RUNS} interleaved runs:"
    );
    for ((name, _, _), t) in runs.iter().zip(times) {
        let (median, min) = median_min(t);
        println!("  {name}: median {median:.1} ms, min {min:.1} ms");
    }
}

fn main() {
    println!(
        "lifting benchmark: median of {RUNS} runs, {} rayon threads",
        rayon::current_num_threads()
    );
    bench("marschner-lobb 256^3", &marschner_lobb(256), 3);
    bench("random 197x233x189", &random([197, 233, 189]), 3);
    against_reference();
}
