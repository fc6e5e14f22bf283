//! The synthetic fields: names and sizes, layout, and each field's shape
//! against its formula.

use tetralod::input::synthetic::{self, Synthetic};
use tetralod::{Error, SampleType, Volume};

#[test]
fn synthetic_parse() {
    assert_eq!(Synthetic::parse("sphere").unwrap(), (Synthetic::Sphere, 64));
    assert_eq!(
        Synthetic::parse("torus:96").unwrap(),
        (Synthetic::Torus, 96)
    );
    assert_eq!(
        Synthetic::parse("marschner-lobb:41").unwrap(),
        (Synthetic::MarschnerLobb, 41)
    );
    assert_eq!(Synthetic::parse("gaussian").unwrap().0, Synthetic::Gaussian);
    assert_eq!(
        Synthetic::parse("noise:16").unwrap(),
        (Synthetic::Noise, 16)
    );
    for bad in [
        "cube",
        "sphere:",
        "sphere:x",
        "sphere:1",
        "torus:-3",
        "",
        "sphere:2097152",
    ] {
        let e = Synthetic::parse(bad).unwrap_err();
        assert!(matches!(e, Error::Invalid(_)), "{bad:?}: {e:?}");
    }
    let e = Synthetic::parse("cube:32").unwrap_err();
    assert!(e.to_string().contains("cube"), "{e}");
    assert!(e.to_string().contains("marschner-lobb"), "{e}");
}

#[test]
fn synthetic_volumes_have_the_documented_layout() {
    for kind in Synthetic::ALL {
        let v: Volume = synthetic::generate(kind, 12);
        assert_eq!(v.dims, [12, 12, 12], "{kind}");
        assert_eq!(v.sample_type, SampleType::F32);
        assert_eq!(v.spacing, [1.0; 3]);
        assert_eq!(v.origin, [0.0; 3]);
        assert!(v.data.iter().all(|x| x.is_finite()), "{kind}");
    }
}

#[test]
fn sphere_radius() {
    let size = 65;
    let iso = 0.5;
    let v = synthetic::generate(Synthetic::Sphere, size);
    let r = synthetic::sphere_radius_voxels(size, iso);
    assert_eq!(r, 16.0);
    let c = (size - 1) / 2; // 32
    assert!(v.get(c, c, c) > iso as f32);
    // Along +x and -z the field crosses iso between r−1 and r+1 voxels out.
    let r = r as usize;
    assert!(v.get(c + r - 1, c, c) > iso as f32);
    assert!(v.get(c + r + 1, c, c) < iso as f32);
    assert!(v.get(c, c, c - r + 1) > iso as f32);
    assert!(v.get(c, c, c - r - 1) < iso as f32);
    // And at exactly r voxels it is the iso value.
    assert!((v.get(c, c + r, c) - iso as f32).abs() < 1e-6);

    // An even size has its centre between samples.
    let size = 40;
    let v = synthetic::generate(Synthetic::Sphere, size);
    let r = synthetic::sphere_radius_voxels(size, 0.25); // 14.625
    let centre = (size as f64 - 1.0) / 2.0; // 19.5
    let inside = (centre + r - 0.5) as usize;
    let outside = (centre + r + 0.5).ceil() as usize;
    assert!(v.get(inside, 20, 20) > 0.25 && v.get(outside, 19, 19) < 0.25);
}

#[test]
fn torus_shape() {
    let size = 101;
    let v = synthetic::generate(Synthetic::Torus, size);
    let c = 50;
    // The centre is outside (negative), the core circle at u = 0.55 inside.
    assert!(v.get(c, c, c) < 0.0);
    let core = (c as f64 + 0.55 * 50.0) as usize; // 77.5 → 77
    assert!(v.get(core, c, c) > 0.2);
    // The tube spans u ∈ [0.3, 0.8] on the x axis.
    assert!(v.get(c + 14, c, c) < 0.0 && v.get(c + 16, c, c) > 0.0);
    assert!(v.get(c + 39, c, c) > 0.0 && v.get(c + 41, c, c) < 0.0);
}

#[test]
fn marschner_lobb_range_and_values() {
    let v = synthetic::generate(Synthetic::MarschnerLobb, 41);
    let (lo, hi) = v.value_range();
    assert!(lo >= 0.0 && hi <= 1.0, "{lo}..{hi}");
    // Nearly the full range is reached.
    assert!(lo < 0.05 && hi > 0.95, "{lo}..{hi}");
    // At the origin: ρ_r(0) = cos(12π) = 1, so ρ = (1 + 2α)/(2(1+α)) = 0.6.
    assert!((v.get(20, 20, 20) - 0.6).abs() < 1e-6);
    // At u = (0, 0, 1): (1 − 1 + 0.5)/2.5 = 0.2.
    assert!((v.get(20, 20, 40) - 0.2).abs() < 1e-6);
}

#[test]
fn gaussian_values() {
    let v = synthetic::generate(Synthetic::Gaussian, 21);
    assert!((v.get(10, 10, 10) - 1.0).abs() < 1e-7);
    // u = (0.3, 0, 0) is one sigma out: exp(−1/2).
    assert!((v.get(13, 10, 10) - (-0.5f32).exp()).abs() < 1e-6);
}

#[test]
fn noise_is_deterministic_and_in_range() {
    let a = synthetic::generate(Synthetic::Noise, 33);
    let b = synthetic::generate(Synthetic::Noise, 33);
    assert_eq!(a.data, b.data);
    let (lo, hi) = a.value_range();
    assert!(lo >= 0.0 && hi <= 1.0, "{lo}..{hi}");
    assert!(hi - lo > 0.2, "noise is nearly constant: {lo}..{hi}");
    // The field is defined on normalised coordinates: sample 16 of 33 and
    // sample 32 of 65 are the same point.
    let c = synthetic::generate(Synthetic::Noise, 65);
    assert!((a.get(16, 8, 4) - c.get(32, 16, 8)).abs() < 1e-6);
}
