//! Cache hints for loops that visit data in no spatial order (the bounds of
//! a selection's diamonds, a level's scattered points): asking for an item
//! a few iterations before its use lets its cache miss overlap the work in
//! between. A hint changes no result.

/// Asks the cache for `items[i]` (nothing when `i` is out of bounds or the
/// target has no prefetch instruction).
#[inline(always)]
pub(crate) fn prefetch<T>(items: &[T], i: usize) {
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (items, i);
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = items.get(i) {
        // SAFETY: a prefetch neither reads memory architecturally nor
        // faults, whatever the address (here one inside `items`); SSE is in
        // the x86_64 baseline.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                (x as *const T).cast::<i8>(),
            )
        }
    }
}
