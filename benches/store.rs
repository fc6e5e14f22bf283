//! Store write and read times on an MNI-sized volume (197×233×189, u16
//! samples of a smooth field): encoding, the diamond metadata,
//! `write_store`, a plain `fs::read` of the file, `read_header`,
//! `read_store`, `read_store_with_meta` and `read_prefix` to level 6, one
//! run each, in a temporary directory that is removed afterwards.
//!
//! Run: `cargo bench -p tetralod-benches --bench store`.

use std::time::Instant;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::store::{read_header, read_prefix, read_store, read_store_with_meta};
use tetralod::{EncodedVolume, SampleType, Volume};

/// A smooth field with structure on every axis (the store tests' field).
fn field(x: usize, y: usize, z: usize) -> f32 {
    let (x, y, z) = (x as f32, y as f32, z as f32);
    (0.37 * x).sin() * 40.0 + (0.21 * y + 0.05 * z).cos() * 25.0 + 0.3 * x * y / (1.0 + z)
}

/// The u16 volume of [`field`] with odd spacing and origin, encoded.
fn encoded(dims: [usize; 3], octaves: Option<u32>) -> EncodedVolume {
    let mut v = Volume::from_fn(dims, SampleType::U16, field).expect("valid dims");
    v.spacing = [0.7, 1.0 / 3.0, 2.5e-3];
    v.origin = [-12.345678901234567, 0.1, 1e10];
    EncodedVolume::encode(&v, octaves).expect("encodable volume")
}

/// The bit patterns of `v`, for exact comparison.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn main() {
    let dir = std::env::temp_dir().join(format!("tetralod-bench-store-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let t = Instant::now();
    let enc = encoded([197, 233, 189], None);
    println!("encode {:?}", t.elapsed());
    let path = dir.join("mni.tlod");
    let t = Instant::now();
    let meta = DiamondMeta::compute(&enc);
    println!("metadata {:?}", t.elapsed());
    let t = Instant::now();
    let s = tetralod::store::write_store(&path, &enc, &meta).expect("write store");
    println!(
        "write {:?} ({} bytes, header {})",
        t.elapsed(),
        s.bytes,
        s.header_bytes
    );
    let t = Instant::now();
    let raw = std::fs::read(&path).expect("read store file");
    println!("fs::read {:?} ({} bytes)", t.elapsed(), raw.len());
    let t = Instant::now();
    read_header(&path).expect("read header");
    println!("read_header {:?}", t.elapsed());
    let t = Instant::now();
    let back = read_store(&path).expect("read store");
    println!("read {:?}", t.elapsed());
    assert_eq!(bits(&back.coefficients), bits(&enc.coefficients));
    let t = Instant::now();
    let (_, meta) = read_store_with_meta(&path).expect("read store with metadata");
    println!("read with metadata {:?}", t.elapsed());
    assert_eq!(meta.len(), enc.lattice.padded_len());
    let t = Instant::now();
    read_prefix(&path, 6).expect("read prefix");
    println!("read prefix 6 {:?}", t.elapsed());
    std::fs::remove_dir_all(&dir).ok();
}
