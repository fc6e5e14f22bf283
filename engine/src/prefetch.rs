//! Cache hints for loops that visit data in no spatial order (the bounds of
//! a selection's diamonds, a level's scattered points): asking for an item
//! a few iterations before its use lets its cache miss overlap the work in
//! between. A hint changes no result.

/// How many items ahead of its use a loop asks for an item's data.
const AHEAD: usize = 8;

/// The items in order, `hint` called with the item [`AHEAD`] places
/// further on before each is given out (the loop's one way to look ahead).
#[inline(always)]
pub(crate) fn looking_ahead<T: Copy, S: AsRef<[T]>>(
    items: S,
    hint: impl Fn(T),
) -> impl Iterator<Item = T> {
    (0..items.as_ref().len()).map(move |i| {
        let items = items.as_ref();
        if let Some(&ahead) = items.get(i + AHEAD) {
            hint(ahead);
        }
        items[i]
    })
}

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
