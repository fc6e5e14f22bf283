//! Multiresolution core benchmarks: encode and decode
//! throughput and peak memory, full-resolution uniform extraction, on the MNI
//! template and Marschner–Lobb 256³ f32.
//!
//! `cargo bench -p tetralod-benches --bench core` — each measurement runs in
//! a child process of its own so its peak RSS is its own.

use std::process::Command;
use tetralod::{wavelet::lifting, EncodedVolume};
use tetralod_benches::{dataset, median_seconds, peak_rss_mib};

fn child(name: &str, phase: &str) {
    let (volume, iso) = dataset(name);
    let base = peak_rss_mib();
    let voxels = volume.len() as f64;
    let row = match phase {
        "encode" => {
            let (t, e) = median_seconds(5, || EncodedVolume::encode(&volume, Some(3)).unwrap());
            serde_json::json!({"seconds": t, "mvoxels_per_s": voxels / t / 1e6, "padded": e.lattice.padded})
        }
        "decode" => {
            let e = EncodedVolume::encode(&volume, Some(3)).unwrap();
            let (t, _) = median_seconds(5, || {
                let mut c = e.coefficients.clone();
                lifting::decode(&e.lattice, &mut c);
                c
            });
            serde_json::json!({"seconds": t, "mvoxels_per_s": voxels / t / 1e6})
        }
        "extract" => {
            let e = EncodedVolume::encode(&volume, Some(3)).unwrap();
            let finest = e.lattice.finest_level();
            let values = e.approximation(finest);
            let (t, (mesh, _)) = median_seconds(5, || {
                tetralod::surface::uniform::extract_from_values(&e, &values, finest, iso)
            });
            serde_json::json!({"seconds": t, "iso": iso, "triangles": mesh.triangle_count(), "vertices": mesh.vertex_count()})
        }
        _ => panic!("unknown phase {phase}"),
    };
    let mut row = row;
    row["peak_rss_mib"] = serde_json::json!(peak_rss_mib());
    row["input_rss_mib"] = serde_json::json!(base);
    println!("{row}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        child(&args[i + 1], &args[i + 2]);
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut all = serde_json::Map::new();
    for name in ["mni", "ml256"] {
        let mut rows = serde_json::Map::new();
        for phase in ["encode", "decode", "extract"] {
            let out = Command::new(&exe)
                .args(["--child", name, phase])
                .output()
                .unwrap();
            let row: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
                panic!("{name} {phase}: {}", String::from_utf8_lossy(&out.stderr))
            });
            eprintln!("{name:6} {phase:8} {row}");
            rows.insert(phase.into(), row);
        }
        all.insert(name.into(), rows.into());
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(all)).unwrap()
    );
}
