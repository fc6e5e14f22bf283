//! `tetralod encode`: a volume into a progressive store.

use crate::input::InputArgs;
use crate::report::Report;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::store::streaming::{
    encode_to_store_with, in_memory_bytes, FileSlices, RawSlices, SliceSource, VolumeSlices,
    WithSpacing, DEFAULT_MEMORY_LIMIT,
};
use tetralod::store::StoreOptions;
use tetralod::wavelet::lattice::Lattice;
use tetralod::wavelet::transform::Transform;
use tetralod::{EncodedVolume, Result, Volume};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: InputArgs,
    /// The store to write (.tlod).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// RGB input (NRRD with a 3-vector axis, or interleaved raw u8 with
    /// --dims): one store per channel, OUTPUT's NAME.{r,g,b}.tlod.
    #[arg(long)]
    pub rgb: bool,
    /// Memory cap of encoding in MiB: volumes whose in-memory encoding
    /// would need more are encoded streaming (slice by slice, spill files
    /// beside the output) within this much memory. Default: in memory when
    /// the encoding fits in a quarter of the memory available, else
    /// streaming within 256 MiB.
    #[arg(long)]
    pub memory_limit: Option<usize>,
    /// Encode streaming whatever the size (the store is the same bit for
    /// bit).
    #[arg(long)]
    pub streaming: bool,
    /// Lossless integer mode for u8/u16/i16 input: the reversible integer
    /// lifting (floor rounding) and zigzag-coded integer chunks. Without
    /// it, the f32 transform (the paper's arithmetic).
    #[arg(long)]
    pub integer: bool,
    /// Store raw fixed-size chunks instead of zstd-compressed ones.
    #[arg(long)]
    pub raw_chunks: bool,
    /// zstd level of compressed chunks (1 fastest … 19 smallest).
    #[arg(long, default_value_t = tetralod::store::codec::DEFAULT_ZSTD_LEVEL,
          value_parser = clap::value_parser!(i32).range(1..=19))]
    pub zstd_level: i32,
}

/// The memory the system reports available (`MemAvailable`), if it does.
fn available_memory_bytes() -> Option<usize> {
    crate::report::proc_kib("/proc/meminfo", "MemAvailable").map(|kib| kib as usize * 1024)
}

impl Args {
    /// The largest in-memory encoding: `--memory-limit`, else a quarter of
    /// the available memory (256 MiB where the system does not say).
    fn in_memory_limit(&self) -> usize {
        match self.memory_limit {
            Some(mib) => mib.saturating_mul(1 << 20),
            None => available_memory_bytes().map_or(DEFAULT_MEMORY_LIMIT, |b| b / 4),
        }
    }

    /// The working set of a streamed encode: `--memory-limit`, else 256 MiB.
    fn streaming_budget(&self) -> usize {
        self.memory_limit
            .map_or(DEFAULT_MEMORY_LIMIT, |mib| mib.saturating_mul(1 << 20))
    }

    fn store_options(&self) -> StoreOptions {
        StoreOptions {
            compress: !self.raw_chunks,
            zstd_level: self.zstd_level,
        }
    }

    fn transform(&self) -> Transform {
        if self.integer {
            Transform::Integer
        } else {
            Transform::F32
        }
    }
}

/// Encodes in memory with a progress bar over the octaves (hidden when
/// `quiet`), printing the automatic octave choice.
pub fn encode_with_progress(
    volume: &Volume,
    octaves: Option<u32>,
    quiet: bool,
) -> Result<EncodedVolume> {
    encode_with_transform(volume, octaves, Transform::F32, quiet)
}

/// [`encode_with_progress`] with the given lifting arithmetic.
pub fn encode_with_transform(
    volume: &Volume,
    octaves: Option<u32>,
    transform: Transform,
    quiet: bool,
) -> Result<EncodedVolume> {
    let lattice = Lattice::with_octaves(volume.dims, octaves)?;
    if !quiet && octaves.is_none() {
        eprintln!(
            "octaves: K = {} (automatic), padded to {}x{}x{}",
            lattice.octaves, lattice.padded[0], lattice.padded[1], lattice.padded[2]
        );
    }
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(lattice.octaves as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("encoding {bar:30} octave {pos}/{len} {elapsed}")
            .expect("valid template"),
    );
    let encoded = EncodedVolume::encode_with_transform(
        volume,
        Some(lattice.octaves),
        transform,
        |done, _| bar.set_position(done as u64),
    )?;
    bar.finish_and_clear();
    Ok(encoded)
}

/// Runs `f` under a spinner naming the phase `what` (hidden when `quiet`).
fn with_spinner<T>(what: &str, quiet: bool, f: impl FnOnce() -> T) -> T {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new_spinner()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} {elapsed}").expect("valid template"),
    );
    bar.set_message(what.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(100));
    let out = f();
    bar.finish_and_clear();
    out
}

/// Computes the per-diamond metadata with a progress bar (hidden when
/// `quiet`).
pub fn meta_with_progress(encoded: &EncodedVolume, quiet: bool) -> DiamondMeta {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(2 * encoded.lattice.finest_level() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("diamond bounds {bar:30} {pos}/{len} {elapsed}")
            .expect("valid template"),
    );
    let meta = DiamondMeta::compute_with_progress(encoded, |done, _| bar.set_position(done as u64));
    bar.finish_and_clear();
    meta
}

/// Encodes streaming with a progress bar (rate and ETA, hidden when
/// `quiet`): raw, NRRD, NIfTI, TIFF and Zarr files are read slice by slice,
/// other inputs are read first.
fn run_streaming(args: &Args, report: &Report, read: Option<Volume>) -> Result<()> {
    let t0 = Instant::now();
    let limit = args.streaming_budget();
    let raw = match read {
        Some(_) => None,
        None => args.input.raw_file()?,
    };
    // NRRD, NIfTI (also gzip-compressed), TIFF and Zarr stream too; ascii NRRD
    // is read whole.
    let mut file_slices = match (&read, &raw) {
        (None, None) => match args.input.volume_file()? {
            Some(path) => FileSlices::open_with(path, &args.input.selection(), limit)?,
            None => None,
        },
        _ => None,
    };
    let volume;
    let mut raw_slices;
    let mut volume_slices;
    let source: &mut dyn SliceSource = match (&raw, &mut file_slices) {
        (Some((path, spec)), _) => {
            raw_slices = RawSlices::open(path, spec)?;
            &mut raw_slices
        }
        (None, Some(f)) => {
            if let (Some(note), Some(path)) = (f.conversion(), args.input.volume_file()?) {
                eprintln!("note: {}: {note}", path.display());
            }
            f
        }
        (None, None) => {
            volume = match read {
                Some(v) => v,
                None => match args.input.open()? {
                    crate::input::Source::Volume(v) => v,
                    crate::input::Source::Store(e) => e.input_volume(),
                },
            };
            if !args.json {
                eprintln!(
                    "note: streaming reads raw, NRRD, NIfTI, TIFF and Zarr files slice by slice; \
                     this input was read whole"
                );
            }
            volume_slices = VolumeSlices::new(&volume);
            &mut volume_slices
        }
    };
    // The user's --spacing applies to files that declare their own too.
    let mut respaced;
    let source: &mut dyn SliceSource = match args.input.spacing()? {
        Some(spacing) => {
            respaced = WithSpacing { source, spacing };
            &mut respaced
        }
        None => source,
    };
    let dims = source.dims();
    let lattice = args
        .input
        .name_errors(Lattice::with_octaves(dims, args.input.octaves))?;
    if !args.json && args.input.octaves.is_none() {
        eprintln!(
            "octaves: K = {} (automatic), padded to {}x{}x{}",
            lattice.octaves, lattice.padded[0], lattice.padded[1], lattice.padded[2]
        );
    }
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(1)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "encoding (streaming) {bar:30} {percent}% {per_sec} planes, {elapsed} elapsed, ETA {eta}",
        )
        .expect("valid template"),
    );
    let summary = args.input.name_errors(encode_to_store_with(
        source,
        Some(lattice.octaves),
        &args.output,
        limit,
        args.transform(),
        args.store_options(),
        &mut |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
    ))?;
    bar.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let voxels = dims.iter().product::<usize>() as f64;
    let meta_bytes: u64 = summary.level_meta_bytes.iter().sum();
    report.say(format!(
        "wrote {} ({} bytes, {} of them diamond metadata, K = {}) streaming in {:.3} s ({:.1} Mvoxel/s)",
        args.output.display(),
        summary.bytes,
        meta_bytes,
        lattice.octaves,
        seconds,
        voxels / seconds / 1e6,
    ));
    report.json(&serde_json::json!({
        "output": args.output,
        "octaves": lattice.octaves,
        "dims": lattice.dims,
        "padded_dims": lattice.padded,
        "bytes": summary.bytes,
        "meta_bytes": meta_bytes,
        "transform": args.transform().name(),
        "compressed": !args.raw_chunks,
        "streaming": true,
        "seconds": { "total": seconds },
    }));
    Ok(())
}

/// Whether to encode streaming: asked for, or the in-memory encoding of a
/// raw input would exceed the memory limit.
fn wants_streaming(args: &Args) -> Result<bool> {
    if args.streaming {
        return Ok(true);
    }
    let limit = args.in_memory_limit();
    if let Some((_, spec)) = args.input.raw_file()? {
        let lattice = Lattice::with_octaves(spec.dims, args.input.octaves)?;
        return Ok(in_memory_bytes(&lattice) > limit);
    }
    // A NRRD, NIfTI, TIFF or Zarr file: its headers give the size without
    // reading the samples.
    if let Some(path) = args.input.volume_file()? {
        let selection = args.input.selection();
        if let Some(f) = FileSlices::open_with(path, &selection, args.streaming_budget())? {
            let lattice = Lattice::with_octaves(f.dims(), args.input.octaves)?;
            return Ok(in_memory_bytes(&lattice) > limit);
        }
    }
    Ok(false)
}

pub fn run(args: Args) -> Result<()> {
    args.input.refuse_as_output(&args.output)?;
    if args.rgb {
        return crate::colour_input::run_encode(
            &args.input,
            &args.output,
            args.transform(),
            args.json,
        );
    }
    let report = Report::new(args.json);
    if wants_streaming(&args)? {
        return run_streaming(&args, &report, None);
    }
    let t0 = Instant::now();
    let volume = match args.input.open()? {
        crate::input::Source::Volume(v) => v,
        crate::input::Source::Store(e) => e.input_volume(),
    };
    let lattice = args
        .input
        .name_errors(Lattice::with_octaves(volume.dims, args.input.octaves))?;
    if in_memory_bytes(&lattice) > args.in_memory_limit() {
        // Read whole already (not a raw file): the transform still streams.
        return run_streaming(&args, &report, Some(volume));
    }
    let read_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let encoded = args.input.name_errors(encode_with_transform(
        &volume,
        args.input.octaves,
        args.transform(),
        args.json,
    ))?;
    let encode_seconds = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let meta = meta_with_progress(&encoded, args.json);
    let meta_seconds = t2.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let bytes = with_spinner("compressing", args.json, || {
        tetralod::store::encode_store(&args.output, &encoded, &meta, args.store_options())
    })?;
    let compress_seconds = t3.elapsed().as_secs_f64();
    let t4 = Instant::now();
    let summary = with_spinner("writing", args.json, || bytes.write(&args.output))?;
    let write_seconds = t4.elapsed().as_secs_f64();
    let voxels = volume.len() as f64;
    let meta_bytes: u64 = summary.level_meta_bytes.iter().sum();
    report.say(format!(
        "wrote {} ({} bytes, {} of them diamond metadata, K = {}): read {:.3} s, lifting {:.3} s ({:.1} Mvoxel/s), bounds {:.3} s, compression {:.3} s, write {:.3} s",
        args.output.display(),
        summary.bytes,
        meta_bytes,
        encoded.lattice.octaves,
        read_seconds,
        encode_seconds,
        voxels / encode_seconds / 1e6,
        meta_seconds,
        compress_seconds,
        write_seconds
    ));
    report.json(&serde_json::json!({
        "output": args.output,
        "octaves": encoded.lattice.octaves,
        "dims": encoded.lattice.dims,
        "padded_dims": encoded.lattice.padded,
        "bytes": summary.bytes,
        "meta_bytes": meta_bytes,
        "transform": encoded.transform.name(),
        "compressed": !args.raw_chunks,
        "streaming": false,
        "seconds": {
            "read": read_seconds,
            "encode": encode_seconds,
            "meta": meta_seconds,
            "compress": compress_seconds,
            "write": write_seconds,
        },
    }));
    Ok(())
}
