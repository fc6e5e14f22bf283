//! Development probe: where EncodedVolume::encode spends its time.
use std::time::Instant;
use tetralod::*;
fn main() {
    let vol = synthetic::generate(synthetic::Synthetic::MarschnerLobb, 256);
    let lattice = lattice::Lattice::new(vol.dims, 3).unwrap();
    for _ in 0..3 {
        let t = Instant::now();
        let mut c = lattice::pad(&lattice, &vol.data);
        let t1 = t.elapsed();
        let r = vol.value_range();
        let t2 = t.elapsed();
        lifting::encode(&lattice, &mut c);
        let t3 = t.elapsed();
        println!(
            "pad {:?} range {:?} lift {:?} {:?}",
            t1,
            t2 - t1,
            t3 - t2,
            r.0
        );
    }
}
