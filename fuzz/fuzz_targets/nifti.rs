//! NIfTI-1 files, plain and gzip-compressed (the bytes as the .nii.gz
//! file): whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let Some((&how, rest)) = data.split_first() else {
        return;
    };
    let name = if how & 1 == 0 { "v.nii" } else { "v.nii.gz" };
    let p = common::file(Some("n"), name, rest);
    common::read_both(&p);
});
