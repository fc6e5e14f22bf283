//! Viewer scripts: parsed, then every camera action replayed on the
//! viewer's controls from a fitted view; the camera must stay valid.
#![no_main]
use tetralod::camera::controls::CameraController;
use tetralod::camera::script::{Action, Step};
use tetralod::camera::{Camera, View};
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(steps) = tetralod::camera::script::parse(text, "s.json") else {
        return;
    };
    let fit = Camera::fit([0.0; 3], [10.0, 20.0, 30.0], View::Iso, 640, 480, 45.0);
    let mut c = CameraController::from_camera(&fit, 18.7);
    for step in steps {
        let Step::Act(a) = step else { continue };
        match a {
            Action::Iso(v) => assert!(v.is_finite()),
            Action::Tau(t) => assert!(t.is_finite() && t >= 0.0),
            _ => c.act(&a),
        }
        let cam = c.camera(640, 480);
        assert!(cam.validate().is_ok(), "{:?} after {a:?}: {cam:?}", c.mode);
        assert!(cam.view_matrix().is_finite());
    }
});
