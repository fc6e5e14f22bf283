//! Colour volumes (the paper's brain data, Figures 10 and 11): RGB u8
//! samples, each channel encoded independently as an ordinary scalar
//! volume (one store per channel), isosurfaces of the `V` channel of HSV
//! (`V = max(R, G, B)`), meshes with per-vertex colour, and colour slices.
//!
//! - Input: interleaved raw RGB u8 (`R G B R G B …`, x fastest), or a NRRD
//!   with a leading 3-vector axis (`dimension: 4`, `sizes: 3 X Y Z`).
//! - `V` at level `ℓ` is the per-vertex maximum of the three channels'
//!   `A_ℓ`, so at full resolution it is `max(R, G, B)` of the input; the
//!   isosurface is extracted from it as from any scalar level.
//! - A mesh vertex's colour is the three channels' level-`ℓ` values
//!   interpolated linearly on the tetrahedron holding it (along the
//!   crossing's edge: the linear interpolation of the edge's ends), / 255.
//! - Storage: one `.tlod` per channel beside each other, `NAME.r.tlod`,
//!   `NAME.g.tlod`, `NAME.b.tlod` ([`channel_store_paths`]); the store format
//!   is unchanged.

use crate::diamond::bounds::DiamondMeta;
use crate::error::{Error, Result};
use crate::image::RgbaImage;
use crate::input::nrrd::read_nrrd_channels;
use crate::input::volume::{SampleType, Volume};
use crate::mesh::Mesh;
use crate::paper::slice::{slice, LevelField, SlicePlane};
use crate::wavelet::encoded::EncodedVolume;
use std::path::{Path, PathBuf};

/// The channel names, in order.
pub const CHANNELS: [&str; 3] = ["r", "g", "b"];

/// An RGB volume as three scalar volumes (values 0 … 255).
#[derive(Clone, Debug)]
pub struct ColourVolume {
    /// The red, green and blue channels, in that order.
    pub channels: [Volume; 3],
}

impl ColourVolume {
    /// From interleaved samples `R G B R G B …` of `dims` voxels.
    pub fn from_interleaved(dims: [usize; 3], data: &[f32]) -> Result<Self> {
        let n = crate::input::volume::checked_voxel_count(dims)?;
        if data.len() != 3 * n {
            return Err(Error::invalid(format!(
                "colour volume of dims {}x{}x{} needs {} interleaved samples, got {}",
                dims[0],
                dims[1],
                dims[2],
                3 * n,
                data.len()
            )));
        }
        let channel = |c: usize| {
            let samples = data.iter().skip(c).step_by(3).copied().collect();
            Volume::new(dims, SampleType::U8, samples)
        };
        Ok(ColourVolume {
            channels: [channel(0)?, channel(1)?, channel(2)?],
        })
    }

    /// Samples per axis (the same for every channel).
    pub fn dims(&self) -> [usize; 3] {
        self.channels[0].dims
    }

    /// `V = max(R, G, B)` per voxel (HSV value), a u8 scalar volume.
    pub fn value_channel(&self) -> Volume {
        let [r, g, b] = &self.channels;
        let data = r
            .data
            .iter()
            .zip(&g.data)
            .zip(&b.data)
            .map(|((r, g), b)| r.max(*g).max(*b))
            .collect();
        let mut v = Volume::new(self.dims(), SampleType::U8, data).expect("same dims");
        v.spacing = r.spacing;
        v.origin = r.origin;
        v
    }
}

/// Reads interleaved raw RGB u8 of `dims` voxels (exactly `3·n` bytes).
pub fn read_rgb_raw(path: &Path, dims: [usize; 3], spacing: [f64; 3]) -> Result<ColourVolume> {
    let n = crate::input::volume::checked_voxel_count(dims)
        .map_err(|e| Error::format(path, e.to_string()))?;
    let bytes = crate::regular_file::read(path)?;
    if bytes.len() != 3 * n {
        return Err(Error::format(
            path,
            format!(
                "interleaved RGB u8 of dims {}x{}x{} needs {} bytes, the file has {}",
                dims[0],
                dims[1],
                dims[2],
                3 * n,
                bytes.len()
            ),
        ));
    }
    let data: Vec<f32> = bytes.iter().map(|&b| f32::from(b)).collect();
    let mut cv = ColourVolume::from_interleaved(dims, &data)?;
    for c in &mut cv.channels {
        c.spacing = spacing;
    }
    Ok(cv)
}

/// Reads a NRRD colour volume (a leading 3-vector axis of u8 samples).
pub fn read_rgb_nrrd(path: &Path) -> Result<ColourVolume> {
    let (v, _, channels) = read_nrrd_channels(path)?;
    if channels != 3 {
        return Err(Error::format(
            path,
            "not a colour volume: expected `dimension: 4` with `sizes: 3 X Y Z`",
        ));
    }
    if v.sample_type != SampleType::U8 {
        return Err(Error::format(
            path,
            format!(
                "colour samples must be uchar/uint8, not {}",
                v.sample_type.name()
            ),
        ));
    }
    let dims = [v.dims[0] / 3, v.dims[1], v.dims[2]];
    let mut cv = ColourVolume::from_interleaved(dims, &v.data)?;
    for c in &mut cv.channels {
        c.spacing = v.spacing;
        c.origin = v.origin;
    }
    Ok(cv)
}

/// The three channel stores of `path`: `NAME.tlod` → `NAME.r.tlod`,
/// `NAME.g.tlod`, `NAME.b.tlod`.
pub fn channel_store_paths(path: &Path) -> [PathBuf; 3] {
    CHANNELS.map(|c| path.with_extension(format!("{c}.tlod")))
}

/// The three channels encoded independently (one lattice for all).
#[derive(Clone, Debug)]
pub struct EncodedColour {
    /// The red, green and blue channels' hierarchies, in that order.
    pub channels: [EncodedVolume; 3],
}

impl EncodedColour {
    /// Encodes each channel with the same `octaves` (default: the
    /// automatic choice for the volume's size).
    pub fn encode(volume: &ColourVolume, octaves: Option<u32>) -> Result<Self> {
        let k = octaves
            .unwrap_or_else(|| crate::wavelet::lattice::Lattice::auto_octaves(volume.dims()));
        let [r, g, b] = &volume.channels;
        Ok(EncodedColour {
            channels: [
                EncodedVolume::encode(r, Some(k))?,
                EncodedVolume::encode(g, Some(k))?,
                EncodedVolume::encode(b, Some(k))?,
            ],
        })
    }

    /// Writes one store per channel ([`channel_store_paths`]), each with
    /// its diamond metadata; returns the paths.
    pub fn write_stores(&self, path: &Path) -> Result<[PathBuf; 3]> {
        let paths = channel_store_paths(path);
        for (e, p) in self.channels.iter().zip(&paths) {
            crate::store::write_store(p, e, &DiamondMeta::compute(e))?;
        }
        Ok(paths)
    }

    /// Reads the three channel stores of `path` and checks they belong
    /// together (same lattice and placement).
    pub fn read_stores(path: &Path) -> Result<Self> {
        let paths = channel_store_paths(path);
        let [r, g, b] = [0, 1, 2].map(|c| crate::store::read_store(&paths[c]));
        let channels = [r?, g?, b?];
        for (c, p) in channels.iter().zip(&paths).skip(1) {
            if c.lattice != channels[0].lattice
                || c.spacing != channels[0].spacing
                || c.origin != channels[0].origin
            {
                return Err(Error::format(
                    p,
                    format!(
                        "this channel's lattice or placement differs from {}'s",
                        paths[0].display()
                    ),
                ));
            }
        }
        Ok(EncodedColour { channels })
    }

    /// The three channels' level-`level` fields (`A_level`, decoded once).
    pub fn level_fields(&self, level: u32) -> Result<[LevelField; 3]> {
        let [r, g, b] = [0, 1, 2].map(|c| LevelField::with_wavelets(&self.channels[c], level));
        Ok([r?, g?, b?])
    }

    /// The padded `V` field of the channels' fields: the per-vertex maximum
    /// of their `A_level` (valid on the vertices of level ≤ `level`).
    pub fn value_field(fields: &[LevelField; 3]) -> Vec<f32> {
        let [r, g, b] = fields.each_ref().map(|f| &f.values);
        r.iter()
            .zip(g)
            .zip(b)
            .map(|((r, g), b)| r.max(*g).max(*b))
            .collect()
    }

    /// The isosurface `V = iso` of the uniform level `level`, coloured.
    pub fn value_isosurface(&self, level: u32, iso: f32) -> Result<Mesh> {
        let fields = self.level_fields(level)?;
        let values = Self::value_field(&fields);
        let (mut mesh, _) =
            crate::surface::uniform::extract_from_values(&self.channels[0], &values, level, iso);
        self.colour_mesh(&mut mesh, &fields);
        Ok(mesh)
    }

    /// Sets every vertex's colour from the channels' fields.
    pub fn colour_mesh(&self, mesh: &mut Mesh, fields: &[LevelField; 3]) {
        let e = &self.channels[0];
        let dims = e.lattice.dims;
        let colours = mesh
            .positions
            .iter()
            .map(|p| {
                // Back to index units, inside the box despite f32 rounding.
                let q: [f64; 3] = std::array::from_fn(|i| {
                    ((f64::from(p[i]) - e.origin[i]) / e.spacing[i])
                        .clamp(0.0, (dims[i] - 1) as f64)
                });
                fields
                    .each_ref()
                    .map(|f| (f.tetrahedral(q) / 255.0).clamp(0.0, 1.0) as f32)
            })
            .collect();
        mesh.colors = Some(colours);
    }

    /// A colour slice at `level` (with or without wavelets), white outside
    /// the volume; opaque.
    pub fn slice_image(
        &self,
        level: u32,
        plane: SlicePlane,
        with_wavelets: bool,
    ) -> Result<RgbaImage> {
        let mut slices = Vec::with_capacity(3);
        for e in &self.channels {
            let field = if with_wavelets {
                LevelField::with_wavelets(e, level)?
            } else {
                LevelField::without_wavelets(e, level)?
            };
            slices.push(slice(&field, plane)?);
        }
        let (w, h) = (slices[0].width, slices[0].height);
        let mut img = RgbaImage::filled(w as u32, h as u32, [0, 0, 0, 255]);
        for j in 0..h {
            for i in 0..w {
                let k = i + w * j;
                let c = if slices[0].values[k].is_nan() {
                    [255; 3]
                } else {
                    [0, 1, 2].map(|c| slices[c].values[k].round().clamp(0.0, 255.0) as u8)
                };
                img.set_rgb(i as u32, j as u32, c);
            }
        }
        Ok(img)
    }
}
