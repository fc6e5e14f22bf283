//! `tetralod demo`: the main job on a built-in dataset, no files needed.

use crate::report::Report;
use std::path::PathBuf;
use std::time::Instant;
use tetralod::camera::{Camera, View};
use tetralod::input::synthetic::{generate, Synthetic};
use tetralod::wavelet::reconstruct::table1;
use tetralod::{Error, Result};

#[derive(clap::Args)]
pub struct Args {
    /// Folder for the store and meshes.
    #[arg(short, long, default_value = "tetralod-demo")]
    pub output: PathBuf,
    /// The built-in field, e.g. marschner-lobb:128 or torus:96.
    #[arg(long, default_value = "marschner-lobb:128")]
    pub synthetic: String,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    std::fs::create_dir_all(&args.output).map_err(|e| Error::io(&args.output, e))?;
    let (kind, size) = Synthetic::parse(&args.synthetic)?;
    let iso = kind.default_iso();
    let volume = generate(kind, size);
    report.say(format!(
        "dataset: {kind} {size}³ (built in), isovalue {iso}"
    ));
    let t0 = Instant::now();
    let encoded = super::encode::encode_with_progress(&volume, None, args.json)?;
    let encode_seconds = t0.elapsed().as_secs_f64();
    let meta = super::encode::meta_with_progress(&encoded, args.json);
    let store = args.output.join(format!("{kind}.tlod"));
    let summary = tetralod::store::write_store(&store, &encoded, &meta)?;
    report.say(format!(
        "encoded in {encode_seconds:.3} s, K = {}; store {} ({} bytes)",
        encoded.lattice.octaves,
        store.display(),
        summary.bytes
    ));
    let rows = table1(&volume, &encoded);
    report.say("Table 1 (RMS error as a fraction of the range):");
    super::rms::print_table(&report, &rows);
    let finest = encoded.lattice.finest_level();
    let coarse = finest.saturating_sub(6);
    let mut meshes = Vec::new();
    let mut full_mesh = None;
    for (name, level) in [("coarse", coarse), ("full", finest)] {
        let (mesh, stats) = tetralod::surface::uniform::extract_uniform(&encoded, level, iso);
        let path = args.output.join(format!("{kind}-{name}-level{level}.obj"));
        tetralod::mesh::write_mesh(&path, &mesh)?;
        report.say(format!(
            "level {level:>2} ({name}): {:>8} triangles {:>8} vertices in {:.3} s -> {}",
            mesh.triangle_count(),
            mesh.vertex_count(),
            stats.decode_seconds + stats.extract_seconds,
            path.display()
        ));
        meshes.push(serde_json::json!({
            "level": level, "triangles": mesh.triangle_count(),
            "vertices": mesh.vertex_count(), "path": path,
        }));
        full_mesh = Some(mesh);
    }
    let preview = preview(
        &args.output.join(format!("{kind}-preview.png")),
        &encoded,
        &full_mesh.expect("the full level is extracted"),
    )?;
    report.say(format!(
        "preview (CPU ray caster, iso view, 640×360, full level): {}",
        preview.display()
    ));
    report.json(&serde_json::json!({
        "dataset": format!("{kind}:{size}"),
        "octaves": encoded.lattice.octaves,
        "store": store,
        "rms": {"octaves": encoded.lattice.octaves, "rows": rows},
        "meshes": meshes,
        "preview": preview,
    }));
    Ok(())
}

/// A PNG of the full-resolution surface from the fitted iso view, drawn by
/// the CPU ray caster (works on any machine).
fn preview(
    path: &std::path::Path,
    encoded: &tetralod::EncodedVolume,
    mesh: &tetralod::Mesh,
) -> Result<PathBuf> {
    use crate::frame_render::{CpuRenderer, FrameRenderer};
    let (lo, hi) = encoded.world_box();
    let camera = Camera::fit(lo, hi, View::Iso, 640, 360, 45.0);
    let image = CpuRenderer.render(mesh, &camera)?;
    image.write_png(path)?;
    Ok(path.to_path_buf())
}
