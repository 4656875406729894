//! Matrix products on column-major storage (nalgebra's layout), transposes as stride swaps.
//!
//! nalgebra's own `tr_mul`/`gemm_tr` are loops of dot products, much slower, and its
//! small-dimension fallback mis-handles strided operands, so products go to this crate's
//! tiles or to one of two GEMM crates by the same author, on the same storage, with no copy
//! made for a transposed operand:
//! - f32 with A's columns contiguous (X·W, δ·Wᵀ) on AVX-512 or AVX2: `tiles.rs`, unpacked
//!   tiles for these small operands, the same bits as the crates below and faster at these
//!   widths (docs/performance.md, "Matrix products").
//! - matrix · matrix otherwise: `private-gemm-x86` (faer's x86-64 kernels). It packs into one buffer per
//!   thread, allocated on the thread's first product, so a product in steady state allocates
//!   nothing; the `gemm` crate allocates its packing flags (and often its packing buffer) in
//!   every such product.
//! - a row or a column (m = 1 or n = 1: the acting forward pass, a width-1 output layer,
//!   bias gradients): the `gemm` crate's gemv paths, which allocate nothing (timings:
//!   `cargo bench --bench gemm_shapes`).
//!
//! All run on one thread here; the second core is used by splitting the update into
//! independent tasks (`Agent::update`).

#[cfg(target_arch = "x86_64")]
mod tiles;

use super::kernels::{self, Act, Scalar};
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

    /// `dst = a·b` (+ `bias` on each row, then ReLU if `relu`) by this crate's own kernel where
    /// it has one for the type, the shape and the CPU; false: not computed.
    fn own_kernel(
        _dst: &mut [Self],
        _a: MatRef<'_, Self>,
        _b: MatRef<'_, Self>,
        _bias: Option<&[Self]>,
        _relu: bool,
    ) -> bool {
        false
    }
}

impl Element for f32 {
    #[cfg(target_arch = "x86_64")]
    const DTYPE: private_gemm_x86::DType = private_gemm_x86::DType::F32;

    #[cfg(target_arch = "x86_64")]
    fn own_kernel(dst: &mut [f32], a: MatRef<'_, f32>, b: MatRef<'_, f32>, bias: Option<&[f32]>, relu: bool) -> bool {
        if a.rs != 1 || a.rows < 2 || b.rs < 0 {
            return false;
        }
        // the AVX2 tiles stop at two columns: the one-column gemv they would replace is not
        // known to sum in their order on such CPUs
        let run = match own_isa() {
            Some(OwnIsa::Avx512) => tiles::matmul_avx512,
            Some(OwnIsa::Avx2) if b.cols > 1 => tiles::matmul_avx2,
            _ => return false,
        };
        assert!(bias.is_none_or(|bias| bias.len() == b.cols));
        let ep = tiles::Epilogue { bias: bias.map_or(std::ptr::null(), |b| b.as_ptr()), relu };
        // SAFETY: the CPU has the tiles' features (`own_isa`); `check` and the views keep
        // every element of a (m × k, column stride cs), b and dst (m × n) inside their slices,
        // the assert above the bias's n.
        unsafe {
            let (shape, bs) = ((a.rows, a.cols, b.cols), (b.rs as usize, b.cs as usize));
            run(shape, (a.data.as_ptr(), a.cs as usize), (b.data.as_ptr(), bs), dst.as_mut_ptr(), ep);
        }
        true
    }
}

/// The instruction sets of the own tiles.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug, PartialEq)]
enum OwnIsa {
    Avx512,
    Avx2,
}

/// The widest own tiles this CPU runs (std checks once, then reads a cached flag).
#[cfg(target_arch = "x86_64")]
fn own_isa() -> Option<OwnIsa> {
    if std::arch::is_x86_feature_detected!("avx512f") {
        Some(OwnIsa::Avx512)
    } else if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        Some(OwnIsa::Avx2)
    } else {
        None
    }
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

/// A layer's forward pass: `y (B × n, column-major) = act(x·w + 1·bᵀ)`, the bias and a ReLU
/// applied in the product's kernel where it can (the same bits as applying them after).
pub fn affine<T: Element + Scalar>(y: &mut [T], x: MatRef<'_, T>, w: MatRef<'_, T>, b: &[T], act: Act) {
    check(y, x, w);
    let fused = match act {
        Act::Relu => T::own_kernel(y, x, w, Some(b), true),
        Act::Linear => T::own_kernel(y, x, w, Some(b), false),
        Act::Tanh => false,
    };
    if !fused {
        product(y, x, w);
        kernels::bias_act(y, b, act);
    }
}

/// `dst (m × n, column-major) = a·b`.
pub fn matmul<T: Element>(dst: &mut [T], a: MatRef<'_, T>, b: MatRef<'_, T>) {
    check(dst, a, b);
    if !T::own_kernel(dst, a, b, None, false) {
        product(dst, a, b);
    }
}

fn check<T>(dst: &[T], a: MatRef<'_, T>, b: MatRef<'_, T>) {
    assert_eq!(a.cols, b.rows, "inner dimensions {} vs {}", a.cols, b.rows);
    assert!(dst.len() >= a.rows * b.cols);
    CALLS.fetch_add(1, Ordering::Relaxed);
}

/// `dst = a·b` by the two crates (after `check`).
fn product<T: Element>(dst: &mut [T], a: MatRef<'_, T>, b: MatRef<'_, T>) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    #[cfg(target_arch = "x86_64")]
    if m > 1
        && n > 1
        && let Some(isa) = x86_isa()
    {
        // SAFETY: `check` and the views keep every index inside the slices;
        // the kernel reads `a`, `b` and writes `dst` (m × n, strides 1 and m) only.
        unsafe { private_gemm(isa, dst, a, b) };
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
            false,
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

/// The widest instruction set `private-gemm-x86` has kernels for on this CPU: that of the
/// own tiles.
#[cfg(target_arch = "x86_64")]
fn x86_isa() -> Option<private_gemm_x86::InstrSet> {
    own_isa().map(|isa| match isa {
        OwnIsa::Avx512 => private_gemm_x86::InstrSet::Avx512,
        OwnIsa::Avx2 => private_gemm_x86::InstrSet::Avx256,
    })
}

/// # Safety
/// `a` (m × k), `b` (k × n) and `dst` (m × n) must lie inside their slices (checked by the caller).
#[cfg(target_arch = "x86_64")]
unsafe fn private_gemm<T: Element>(isa: private_gemm_x86::InstrSet, dst: &mut [T], a: MatRef<'_, T>, b: MatRef<'_, T>) {
    use private_gemm_x86::{Accum, DstKind, IType};
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let alpha = T::one();
    let null = std::ptr::null();
    // SAFETY: the three matrices lie inside their slices (this fn's contract) and `isa` is one
    // the CPU has (the caller detected it)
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
            Accum::Replace,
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
/// allocate nothing; `rl::with_threads` calls it on every thread of its pool. A is
/// transposed so that the product goes to `private-gemm-x86` (the own tiles allocate nothing).
pub fn warm_up() {
    let x = [1.0f32; 4];
    let mut y = [0.0f32; 4];
    matmul(&mut y, MatRef::col_major(&x, 2, 2).t(), MatRef::col_major(&x, 2, 2));
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn mat(r: usize, c: usize, s: f32) -> DMatrix<f32> {
        DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 3) as f32 * s).sin())
    }

    /// Agrees with nalgebra's plain products for every transpose combination and for the
    /// small shapes (widths 1 and 4) where nalgebra's fast path is not used.
    #[test]
    fn agrees_with_nalgebra_reference() {
        for &(m, k, n) in &[(256, 21, 180), (180, 256, 4), (256, 180, 1), (3, 5, 2), (1, 17, 180), (256, 1, 180)] {
            let (a, b) = (mat(m, k, 0.37), mat(k, n, 0.11));
            let (at, bt) = (a.transpose(), b.transpose());
            let want = &a * &b;
            let check = |got: &[f32]| {
                for (g, w) in got.iter().zip(want.as_slice()) {
                    assert!((g - w).abs() < 1e-4 * (1.0 + w.abs()), "{m}x{k}x{n}: {g} vs {w}");
                }
            };
            let mut got = vec![0.0f32; m * n];
            for (a, b) in [(&a, &b), (&at, &b), (&a, &bt), (&at, &bt)] {
                let av = if a.nrows() == m { MatRef::from(a) } else { MatRef::from(a).t() };
                let bv = if b.nrows() == k { MatRef::from(b) } else { MatRef::from(b).t() };
                got.fill(f32::NAN);
                matmul(&mut got, av, bv);
                check(&got);
            }
        }
    }

    /// (m, k, n), A, B and whether B is stored transposed.
    type Case = ((usize, usize, usize), DMatrix<f32>, DMatrix<f32>, bool);

    /// Row counts around the tiles' vectors and row blocks, column counts around their
    /// 6-column tiles, B plain and transposed.
    fn tile_cases() -> Vec<Case> {
        let mut cases = Vec::new();
        for m in [2, 5, 8, 9, 16, 17, 31, 58, 62, 64, 65, 100, 128, 130] {
            for (k, n) in [(1, 2), (4, 64), (62, 64), (64, 4), (64, 7), (33, 13), (180, 180), (64, 1)] {
                for transposed in [false, true] {
                    let b = if transposed { mat(n, k, 0.23) } else { mat(k, n, 0.11) };
                    cases.push(((m, k, n), mat(m, k, 0.37), b, transposed));
                }
            }
        }
        cases
    }

    fn same_bits(x: &[f32], y: &[f32]) -> bool {
        x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// The own AVX-512 tiles give the bits of the paths `matmul` would take without them
    /// (`private-gemm-x86`, the `gemm` crate's gemv for one column; every element one FMA chain
    /// over k from +0), so the shipped models stay. Ignored by default: it needs an AVX-512F
    /// CPU and fails without one; .ci/run runs it where the CPU has avx512f and says so where
    /// it has not.
    #[test]
    #[cfg(target_arch = "x86_64")]
    #[ignore = "needs AVX-512F: cargo test --release avx512_tiles -- --ignored"]
    fn avx512_tiles_give_the_crates_bits() {
        assert_eq!(
            own_isa(),
            Some(OwnIsa::Avx512),
            "this CPU has no AVX-512F: the AVX-512 tiles cannot be checked here"
        );
        for ((m, k, n), a, b, t) in tile_cases() {
            let bv = if t { MatRef::from(&b).t() } else { MatRef::from(&b) };
            let (mut own, mut theirs) = (vec![f32::NAN; m * n], vec![f32::NAN; m * n]);
            assert!(f32::own_kernel(&mut own, (&a).into(), bv, None, false));
            product(&mut theirs, (&a).into(), bv);
            assert!(same_bits(&own, &theirs), "AVX-512 {m}x{k}x{n}: bits differ");
        }
    }

    /// The own AVX2 tiles give the bits of `private-gemm-x86`'s AVX2 kernels (run on AVX-512
    /// CPUs too, which have AVX2).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_tiles_give_the_crates_bits() {
        let isa = own_isa();
        if isa.is_none() {
            return; // neither AVX-512 nor AVX2 with FMA: `matmul` never takes the own tiles
        }
        for ((m, k, n), a, b, t) in tile_cases().into_iter().filter(|c| c.0.2 > 1) {
            let bv = if t { MatRef::from(&b).t() } else { MatRef::from(&b) };
            let (mut own, mut theirs) = (vec![f32::NAN; m * n], vec![f32::NAN; m * n]);
            let ep = tiles::Epilogue { bias: std::ptr::null(), relu: false };
            // SAFETY: AVX2 and FMA are there (own_isa); shapes as `matmul` asserts them.
            unsafe {
                let (bp, bs) = (bv.data.as_ptr(), (bv.rs as usize, bv.cs as usize));
                tiles::matmul_avx2((m, k, n), (a.as_slice().as_ptr(), m), (bp, bs), own.as_mut_ptr(), ep);
                private_gemm(private_gemm_x86::InstrSet::Avx256, &mut theirs, (&a).into(), bv);
            }
            assert!(same_bits(&own, &theirs), "AVX2 {m}x{k}x{n}: bits differ");
        }
    }

    /// The bias and ReLU applied inside the kernel give the bits of applying them after the
    /// product (`kernels::bias_act`), zeros, negative zeros and NaN among the sums.
    #[test]
    fn fused_bias_and_relu_give_the_separate_passes_bits() {
        for (m, k, n) in [(128, 62, 64), (128, 64, 1), (17, 5, 7), (1, 4, 3)] {
            let (mut x, w) = (mat(m, k, 0.37), mat(k, n, 0.11));
            x.row_mut(0).fill(0.0); // sums of +0 and -0 products
            x[(m - 1, 0)] = f32::NAN;
            let b: Vec<f32> = (0..n).map(|j| if j % 3 == 0 { -0.0 } else { (j as f32 * 0.7).cos() }).collect();
            for act in [Act::Relu, Act::Linear, Act::Tanh] {
                let (mut fused, mut apart) = (vec![0.0f32; m * n], vec![0.0f32; m * n]);
                affine(&mut fused, (&x).into(), (&w).into(), &b, act);
                product(&mut apart, (&x).into(), (&w).into());
                kernels::bias_act(&mut apart, &b, act);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fused), bits(&apart), "{m}x{k}x{n} {act:?}");
            }
        }
    }
}
