//! A volume after the wavelet transform: the lattice, the world placement
//! and the in-place coefficient array (coarsest approximations on the
//! stride-`2^K` grid, details everywhere else). This is what the store holds
//! and what every consumer (reconstruction, extraction, refinement) reads.

use crate::error::Result;
use crate::input::volume::{SampleType, Volume};
use crate::wavelet::lattice::{pad_with_range, Lattice};
use crate::wavelet::transform::Transform;

/// A wavelet-encoded volume: its lattice, world placement and the
/// coefficient array of the whole padded grid.
#[derive(Clone, Debug)]
pub struct EncodedVolume {
    /// The padded grid and octave count the coefficients live on.
    pub lattice: Lattice,
    /// World size of one voxel step per axis.
    pub spacing: [f64; 3],
    /// World position of sample (0, 0, 0).
    pub origin: [f64; 3],
    /// The type of the original samples (decides the error normalisation).
    pub sample_type: SampleType,
    /// `(min, max)` of the original (unpadded) samples.
    pub value_range: (f32, f32),
    /// `lattice.padded_len()` coefficients, x fastest (exact integers in
    /// [`Transform::Integer`] volumes).
    pub coefficients: Vec<f32>,
    /// The lifting arithmetic the coefficients were made with.
    pub transform: Transform,
}

impl EncodedVolume {
    /// Pads and encodes `volume` with `octaves` octaves (automatic rule when
    /// `None`).
    pub fn encode(volume: &Volume, octaves: Option<u32>) -> Result<Self> {
        Self::encode_with_progress(volume, octaves, |_, _| {})
    }

    /// [`EncodedVolume::encode`], calling `progress(octaves_done, octaves)`
    /// after each octave.
    pub fn encode_with_progress(
        volume: &Volume,
        octaves: Option<u32>,
        progress: impl FnMut(u32, u32),
    ) -> Result<Self> {
        Self::encode_with_transform(volume, octaves, Transform::F32, progress)
    }

    /// Encodes with the given lifting arithmetic. The integer transform
    /// needs u8, u16 or i16 samples holding integers.
    pub fn encode_with_transform(
        volume: &Volume,
        octaves: Option<u32>,
        transform: Transform,
        mut progress: impl FnMut(u32, u32),
    ) -> Result<Self> {
        check_transform(volume, transform)?;
        let lattice = Lattice::with_octaves(volume.dims, octaves)?;
        let (mut coefficients, value_range) = pad_with_range(&lattice, &volume.data);
        for octave in 0..lattice.octaves {
            transform.encode_octave(&lattice, &mut coefficients, octave);
            progress(octave + 1, lattice.octaves);
        }
        Ok(EncodedVolume {
            lattice,
            spacing: volume.spacing,
            origin: volume.origin,
            sample_type: volume.sample_type,
            value_range,
            coefficients,
            transform,
        })
    }

    /// A copy of the coefficients to decode in place, written by every
    /// thread (a fresh array's pages are mapped where they are first
    /// written, so the threads share those faults too).
    pub fn working_copy(&self) -> Vec<f32> {
        use rayon::prelude::*;
        const PIECE: usize = 1 << 16;
        let mut out = vec![0.0f32; self.coefficients.len()];
        out.par_chunks_mut(PIECE)
            .zip(self.coefficients.par_chunks(PIECE))
            .for_each(|(o, c)| o.copy_from_slice(c));
        out
    }

    /// The padded array holding `A_level` on every vertex of level ≤ `level`
    /// (details of finer levels elsewhere).
    pub fn approximation(&self, level: u32) -> Vec<f32> {
        let mut a = self.working_copy();
        self.transform
            .decode_levels(&self.lattice, &mut a, 0, level);
        a
    }

    /// The original-size volume reconstructed at `level`: every original
    /// sample is the level-`level` approximation interpolated at full
    /// resolution with all finer details set to zero (at level `3K` this is
    /// the input, within f32 rounding).
    pub fn reconstruct(&self, level: u32) -> Volume {
        let full = crate::wavelet::reconstruct::zero_detail_reconstruction(self, level);
        let data = crate::wavelet::lattice::unpad(&self.lattice, &full);
        let mut v = Volume::new(self.lattice.dims, SampleType::F32, data)
            .expect("dims were validated by the lattice");
        v.spacing = self.spacing;
        v.origin = self.origin;
        v.sample_type = self.sample_type;
        v
    }

    /// The volume this was encoded from: the level-`3K` reconstruction,
    /// rounded back to integers where the samples were integers (the f32
    /// transform returns them within f32 rounding; the integer one exactly).
    pub fn input_volume(&self) -> Volume {
        let mut v = self.reconstruct(self.lattice.finest_level());
        if v.sample_type != SampleType::F32 {
            v.data.iter_mut().for_each(|x| *x = x.round());
        }
        v
    }

    /// The original box `[0, n−1]` in world units: `(lo, hi)` corners.
    pub fn world_box(&self) -> ([f64; 3], [f64; 3]) {
        let hi = std::array::from_fn(|i| {
            self.origin[i] + self.spacing[i] * (self.lattice.dims[i] - 1) as f64
        });
        (self.origin, hi)
    }

    /// World position of a padded grid point.
    pub fn world(&self, p: [f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|i| (self.origin[i] + self.spacing[i] * p[i] as f64) as f32)
    }
}

/// Refuses a transform the samples cannot use: the integer one needs an
/// integer sample type of at most 16 bits and integer values.
pub fn check_transform(volume: &Volume, transform: Transform) -> Result<()> {
    if !transform.supports(volume.sample_type) {
        return Err(crate::Error::invalid(format!(
            "the {} transform needs u8, u16 or i16 samples, not {}",
            transform.name(),
            volume.sample_type.name()
        )));
    }
    if transform == Transform::F32 {
        crate::limits::check_f32_samples(&volume.data, "")?;
    }
    if transform == Transform::Integer {
        if let Some(v) = volume
            .data
            .iter()
            .find(|v| v.fract() != 0.0 || v.abs() > 65535.0)
        {
            return Err(crate::Error::invalid(format!(
                "the integer transform needs integer samples within 16 bits, found {v}"
            )));
        }
    }
    Ok(())
}
