//! Functions compiled for AVX-512 and AVX2 besides the baseline and picked at run time: the
//! crate is built for plain x86-64, where loops run 4 lanes wide. Used by the learner's
//! element-wise passes (nn/kernels.rs) and the learned actuator's pass (sim/learned.rs).

/// `$vis fn $name<T: Bound>(args) body` compiled three times (AVX-512, AVX2, baseline); the
/// first the CPU has runs. The body is inlined into each, so its loops vectorise for that
/// instruction set.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident $(<$t:ident: $bound:path>)? ($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        $vis fn $name $(<$t: $bound>)? ($($arg: $ty),*) {
            #[inline(always)]
            fn body $(<$t: $bound>)? ($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn v4 $(<$t: $bound>)? ($($arg: $ty),*) { body($($arg),*) }
                #[target_feature(enable = "avx2")]
                fn v3 $(<$t: $bound>)? ($($arg: $ty),*) { body($($arg),*) }
                if std::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has the feature the function is compiled for.
                    return unsafe { v4($($arg),*) };
                }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: as above.
                    return unsafe { v3($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use multiversion;
