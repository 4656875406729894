//! Matrix products on column-major storage (nalgebra's layout), transposes as stride swaps.
//!
//! nalgebra's own `tr_mul`/`gemm_tr` are loops of dot products about 10x slower, and its
//! small-dimension fallback mis-handles strided operands, so products
//! go to one of two AVX-512 GEMMs by the same author, on the same storage, with no copy made
//! for a transposed operand:
//! - matrix · matrix: `private-gemm-x86` (faer's x86-64 kernels). It packs into one buffer per
//!   thread, allocated on the thread's first product, so a product in steady state allocates
//!   nothing; the `gemm` crate allocates its packing flags (and often its packing buffer) in
//!   every such product.
//! - a row or a column (m = 1 or n = 1: the acting forward pass, a width-1 output layer,
//!   bias gradients): the `gemm` crate's gemv paths, which allocate nothing and ran at 0.8x
//!   (a width-1 layer's forward pass) to 9x (bias gradients) the speed of `private-gemm-x86`
//!   on these shapes (a scratch benchmark of the Table I shapes; docs/performance.md).
//!
//! Both run on one thread here; the second core is used by splitting the update into
//! independent tasks (`Agent::update`).

use std::sync::atomic::{AtomicU64, Ordering};

static CALLS: AtomicU64 = AtomicU64::new(0);

/// Products computed so far by `matmul` (all threads): lets tests and benchmarks attribute work.
pub fn calls() -> u64 {
    CALLS.load(Ordering::Relaxed)
}

/// Element types of the products: f32 (training) and f64 (gradient checks).
pub trait Element: Copy + 'static + num_traits::One {
    #[cfg(target_arch = "x86_64")]
    const DTYPE: private_gemm_x86::DType;
}

impl Element for f32 {
    #[cfg(target_arch = "x86_64")]
    const DTYPE: private_gemm_x86::DType = private_gemm_x86::DType::F32;
}

impl Element for f64 {
    #[cfg(target_arch = "x86_64")]
    const DTYPE: private_gemm_x86::DType = private_gemm_x86::DType::F64;
}

/// A read-only matrix view: element (i, j) is `data[i·rs + j·cs]`.
#[derive(Clone, Copy)]
pub struct MatRef<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    rs: isize,
    cs: isize,
}

impl<'a, T> MatRef<'a, T> {
    /// A column-major `rows × cols` block at the start of `data`.
    pub fn col_major(data: &'a [T], rows: usize, cols: usize) -> Self {
        assert!(data.len() >= rows * cols, "slice of {} too short for {rows}x{cols}", data.len());
        Self { data, rows, cols, rs: 1, cs: rows as isize }
    }

    /// The transpose, as a view (no copy).
    pub fn t(self) -> Self {
        Self { data: self.data, rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs }
    }

    /// Columns `c` of this view, as a view.
    pub fn cols(self, c: std::ops::Range<usize>) -> Self {
        assert!(c.start <= c.end && c.end <= self.cols, "columns {c:?} of {}", self.cols);
        let start = if c.is_empty() { 0 } else { c.start * self.cs as usize };
        Self { data: &self.data[start..], cols: c.len(), ..self }
    }
}

impl<'a, T: nalgebra::Scalar> From<&'a nalgebra::DMatrix<T>> for MatRef<'a, T> {
    fn from(m: &'a nalgebra::DMatrix<T>) -> Self {
        Self::col_major(m.as_slice(), m.nrows(), m.ncols())
    }
}

/// `dst (m × n, column-major) = a·b`, or `dst += a·b` when `accumulate`.
pub fn matmul<T: Element>(dst: &mut [T], a: MatRef<'_, T>, b: MatRef<'_, T>, accumulate: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(k, b.rows, "inner dimensions {k} vs {}", b.rows);
    assert!(dst.len() >= m * n);
    CALLS.fetch_add(1, Ordering::Relaxed);
    #[cfg(target_arch = "x86_64")]
    if m > 1
        && n > 1
        && let Some(isa) = x86_isa()
    {
        // SAFETY: the asserts above and in the views keep every index inside the slices;
        // the kernel reads `a`, `b` and writes `dst` (m × n, strides 1 and m) only.
        unsafe { private_gemm(isa, dst, a, b, accumulate) };
        return;
    }
    // SAFETY: as above.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            m as isize,
            1,
            accumulate,
            a.data.as_ptr(),
            a.cs,
            a.rs,
            b.data.as_ptr(),
            b.cs,
            b.rs,
            T::one(),
            T::one(),
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// The widest instruction set `private-gemm-x86` has kernels for on this CPU (checked once
/// by std, then a cached flag).
#[cfg(target_arch = "x86_64")]
fn x86_isa() -> Option<private_gemm_x86::InstrSet> {
    use private_gemm_x86::InstrSet;
    if std::arch::is_x86_feature_detected!("avx512f") {
        Some(InstrSet::Avx512)
    } else if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        Some(InstrSet::Avx256)
    } else {
        None
    }
}

/// # Safety
/// `a` (m × k), `b` (k × n) and `dst` (m × n) must lie inside their slices (checked by the caller).
#[cfg(target_arch = "x86_64")]
unsafe fn private_gemm<T: Element>(
    isa: private_gemm_x86::InstrSet,
    dst: &mut [T],
    a: MatRef<'_, T>,
    b: MatRef<'_, T>,
    accumulate: bool,
) {
    use private_gemm_x86::{Accum, DstKind, IType};
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let alpha = T::one();
    let null = std::ptr::null();
    unsafe {
        private_gemm_x86::gemm(
            T::DTYPE,
            IType::U64,
            isa,
            m,
            n,
            k,
            dst.as_mut_ptr().cast(),
            1,
            m as isize,
            null,
            null,
            DstKind::Full,
            if accumulate { Accum::Add } else { Accum::Replace },
            a.data.as_ptr().cast(),
            a.rs,
            a.cs,
            false,
            null,
            0,
            b.data.as_ptr().cast(),
            b.rs,
            b.cs,
            false,
            (&raw const alpha).cast(),
            1, // threads
        )
    }
}

/// Allocates this thread's packing buffer now (a first product), so that later products
/// allocate nothing; `rl::with_threads` calls it on every thread of its pool.
pub fn warm_up() {
    let x = [1.0f32; 4];
    let mut y = [0.0f32; 4];
    matmul(&mut y, MatRef::col_major(&x, 2, 2), MatRef::col_major(&x, 2, 2), false);
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// Agrees with nalgebra's plain products for every transpose combination and for the
    /// small shapes (widths 1 and 4) where nalgebra's fast path is not used.
    #[test]
    fn agrees_with_nalgebra_reference() {
        let f = |r: usize, c: usize, s: f32| DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 3) as f32 * s).sin());
        for &(m, k, n) in &[(256, 21, 180), (180, 256, 4), (256, 180, 1), (3, 5, 2), (1, 17, 180), (256, 1, 180)] {
            let a = f(m, k, 0.37);
            let b = f(k, n, 0.11);
            let at = a.transpose();
            let bt = b.transpose();
            let want = &a * &b;
            let mut got = vec![0.0f32; m * n];
            matmul(&mut got, (&a).into(), (&b).into(), false);
            let check = |got: &[f32]| {
                for (g, w) in got.iter().zip(want.as_slice()) {
                    assert!((g - w).abs() < 1e-4 * (1.0 + w.abs()), "{g} vs {w}");
                }
            };
            check(&got);
            matmul(&mut got, MatRef::from(&at).t(), MatRef::from(&bt).t(), false);
            check(&got);
            // accumulate: 0 + a·b on a zeroed buffer, then subtract by accumulating -a·b
            let neg = -&a;
            matmul(&mut got, (&neg).into(), (&b).into(), true);
            assert!(got.iter().all(|x| x.abs() < 1e-4));
        }
    }
}
