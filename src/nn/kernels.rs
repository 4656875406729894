//! The MLP's and Adam's element-wise passes, compiled for AVX-512 and AVX2 besides the
//! baseline and picked at run time: the crate is built for plain x86-64, where these loops
//! run 4 lanes wide. Every path gives the same bits: IEEE operations lane by lane, no
//! reassociation, no FMA contraction (Rust contracts nothing), `tanh` in straight-line code.

use std::ops::{Add, AddAssign, Mul, Sub};

pub(crate) use crate::simd::multiversion;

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

/// Rows `rows_to_columns` takes at a time: one AVX-512 register's lanes.
pub const BLOCK_ROWS: usize = 16;

/// Rows into a column-major block: `dst[j·ld + r0 + t] = rows[t][j]` for every row given
/// (at most `BLOCK_ROWS`, all of one width); the rows given as None are left as they were. A replay's
/// transitions are rows, a batch's matrices columns: AVX-512 turns 16 × 16 of them at a time
/// in registers (AVX2 8 × 8) instead of 256 scattered stores.
pub fn rows_to_columns(dst: &mut [f32], ld: usize, r0: usize, rows: &[Option<&[f32]>]) {
    let Some(w) = rows.iter().flatten().map(|r| r.len()).next() else { return };
    assert!(rows.len() <= BLOCK_ROWS && r0 + rows.len() <= ld && w * ld <= dst.len());
    assert!(rows.iter().flatten().all(|r| r.len() == w), "rows of different widths");
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F; the asserts keep every store inside `dst`, every load
        // inside its row.
        unsafe { avx512::rows_to_columns(dst, ld, r0, rows, w) };
        return;
    } else if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2; the same asserts bound the stores and loads.
        unsafe { avx2::rows_to_columns(dst, ld, r0, rows, w) };
        return;
    }
    plain_rows_to_columns(dst, ld, r0, rows);
}

fn plain_rows_to_columns(dst: &mut [f32], ld: usize, r0: usize, rows: &[Option<&[f32]>]) {
    for (t, row) in rows.iter().enumerate() {
        for (j, &v) in row.iter().flat_map(|r| r.iter().enumerate()) {
            dst[j * ld + r0 + t] = v;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// r[q] ← column q of the 16 × 16 block whose rows are r.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn transpose16(r: &mut [__m512; 16]) {
        let mut t = [_mm512_setzero_ps(); 16];
        for i in 0..8 {
            t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        for b in (0..16).step_by(4) {
            r[b] = _mm512_shuffle_ps::<0x44>(t[b], t[b + 2]);
            r[b + 1] = _mm512_shuffle_ps::<0xEE>(t[b], t[b + 2]);
            r[b + 2] = _mm512_shuffle_ps::<0x44>(t[b + 1], t[b + 3]);
            r[b + 3] = _mm512_shuffle_ps::<0xEE>(t[b + 1], t[b + 3]);
        }
        for b in [0, 8] {
            for i in 0..4 {
                t[b + i] = _mm512_shuffle_f32x4::<0x88>(r[b + i], r[b + 4 + i]);
                t[b + 4 + i] = _mm512_shuffle_f32x4::<0xDD>(r[b + i], r[b + 4 + i]);
            }
        }
        for i in 0..8 {
            r[i] = _mm512_shuffle_f32x4::<0x88>(t[i], t[8 + i]);
            r[8 + i] = _mm512_shuffle_f32x4::<0xDD>(t[i], t[8 + i]);
        }
    }

    /// `super::rows_to_columns` (w the rows' width) in blocks of 16 columns.
    ///
    /// # Safety
    /// AVX-512F; `dst` holds `(w - 1)·ld + r0 + rows.len()` elements.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn rows_to_columns(dst: &mut [f32], ld: usize, r0: usize, rows: &[Option<&[f32]>], w: usize) {
        let given = rows.iter().enumerate().fold(0u16, |m, (t, r)| m | ((r.is_some() as u16) << t));
        let ptrs: [*const f32; 16] =
            std::array::from_fn(|t| rows.get(t).copied().flatten().map_or(std::ptr::null(), |r| r.as_ptr()));
        for j0 in (0..w).step_by(16) {
            let cols = (w - j0).min(16);
            let lanes = (u32::MAX >> (32 - cols)) as __mmask16;
            let mut r: [__m512; 16] = std::array::from_fn(|t| {
                let mask = if given >> t & 1 == 1 { lanes } else { 0 };
                // SAFETY: a row's loads stay inside its w elements (lanes); absent rows load nothing
                unsafe { _mm512_maskz_loadu_ps(mask, ptrs[t].wrapping_add(j0)) }
            });
            transpose16(&mut r);
            for (q, &col) in r.iter().enumerate().take(cols) {
                // SAFETY: the stores stay inside dst's column j0 + q at the given rows only (mask)
                unsafe { _mm512_mask_storeu_ps(dst.as_mut_ptr().add((j0 + q) * ld + r0), given, col) };
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// r[q] ← column q of the 8 × 8 block whose rows are r.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn transpose8(r: &mut [__m256; 8]) {
        let mut t = [_mm256_setzero_ps(); 8];
        for i in 0..4 {
            t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        for b in [0, 4] {
            r[b] = _mm256_shuffle_ps::<0x44>(t[b], t[b + 2]);
            r[b + 1] = _mm256_shuffle_ps::<0xEE>(t[b], t[b + 2]);
            r[b + 2] = _mm256_shuffle_ps::<0x44>(t[b + 1], t[b + 3]);
            r[b + 3] = _mm256_shuffle_ps::<0xEE>(t[b + 1], t[b + 3]);
        }
        for i in 0..4 {
            t[i] = _mm256_permute2f128_ps::<0x20>(r[i], r[4 + i]);
            t[4 + i] = _mm256_permute2f128_ps::<0x31>(r[i], r[4 + i]);
        }
        *r = t;
    }

    /// `super::rows_to_columns` (w the rows' width) in blocks of 8 rows by 8 columns.
    ///
    /// # Safety
    /// AVX2; `dst` holds `(w - 1)·ld + r0 + rows.len()` elements.
    #[target_feature(enable = "avx2")]
    pub unsafe fn rows_to_columns(dst: &mut [f32], ld: usize, r0: usize, rows: &[Option<&[f32]>], w: usize) {
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let first = |n: usize| _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), lane); // lanes < n
        for (h, part) in rows.chunks(8).enumerate() {
            let ptrs: [*const f32; 8] =
                std::array::from_fn(|t| part.get(t).copied().flatten().map_or(std::ptr::null(), |r| r.as_ptr()));
            let given: [i32; 8] = std::array::from_fn(|t| -i32::from(!ptrs[t].is_null())); // lanes of the rows given
            // SAFETY: 8 i32 read from an array of 8
            let given = unsafe { _mm256_loadu_si256(given.as_ptr().cast()) };
            for j0 in (0..w).step_by(8) {
                let cols = (w - j0).min(8);
                let lanes = first(cols);
                // SAFETY (here and below): a row's loads stay inside its w elements (lanes),
                // the stores inside dst's columns j0..j0 + cols at the given rows only.
                let mut r: [__m256; 8] = std::array::from_fn(|t| {
                    let mask = if ptrs[t].is_null() { _mm256_setzero_si256() } else { lanes };
                    // SAFETY: masked to the row's lanes, none for a null row
                    unsafe { _mm256_maskload_ps(ptrs[t].wrapping_add(j0), mask) }
                });
                transpose8(&mut r);
                for (q, &col) in r.iter().enumerate().take(cols) {
                    // SAFETY: column j0 + q < w of dst, masked to the given rows
                    unsafe { _mm256_maskstore_ps(dst.as_mut_ptr().add((j0 + q) * ld + r0 + 8 * h), given, col) };
                }
            }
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

    /// 16 × 16 and 8 × 8 blocks and their edges (widths past a block, blocks of fewer rows,
    /// rows skipped) land where a plain loop puts them, other elements untouched, on every
    /// path this CPU has.
    #[test]
    fn rows_to_columns_is_the_plain_copy() {
        for (w, ld, r0, n) in [(58, 128, 0, 16), (58, 128, 112, 16), (4, 100, 96, 4), (17, 33, 5, 9), (1, 16, 0, 16)] {
            let src: Vec<Vec<f32>> = (0..n).map(|t| (0..w).map(|j| (t * 1000 + j) as f32).collect()).collect();
            let rows: Vec<Option<&[f32]>> =
                src.iter().enumerate().map(|(t, r)| (t % 3 != 1).then_some(&r[..])).collect();
            let mut want = vec![-1.0f32; w * ld];
            for (t, r) in rows.iter().enumerate() {
                for (j, &v) in r.iter().flat_map(|r| r.iter().enumerate()) {
                    want[j * ld + r0 + t] = v;
                }
            }
            let mut got = vec![-1.0f32; w * ld];
            rows_to_columns(&mut got, ld, r0, &rows);
            assert_eq!(got, want, "w {w} ld {ld} r0 {r0} n {n}");
            let mut got = vec![-1.0f32; w * ld];
            plain_rows_to_columns(&mut got, ld, r0, &rows);
            assert_eq!(got, want, "plain: w {w} ld {ld} r0 {r0} n {n}");
            // the AVX2 blocks too where the CPU would take the AVX-512 ones
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                let mut got = vec![-1.0f32; w * ld];
                // SAFETY: AVX2 is there; the sizes are those `rows_to_columns` asserts.
                unsafe { avx2::rows_to_columns(&mut got, ld, r0, &rows, w) };
                assert_eq!(got, want, "AVX2: w {w} ld {ld} r0 {r0} n {n}");
            }
        }
    }
}
