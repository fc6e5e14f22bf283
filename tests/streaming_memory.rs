//! The streamed encoder's working set does not grow with the depth: the
//! peak heap growth while encoding a volume 8× deeper is at most 1.5× as
//! large (and well below one copy of the volume), also when the volume is
//! read page by page from a TIFF file or a slab of chunks at a time from a
//! Zarr array, measured with a counting global allocator. (Its own test binary, so that no other test allocates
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

/// Writes `v` (u8 samples) as a Zarr v2 array of zlib chunks of 32³.
fn write_zarr(v: &Volume, dir: &std::path::Path) {
    use std::io::Write;
    let [nx, ny, nz] = v.dims;
    let c = 32;
    std::fs::create_dir_all(dir).unwrap();
    let meta = serde_json::json!({"zarr_format": 2, "shape": [nz, ny, nx], "chunks": [c, c, c],
        "dtype": "|u1", "compressor": {"id": "zlib", "level": 1}, "fill_value": 0,
        "order": "C", "filters": null});
    std::fs::write(dir.join(".zarray"), meta.to_string()).unwrap();
    for kz in 0..nz.div_ceil(c) {
        for ky in 0..ny.div_ceil(c) {
            for kx in 0..nx.div_ceil(c) {
                let mut chunk = vec![0u8; c * c * c];
                for z in 0..c {
                    for y in 0..c {
                        for x in 0..c {
                            let (gx, gy, gz) = (kx * c + x, ky * c + y, kz * c + z);
                            if gx < nx && gy < ny && gz < nz {
                                chunk[(z * c + y) * c + x] = v.get(gx, gy, gz) as u8;
                            }
                        }
                    }
                }
                let mut e =
                    flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
                e.write_all(&chunk).unwrap();
                std::fs::write(dir.join(format!("{kz}.{ky}.{kx}")), e.finish().unwrap()).unwrap();
            }
        }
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
    let zarr = dir.path().join("deep.zarr");
    write_zarr(&deep_volume, &zarr);
    let shallow_zarr = dir.path().join("shallow.zarr");
    write_zarr(&shallow_volume, &shallow_zarr);
    drop(deep_volume);
    let mut pages = FileSlices::open(&path).unwrap().unwrap();
    let tiff = streamed_peak(&mut pages, voxels);
    eprintln!("peak heap growth: depth 320 from TIFF {tiff} B");
    assert!(
        tiff as f64 <= 1.5 * shallow as f64,
        "peak heap growth {tiff} B at depth 320 from TIFF vs {shallow} B at depth 40"
    );
    assert!(tiff < voxels, "peak {tiff} B for {voxels} voxels from TIFF");
    // A slab of chunks at a time from a Zarr array (chunks decoded on every
    // thread): 8× deeper, at most 1.5× the peak, as from memory.
    let mut slabs = FileSlices::open(&shallow_zarr).unwrap().unwrap();
    let shallow_from_zarr = streamed_peak(&mut slabs, shallow_volume.len());
    let mut slabs = FileSlices::open(&zarr).unwrap().unwrap();
    let peak = streamed_peak(&mut slabs, voxels);
    eprintln!("peak heap growth from Zarr: depth 40 {shallow_from_zarr} B, depth 320 {peak} B");
    assert!(
        peak as f64 <= 1.5 * shallow_from_zarr as f64,
        "peak heap growth {peak} B at depth 320 from Zarr vs {shallow_from_zarr} B at depth 40"
    );
    assert!(peak < voxels, "peak {peak} B for {voxels} voxels from Zarr");
}
