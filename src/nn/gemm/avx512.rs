//! `C = A·B` in f32 for the MLP's products whose left operand has contiguous columns (the
//! forward pass X·W and the input gradient δ·Wᵀ), without packing: A (at most 64 rows at a
//! time, a few kB at these widths) stays in L1 while the columns of C go by in tiles of
//! 4 × 16 rows by 6 columns, 24 accumulators in registers. Each element of C is one chain
//! of FMAs over k in order from +0, as in `private-gemm-x86`'s kernels: the same bits. The
//! forward pass's bias and ReLU are applied to the tile in registers before it is stored.

use std::arch::x86_64::*;

/// Rows of a tile, in 16-lane vectors, and its columns (4·6 accumulators + 4 of A + 1 of B
/// of the 32 registers).
const MV: usize = 4;
const NR: usize = 6;

/// What is done to C = A·B before it is stored: + `bias[j]` on column j (null: nothing),
/// then ReLU.
#[derive(Clone, Copy)]
pub struct Epilogue {
    pub bias: *const f32,
    pub relu: bool,
}

/// One tile: C[.., ..NC] of `MVV` vectors of rows = A (rows × k, column stride `lda`) ·
/// B[.., ..NC] with B(p, j) = `b[p·brs + j·bcs]`, then `ep` from its column `j0`; lanes
/// outside `mask` in the last vector of rows are neither read nor written.
///
/// # Safety
/// AVX-512F; every element addressed lies inside the caller's slices.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<const MVV: usize, const NC: usize>(
    k: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    (brs, bcs): (usize, usize),
    c: *mut f32,
    ldc: usize,
    mask: __mmask16,
    (ep, j0): (Epilogue, usize),
) {
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); MVV]; NC];
        for p in 0..k {
            let ap = a.add(p * lda);
            let av: [__m512; MVV] = std::array::from_fn(|i| {
                if i + 1 == MVV { _mm512_maskz_loadu_ps(mask, ap.add(16 * i)) } else { _mm512_loadu_ps(ap.add(16 * i)) }
            });
            let bp = b.add(p * brs);
            for (j, acc) in acc.iter_mut().enumerate() {
                let bj = _mm512_set1_ps(*bp.add(j * bcs));
                for (acc, &a) in acc.iter_mut().zip(&av) {
                    *acc = _mm512_fmadd_ps(a, bj, *acc); // c_ij ← a_ip·b_pj + c_ij
                }
            }
        }
        for (j, acc) in acc.iter().enumerate() {
            let bias = if ep.bias.is_null() { None } else { Some(_mm512_set1_ps(*ep.bias.add(j0 + j))) };
            for (i, &v) in acc.iter().enumerate() {
                let v = bias.map_or(v, |b| _mm512_add_ps(v, b));
                // max(x, 0) = x > 0 ? x : 0, NaN and -0 included: `kernels::relu`'s bits
                let v = if ep.relu { _mm512_max_ps(v, _mm512_setzero_ps()) } else { v };
                let cp = c.add(j * ldc + 16 * i);
                if i + 1 == MVV { _mm512_mask_storeu_ps(cp, mask, v) } else { _mm512_storeu_ps(cp, v) }
            }
        }
    }
}

/// A block of rows against all n columns: full tiles of NR columns, then the rest.
///
/// # Safety
/// As `tile`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn row_block<const MVV: usize>(
    k: usize,
    n: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    bs: (usize, usize),
    c: *mut f32,
    ldc: usize,
    mask: __mmask16,
    ep: Epilogue,
) {
    unsafe {
        let mut j = 0;
        while j + NR <= n {
            tile::<MVV, NR>(k, a, lda, b.add(j * bs.1), bs, c.add(j * ldc), ldc, mask, (ep, j));
            j += NR;
        }
        let (b, c, ep) = (b.add(j * bs.1), c.add(j * ldc), (ep, j));
        match n - j {
            0 => {}
            1 => tile::<MVV, 1>(k, a, lda, b, bs, c, ldc, mask, ep),
            2 => tile::<MVV, 2>(k, a, lda, b, bs, c, ldc, mask, ep),
            3 => tile::<MVV, 3>(k, a, lda, b, bs, c, ldc, mask, ep),
            4 => tile::<MVV, 4>(k, a, lda, b, bs, c, ldc, mask, ep),
            _ => tile::<MVV, 5>(k, a, lda, b, bs, c, ldc, mask, ep),
        }
    }
}

/// `c (m × n, column-major) = ep(a·b)`: a(i, p) = `a[i + p·lda]`, b(p, j) = `b[p·brs + j·bcs]`.
///
/// # Safety
/// The CPU has AVX-512F; `a`, `b`, `c` and a non-null `ep.bias` (n) hold every element
/// addressed.
#[target_feature(enable = "avx512f")]
pub unsafe fn matmul(
    (m, k, n): (usize, usize, usize),
    (a, lda): (*const f32, usize),
    b: *const f32,
    bs: (usize, usize),
    c: *mut f32,
    ep: Epilogue,
) {
    unsafe {
        for i in (0..m).step_by(16 * MV) {
            let rows = (m - i).min(16 * MV);
            let (a, c) = (a.add(i), c.add(i));
            let last = rows - 16 * ((rows - 1) / 16); // rows in the last vector, 1..=16
            let mask = (u32::MAX >> (32 - last)) as __mmask16;
            match rows.div_ceil(16) {
                1 => row_block::<1>(k, n, a, lda, b, bs, c, m, mask, ep),
                2 => row_block::<2>(k, n, a, lda, b, bs, c, m, mask, ep),
                3 => row_block::<3>(k, n, a, lda, b, bs, c, m, mask, ep),
                _ => row_block::<MV>(k, n, a, lda, b, bs, c, m, mask, ep),
            }
        }
    }
}
