//! A cache hint for gathers whose addresses are known before their data is
//! needed.
//!
//! Contract: [`prefetch`] asks the CPU to start loading the cache line that holds
//! `value` and returns at once; it never changes a value or a result, only when
//! memory arrives. On targets other than x86-64 it does nothing.

/// Start loading the cache line of `value` into every cache level.
#[inline(always)]
pub fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch never faults and reads nothing architecturally; the
        // pointer comes from a reference, so it is valid anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((value as *const T).cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}
