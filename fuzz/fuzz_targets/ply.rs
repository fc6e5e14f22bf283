//! PLY meshes (ascii and binary), read back as a mesh.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(None, "m.ply", data);
    if let Ok(m) = tetralod::mesh::ply::read_ply(&p) {
        let n = m.positions.len() as u32;
        assert!(m.triangles.iter().flatten().all(|&i| i < n));
    }
});
