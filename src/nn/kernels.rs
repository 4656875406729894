//! The MLP's and Adam's element-wise passes, compiled for AVX-512 and AVX2 besides the
//! baseline and picked at run time: the crate is built for plain x86-64, where these loops
//! run 4 lanes wide. Every path gives the same bits: IEEE operations lane by lane, no
//! reassociation, no FMA contraction (Rust contracts nothing), `tanh` in straight-line code.

use std::ops::{Add, AddAssign, Mul, Sub};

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

/// The scalars of the passes: f32 (training; its tanh is `tanh::tanh`) and f64 (gradient
/// checks; std's tanh).
pub trait Scalar: Copy + PartialOrd + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + AddAssign {
    const ZERO: Self;
    const ONE: Self;
    fn tanh_out(self) -> Self;
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    #[inline(always)]
    fn tanh_out(self) -> Self {
        super::tanh::tanh(self)
    }
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn tanh_out(self) -> Self {
        self.tanh()
    }
}

/// What follows a layer's product: ReLU (hidden layers) or the head's activation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Act {
    Relu,
    Linear,
    Tanh,
}

#[inline(always)]
fn relu<T: Scalar>(x: T) -> T {
    if x > T::ZERO { x } else { T::ZERO }
}

multiversion! {
    /// y ← act(y + b_j), column j of the column-major (B, n) block y, b of length n.
    pub fn bias_act<T: Scalar>(y: &mut [T], b: &[T], act: Act) {
        let rows = y.len() / b.len();
        for (col, &bj) in y.chunks_exact_mut(rows).zip(b) {
            // plain loops, not closures: they must inline into the instruction set's copy
            match act {
                Act::Relu => {
                    for v in col {
                        *v = relu(*v + bj);
                    }
                }
                Act::Linear => {
                    for v in col {
                        *v += bj;
                    }
                }
                Act::Tanh => {
                    for v in col {
                        *v = (*v + bj).tanh_out();
                    }
                }
            }
        }
    }
}

multiversion! {
    /// δ ← g ⊙ (1 - y²): back through y = tanh(·).
    pub fn tanh_grad<T: Scalar>(delta: &mut [T], g: &[T], y: &[T]) {
        for ((d, &g), &y) in delta.iter_mut().zip(g).zip(y) {
            *d = g * (T::ONE - y * y);
        }
    }
}

multiversion! {
    /// δ ← δ where the layer's output a > 0, else 0: back through a = relu(·).
    pub fn relu_grad<T: Scalar>(delta: &mut [T], a: &[T]) {
        for (d, &a) in delta.iter_mut().zip(a) {
            *d = if a > T::ZERO { *d } else { T::ZERO };
        }
    }
}

multiversion! {
    /// θ' ← θ' + τ(θ - θ').
    pub fn polyak<T: Scalar>(target: &mut [T], online: &[T], tau: T) {
        for (t, &o) in target.iter_mut().zip(online) {
            *t += tau * (o - *t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The dispatched kernels (vector bodies and their remainders) against plain scalar loops,
    /// bit for bit, on blocks whose lengths are not multiples of the vector width.
    #[test]
    fn kernels_are_their_scalar_loops() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        for (rows, cols) in [(1, 1), (1, 4), (7, 3), (33, 5), (128, 64)] {
            let mut v =
                |scale: f32| -> Vec<f32> { (0..rows * cols).map(|_| scale * rng.random_range(-1.0..1.0)).collect() };
            let (y, g, a, b) = (v(4.0), v(1.0), v(1.0), v(1.0)[..cols].to_vec());
            let each = |f: &dyn Fn(f32, f32) -> f32| -> Vec<f32> {
                y.iter().enumerate().map(|(i, &v)| f(v, b[i / rows])).collect()
            };
            let run = |act| {
                let mut out = y.clone();
                bias_act(&mut out, &b, act);
                out
            };
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&run(Act::Relu)), bits(&each(&|v, b| relu(v + b))));
            assert_eq!(bits(&run(Act::Tanh)), bits(&each(&|v, b| crate::nn::tanh::tanh(v + b))));
            assert_eq!(bits(&run(Act::Linear)), bits(&each(&|v, b| v + b)));
            let mut d = y.clone();
            tanh_grad(&mut d, &g, &a);
            let want: Vec<f32> = g.iter().zip(&a).map(|(&g, &y)| g * (1.0 - y * y)).collect();
            assert_eq!(bits(&d), bits(&want));
            let mut d = y.clone();
            relu_grad(&mut d, &a);
            let want: Vec<f32> = y.iter().zip(&a).map(|(&d, &a)| if a > 0.0 { d } else { 0.0 }).collect();
            assert_eq!(bits(&d), bits(&want));
            let mut t = y.clone();
            polyak(&mut t, &g, 0.005);
            let want: Vec<f32> = y.iter().zip(&g).map(|(&t, &o)| t + 0.005 * (o - t)).collect();
            assert_eq!(bits(&t), bits(&want));
        }
    }
}
