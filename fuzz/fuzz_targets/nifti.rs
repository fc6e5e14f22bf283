//! NIfTI-1 and NIfTI-2 files, plain and gzip-compressed (the bytes as the
//! .nii.gz file), and header/image pairs (the first 540 bytes the header,
//! the rest the image): whole and streamed.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let Some((&how, rest)) = data.split_first() else {
        return;
    };
    let gz = if how & 1 == 0 { "" } else { ".gz" };
    let p = if how & 2 == 0 {
        common::file(Some("n"), &format!("v.nii{gz}"), rest)
    } else {
        let (header, image) = rest.split_at(rest.len().min(540));
        let p = common::file(Some("n"), &format!("v.hdr{gz}"), header);
        std::fs::write(p.with_file_name(format!("v.img{gz}")), image).expect("a scratch file");
        p
    };
    common::read_both(&p);
});
