//! Flight paths: interpolation passes through every keyframe, is smooth
//! between them, the JSON form round-trips and bad paths are refused, and
//! the orbit path keeps the whole volume box in view.

use tetralod::camera::flight_path::{orthonormal_up, FlightPath, Keyframe};
use tetralod::camera::Camera;
use tetralod::image::raycast::Pinhole;
use tetralod_tests::Rng;

fn random_path(rng: &mut Rng, n: usize) -> FlightPath {
    let mut time = 0.0;
    FlightPath {
        keyframes: (0..n)
            .map(|_| {
                time += 0.2 + 2.0 * rng.uniform();
                Keyframe {
                    time,
                    eye: [0, 1, 2].map(|_| 10.0 * rng.uniform() - 5.0),
                    target: [0, 1, 2].map(|_| rng.uniform() - 0.5),
                    up: [rng.uniform() - 0.5, rng.uniform() - 0.5, 1.0],
                    fovy_deg: 30.0 + 30.0 * rng.uniform(),
                }
            })
            .collect(),
    }
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

#[test]
fn interpolation_passes_through_every_keyframe() {
    let mut rng = Rng::new(21);
    for n in [1, 2, 3, 7] {
        let path = random_path(&mut rng, n);
        path.validate().unwrap();
        for k in &path.keyframes {
            let c = path.camera_at(k.time, 64, 48);
            assert!(close(c.eye, k.eye, 1e-9) && close(c.target, k.target, 1e-9));
            assert!((c.fovy_deg - k.fovy_deg).abs() < 1e-9);
            let want_up = orthonormal_up(k.up, k.eye, k.target).unwrap();
            assert!(close(c.up, want_up, 1e-9), "{:?} vs {want_up:?}", c.up);
            assert_eq!((c.width, c.height), (64, 48));
            c.validate().unwrap();
        }
    }
}

#[test]
fn interpolation_is_smooth_and_the_up_vector_orthonormal() {
    let mut rng = Rng::new(5);
    let path = random_path(&mut rng, 6);
    let (t0, t1) = (path.keyframes[0].time, path.keyframes[5].time);
    let h = 1e-5;
    let velocity = |t: f64| {
        let (a, b) = (
            path.camera_at(t - h, 8, 8).eye,
            path.camera_at(t + h, 8, 8).eye,
        );
        [0, 1, 2].map(|k| (b[k] - a[k]) / (2.0 * h))
    };
    // Continuous velocity across interior keyframes (C1), and matching the
    // Catmull–Rom tangent: the time-weighted mean of the neighbouring slopes.
    for i in 1..5 {
        let ks = &path.keyframes;
        let t = ks[i].time;
        let left = velocity(t - 10.0 * h);
        let right = velocity(t + 10.0 * h);
        assert!(close(
            left,
            right,
            1e-2 * (1.0 + left.iter().map(|x| x.abs()).fold(0.0, f64::max))
        ));
        let (h0, h1) = (t - ks[i - 1].time, ks[i + 1].time - t);
        let want: [f64; 3] = std::array::from_fn(|k| {
            let before = (ks[i].eye[k] - ks[i - 1].eye[k]) / h0;
            let after = (ks[i + 1].eye[k] - ks[i].eye[k]) / h1;
            (before * h1 + after * h0) / (h0 + h1)
        });
        assert!(close(
            velocity(t + 2.0 * h),
            want,
            1e-3 * (1.0 + want.iter().map(|x| x.abs()).fold(0.0, f64::max))
        ));
    }
    let mut t = t0;
    while t < t1 {
        let c = path.camera_at(t, 8, 8);
        let f: [f64; 3] = std::array::from_fn(|k| c.target[k] - c.eye[k]);
        let dot: f64 = (0..3).map(|k| f[k] * c.up[k]).sum();
        let len: f64 = c.up.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!(dot.abs() < 1e-9 && (len - 1.0).abs() < 1e-12);
        // fovy is linear in time between keyframes.
        let i = path.keyframes.iter().rposition(|k| k.time <= t).unwrap();
        let (a, b) = (path.keyframes[i], path.keyframes[(i + 1).min(5)]);
        if b.time > a.time {
            let s = (t - a.time) / (b.time - a.time);
            assert!((c.fovy_deg - (a.fovy_deg + s * (b.fovy_deg - a.fovy_deg))).abs() < 1e-9);
        }
        t += 0.037;
    }
    // Outside the span the ends hold.
    assert_eq!(path.camera_at(t0 - 5.0, 8, 8), path.camera_at(t0, 8, 8));
}

#[test]
fn sampling_json_and_bad_paths() {
    let mut rng = Rng::new(9);
    let mut path = random_path(&mut rng, 3);
    let t0 = path.keyframes[0].time;
    for k in &mut path.keyframes {
        k.time -= t0;
    }
    path.keyframes[1].time = 0.5;
    path.keyframes[2].time = 1.0;
    let frames = path.sample(30.0, 16, 9).unwrap();
    assert_eq!(frames.len(), 31);
    assert_eq!(frames[15].1, path.camera_at(0.5, 16, 9));
    assert!((frames[30].0 - 1.0).abs() < 1e-12);
    let back = FlightPath::from_json(&path.to_json()).unwrap();
    assert_eq!(back, path);
    // fovy_deg is optional.
    let minimal =
        r#"{"keyframes": [{"time": 0, "eye": [0, -5, 0], "target": [0, 0, 0], "up": [0, 0, 1]}]}"#;
    assert_eq!(
        FlightPath::from_json(minimal).unwrap().keyframes[0].fovy_deg,
        45.0
    );
    for (bad, needle) in [
        (r#"{"keyframes": []}"#, "no keyframes"),
        (
            r#"{"keyframes": [{"time": 1, "eye": [0,-5,0], "target": [0,0,0], "up": [0,0,1]},
                           {"time": 1, "eye": [0,-4,0], "target": [0,0,0], "up": [0,0,1]}]}"#,
            "not after",
        ),
        (
            r#"{"keyframes": [{"time": 0, "eye": [0,0,5], "target": [0,0,0], "up": [0,0,1]}]}"#,
            "parallel",
        ),
        (r#"{"frames": 3}"#, "JSON"),
    ] {
        let err = FlightPath::from_json(bad).unwrap_err().to_string();
        assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    }
    // Valid keyframes whose path runs the eye through the target: the
    // sampling names the frame and its time.
    let through = FlightPath::from_json(
        r#"{"keyframes": [{"time": 0, "eye": [-10,0,0], "target": [0,0,0], "up": [0,0,1]},
                          {"time": 1, "eye": [10,0,0], "target": [0,0,0], "up": [0,0,1]}]}"#,
    )
    .unwrap();
    let err = through.sample(10.0, 16, 9).unwrap_err().to_string();
    for needle in ["frame 5 ", "t = 0.5", "eye and target coincide"] {
        assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("p.json");
    std::fs::write(&file, r#"{"keyframes": 3}"#).unwrap();
    let err = FlightPath::load(&file).unwrap_err().to_string();
    assert!(err.contains("p.json"), "{err}");
}

#[test]
fn the_orbit_keeps_the_volume_box_in_view() {
    for (lo, hi) in [
        ([0.0; 3], [196.0, 232.0, 188.0]),
        ([-1.0, -2.0, 0.5], [3.0, 0.0, 9.0]),
    ] {
        let frames = 48;
        for (w, h) in [(320u32, 180u32), (180, 320), (1920, 1080)] {
            let path = FlightPath::orbit(lo, hi, frames, 30.0, (w, h), 45.0);
            let sampled = path.sample(30.0, w, h).unwrap();
            assert_eq!(sampled.len(), frames);
            for (f, (_, cam)) in sampled.iter().enumerate() {
                let want = Camera::orbit(lo, hi, f, frames, w, h, 45.0);
                assert!(close(cam.eye, want.eye, 1e-9) && close(cam.target, want.target, 1e-9));
                let pin = Pinhole::new(cam);
                for corner in 0..8 {
                    let p = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { hi[k] } else { lo[k] });
                    let [x, y] = pin.project(p).expect("corner in front of the eye");
                    assert!(
                        (0.0..=w as f64).contains(&x) && (0.0..=h as f64).contains(&y),
                        "frame {f} ({w}×{h}): corner {p:?} at ({x:.1}, {y:.1})"
                    );
                }
            }
        }
    }
}
