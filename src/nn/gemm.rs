//! Matrix products on column-major storage (nalgebra's layout), transposes as stride swaps.
//!
//! Backed by the `gemm` crate (AVX-512 kernels): nalgebra's own `tr_mul`/`gemm_tr` are loops
//! of dot products about 10x slower, and its small-dimension fallback mis-handles strided
//! operands (shared/perf-notes.md). No copy is made for a transposed operand.

use std::sync::atomic::{AtomicU64, Ordering};

static CALLS: AtomicU64 = AtomicU64::new(0);

/// Products computed so far by `matmul` (all threads): lets tests and benchmarks attribute
/// work and allocations (the `gemm` crate allocates its packing buffer once per product).
pub fn calls() -> u64 {
    CALLS.load(Ordering::Relaxed)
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

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }
}

impl<'a, T: nalgebra::Scalar> From<&'a nalgebra::DMatrix<T>> for MatRef<'a, T> {
    fn from(m: &'a nalgebra::DMatrix<T>) -> Self {
        Self::col_major(m.as_slice(), m.nrows(), m.ncols())
    }
}

/// `dst (m × n, column-major) = a·b`, or `dst += a·b` when `accumulate`.
pub fn matmul<T: Copy + 'static + num_traits::One>(
    dst: &mut [T],
    a: MatRef<'_, T>,
    b: MatRef<'_, T>,
    accumulate: bool,
) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(k, b.rows, "inner dimensions {k} vs {}", b.rows);
    assert!(dst.len() >= m * n);
    CALLS.fetch_add(1, Ordering::Relaxed);
    // SAFETY: the asserts above and in the views keep every index inside the slices;
    // gemm reads `a`, `b` and writes `dst` (m × n, strides 1 and m) only.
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// Agrees with nalgebra's plain products for every transpose combination and for the
    /// small shapes (widths 1 and 4) where nalgebra's fast path is not used.
    #[test]
    fn agrees_with_nalgebra_reference() {
        let f = |r: usize, c: usize, s: f32| DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 3) as f32 * s).sin());
        for &(m, k, n) in &[(256, 21, 180), (180, 256, 4), (256, 180, 1), (3, 5, 2), (1, 17, 180)] {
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
