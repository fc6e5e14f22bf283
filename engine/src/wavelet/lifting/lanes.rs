//! The lane width of the row kernels: the [`Vector`] operations they are
//! written in, [`NoLanes`] (scalar loops only) and [`Lanes`], the widest
//! vectors the CPU and the octave's sample stride allow. The x86-64 vector
//! types are in `simd`.

/// A few SIMD lanes of `f32`, or none (`N = 0`: scalar code only).
///
/// # Safety
/// The methods need the instruction set of the type (checked by the caller)
/// and pointers valid for `N` elements.
pub(super) trait Vector: Copy {
    /// The number of lanes (0: no vector code).
    const N: usize;
    /// `N` values from `p` (unaligned).
    unsafe fn load(p: *const f32) -> Self;
    /// The lanes to `p` (unaligned).
    unsafe fn store(self, p: *mut f32);
    /// `x` in every lane.
    unsafe fn splat(x: f32) -> Self;
    /// Lane-wise sum.
    unsafe fn add(self, other: Self) -> Self;
    /// Lane-wise product.
    unsafe fn mul(self, other: Self) -> Self;
    /// Even lanes from `self`, odd lanes from `other`.
    unsafe fn even_from(self, other: Self) -> Self;
    /// Odd lanes from `self`, even lanes from `other`.
    unsafe fn odd_from(self, other: Self) -> Self;
}

/// No vector lanes: the kernels run their scalar loops only.
#[derive(Clone, Copy)]
pub(super) struct NoLanes;

impl Vector for NoLanes {
    const N: usize = 0;
    unsafe fn load(_: *const f32) -> Self {
        unreachable!()
    }
    unsafe fn store(self, _: *mut f32) {
        unreachable!()
    }
    unsafe fn splat(_: f32) -> Self {
        unreachable!()
    }
    unsafe fn add(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn mul(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn even_from(self, _: Self) -> Self {
        unreachable!()
    }
    unsafe fn odd_from(self, _: Self) -> Self {
        unreachable!()
    }
}

/// The vector width the kernels of an octave use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Lanes {
    /// Scalar loops with the row's sample stride.
    Scalar,
    /// 4-lane SSE2 (the x86-64 baseline), unit stride only.
    #[cfg(target_arch = "x86_64")]
    Sse,
    /// 8-lane AVX, unit stride only, when the CPU has it.
    #[cfg(target_arch = "x86_64")]
    Avx,
}

impl Lanes {
    /// The widest kernels usable for rows with sample stride `stride`.
    pub(super) fn detect(stride: usize) -> Lanes {
        if stride != 1 {
            return Lanes::Scalar;
        }
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") {
                Lanes::Avx
            } else {
                Lanes::Sse
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Lanes::Scalar
    }
}
