//! `tetralod info`: what a store holds (or what encoding a volume would give).

use crate::input::{is_store, InputArgs};
use crate::report::Report;
use tetralod::store::codec;
use tetralod::store::format::{COEFFICIENT_BYTES, DIAMOND_BYTES};
use tetralod::Result;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    #[arg(long)]
    pub json: bool,
}

/// The figures `info` shows, from a store's header or an in-memory encoding.
#[derive(serde::Serialize)]
struct Info {
    source: String,
    format_version: Option<u32>,
    dims: [usize; 3],
    padded_dims: [usize; 3],
    octaves: u32,
    spacing: [f64; 3],
    origin: [f64; 3],
    sample_type: &'static str,
    value_range: [f32; 2],
    /// The lifting arithmetic (`f32` or `integer`).
    transform: String,
    /// How coefficient and metadata chunks are stored.
    coefficient_encoding: String,
    diamond_encoding: String,
    /// Per level 0 … 3K: vertices, coefficient bytes and diamond metadata
    /// bytes.
    levels: Vec<LevelRow>,
    /// Coefficients and metadata together.
    payload_bytes: u64,
    meta_bytes: u64,
    file_bytes: Option<u64>,
    /// Payload bytes per original voxel.
    bytes_per_voxel: f64,
    /// How a volume file's samples became the volume's, when they were
    /// converted (e.g. float64 read as float32).
    conversion: Option<String>,
}

#[derive(serde::Serialize)]
struct LevelRow {
    level: u32,
    vertices: usize,
    bytes: u64,
    meta_bytes: u64,
    /// Coefficient and metadata bytes per vertex of the level.
    bytes_per_voxel: f64,
}

impl LevelRow {
    fn new(level: u32, vertices: usize, bytes: u64, meta_bytes: u64) -> Self {
        LevelRow {
            level,
            vertices,
            bytes,
            meta_bytes,
            bytes_per_voxel: (bytes + meta_bytes) as f64 / vertices.max(1) as f64,
        }
    }
}

/// Payload bytes per original voxel.
fn per_voxel(payload: u64, dims: [usize; 3]) -> f64 {
    payload as f64 / dims.iter().product::<usize>().max(1) as f64
}

pub fn run(args: Args) -> Result<()> {
    let report = Report::new(args.json);
    let store_path = args
        .input
        .input
        .as_ref()
        .filter(|p| args.input.synthetic.is_none() && args.input.dims.is_none() && is_store(p));
    let info = match store_path {
        Some(path) => {
            args.input.refuse_selection()?;
            let h = tetralod::store::read_header(path)?;
            Info {
                source: path.display().to_string(),
                format_version: Some(h.version),
                dims: h.dims,
                padded_dims: h.padded,
                octaves: h.octaves,
                spacing: h.spacing,
                origin: h.origin,
                sample_type: h.sample_type.name(),
                value_range: [h.value_range.0, h.value_range.1],
                transform: h.transform.name().to_string(),
                coefficient_encoding: h.coefficient_encoding.clone(),
                diamond_encoding: h.diamond_encoding.clone(),
                levels: h
                    .levels
                    .iter()
                    .map(|l| LevelRow::new(l.level, l.vertices, l.bytes, l.meta_bytes))
                    .collect(),
                payload_bytes: h.levels.iter().map(|l| l.bytes + l.meta_bytes).sum(),
                meta_bytes: h.levels.iter().map(|l| l.meta_bytes).sum(),
                file_bytes: Some(h.file_size),
                bytes_per_voxel: per_voxel(
                    h.levels.iter().map(|l| l.bytes + l.meta_bytes).sum(),
                    h.dims,
                ),
                conversion: None,
            }
        }
        None => {
            let (e, conversion) = args.input.open_encoded_noting(args.json)?;
            let l = e.lattice;
            let levels: Vec<LevelRow> = (0..=l.finest_level())
                .map(|level| {
                    let n = l.vertex_count(level);
                    let meta = if level == 0 {
                        0
                    } else {
                        DIAMOND_BYTES * n as u64
                    };
                    LevelRow::new(level, n, COEFFICIENT_BYTES * n as u64, meta)
                })
                .collect();
            let payload = levels.iter().map(|r| r.bytes + r.meta_bytes).sum();
            Info {
                source: format!("{} (encoded in memory)", args.input.describe()),
                format_version: None,
                dims: l.dims,
                padded_dims: l.padded,
                octaves: l.octaves,
                spacing: e.spacing,
                origin: e.origin,
                sample_type: e.sample_type.name(),
                value_range: [e.value_range.0, e.value_range.1],
                transform: e.transform.name().to_string(),
                coefficient_encoding: format!("{} (uncompressed estimate)", codec::F32LE),
                diamond_encoding: codec::Q5.to_string(),
                payload_bytes: payload,
                meta_bytes: levels.iter().map(|r| r.meta_bytes).sum(),
                levels,
                file_bytes: None,
                bytes_per_voxel: per_voxel(payload, l.dims),
                conversion,
            }
        }
    };
    let [x, y, z] = info.dims;
    let [px, py, pz] = info.padded_dims;
    report.say(format!("source:       {}", info.source));
    if let Some(v) = info.format_version {
        report.say(format!("format:       tetralod store version {v}"));
    }
    report.say(format!("dims:         {x}x{y}x{z} {}", info.sample_type));
    report.say(format!("padded dims:  {px}x{py}x{pz}"));
    report.say(format!(
        "octaves:      K = {} (levels 0 … {})",
        info.octaves,
        3 * info.octaves
    ));
    report.say(format!(
        "transform:    {} (coefficients {}, diamond metadata {})",
        info.transform, info.coefficient_encoding, info.diamond_encoding
    ));
    report.say(format!("spacing:      {:?}", info.spacing));
    report.say(format!("origin:       {:?}", info.origin));
    report.say(format!(
        "value range:  {} … {}",
        info.value_range[0], info.value_range[1]
    ));
    if let Some(c) = &info.conversion {
        report.say(format!("samples:      {c}"));
    }
    report.say("level   vertices        bytes   meta bytes  bytes/vertex");
    for r in &info.levels {
        report.say(format!(
            "{:>5} {:>10} {:>12} {:>12} {:>13.2}",
            r.level, r.vertices, r.bytes, r.meta_bytes, r.bytes_per_voxel
        ));
    }
    report.say(format!(
        "payload:      {} bytes ({} of them diamond metadata), {:.2} bytes per voxel",
        info.payload_bytes, info.meta_bytes, info.bytes_per_voxel
    ));
    if let Some(b) = info.file_bytes {
        report.say(format!("file:         {b} bytes"));
    }
    report.json(&serde_json::to_value(&info).expect("info serialises"));
    Ok(())
}
