//! VTK XML parallel images: the `.pvti` header from the fuzzer's bytes,
//! beside two fixed pieces (2×2×2 and 3×2×2 UInt16 images, appended raw),
//! whole and streamed.
#![no_main]
mod common;

/// A piece of `nx`×2×2 UInt16 samples on the extent starting at x = `x0`.
fn piece(x0: i64, nx: usize) -> Vec<u8> {
    let extent = format!("{x0} {} 0 1 0 1", x0 + nx as i64 - 1);
    let samples: Vec<u8> = (0..nx * 4).flat_map(|v| (v as u16).to_le_bytes()).collect();
    let mut f = format!(
        "<VTKFile type=\"ImageData\" byte_order=\"LittleEndian\"><ImageData WholeExtent=\"{extent}\">\
         <Piece Extent=\"{extent}\"><PointData><DataArray type=\"UInt16\" Name=\"v\" \
         format=\"appended\" offset=\"0\"/></PointData></Piece></ImageData>\
         <AppendedData encoding=\"raw\">_"
    )
    .into_bytes();
    f.extend_from_slice(&(samples.len() as u32).to_le_bytes());
    f.extend_from_slice(&samples);
    f.extend_from_slice(b"</AppendedData></VTKFile>");
    f
}

libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("p"), "i.pvti", data);
    std::fs::write(p.with_file_name("a.vti"), piece(0, 2)).expect("a scratch file");
    std::fs::write(p.with_file_name("b.vti"), piece(1, 3)).expect("a scratch file");
    common::read_both(&p);
});
