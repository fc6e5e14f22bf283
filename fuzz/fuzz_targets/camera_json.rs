//! Camera JSON files, loaded and validated; a valid camera must then give
//! its projection without panicking.
#![no_main]
mod common;
libfuzzer_sys::fuzz_target!(init: common::init(), |data: &[u8]| {
    let p = common::file(None, "c.json", data);
    if let Ok(cam) = tetralod::Camera::load(&p) {
        assert!(cam.view_matrix().is_finite(), "{cam:?}");
        let _ = cam.view_params();
    }
});
