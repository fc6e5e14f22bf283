use std::collections::HashMap;
use tetralod::*;
fn edges(m: &Mesh) -> (usize, usize, usize) {
    let mut e: HashMap<(u32, u32), (i32, i32)> = HashMap::new();
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let ent = e.entry((a.min(b), a.max(b))).or_default();
            ent.0 += 1;
            ent.1 += if a < b { 1 } else { -1 };
        }
    }
    let bnd = e.values().filter(|v| v.0 == 1).count();
    let nm = e.values().filter(|v| v.0 > 2).count();
    let inc = e.values().filter(|v| v.0 == 2 && v.1 != 0).count();
    (bnd, nm, inc)
}
fn main() {
    let n: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(64);
    let c = (n - 1) as f32 / 2.0;
    let vol = Volume::from_fn([n, n + 3, n - 5], SampleType::F32, |x, y, z| {
        let d = ((x as f32 - c).powi(2) + (y as f32 - c).powi(2) + (z as f32 - c).powi(2)).sqrt();
        1.0 - d / c
    }).unwrap();
    let t = std::time::Instant::now();
    let enc = EncodedVolume::encode(&vol, None).unwrap();
    println!("encode {:?} K={} padded {:?}", t.elapsed(), enc.lattice.octaves, enc.lattice.padded);
    for level in 0..=enc.lattice.finest_level() {
        let (m, s) = uniform::extract_uniform(&enc, level, 0.5);
        println!("level {level}: {} tris {} verts edges(bnd,nm,inc)={:?} dec {:.3} ext {:.3}", m.triangle_count(), m.vertex_count(), edges(&m), s.decode_seconds, s.extract_seconds);
    }
    // ML 256
    let n = 256;
    let ml = Volume::from_fn([n, n, n], SampleType::F32, |x, y, z| {
        let u = |i: usize| 2.0 * i as f64 / (n - 1) as f64 - 1.0;
        let (x, y, z) = (u(x), u(y), u(z));
        let r = (x * x + y * y).sqrt();
        let rr = (2.0 * std::f64::consts::PI * 6.0 * (std::f64::consts::PI * r / 2.0).cos()).cos();
        ((1.0 - (std::f64::consts::PI * z / 2.0).sin() + 0.25 * (1.0 + rr)) / (2.0 * 1.25)) as f32
    }).unwrap();
    let t = std::time::Instant::now();
    let enc = EncodedVolume::encode(&ml, Some(3)).unwrap();
    println!("ML encode {:?}", t.elapsed());
    let mut c = enc.coefficients.clone();
    let t = std::time::Instant::now();
    lifting::decode(&enc.lattice, &mut c);
    println!("ML decode {:?}", t.elapsed());
    let (m, s) = uniform::extract_from_values(&enc, &c, enc.lattice.finest_level(), 0.5);
    let t = std::time::Instant::now();
    let (m2, _) = uniform::extract_from_values(&enc, &c, enc.lattice.finest_level(), 0.5);
    println!("ML full: {} tris {} verts {:?} active {} ext {:?}", m.triangle_count(), m.vertex_count(), edges(&m), s.active_cells, t.elapsed());
    assert_eq!(m, m2);
    let t = std::time::Instant::now();
    let (m3, _) = uniform::extract_from_values(&enc, &c, enc.lattice.finest_level(), 10.0);
    println!("cull only {:?} {}", t.elapsed(), m3.triangle_count());
}
#[allow(dead_code)]
fn unused() {}
