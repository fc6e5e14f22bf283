//! TIFF and BigTIFF files (pages as slices): whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("t"), "v.tif", data);
    common::read_both(&p);
});
