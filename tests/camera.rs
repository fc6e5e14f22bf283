//! Cameras: fitted views and orbits keep the whole box in view; the
//! frustum test and the projected error behave as their formulas say.

use glam::DVec3;
use tetralod::camera::{Camera, View};

fn corners(lo: [f64; 3], hi: [f64; 3]) -> Vec<DVec3> {
    (0..8)
        .map(|c| {
            DVec3::new(
                if c & 1 == 1 { hi[0] } else { lo[0] },
                if c & 2 == 2 { hi[1] } else { lo[1] },
                if c & 4 == 4 { hi[2] } else { lo[2] },
            )
        })
        .collect()
}

#[test]
fn fitted_views_and_orbits_see_every_corner_of_the_box() {
    let (lo, hi) = ([-98.0, -134.0, -72.0], [98.0, 98.0, 116.0]);
    for view in [View::Front, View::Side, View::Top, View::Iso] {
        let cam = Camera::fit(lo, hi, view, 1920, 1080, 45.0);
        cam.validate().unwrap();
        let v = cam.view_params();
        for c in corners(lo, hi) {
            assert!(v.sphere_visible(c, 0.0), "{view:?} misses corner {c:?}");
        }
    }
    for f in 0..24 {
        let cam = Camera::orbit(lo, hi, f, 24, 1280, 720, 40.0);
        cam.validate().unwrap();
        let v = cam.view_params();
        for c in corners(lo, hi) {
            assert!(
                v.sphere_visible(c, 0.0),
                "orbit frame {f} misses corner {c:?}"
            );
        }
    }
    // Frames go round: the first and the middle eye are on opposite sides.
    let a = DVec3::from(Camera::orbit(lo, hi, 0, 24, 1280, 720, 40.0).eye);
    let b = DVec3::from(Camera::orbit(lo, hi, 12, 24, 1280, 720, 40.0).eye);
    let centre = (DVec3::from(lo) + DVec3::from(hi)) / 2.0;
    assert!((a - centre).truncate().dot((b - centre).truncate()) < 0.0);
}

#[test]
fn frustum_and_projected_error_follow_their_formulas() {
    let cam = Camera {
        eye: [0.0, 0.0, 0.0],
        target: [0.0, 10.0, 0.0],
        up: [0.0, 0.0, 1.0],
        fovy_deg: 90.0,
        width: 1000,
        height: 500,
    };
    let v = cam.view_params();
    // λ_px = height / (2 tan(fovy/2)) = 250.
    assert!((v.lambda_px - 250.0).abs() < 1e-9);
    // A length 1 at distance 10 (sphere of radius 0) is 25 px.
    assert!((v.projected(1.0, DVec3::new(0.0, 10.0, 0.0), 0.0) - 25.0).abs() < 1e-9);
    assert_eq!(
        v.projected(1.0, DVec3::new(0.0, 1.0, 0.0), 2.0),
        f64::INFINITY
    );
    assert!(v.sphere_visible(DVec3::new(0.0, 10.0, 0.0), 0.1));
    assert!(
        !v.sphere_visible(DVec3::new(0.0, -10.0, 0.0), 1.0),
        "behind the eye"
    );
    // Vertical half-angle 45°: z = 9.9 at y = 10 is in, z = 10.5 is out.
    assert!(v.sphere_visible(DVec3::new(0.0, 10.0, 9.9), 0.0));
    assert!(!v.sphere_visible(DVec3::new(0.0, 10.0, 10.5), 0.0));
    // Horizontal half-angle atan(2): x = 19.9 in, x = 20.5 out.
    assert!(v.sphere_visible(DVec3::new(19.9, 10.0, 0.0), 0.0));
    assert!(!v.sphere_visible(DVec3::new(20.5, 10.0, 0.0), 0.0));
    let bad = Camera {
        up: [0.0, 1.0, 0.0],
        ..cam
    };
    assert!(bad.validate().is_err());
}

#[test]
fn cameras_beyond_the_coordinate_limit_are_refused() {
    let ok = Camera {
        eye: [10.0, -30.0, 20.0],
        target: [8.0, 8.0, 8.0],
        up: [0.0, 0.0, 1.0],
        fovy_deg: 45.0,
        width: 64,
        height: 48,
    };
    ok.validate().unwrap();
    for far in [1e308, -1e308, 1e16] {
        for which in 0..2 {
            let mut c = ok;
            if which == 0 {
                c.eye[1] = far;
            } else {
                c.target[2] = far;
            }
            let m = c.validate().unwrap_err().to_string();
            assert!(
                m.contains("beyond") && m.contains(&format!("{far:e}")),
                "{m}"
            );
        }
    }
    // Far but inside the limit: a valid camera with a finite view matrix.
    let mut c = ok;
    c.eye = [1e15, -1e15, 1e15];
    c.validate().unwrap();
    assert!(c.view_matrix().is_finite());
}
