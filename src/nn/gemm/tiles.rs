//! `C = A·B` in f32 for the MLP's products whose left operand has contiguous columns (the
//! forward pass X·W and the input gradient δ·Wᵀ), without packing: A (a block of its rows at
//! a time, a few kB at these widths) stays in L1 while the columns of C go by in tiles of
//! `MV` vectors of rows by 6 columns, the accumulators in registers (AVX-512: 4 × 16 rows,
//! 24 of the 32 registers; AVX2: 2 × 8 rows, 12 of the 16). Each element of C is one chain
//! of FMAs over k in order from +0, as in `private-gemm-x86`'s kernels: the same bits. The
//! forward pass's bias and ReLU are applied to the tile in registers before it is stored.

use std::arch::x86_64::*;

/// Columns of a tile.
const NR: usize = 6;

/// The vector operations a tile needs, for one instruction set; `Mask` selects the valid
/// lanes of a block's last vector of rows.
///
/// # Safety
/// Every method needs the CPU features of its instruction set and valid pointers.
trait Isa {
    type V: Copy;
    type Mask: Copy;
    const LANES: usize;
    /// Vectors of rows in a full tile.
    const MV: usize;
    unsafe fn mask(valid: usize) -> Self::Mask;
    unsafe fn zero() -> Self::V;
    unsafe fn splat(x: f32) -> Self::V;
    unsafe fn load(p: *const f32, m: Option<Self::Mask>) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V, m: Option<Self::Mask>);
    /// a·b + c, rounded once.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// max(x, 0) = x > 0 ? x : 0, NaN and -0 included: `kernels::relu`'s bits.
    unsafe fn relu(x: Self::V) -> Self::V;
}

struct Avx512;

impl Isa for Avx512 {
    type V = __m512;
    type Mask = __mmask16;
    const LANES: usize = 16;
    const MV: usize = 4;
    #[inline(always)]
    unsafe fn mask(valid: usize) -> __mmask16 {
        (u32::MAX >> (32 - valid)) as __mmask16
    }
    #[inline(always)]
    unsafe fn zero() -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; registers only
        unsafe { _mm512_setzero_ps() }
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; registers only
        unsafe { _mm512_set1_ps(x) }
    }
    #[inline(always)]
    unsafe fn load(p: *const f32, m: Option<__mmask16>) -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; the lanes at `p` (or `m`'s) are the caller's
        unsafe { m.map_or_else(|| _mm512_loadu_ps(p), |m| _mm512_maskz_loadu_ps(m, p)) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m512, m: Option<__mmask16>) {
        // SAFETY: AVX-512F by the trait's contract; the lanes at `p` (or `m`'s) are the caller's
        unsafe { m.map_or_else(|| _mm512_storeu_ps(p, v), |m| _mm512_mask_storeu_ps(p, m, v)) }
    }
    #[inline(always)]
    unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; registers only
        unsafe { _mm512_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    unsafe fn add(a: __m512, b: __m512) -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; registers only
        unsafe { _mm512_add_ps(a, b) }
    }
    #[inline(always)]
    unsafe fn relu(x: __m512) -> __m512 {
        // SAFETY: AVX-512F by the trait's contract; registers only
        unsafe { _mm512_max_ps(x, _mm512_setzero_ps()) }
    }
}

struct Avx2;

impl Isa for Avx2 {
    type V = __m256;
    type Mask = __m256i;
    const LANES: usize = 8;
    const MV: usize = 2;
    #[inline(always)]
    unsafe fn mask(valid: usize) -> __m256i {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_cmpgt_epi32(_mm256_set1_epi32(valid as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)) }
    }
    #[inline(always)]
    unsafe fn zero() -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_setzero_ps() }
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_set1_ps(x) }
    }
    #[inline(always)]
    unsafe fn load(p: *const f32, m: Option<__m256i>) -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; the lanes at `p` (or `m`'s) are the caller's
        unsafe { m.map_or_else(|| _mm256_loadu_ps(p), |m| _mm256_maskload_ps(p, m)) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m256, m: Option<__m256i>) {
        // SAFETY: AVX2 and FMA by the trait's contract; the lanes at `p` (or `m`'s) are the caller's
        unsafe { m.map_or_else(|| _mm256_storeu_ps(p, v), |m| _mm256_maskstore_ps(p, m, v)) }
    }
    #[inline(always)]
    unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    unsafe fn add(a: __m256, b: __m256) -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_add_ps(a, b) }
    }
    #[inline(always)]
    unsafe fn relu(x: __m256) -> __m256 {
        // SAFETY: AVX2 and FMA by the trait's contract; registers only
        unsafe { _mm256_max_ps(x, _mm256_setzero_ps()) }
    }
}

/// What is done to C = A·B before it is stored: + `bias[j]` on column j (null: nothing),
/// then ReLU.
#[derive(Clone, Copy)]
pub struct Epilogue {
    pub bias: *const f32,
    pub relu: bool,
}

/// The operands: a(i, p) = `a[i + p·lda]`, b(p, j) = `b[p·brs + j·bcs]`, c (m × n,
/// column-major, ldc = m), each pointer at the block's corner.
#[derive(Clone, Copy)]
struct Ops {
    k: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    bs: (usize, usize),
    c: *mut f32,
    ldc: usize,
}

/// One tile: C[.., ..NC] of `MVV` vectors of rows = A (rows × k) · B[.., ..NC], then `ep` (its
/// bias from the tile's column `j0`); lanes outside `mask` in the last vector of rows are
/// neither read nor written.
///
/// # Safety
/// `I`'s CPU features; every element addressed lies inside the caller's slices.
#[inline(always)]
unsafe fn tile<I: Isa, const MVV: usize, const NC: usize>(o: Ops, mask: Option<I::Mask>, (ep, j0): (Epilogue, usize)) {
    // SAFETY: `I`'s features are the caller's; a row p < k of A from `o.a` (MVV vectors, the
    // last masked), B's (p, j < NC) and C's NC columns of MVV vectors are the tile's own
    // elements, inside the slices by the caller's contract
    unsafe {
        let last = |i: usize| if i + 1 == MVV { mask } else { None };
        let mut acc = [[I::zero(); MVV]; NC];
        for p in 0..o.k {
            let ap = o.a.add(p * o.lda);
            let av: [I::V; MVV] = std::array::from_fn(|i| I::load(ap.add(I::LANES * i), last(i)));
            let bp = o.b.add(p * o.bs.0);
            for (j, acc) in acc.iter_mut().enumerate() {
                let bj = I::splat(*bp.add(j * o.bs.1));
                for (acc, &a) in acc.iter_mut().zip(&av) {
                    *acc = I::fma(a, bj, *acc); // c_ij ← a_ip·b_pj + c_ij
                }
            }
        }
        for (j, acc) in acc.iter().enumerate() {
            let bias = if ep.bias.is_null() { None } else { Some(I::splat(*ep.bias.add(j0 + j))) };
            for (i, &v) in acc.iter().enumerate() {
                let v = bias.map_or(v, |b| I::add(v, b));
                let v = if ep.relu { I::relu(v) } else { v };
                I::store(o.c.add(j * o.ldc + I::LANES * i), v, last(i));
            }
        }
    }
}

/// A block of rows against all n columns: full tiles of NR columns, then the rest.
///
/// # Safety
/// As `tile`.
#[inline(always)]
unsafe fn row_block<I: Isa, const MVV: usize>(o: Ops, n: usize, mask: Option<I::Mask>, ep: Epilogue) {
    // SAFETY: column j < n of B and C, each tile's NC columns ending at or before n
    unsafe {
        let at = |j: usize| Ops { b: o.b.add(j * o.bs.1), c: o.c.add(j * o.ldc), ..o };
        let mut j = 0;
        while j + NR <= n {
            tile::<I, MVV, NR>(at(j), mask, (ep, j));
            j += NR;
        }
        let (o, ep) = (at(j), (ep, j));
        match n - j {
            0 => {}
            1 => tile::<I, MVV, 1>(o, mask, ep),
            2 => tile::<I, MVV, 2>(o, mask, ep),
            3 => tile::<I, MVV, 3>(o, mask, ep),
            4 => tile::<I, MVV, 4>(o, mask, ep),
            _ => tile::<I, MVV, 5>(o, mask, ep),
        }
    }
}

/// `c (m × n, column-major) = ep(a·b)` in blocks of `I::MV` vectors of rows.
///
/// # Safety
/// As `tile`; a non-null `ep.bias` holds n elements.
#[inline(always)]
unsafe fn blocks<I: Isa>((m, n): (usize, usize), o: Ops, ep: Epilogue) {
    let block = I::LANES * I::MV;
    // SAFETY: row i < m of A and C, each block's rows ending at or before m (the last vector
    // masked to the rows left)
    unsafe {
        for i in (0..m).step_by(block) {
            let rows = (m - i).min(block);
            let o = Ops { a: o.a.add(i), c: o.c.add(i), ..o };
            let valid = rows - I::LANES * ((rows - 1) / I::LANES); // rows in the last vector
            let mask = (valid < I::LANES).then(|| I::mask(valid));
            match rows.div_ceil(I::LANES) {
                1 => row_block::<I, 1>(o, n, mask, ep),
                2 => row_block::<I, 2>(o, n, mask, ep),
                3 => row_block::<I, 3>(o, n, mask, ep),
                _ => row_block::<I, 4>(o, n, mask, ep),
            }
        }
    }
}

/// `c (m × n, column-major, ldc = m) = ep(a·b)`: a(i, p) = `a[i + p·lda]`, b(p, j) =
/// `b[p·brs + j·bcs]`.
///
/// # Safety
/// The CPU has AVX-512F; `a`, `b`, `c` and a non-null `ep.bias` (n) hold every element
/// addressed.
#[target_feature(enable = "avx512f")]
pub unsafe fn matmul_avx512(
    (m, k, n): (usize, usize, usize),
    (a, lda): (*const f32, usize),
    (b, bs): (*const f32, (usize, usize)),
    c: *mut f32,
    ep: Epilogue,
) {
    // SAFETY: AVX-512F is enabled here and the caller's contract covers the pointers
    unsafe { blocks::<Avx512>((m, n), Ops { k, a, lda, b, bs, c, ldc: m }, ep) }
}

/// `matmul_avx512` for AVX2 and FMA.
///
/// # Safety
/// The CPU has AVX2 and FMA; as `matmul_avx512` otherwise.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn matmul_avx2(
    (m, k, n): (usize, usize, usize),
    (a, lda): (*const f32, usize),
    (b, bs): (*const f32, (usize, usize)),
    c: *mut f32,
    ep: Epilogue,
) {
    // SAFETY: AVX2 and FMA are enabled here and the caller's contract covers the pointers
    unsafe { blocks::<Avx2>((m, n), Ops { k, a, lda, b, bs, c, ldc: m }, ep) }
}
