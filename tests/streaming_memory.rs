//! The streamed encoder's working set does not grow with the depth: the
//! peak heap growth while encoding a volume 8× deeper is at most 1.5× as
//! large (and well below one copy of the volume), also when the volume is
//! read page by page from a TIFF file, a slab of chunks at a time from a
//! Zarr array or a file at a time from a DICOM series, measured with a
//! counting global allocator. (Its own test binary, so that no other test
//! allocates meanwhile.)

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

/// One DICOM element in explicit VR little endian.
fn dicom_element(out: &mut Vec<u8>, (group, elem): (u16, u16), vr: &str, value: &[u8]) {
    let mut value = value.to_vec();
    if value.len() % 2 == 1 {
        value.push(if vr == "UI" || vr == "OB" { 0 } else { b' ' });
    }
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(vr.as_bytes());
    if matches!(vr, "OB" | "OW") {
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(value.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&(value.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(&value);
}

/// Writes `v` (u8 samples) as a DICOM series, one explicit VR little
/// endian file of 8-bit samples a slice, 1.5 apart along z, named in
/// reverse slice order.
fn write_dicom(v: &Volume, dir: &std::path::Path) {
    let [nx, ny, nz] = v.dims;
    std::fs::create_dir_all(dir).unwrap();
    for (z, page) in v.data.chunks(nx * ny).enumerate() {
        let mut out = vec![0u8; 128];
        out.extend_from_slice(b"DICM");
        let mut meta = Vec::new();
        dicom_element(&mut meta, (0x0002, 0x0001), "OB", &[0, 1]);
        dicom_element(
            &mut meta,
            (0x0002, 0x0002),
            "UI",
            b"1.2.840.10008.5.1.4.1.1.2",
        );
        dicom_element(
            &mut meta,
            (0x0002, 0x0003),
            "UI",
            format!("1.2.3.{z}").as_bytes(),
        );
        dicom_element(&mut meta, (0x0002, 0x0010), "UI", b"1.2.840.10008.1.2.1");
        dicom_element(
            &mut out,
            (0x0002, 0x0000),
            "UL",
            &(meta.len() as u32).to_le_bytes(),
        );
        out.extend_from_slice(&meta);
        let mut e = |tag, vr, value: &[u8]| dicom_element(&mut out, tag, vr, value);
        e((0x0020, 0x000E), "UI", b"1.2.3.4");
        e((0x0020, 0x0013), "IS", (z + 1).to_string().as_bytes());
        e(
            (0x0020, 0x0032),
            "DS",
            format!("0\\0\\{}", 1.5 * z as f64).as_bytes(),
        );
        e((0x0020, 0x0037), "DS", b"1\\0\\0\\0\\1\\0");
        e((0x0028, 0x0002), "US", &1u16.to_le_bytes());
        e((0x0028, 0x0004), "CS", b"MONOCHROME2");
        e((0x0028, 0x0010), "US", &(ny as u16).to_le_bytes());
        e((0x0028, 0x0011), "US", &(nx as u16).to_le_bytes());
        e((0x0028, 0x0030), "DS", b"1\\1");
        e((0x0028, 0x0100), "US", &8u16.to_le_bytes());
        e((0x0028, 0x0101), "US", &8u16.to_le_bytes());
        e((0x0028, 0x0102), "US", &7u16.to_le_bytes());
        e((0x0028, 0x0103), "US", &0u16.to_le_bytes());
        let pixels: Vec<u8> = page.iter().map(|&s| s as u8).collect();
        e((0x7FE0, 0x0010), "OB", &pixels);
        std::fs::write(dir.join(format!("IM{:04}", nz - z)), out).unwrap();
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
    let dicom = dir.path().join("deep_dicom");
    write_dicom(&deep_volume, &dicom);
    let shallow_dicom = dir.path().join("shallow_dicom");
    write_dicom(&shallow_volume, &shallow_dicom);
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
    // A file at a time from a DICOM series (the headers of every slice are
    // read before the encode starts): 8× deeper, at most 1.5× the peak.
    let mut files = FileSlices::open(&shallow_dicom).unwrap().unwrap();
    let shallow_from_dicom = streamed_peak(&mut files, shallow_volume.len());
    let mut files = FileSlices::open(&dicom).unwrap().unwrap();
    let peak = streamed_peak(&mut files, voxels);
    eprintln!("peak heap growth from DICOM: depth 40 {shallow_from_dicom} B, depth 320 {peak} B");
    assert!(
        peak as f64 <= 1.5 * shallow_from_dicom as f64,
        "peak heap growth {peak} B at depth 320 from DICOM vs {shallow_from_dicom} B at depth 40"
    );
    assert!(
        peak < voxels,
        "peak {peak} B for {voxels} voxels from DICOM"
    );
}
