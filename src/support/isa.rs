//! The vector instruction set every kernel runs on: detected once, capped by
//! `RAYVIS_ISA`, forced per thread by tests, and one way to write a kernel that
//! is compiled for each level.
//!
//! Contract.
//! - [`Isa`] lists the levels in increasing order; each level includes those
//!   below it. On x86-64: [`Isa::Baseline`] (the crate's build target, SSE2),
//!   [`Isa::Avx2`] (AVX2 and FMA) and [`Isa::Avx512`] (AVX-512 F, DQ, VL and BW,
//!   with AVX2 and FMA). On any other architecture only `Baseline` exists; an
//!   aarch64 level (NEON or SVE kernels) would be a new variant, detected in
//!   [`detected`] and given a wrapper in [`multiversion!`](crate::multiversion).
//! - [`detected`] is the highest level this CPU supports, asked once per process.
//! - [`active`] is the level kernels run at: the calling thread's forced level
//!   while inside [`with_isa`], otherwise the process level, which is
//!   [`detected`] capped by the environment variable `RAYVIS_ISA`
//!   (`baseline`, `avx2` or `avx512`; read once). A cap above the CPU's level
//!   gives the CPU's level; an unknown value is reported once on stderr and
//!   ignored by the library, and refused by the command line
//!   ([`check_environment`], exit code 2).
//! - [`with_isa`] forces a level on the calling thread only: work it hands to
//!   other threads runs at the process level, so tests of parallel code force
//!   the level inside a one-thread pool.
//! - [`multiversion!`](crate::multiversion) defines a function from an
//!   `#[inline(always)]` body, compiled once per level and chosen by [`active`]
//!   on every call. Objects that run one kernel many times (the BVH) may instead
//!   read [`active`] once when they are built, as long as tests can choose.
//!
//! Which results are the same at every level is each kernel's own promise,
//! stated in its module: plain loops of correctly rounded operations (Rust never
//! contracts `a · b + c` into a fused multiply-add) give the same bits on every
//! level; kernels written with fused multiply-adds do not match a baseline
//! fallback bit for bit. Each kernel's tests run every level of
//! [`available_levels`] and check its promise.

use std::cell::Cell;
use std::sync::OnceLock;

/// A level of vector instructions (module docs), in increasing order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Isa {
    /// What the crate is built for (x86-64: SSE2), on every CPU.
    Baseline,
    /// x86-64 with AVX2 and FMA: 8 lanes of f32.
    Avx2,
    /// x86-64 with AVX-512 F, DQ, VL and BW (and AVX2, FMA): 16 lanes of f32,
    /// 64-bit lane multiplies.
    Avx512,
}

/// Every level, lowest first.
pub const ALL: [Isa; 3] = [Isa::Baseline, Isa::Avx2, Isa::Avx512];

/// The environment variable that caps the process level.
pub const ENVIRONMENT_VARIABLE: &str = "RAYVIS_ISA";

impl Isa {
    /// The level's name as `RAYVIS_ISA` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// The level named `name` (as [`Isa::name`] spells it, any case).
    pub fn parse(name: &str) -> Option<Isa> {
        ALL.into_iter()
            .find(|isa| isa.name().eq_ignore_ascii_case(name.trim()))
    }
}

/// The highest level this CPU supports (asked once).
pub fn detected() -> Isa {
    static DETECTED: OnceLock<Isa> = OnceLock::new();
    *DETECTED.get_or_init(detect)
}

/// Ask the CPU.
fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        let avx512 = avx2
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512bw");
        if avx512 {
            return Isa::Avx512;
        }
        if avx2 {
            return Isa::Avx2;
        }
    }
    Isa::Baseline
}

/// The cap `RAYVIS_ISA` sets: `Ok(None)` when unset or empty, `Err(value)` when
/// it names no level.
fn environment_cap() -> std::result::Result<Option<Isa>, String> {
    match std::env::var(ENVIRONMENT_VARIABLE) {
        Ok(value) if value.trim().is_empty() => Ok(None),
        Ok(value) => Isa::parse(&value).map(Some).ok_or(value),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(value)) => Err(value.to_string_lossy().into_owned()),
    }
}

/// The level of every thread outside [`with_isa`]: [`detected`] capped by
/// `RAYVIS_ISA` (read once).
pub fn process_level() -> Isa {
    static LEVEL: OnceLock<Isa> = OnceLock::new();
    *LEVEL.get_or_init(|| match environment_cap() {
        Ok(Some(cap)) => cap.min(detected()),
        Ok(None) => detected(),
        Err(value) => {
            use std::io::Write;
            // Best effort: a closed stderr must not stop the kernels.
            let _ = writeln!(
                std::io::stderr(),
                "rayvis: warning: {ENVIRONMENT_VARIABLE}={value:?} names no level \
                 (baseline, avx2, avx512); ignored"
            );
            detected()
        }
    })
}

/// An input error when `RAYVIS_ISA` is set to something that names no level.
pub fn check_environment() -> crate::Result<()> {
    environment_cap().map(|_| ()).map_err(|value| {
        crate::Error::input(format!(
            "{ENVIRONMENT_VARIABLE}: {value:?} names no instruction set level \
             (expected baseline, avx2 or avx512)"
        ))
    })
}

thread_local! {
    /// The level [`with_isa`] forces on this thread.
    static FORCED: Cell<Option<Isa>> = const { Cell::new(None) };
}

/// The level kernels run at on this thread (module docs).
#[inline]
pub fn active() -> Isa {
    FORCED.with(Cell::get).unwrap_or_else(process_level)
}

/// Every level this CPU runs, lowest first (what per-kernel tests loop over).
pub fn available_levels() -> Vec<Isa> {
    ALL.into_iter().filter(|&isa| isa <= detected()).collect()
}

/// Run `work` with kernels on this thread at `level` (capped by [`detected`]),
/// then restore the thread's previous level, also if `work` panics.
pub fn with_isa<T>(level: Isa, work: impl FnOnce() -> T) -> T {
    struct Restore(Option<Isa>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.with(|forced| forced.set(self.0));
        }
    }
    let _restore = Restore(FORCED.with(|forced| forced.replace(Some(level.min(detected())))));
    work()
}

/// Define a function that runs an `#[inline(always)]` body compiled for the
/// [`active`] level: the body once per level, each copy with that level's
/// `#[target_feature]`s, so the compiler vectorises the same loops for each.
///
/// ```ignore
/// multiversion! {
///     /// Docs of the dispatching function.
///     pub fn add_column_sums(columns: usize, z: &[f32], sums: &mut [f32]) => add_column_sums_body
/// }
/// ```
///
/// The arguments are passed on unchanged; the body may return a value
/// (`fn name(args) -> Type => body`).
#[macro_export]
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $body:path) => {
        $(#[$meta])*
        #[inline]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                /// The body compiled for AVX-512.
                ///
                /// # Safety
                /// The CPU must support `Isa::Avx512`.
                #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                /// The body compiled for AVX2.
                ///
                /// # Safety
                /// The CPU must support `Isa::Avx2`.
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                match $crate::support::isa::active() {
                    // SAFETY: `active` never exceeds the detected level.
                    $crate::support::isa::Isa::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    $crate::support::isa::Isa::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::support::isa::Isa::Baseline => {}
                }
            }
            $body($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_parse_by_name_and_are_ordered() {
        for isa in ALL {
            assert_eq!(Isa::parse(isa.name()), Some(isa));
            assert_eq!(Isa::parse(&isa.name().to_uppercase()), Some(isa));
        }
        assert_eq!(Isa::parse("sse9"), None);
        assert!(Isa::Baseline < Isa::Avx2 && Isa::Avx2 < Isa::Avx512);
    }

    #[test]
    fn forcing_a_level_holds_on_this_thread_only_and_is_restored() {
        let outside = active();
        let levels = available_levels();
        assert_eq!(levels[0], Isa::Baseline);
        assert_eq!(*levels.last().unwrap(), detected());
        for &level in &levels {
            with_isa(level, || {
                assert_eq!(active(), level);
                // Another thread keeps the process level.
                let other = std::thread::spawn(active).join().unwrap();
                assert_eq!(other, process_level());
                // Nested, then back.
                with_isa(Isa::Baseline, || assert_eq!(active(), Isa::Baseline));
                assert_eq!(active(), level);
            });
        }
        assert_eq!(active(), outside);
        // Above the CPU: capped; restored after a panic too.
        with_isa(Isa::Avx512, || assert_eq!(active(), detected()));
        let caught = std::panic::catch_unwind(|| with_isa(Isa::Baseline, || panic!("inside")));
        assert!(caught.is_err());
        assert_eq!(active(), outside);
    }

    crate::multiversion! {
        /// Sum of squares, multiversioned (test kernel).
        fn sum_of_squares(values: &[f32]) -> f32 => sum_of_squares_body
    }

    #[inline(always)]
    fn sum_of_squares_body(values: &[f32]) -> f32 {
        values.iter().map(|v| v * v).fold(0.0, |a, b| a + b)
    }

    #[test]
    fn a_multiversioned_kernel_gives_the_same_bits_at_every_level() {
        let values: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin()).collect();
        let expected = sum_of_squares_body(&values);
        for level in available_levels() {
            let got = with_isa(level, || sum_of_squares(&values));
            assert_eq!(got.to_bits(), expected.to_bits(), "{level:?}");
        }
    }
}
