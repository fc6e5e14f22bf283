//! Stores: opening (header, chunk index), reading every level with the
//! diamond metadata, and one chunk at a time; errors are answers, panics
//! findings.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(None, "s.tlod", data);
    let Ok(reader) = tetralod::StoreReader::open(&p) else {
        return;
    };
    let finest = reader.header().finest_level();
    let _ = reader.read_levels(finest);
    let _ = tetralod::store::read_store_with_meta(&p);
});
