//! Zarr arrays: the metadata JSON (v2 `.zarray` or v3 `zarr.json`) and one
//! chunk from the fuzzer's bytes (a two-byte length, the JSON, the chunk).
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let [l0, l1, rest @ ..] = data else {
        return;
    };
    let len = (u16::from_le_bytes([*l0, *l1]) as usize).min(rest.len());
    let (json, chunk) = rest.split_at(len);
    let v3 = l1 & 0x80 != 0;
    let (meta, chunk_name) = if v3 {
        ("zarr.json", "c/0/0/0")
    } else {
        (".zarray", "0.0.0")
    };
    let p = common::file(Some("z.zarr"), meta, json);
    let dir = p.parent().expect("a folder").to_path_buf();
    let chunk_path = dir.join(chunk_name);
    std::fs::create_dir_all(chunk_path.parent().expect("a folder")).expect("a chunk folder");
    std::fs::write(&chunk_path, chunk).expect("a scratch file");
    common::read_both(&dir);
});
