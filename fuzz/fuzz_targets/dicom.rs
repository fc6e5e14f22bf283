//! DICOM files, alone and as a two-slice series (the bytes split in two
//! files): the series reader whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let Some((&how, rest)) = data.split_first() else {
        return;
    };
    let p = common::file(Some("d"), "a.dcm", rest);
    if how & 1 == 1 {
        // A second slice: the same file, its last bytes changed.
        let mut second = rest.to_vec();
        if let Some(b) = second.last_mut() {
            *b ^= how;
        }
        std::fs::write(common::scratch().join("d").join("b.dcm"), second).expect("a scratch file");
    }
    common::read_both(&p);
    common::read_both(p.parent().expect("a folder"));
});
