//! MRC and CCP4 maps, plain and gzipped: whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(Some("m"), "m.mrc", data);
    common::read_both(&p);
});
