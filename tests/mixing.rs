//! The streamed mixing layer: deterministic, the right size, both fluids and
//! a mixing zone between them, an interface near mid-depth, and the same
//! shape at any resolution.

use tetralod::input::mixing::{mixing_value, write_mixing_raw};
use tetralod::input::raw::{read_raw, RawSpec};
use tetralod::SampleType;

fn write(dims: [usize; 3]) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.raw");
    let mut calls = Vec::new();
    write_mixing_raw(&path, dims, |done, total| calls.push((done, total))).unwrap();
    assert_eq!(
        calls,
        (1..=dims[2]).map(|z| (z, dims[2])).collect::<Vec<_>>()
    );
    std::fs::read(&path).unwrap()
}

#[test]
fn deterministic_and_exactly_sized() {
    let dims = [33, 17, 25];
    let a = write(dims);
    let b = write(dims);
    assert_eq!(a.len(), 33 * 17 * 25);
    assert!(a == b, "two writes differ");
    // x fastest, then y, then z, and equal to the pure function.
    for (i, j, k) in [(0, 0, 0), (32, 16, 24), (5, 9, 12), (17, 3, 11)] {
        let u = [i as f64 / 32.0, j as f64 / 16.0, k as f64 / 24.0];
        assert_eq!(a[i + 33 * (j + 17 * k)], mixing_value(u), "at {i},{j},{k}");
    }
}

#[test]
fn both_fluids_a_mixing_zone_and_an_interface_at_mid_depth() {
    let dims = [48, 40, 64];
    let v = write(dims);
    let [nx, ny, nz] = dims;
    assert_eq!(*v.iter().min().unwrap(), 0);
    assert_eq!(*v.iter().max().unwrap(), 255);
    let between = v.iter().filter(|&&s| s > 0 && s < 255).count();
    let frac = between as f64 / v.len() as f64;
    assert!((0.02..0.5).contains(&frac), "mixing zone fraction {frac}");
    // Heavy fluid at the bottom slice, light at the top, everywhere.
    assert!(v[..nx * ny].iter().all(|&s| s == 255));
    assert!(v[nx * ny * (nz - 1)..].iter().all(|&s| s == 0));
    // Interface height per column: the heavy (≥ 128) fraction of the depth.
    let mut mean = 0.0;
    for y in 0..ny {
        for x in 0..nx {
            let heavy = (0..nz).filter(|&z| v[x + nx * (y + ny * z)] >= 128).count();
            mean += heavy as f64 / nz as f64;
        }
    }
    mean /= (nx * ny) as f64;
    assert!((mean - 0.5).abs() < 0.06, "mean interface height {mean}");
    // The interface is not flat: column heights vary.
    let h = |x: usize, y: usize| (0..nz).filter(|&z| v[x + nx * (y + ny * z)] >= 128).count();
    let heights: Vec<usize> = (0..ny)
        .flat_map(|y| (0..nx).map(move |x| (x, y)))
        .map(|(x, y)| h(x, y))
        .collect();
    let spread = heights.iter().max().unwrap() - heights.iter().min().unwrap();
    assert!(spread >= 4, "interface spread {spread} slices");
}

#[test]
fn same_shape_at_two_resolutions() {
    let coarse = write([17, 17, 17]);
    let fine = write([33, 33, 33]);
    // Coincident points (coarse i ↔ fine 2i) have the same value.
    for k in 0..17 {
        for j in 0..17 {
            for i in 0..17 {
                assert_eq!(
                    coarse[i + 17 * (j + 17 * k)],
                    fine[2 * i + 33 * (2 * j + 33 * 2 * k)],
                    "at coarse {i},{j},{k}"
                );
            }
        }
    }
    // The field is continuous: a tiny step changes the value by little.
    let a = mixing_value([0.3, 0.4, 0.5]) as i32;
    let b = mixing_value([0.3 + 1e-4, 0.4, 0.5]) as i32;
    assert!((a - b).abs() <= 2, "{a} vs {b}");
}

#[test]
fn reads_back_as_u8_raw() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.raw");
    write_mixing_raw(&path, [9, 7, 5], |_, _| {}).unwrap();
    let v = read_raw(&path, &RawSpec::new([9, 7, 5], SampleType::U8)).unwrap();
    assert_eq!(v.dims, [9, 7, 5]);
    assert_eq!(v.data[0], 255.0);
    assert_eq!(v.data[9 * 7 * 5 - 1], 0.0);
}

#[test]
fn bad_dims_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.raw");
    let e = write_mixing_raw(&path, [4, 1, 4], |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("at least 2"), "{e}");
    assert!(!path.exists());
}
