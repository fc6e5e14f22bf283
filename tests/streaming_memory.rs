//! The streamed encoder's working set does not grow with the depth: the
//! peak heap growth while encoding a volume 8× deeper is at most 1.5× as
//! large (and well below one copy of the volume), also when the volume is
//! read page by page from a TIFF file, measured with a counting global
//! allocator. (Its own test binary, so that no other test allocates
//! meanwhile.)

use tetralod::store::streaming::{
    encode_to_store, FileSlices, SliceSource, VolumeSlices, DEFAULT_MEMORY_LIMIT,
};
use tetralod::{SampleType, Volume};
use tetralod_tests::CountingAllocator;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

/// A field with structure at every scale, as u8.
fn volume(dims: [usize; 3]) -> Volume {
    Volume::from_fn(dims, SampleType::U8, |x, y, z| {
        let (x, y, z) = (x as f32, y as f32, z as f32);
        (127.0 + 60.0 * (0.21 * x).sin() * (0.13 * y + 0.05 * z).cos() + (x * y + z) % 7.0).round()
    })
    .unwrap()
}

/// Peak heap bytes above the level at the start of a streamed encode (the
/// input volume itself is allocated before).
fn peak_growth(v: &Volume) -> usize {
    streamed_peak(&mut VolumeSlices::new(v), v.len())
}

fn streamed_peak(source: &mut dyn SliceSource, voxels: usize) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.tlod");
    let peak = ALLOC.peak_growth(|| {
        encode_to_store(source, Some(3), &out, DEFAULT_MEMORY_LIMIT, &mut |_, _| {}).unwrap();
    });
    assert!(std::fs::metadata(&out).unwrap().len() > voxels as u64);
    peak
}

/// Writes `v` (u8 samples) as a multi-page LZW TIFF.
fn write_tiff(v: &Volume, path: &std::path::Path) {
    use tiff::encoder::{colortype::Gray8, Compression, TiffEncoder};
    let mut enc = TiffEncoder::new(std::fs::File::create(path).unwrap())
        .unwrap()
        .with_compression(Compression::Lzw);
    let [nx, ny, _] = v.dims;
    for page in v.data.chunks(nx * ny) {
        let bytes: Vec<u8> = page.iter().map(|&s| s as u8).collect();
        enc.write_image::<Gray8>(nx as u32, ny as u32, &bytes)
            .unwrap();
    }
}

#[test]
fn peak_memory_of_streamed_encoding_does_not_grow_with_depth() {
    let shallow_volume = volume([96, 80, 40]);
    let deep_volume = volume([96, 80, 320]);
    // Warm up: the rayon pool, thread-locals.
    peak_growth(&shallow_volume);
    let shallow = peak_growth(&shallow_volume);
    let deep = peak_growth(&deep_volume);
    eprintln!("peak heap growth: depth 40 {shallow} B, depth 320 {deep} B");
    assert!(
        deep as f64 <= 1.5 * shallow as f64,
        "peak heap growth {deep} B at depth 320 vs {shallow} B at depth 40"
    );
    // Far below the in-memory encoder (f32 coefficients alone are 4 B a
    // voxel).
    let voxels = deep_volume.len();
    assert!(deep < voxels, "peak {deep} B for {voxels} voxels");
    // Read page by page from a TIFF file: the same bounds.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("deep.tif");
    write_tiff(&deep_volume, &path);
    drop(deep_volume);
    let mut pages = FileSlices::open(&path).unwrap().unwrap();
    let tiff = streamed_peak(&mut pages, voxels);
    eprintln!("peak heap growth: depth 320 from TIFF {tiff} B");
    assert!(
        tiff as f64 <= 1.5 * shallow as f64,
        "peak heap growth {tiff} B at depth 320 from TIFF vs {shallow} B at depth 40"
    );
    assert!(tiff < voxels, "peak {tiff} B for {voxels} voxels from TIFF");
}
