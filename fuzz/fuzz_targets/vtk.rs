//! Legacy VTK structured points, binary and ASCII: whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("k"), "v.vtk", data);
    common::read_both(&p);
});
