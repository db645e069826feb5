//! Runtime choice between an AVX2 build and the plain build of a vectorisable loop.
//!
//! The plain build is what every CPU without AVX2 runs (ARM, older x86). Set the environment
//! variable `ADR_SIMD=plain` (read once, at the first call) or call [`force_plain`] to run it on
//! an AVX2 machine too; the test suite and `.ci/run` do, so both builds are tested.

use std::sync::atomic::{AtomicU8, Ordering};

/// 0: not yet decided; 1: AVX2 where the CPU has it; 2: plain everywhere.
static MODE: AtomicU8 = AtomicU8::new(0);

/// The environment variable that forces the plain build (`ADR_SIMD=plain`).
pub const ENV_VAR: &str = "ADR_SIMD";

/// Whether the plain build is forced (by [`ENV_VAR`] or [`force_plain`]).
#[inline(always)]
pub fn plain_forced() -> bool {
    match MODE.load(Ordering::Relaxed) {
        1 => false,
        2 => true,
        _ => decide(),
    }
}

/// The first call's decision, from [`ENV_VAR`] (out of line: the hot loops inline only the
/// load above).
#[cold]
#[inline(never)]
fn decide() -> bool {
    let plain = std::env::var(ENV_VAR).is_ok_and(|v| v.eq_ignore_ascii_case("plain"));
    MODE.store(if plain { 2 } else { 1 }, Ordering::Relaxed);
    plain
}

/// Force (or stop forcing) the plain build of every AVX2 loop, process-wide. Both builds give
/// the same values, so flipping this while other threads run changes no result.
pub fn force_plain(on: bool) {
    MODE.store(if on { 2 } else { 1 }, Ordering::Relaxed);
}

/// The build the loops run now: `"avx2"` or `"plain"`.
pub fn active_path() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if !plain_forced() && std::arch::is_x86_feature_detected!("avx2") {
        return "avx2";
    }
    "plain"
}

/// `avx2_or_plain! { /// docs  vis fn name(args) -> ret { body } }` defines `name`, whose
/// `body` is compiled twice, with AVX2 and without, and runs the AVX2 build where the CPU has
/// it (detected at run time) unless [`plain_forced`]. The two give the same values when `body`
/// uses only correctly rounded operations (no fused multiply-add), as every user in this crate
/// does. Not for methods or generic functions.
macro_rules! avx2_or_plain {
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                if !$crate::simd::plain_forced() && std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            // out of line, so that the dispatch itself stays a few instructions (inlined
            // here, the plain build's frame was set up on every call, AVX2 or not)
            #[inline(never)]
            #[allow(clippy::too_many_arguments)]
            fn plain($($arg: $ty),*) $(-> $ret)? {
                body($($arg),*)
            }
            plain($($arg),*)
        }
    };
}
