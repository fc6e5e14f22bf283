//! MetaImage headers with attached data (`.mha`, raw or zlib), and `.mhd`
//! headers naming a data file beside them: whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    // The first byte picks attached (.mha) or detached (.mhd + d.raw, the
    // rest split at its half).
    let Some((&how, rest)) = data.split_first() else {
        return;
    };
    if how & 1 == 0 {
        let p = common::file(Some("m"), "v.mha", rest);
        common::read_both(&p);
    } else {
        let (header, raw) = rest.split_at(rest.len() / 2);
        common::file(Some("m"), "d.raw", raw);
        let p = common::scratch().join("m").join("v.mhd");
        std::fs::write(&p, header).expect("a scratch file");
        common::read_both(&p);
    }
});
