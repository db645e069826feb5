//! Runtime choice between an AVX2 build and the plain build of a vectorisable loop.

/// `avx2_or_plain! { /// docs  vis fn name(args) -> ret { body } }` defines `name`, whose
/// `body` is compiled twice, with AVX2 and without, and runs the AVX2 build where the CPU has
/// it (detected at run time). The two give the same values when `body` uses only correctly
/// rounded operations (no fused multiply-add), as every user in this crate does. Not for
/// methods or generic functions.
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
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
