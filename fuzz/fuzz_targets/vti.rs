//! VTK XML images: ASCII, base64 and appended data, raw or compressed
//! blocks, whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("x"), "i.vti", data);
    common::read_both(&p);
});
