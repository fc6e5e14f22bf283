//! NumPy `.npy` arrays: whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("n"), "a.npy", data);
    common::read_both(&p);
});
