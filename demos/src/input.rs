//! Where a command's data comes from: a volume file, a raw file described on
//! the command line, a built-in synthetic field, or a `.tlod` store.

use std::path::{Path, PathBuf};
use std::time::Instant;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::input::synthetic::{self, Synthetic};
use tetralod::input::{ArraySelection, RawSpec};
use tetralod::{EncodedVolume, Error, Result, SampleType, Volume};

/// The input options shared by every command that reads data.
#[derive(clap::Args, Clone, Debug)]
pub struct InputArgs {
    /// Input: a .tlod store, or a volume (.nrrd, .nhdr, .nii, .nii.gz, a
    /// .hdr/.img pair, .mha, .mhd, .vtk, .vti, .pvti, .npy, .mrc, .map, .ccp4,
    /// .rec, a multi-page .tif/.tiff, a folder of TIFF slices, a Zarr or
    /// OME-Zarr folder, a folder of DICOM files or one of them, or raw with
    /// --dims and --type).
    pub input: Option<PathBuf>,
    /// A built-in field instead of a file: sphere, torus, marschner-lobb,
    /// gaussian or noise, optionally with a size, e.g. torus:96.
    #[arg(long, conflicts_with = "input")]
    pub synthetic: Option<String>,
    /// Raw input: samples per axis X,Y,Z.
    #[arg(long, value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Raw input: sample type u8, u16, i16 or f32.
    #[arg(long = "type")]
    pub sample_type: Option<String>,
    /// Raw input: byte order, little or big.
    #[arg(long, default_value = "little")]
    pub endian: String,
    /// Voxel spacing sx,sy,sz in world units: of raw input, or instead of
    /// the one a file declares.
    #[arg(long, value_delimiter = ',')]
    pub spacing: Option<Vec<f64>>,
    /// Octaves K of the wavelet hierarchy (default: the largest K ≤ 10
    /// padding the volume by at most 15%).
    #[arg(long)]
    pub octaves: Option<u32>,
    /// Zarr input: the array to read, a path inside the group (default: the
    /// full resolution of the first OME-NGFF multiscale).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Zarr input: the index on the channel axis (default 0).
    #[arg(long)]
    pub channel: Option<usize>,
    /// Zarr input: the index on the time axis (default 0).
    #[arg(long)]
    pub timepoint: Option<usize>,
    /// DICOM input: the SeriesInstanceUID of the series to read, when a
    /// folder holds several.
    #[arg(long)]
    pub series: Option<String>,
    /// NRRD, MetaImage and .pvti input: read a detached data file (or a
    /// piece) outside the header's folder (refused by default: a header can
    /// name any file you can read).
    #[arg(long)]
    pub data_anywhere: bool,
}

/// What an input turned out to be.
pub enum Source {
    Volume(Volume),
    Store(Box<EncodedVolume>),
}

pub use tetralod::store::is_store;

impl InputArgs {
    /// A short human name of the input.
    pub fn describe(&self) -> String {
        match (&self.input, &self.synthetic) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(s)) => format!("synthetic {s}"),
            (None, None) => "no input".into(),
        }
    }

    /// `--dataset`, `--channel` and `--timepoint`: what to read of a Zarr
    /// image; `--series`: which series of a DICOM folder.
    pub fn selection(&self) -> ArraySelection {
        ArraySelection {
            dataset: self.dataset.clone(),
            channel: self.channel,
            timepoint: self.timepoint,
            series: self.series.clone(),
            data_anywhere: self.data_anywhere,
        }
    }

    /// `--spacing`, checked: three positive finite numbers.
    pub fn spacing(&self) -> Result<Option<[f64; 3]>> {
        let Some(s) = &self.spacing else {
            return Ok(None);
        };
        if s.len() != 3 {
            return Err(Error::invalid("--spacing needs 3 values sx,sy,sz"));
        }
        if s.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(Error::invalid(format!(
                "--spacing {},{},{}: every spacing must be a positive finite number",
                s[0], s[1], s[2]
            )));
        }
        Ok(Some([s[0], s[1], s[2]]))
    }

    fn raw_spec(&self) -> Result<Option<RawSpec>> {
        let spacing = self.spacing()?;
        match (&self.dims, &self.sample_type) {
            (None, None) => Ok(None),
            (Some(d), Some(t)) => {
                if d.len() != 3 {
                    return Err(Error::invalid(format!(
                        "--dims needs 3 values X,Y,Z, got {}",
                        d.len()
                    )));
                }
                let sample_type = SampleType::parse(t).ok_or_else(|| {
                    Error::invalid(format!("--type {t}: use u8, u16, i16 or f32"))
                })?;
                let big_endian = match self.endian.as_str() {
                    "little" => false,
                    "big" => true,
                    e => return Err(Error::invalid(format!("--endian {e}: use little or big"))),
                };
                let spacing = spacing.unwrap_or([1.0; 3]);
                Ok(Some(RawSpec {
                    dims: [d[0], d[1], d[2]],
                    sample_type,
                    big_endian,
                    spacing,
                }))
            }
            _ => Err(Error::invalid(
                "raw input needs both --dims X,Y,Z and --type u8|u16|i16|f32",
            )),
        }
    }

    /// The raw file and its layout when the input is a raw volume file
    /// (`--dims` and `--type` given), for readers that stream it.
    pub fn raw_file(&self) -> Result<Option<(PathBuf, RawSpec)>> {
        if self.synthetic.is_some() {
            return Ok(None);
        }
        match (&self.input, self.raw_spec()?) {
            (Some(path), Some(spec)) => Ok(Some((path.clone(), spec))),
            _ => Ok(None),
        }
    }

    /// The NRRD, NIfTI, TIFF file (or folder of TIFF slices) or Zarr folder
    /// the input names, if it is one (not raw, not a store, not synthetic):
    /// what the streamed encoder can read slice by slice.
    pub fn volume_file(&self) -> Result<Option<&Path>> {
        if self.synthetic.is_some() || self.raw_spec()?.is_some() {
            return Ok(None);
        }
        Ok(self
            .input
            .as_deref()
            .filter(|p| !is_store(p) && tetralod::input::Format::from_path(p).is_some()))
    }

    /// `result`, with a parameter error (what encoding the volume refused:
    /// its samples, its size for the octaves) turned into an error of the
    /// input file, so that the message names it.
    pub fn name_errors<T>(&self, result: Result<T>) -> Result<T> {
        match (result, &self.input) {
            (Err(Error::Invalid(message)), Some(path)) if self.synthetic.is_none() => {
                Err(Error::Format {
                    path: path.clone(),
                    message,
                })
            }
            (other, _) => other,
        }
    }

    /// The store the input names, if it is one (`None` for a synthetic
    /// field or a volume file).
    fn store_path(&self) -> Result<Option<&Path>> {
        if self.synthetic.is_some() {
            return Ok(None);
        }
        let path = self
            .input
            .as_ref()
            .ok_or_else(|| Error::invalid("give an input file or --synthetic NAME[:SIZE]"))?;
        Ok((self.raw_spec()?.is_none() && is_store(path)).then_some(path.as_path()))
    }

    /// Fails when `output` names the input file (or a link to it): writing
    /// it would replace the user's data with the result.
    pub fn refuse_as_output(&self, output: &Path) -> Result<()> {
        match &self.input {
            Some(input) if same_file(input, output) => Err(Error::invalid(format!(
                "{}: the output would replace the input {}; choose another output name",
                output.display(),
                input.display()
            ))),
            _ => Ok(()),
        }
    }

    /// Fails when a Zarr or DICOM selection is given for an input that is
    /// neither (a store or a synthetic field).
    pub fn refuse_selection(&self) -> Result<()> {
        self.selection().check_applies_to(&self.describe(), None)
    }

    /// Fails when `--octaves` contradicts the store's.
    fn check_store_octaves(&self, e: &EncodedVolume) -> Result<()> {
        match self.octaves {
            Some(k) if k != e.lattice.octaves => Err(Error::invalid(format!(
                "--octaves {k}: the store was encoded with {} octaves",
                e.lattice.octaves
            ))),
            _ => Ok(()),
        }
    }

    /// Reads the input as it is: a volume, or a store.
    pub fn open(&self) -> Result<Source> {
        if let Some(name) = &self.synthetic {
            self.refuse_selection()?;
            let (kind, size) = Synthetic::parse(name)?;
            return Ok(Source::Volume(synthetic::generate(kind, size)));
        }
        if let Some(path) = self.store_path()? {
            self.refuse_selection()?;
            return Ok(Source::Store(Box::new(tetralod::store::read_store(path)?)));
        }
        let path = self.input.as_ref().expect("store_path checked the input");
        let raw = self.raw_spec()?;
        let mut volume = tetralod::input::open_volume_with(path, raw.as_ref(), &self.selection())?;
        if let Some(note) = &volume.conversion {
            eprintln!("note: {}: {note}", path.display());
        }
        if raw.is_none() {
            if let Some(s) = self.spacing()? {
                volume.spacing = s;
            }
        }
        Ok(Source::Volume(volume))
    }

    /// The input as an encoded volume: a store as read, a volume encoded in
    /// memory (printing the octaves chosen).
    pub fn open_encoded(&self, quiet: bool) -> Result<EncodedVolume> {
        self.open_encoded_noting(quiet).map(|(e, _)| e)
    }

    /// [`InputArgs::open_encoded`], with how a volume file's samples were
    /// converted, if they were.
    pub fn open_encoded_noting(&self, quiet: bool) -> Result<(EncodedVolume, Option<String>)> {
        match self.open()? {
            Source::Store(e) => {
                self.check_store_octaves(&e)?;
                Ok((*e, None))
            }
            Source::Volume(v) => {
                let encode = crate::commands::encode::encode_with_progress;
                let e = self.name_errors(encode(&v, self.octaves, quiet))?;
                Ok((e, v.conversion))
            }
        }
    }

    /// The input as an encoded volume with its diamond metadata, for
    /// adaptive refinement: a store as read (its stored metadata), a volume
    /// encoded in memory with its metadata computed (printing how long that
    /// took unless `quiet`).
    pub fn open_adaptive(&self, quiet: bool) -> Result<(EncodedVolume, DiamondMeta)> {
        if let Some(path) = self.store_path()? {
            self.refuse_selection()?;
            let (e, meta) = tetralod::store::read_store_with_meta(path)?;
            self.check_store_octaves(&e)?;
            return Ok((e, meta));
        }
        let e = self.open_encoded(quiet)?;
        let t = Instant::now();
        let meta = crate::commands::encode::meta_with_progress(&e, quiet);
        if !quiet {
            eprintln!(
                "diamond metadata: computed in {:.3} s",
                t.elapsed().as_secs_f64()
            );
        }
        Ok((e, meta))
    }

    /// The input as an original volume (a store is decoded at full
    /// resolution) together with its encoding.
    pub fn open_both(&self, quiet: bool) -> Result<(Volume, EncodedVolume)> {
        match self.open()? {
            Source::Store(e) => Ok((e.input_volume(), *e)),
            Source::Volume(v) => {
                let e = crate::commands::encode::encode_with_progress(&v, self.octaves, quiet);
                Ok((v, self.name_errors(e)?))
            }
        }
    }
}

/// Whether `a` and `b` are one existing file (same device and inode where
/// the platform tells, else the same canonical path).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(input: Option<PathBuf>, synthetic: Option<&str>) -> InputArgs {
        InputArgs {
            input,
            synthetic: synthetic.map(str::to_string),
            dims: None,
            sample_type: None,
            endian: "little".into(),
            spacing: None,
            octaves: None,
            dataset: None,
            channel: None,
            timepoint: None,
            series: None,
            data_anywhere: false,
        }
    }

    #[test]
    fn open_adaptive_reads_stored_metadata_or_computes_it() {
        let dir = tempfile::tempdir().unwrap();
        let (e, meta) = args(None, Some("torus:17")).open_adaptive(true).unwrap();
        assert_eq!(meta, DiamondMeta::compute(&e));
        let path = dir.path().join("t.tlod");
        tetralod::store::write_store(&path, &e, &meta).unwrap();
        let store = args(Some(path.clone()), None);
        let (back, back_meta) = store.open_adaptive(true).unwrap();
        assert_eq!(back.coefficients, e.coefficients);
        assert_eq!(back_meta, meta);
        let mut wrong = store.clone();
        wrong.octaves = Some(e.lattice.octaves + 1);
        assert!(wrong.open_adaptive(true).is_err());
    }
}
