//! The x86-64 vector types of the row kernels: [`Sse`] (SSE2, the x86-64
//! baseline) and [`Avx`] (chosen at run time), and [`run_pass_avx`], the
//! pass runner compiled with AVX enabled so the kernels inlined into it
//! use 8-lane instructions.

use super::lanes::Vector;
use super::passes::{run_pass_with, RowAccess};
use super::schedule::{Direction, Substep};
use std::arch::x86_64::*;

/// SSE2 (always present on x86-64).
#[derive(Clone, Copy)]
pub(super) struct Sse(__m128);

impl Vector for Sse {
    const N: usize = 4;
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        // SAFETY: `p` valid for 4 elements (caller).
        Sse(unsafe { _mm_loadu_ps(p) })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        // SAFETY: as `load`.
        unsafe { _mm_storeu_ps(p, self.0) }
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        Sse(unsafe { _mm_set1_ps(x) })
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        Sse(unsafe { _mm_add_ps(self.0, o.0) })
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        Sse(unsafe { _mm_mul_ps(self.0, o.0) })
    }
    #[inline(always)]
    unsafe fn even_from(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        unsafe {
            let m = _mm_castsi128_ps(_mm_setr_epi32(-1, 0, -1, 0));
            Sse(_mm_or_ps(_mm_and_ps(m, self.0), _mm_andnot_ps(m, o.0)))
        }
    }
    #[inline(always)]
    unsafe fn odd_from(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        unsafe { o.even_from(self) }
    }
}

/// AVX, chosen at run time.
#[derive(Clone, Copy)]
pub(super) struct Avx(__m256);

impl Vector for Avx {
    const N: usize = 8;
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        // SAFETY: `p` valid for 8 elements, AVX present (caller).
        Avx(unsafe { _mm256_loadu_ps(p) })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        // SAFETY: as `load`.
        unsafe { _mm256_storeu_ps(p, self.0) }
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        // SAFETY: AVX present (caller).
        Avx(unsafe { _mm256_set1_ps(x) })
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        Avx(unsafe { _mm256_add_ps(self.0, o.0) })
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        Avx(unsafe { _mm256_mul_ps(self.0, o.0) })
    }
    #[inline(always)]
    unsafe fn even_from(self, o: Self) -> Self {
        // SAFETY: as `splat`. Mask bit i set: lane i from `o`.
        Avx(unsafe { _mm256_blend_ps::<0b1010_1010>(self.0, o.0) })
    }
    #[inline(always)]
    unsafe fn odd_from(self, o: Self) -> Self {
        // SAFETY: as `splat`.
        Avx(unsafe { _mm256_blend_ps::<0b1010_1010>(o.0, self.0) })
    }
}

/// [`super::passes::run_pass`] compiled for AVX.
///
/// # Safety
/// As [`super::passes::run_pass`], and the CPU has AVX.
#[target_feature(enable = "avx")]
pub(super) unsafe fn run_pass_avx<R: RowAccess>(
    rows: &R,
    dir: Direction,
    pass: &[(Substep, usize)],
    task: usize,
    r0: usize,
    r1: usize,
) {
    // SAFETY: forwarded contract.
    unsafe { run_pass_with::<Avx, R>(rows, dir, pass, task, r0, r1) }
}
