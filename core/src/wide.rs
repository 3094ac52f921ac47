//! Wide-vector builds of the training steps' element-wise loops, picked at run time.
//!
//! The crate is compiled for baseline x86-64, so the compiler vectorises our own loops with
//! 4-wide SSE2 only, while gemm picks its AVX-512 kernels at run time. [`wide_fn!`] compiles one
//! function three times (AVX-512, AVX2, baseline) and calls the widest the CPU has. Rust never
//! fuses a multiply and an add on its own, and every operation used here is correctly rounded
//! element by element, so the three builds give bit-identical results (a test checks it).

/// `wide_fn! { fn name(args) -> R { body } }` defines `name` with the body compiled for AVX-512
/// and AVX2 besides the baseline, and calls the widest the CPU supports. Functions the body calls
/// should be `#[inline]` so they are compiled into the wide build too.
macro_rules! wide_fn {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? { body($($arg),*) }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? { body($($arg),*) }
                if $crate::wide::level() >= 2 {
                    // SAFETY: `level` found AVX-512F on this CPU.
                    return unsafe { avx512($($arg),*) };
                }
                if $crate::wide::level() == 1 {
                    // SAFETY: `level` found AVX2 on this CPU.
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use wide_fn;

wide_fn! {
    /// a += b, element by element.
    pub(crate) fn add_into(a: &mut [f32], b: &[f32]) {
        a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
    }
}

/// The widest build this CPU runs: 2 for AVX-512F, 1 for AVX2, 0 for the baseline. The variable
/// FPL_SIMD=baseline (or avx2) caps it, for comparisons.
#[cfg(target_arch = "x86_64")]
pub(crate) fn level() -> u8 {
    use std::sync::OnceLock;
    static LEVEL: OnceLock<u8> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        let cap = match std::env::var("FPL_SIMD").as_deref() {
            Ok("baseline") => 0,
            Ok("avx2") => 1,
            _ => 2,
        };
        let found = if std::arch::is_x86_feature_detected!("avx512f") {
            2
        } else {
            u8::from(std::arch::is_x86_feature_detected!("avx2"))
        };
        cap.min(found)
    })
}

#[cfg(test)]
mod tests {
    wide_fn! {
        /// A loop with the operations the training steps use: products, sums, a division, a square root.
        fn mixed(x: &[f32], out: &mut [f32]) {
            for (o, &v) in out.iter_mut().zip(x) {
                *o = (v * 1.37 + 0.5) / ((v * v).sqrt() + 1e-8) - v * v * v;
            }
        }
    }

    /// `mixed`'s body, compiled for the baseline only.
    fn body_baseline(x: &[f32], out: &mut [f32]) {
        for (o, &v) in out.iter_mut().zip(x) {
            *o = (v * 1.37 + 0.5) / ((v * v).sqrt() + 1e-8) - v * v * v;
        }
    }

    #[test]
    fn every_build_gives_the_same_bits() {
        let x: Vec<f32> = (0..1037).map(|i| ((i as f32) * 0.731).sin() * 3.0).collect();
        let mut wide = vec![0f32; x.len()];
        mixed(&x, &mut wide);
        let mut base = vec![0f32; x.len()];
        body_baseline(&x, &mut base);
        assert!(wide.iter().zip(&base).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
