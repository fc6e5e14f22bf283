//! Colour volumes: per-channel round trips through the stores, the V-channel
//! isosurface against a precomputed max(R, G, B) volume, vertex colours
//! against a field whose interpolation is known, OBJ/PLY colour round trips
//! with tobj and the PLY reader, the RGB readers, and colour slices.

use tetralod::colour::{read_rgb_nrrd, read_rgb_raw, ColourVolume, EncodedColour};
use tetralod::paper::slice::SlicePlane;
use tetralod::wavelet::lattice::pad;
use tetralod::{EncodedVolume, SampleType, Volume};
use tetralod_tests::Rng;

const DIMS: [usize; 3] = [20, 14, 11];

/// Interleaved RGB: R a ramp in x (linear, so its interpolation is exact),
/// G constant, B a blob; V = max(R, G, B) has a closed-ish surface at 120.
fn rgb_bytes() -> Vec<u8> {
    let mut out = Vec::new();
    let mut rng = Rng::new(4);
    for z in 0..DIMS[2] {
        for y in 0..DIMS[1] {
            for x in 0..DIMS[0] {
                let r = 4 * x as u8;
                let g = 30u8;
                let d = ((x as f64 - 9.0).powi(2)
                    + (y as f64 - 7.0).powi(2)
                    + (z as f64 - 5.0).powi(2))
                .sqrt();
                let b = (240.0 * (-d * d / 18.0).exp() + rng.uniform() * 3.0) as u8;
                out.extend([r, g, b]);
            }
        }
    }
    out
}

fn colour_volume() -> ColourVolume {
    let data: Vec<f32> = rgb_bytes().iter().map(|&b| f32::from(b)).collect();
    ColourVolume::from_interleaved(DIMS, &data).unwrap()
}

#[test]
fn channels_round_trip_exactly_through_their_stores() {
    let cv = colour_volume();
    let enc = EncodedColour::encode(&cv, Some(2)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let paths = enc.write_stores(&dir.path().join("brain.tlod")).unwrap();
    assert!(paths[1].ends_with("brain.g.tlod"));
    let back = EncodedColour::read_stores(&dir.path().join("brain.tlod")).unwrap();
    let bytes = rgb_bytes();
    for c in 0..3 {
        assert_eq!(back.channels[c].coefficients, enc.channels[c].coefficients);
        let full = back.channels[c].reconstruct(back.channels[c].lattice.finest_level());
        for (i, v) in full.data.iter().enumerate() {
            let want = bytes[3 * i + c];
            assert!((v - f32::from(want)).abs() < 1e-3, "channel {c} voxel {i}");
            assert_eq!(v.round() as u8, want);
        }
    }
    // A missing channel store is named.
    std::fs::remove_file(&paths[2]).unwrap();
    let err = EncodedColour::read_stores(&dir.path().join("brain.tlod"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("brain.b.tlod"), "{err}");
}

#[test]
fn value_isosurface_is_the_isosurface_of_max_rgb() {
    let cv = colour_volume();
    let enc = EncodedColour::encode(&cv, Some(2)).unwrap();
    let finest = enc.channels[0].lattice.finest_level();
    let iso = 120.5; // integer data: no vertex exactly on the isovalue
    let mesh = enc.value_isosurface(finest, iso).unwrap();
    assert!(mesh.triangle_count() > 50);
    // The precomputed V volume, max over the bytes, extracted on its own.
    let bytes = rgb_bytes();
    let v: Vec<f32> = bytes
        .chunks(3)
        .map(|p| f32::from(p[0].max(p[1]).max(p[2])))
        .collect();
    let vol = Volume::new(DIMS, SampleType::U8, v).unwrap();
    assert_eq!(vol.data, cv.value_channel().data);
    let ev = EncodedVolume::encode(&vol, Some(2)).unwrap();
    let padded = pad(&ev.lattice, &vol.data);
    let (want, _) = tetralod::surface::uniform::extract_from_values(&ev, &padded, finest, iso);
    assert_eq!(mesh.triangles, want.triangles);
    assert_eq!(mesh.vertex_count(), want.vertex_count());
    for (a, b) in mesh.positions.iter().zip(&want.positions) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-4, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn vertex_colours_interpolate_the_channels_and_survive_obj_and_ply() {
    let cv = colour_volume();
    let enc = EncodedColour::encode(&cv, Some(2)).unwrap();
    let finest = enc.channels[0].lattice.finest_level();
    let mesh = enc.value_isosurface(finest, 120.5).unwrap();
    let colours = mesh.colors.as_ref().unwrap();
    for (p, c) in mesh.positions.iter().zip(colours) {
        // R = 4x and G = 30 are linear: their interpolation is exact.
        assert!((c[0] - 4.0 * p[0] / 255.0).abs() < 1e-4, "{p:?} {c:?}");
        assert!((c[1] - 30.0 / 255.0).abs() < 1e-5);
        assert!((0.0..=1.0).contains(&c[2]));
    }
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("v.obj");
    tetralod::mesh::write_mesh(&obj, &mesh).unwrap();
    let (models, _) = tobj::load_obj(&obj, &tobj::GPU_LOAD_OPTIONS).unwrap();
    let m = &models[0].mesh;
    assert_eq!(m.vertex_color.len(), 3 * mesh.vertex_count());
    // GPU_LOAD_OPTIONS may reorder vertices: match colours by position.
    let mut by_pos = hashbrown::HashMap::new();
    for (p, c) in mesh.positions.iter().zip(colours) {
        by_pos.insert(p.map(f32::to_bits), *c);
    }
    for k in 0..m.positions.len() / 3 {
        let p = [
            m.positions[3 * k],
            m.positions[3 * k + 1],
            m.positions[3 * k + 2],
        ];
        let want = by_pos[&p.map(f32::to_bits)];
        let got = [
            m.vertex_color[3 * k],
            m.vertex_color[3 * k + 1],
            m.vertex_color[3 * k + 2],
        ];
        assert_eq!(got, want);
    }
    let ply = dir.path().join("v.ply");
    tetralod::mesh::write_mesh(&ply, &mesh).unwrap();
    let back = tetralod::mesh::ply::read_ply(&ply).unwrap();
    let bc = back.colors.unwrap();
    for (a, b) in bc.iter().zip(colours) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }
}

#[test]
fn rgb_readers_and_colour_slices() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = rgb_bytes();
    let raw = dir.path().join("c.rgb");
    std::fs::write(&raw, &bytes).unwrap();
    let a = read_rgb_raw(&raw, DIMS, [1.0; 3]).unwrap();
    let err = read_rgb_raw(&raw, [20, 14, 12], [1.0; 3])
        .unwrap_err()
        .to_string();
    assert!(err.contains("c.rgb") && err.contains("bytes"), "{err}");
    let nrrd = dir.path().join("c.nrrd");
    let mut file = format!(
        "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 3 {} {} {}\nkinds: RGB-color domain domain domain\nspacings: nan 1 2 3\nencoding: raw\n\n",
        DIMS[0], DIMS[1], DIMS[2]
    )
    .into_bytes();
    file.extend(&bytes);
    std::fs::write(&nrrd, &file).unwrap();
    let b = read_rgb_nrrd(&nrrd).unwrap();
    for c in 0..3 {
        assert_eq!(a.channels[c].data, b.channels[c].data);
        assert_eq!(b.channels[c].spacing, [1.0, 2.0, 3.0]);
    }
    let err = tetralod::input::nrrd::read_nrrd(&nrrd)
        .unwrap_err()
        .to_string();
    assert!(err.contains("c.nrrd") && err.contains("colour"), "{err}");
    // Full-resolution colour slice = the input colours.
    let enc = EncodedColour::encode(&b, Some(2)).unwrap();
    let finest = enc.channels[0].lattice.finest_level();
    let img = enc
        .slice_image(finest, SlicePlane::Axis { axis: 2, index: 5 }, true)
        .unwrap();
    assert_eq!(
        (img.width as usize, img.height as usize),
        (DIMS[0], DIMS[1])
    );
    for y in 0..DIMS[1] {
        for x in 0..DIMS[0] {
            let i = x + DIMS[0] * (y + DIMS[1] * 5);
            assert_eq!(
                img.rgb(x as u32, y as u32),
                [bytes[3 * i], bytes[3 * i + 1], bytes[3 * i + 2]]
            );
        }
    }
}
