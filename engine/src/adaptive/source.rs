//! Where the engine's data come from: [`VolumeSource`] gives the lattice and
//! placement, coefficient sources for the local decoders and the diamonds'
//! bounds for the selection; [`InMemory`] (an encoded volume and its
//! metadata) and a [`DiskVolume`] (a store read chunk by chunk) implement
//! it, and the engine runs the same code over either (static dispatch).

use crate::decode::local_decode::CoefficientSource;
use crate::diamond::bounds::DiamondMeta;
use crate::error::Error;
use crate::selection::DiamondBounds;
use crate::store::disk_volume::DiskVolume;
use crate::wavelet::encoded::EncodedVolume;
use crate::wavelet::lattice::Lattice;
use std::sync::Arc;

/// for the local decoders and the diamonds' bounds for the selection.
pub trait VolumeSource: Send + Sync {
    /// The coefficients a local decoder reads.
    type Coefficients: CoefficientSource + Send;
    /// The diamonds' bounds the selection reads.
    type Bounds: DiamondBounds + Sync;

    /// The lattice of the encoded volume.
    fn lattice(&self) -> &Lattice;
    /// World units per lattice step along each axis.
    fn spacing(&self) -> [f64; 3];
    /// The world position of lattice point 0.
    fn origin(&self) -> [f64; 3];
    /// A handle for one decoder.
    fn coefficient_source(&self) -> Self::Coefficients;
    /// The diamonds' bounds.
    fn bounds(&self) -> &Self::Bounds;
    /// Decoder cache entries beyond which a decoder's cache is cleared
    /// between frames.
    fn decoder_cache_limit(&self) -> usize {
        (self.lattice().padded_len() / 4).max(1 << 20)
    }
    /// Bytes of remembered vertex values beyond which they are dropped
    /// between frames (they are a cache: dropping costs decoding again).
    fn shown_limit_bytes(&self) -> usize {
        usize::MAX
    }
    /// The whole encoded volume, when it is in memory: a rebuild then
    /// decodes its vertices' values in bulk instead of one by one.
    fn in_memory_coefficients(&self) -> Option<&EncodedVolume> {
        None
    }
    /// Called at the start of every frame.
    fn begin_frame(&self) {}
    /// A read error since the last frame, if any.
    fn take_error(&self) -> Option<Error> {
        None
    }
    /// Chunks found missing during the frame (progressive reading).
    fn missing_chunks(&self) -> usize {
        0
    }
    /// Whether [`VolumeSource::prefetch_split`] does anything.
    fn prefetches(&self) -> bool {
        false
    }
    /// Asks for the data that splitting `v` (with children `children`) will
    /// need, without waiting.
    fn prefetch_split(&self, _v: [u32; 3], _children: &[[u32; 3]]) {}
}

/// An encoded volume and its diamond metadata, in memory.
#[derive(Clone)]
pub struct InMemory {
    /// The encoded volume.
    pub encoded: Arc<EncodedVolume>,
    /// Its diamonds' metadata.
    pub meta: Arc<DiamondMeta>,
}

impl VolumeSource for InMemory {
    type Coefficients = Arc<EncodedVolume>;
    type Bounds = DiamondMeta;

    fn lattice(&self) -> &Lattice {
        &self.encoded.lattice
    }
    fn spacing(&self) -> [f64; 3] {
        self.encoded.spacing
    }
    fn origin(&self) -> [f64; 3] {
        self.encoded.origin
    }
    fn coefficient_source(&self) -> Arc<EncodedVolume> {
        self.encoded.clone()
    }
    fn bounds(&self) -> &DiamondMeta {
        &self.meta
    }
    fn in_memory_coefficients(&self) -> Option<&EncodedVolume> {
        Some(&self.encoded)
    }
}

impl VolumeSource for Arc<DiskVolume> {
    type Coefficients = Arc<DiskVolume>;
    type Bounds = DiskVolume;

    fn lattice(&self) -> &Lattice {
        DiskVolume::lattice(self)
    }
    fn spacing(&self) -> [f64; 3] {
        DiskVolume::spacing(self)
    }
    fn origin(&self) -> [f64; 3] {
        DiskVolume::origin(self)
    }
    fn coefficient_source(&self) -> Arc<DiskVolume> {
        self.clone()
    }
    fn bounds(&self) -> &DiskVolume {
        self
    }
    fn decoder_cache_limit(&self) -> usize {
        // A decoder entry costs a few tens of bytes: together the decoders
        // stay near the chunk cache's size.
        let workers = rayon::current_num_threads().max(1);
        (self.cache().limit_bytes() / 32 / workers).max(1 << 14)
    }
    fn shown_limit_bytes(&self) -> usize {
        self.cache().limit_bytes().max(1 << 22)
    }
    fn begin_frame(&self) {
        DiskVolume::begin_frame(self)
    }
    fn take_error(&self) -> Option<Error> {
        DiskVolume::take_error(self)
    }
    fn missing_chunks(&self) -> usize {
        DiskVolume::missing_chunks(self)
    }
    fn prefetches(&self) -> bool {
        self.is_progressive()
    }
    fn prefetch_split(&self, v: [u32; 3], children: &[[u32; 3]]) {
        DiskVolume::prefetch_split(self, v, children)
    }
}
