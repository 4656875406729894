//! `cargo bench --bench gemm_shapes`: GFLOP/s of each matrix-product shape of an update (the
//! products `nn::gemm::matmul` makes in `Mlp::forward` and `Mlp::backward`) with the
//! recommended nets (62 critic inputs, 2 x 64, batch 128) and Table I's (21, 3 x 180, batch
//! 256), on one thread, against the FMA ceiling `bench` measures. Tells how far the GEMM
//! kernels themselves are from the ceiling, apart from the rest of the update.

use excavator_rl::nn::gemm::{MatRef, matmul};
use excavator_rl::perf::{fma_peak_gflops, median_rate};

/// Median GFLOP/s of `dst (m × n) = a·b` with k inner, `a` stored transposed if `ta` (as Xᵀ
/// in ∂W = Xᵀ·δ) and `b` if `tb` (as Wᵀ in ∂X = δ·Wᵀ).
fn gflops(m: usize, k: usize, n: usize, ta: bool, tb: bool) -> f64 {
    let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
    let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
    let mut c = vec![0.0f32; m * n];
    let av = if ta { MatRef::col_major(&a, k, m).t() } else { MatRef::col_major(&a, m, k) };
    let bv = if tb { MatRef::col_major(&b, n, k).t() } else { MatRef::col_major(&b, k, n) };
    let flop = 2.0 * (m * k * n) as f64;
    let reps = (1e9 / flop) as usize + 1; // about 1 GFLOP per timing
    median_rate(7, flop * reps as f64 / 1e9, || {
        for _ in 0..reps {
            matmul(&mut c, av, bv);
        }
        std::hint::black_box(&c);
    })
}

fn main() {
    let peak = || excavator_rl::rl::with_threads(1, || fma_peak_gflops(3)).expect("pool");
    let before = peak();
    // (what, m, k, n, a transposed, b transposed); 21 = 17 observations + 4 actions
    let shapes = [
        ("forward X·W, input 62 -> 64", 128, 62, 64, false, false),
        ("forward X·W, hidden 64 -> 64", 128, 64, 64, false, false),
        ("forward X·W, output 64 -> 4", 128, 64, 4, false, false),
        ("dW = Xᵀ·δ, input 62 x 64", 62, 128, 64, true, false),
        ("dW = Xᵀ·δ, hidden 64 x 64", 64, 128, 64, true, false),
        ("dX = δ·Wᵀ, hidden 64 <- 64", 128, 64, 64, false, true),
        ("dX = δ·Wᵀ, output 64 <- 4", 128, 4, 64, false, true),
        ("forward X·W, hidden 180 -> 180", 256, 180, 180, false, false),
        ("forward X·W, input 21 -> 180", 256, 21, 180, false, false),
        ("forward X·W, output 180 -> 4", 256, 180, 4, false, false),
        ("dW = Xᵀ·δ, hidden 180 x 180", 180, 256, 180, true, false),
        ("dW = Xᵀ·δ, input 21 x 180", 21, 256, 180, true, false),
        ("dX = δ·Wᵀ, hidden 180 <- 180", 256, 180, 180, false, true),
        ("dX = δ·Wᵀ, output 180 <- 4", 256, 4, 180, false, true),
    ];
    excavator_rl::rl::with_threads(1, || {
        for (what, m, k, n, ta, tb) in shapes {
            println!("{what:<32} m {m:3} k {k:3} n {n:3}: {:6.1} GFLOP/s", gflops(m, k, n, ta, tb));
        }
    })
    .expect("pool");
    let after = peak();
    match before.zip(after) {
        Some((b, a)) => println!("FMA ceiling of one thread, before / after: {b:.1} / {a:.1} GFLOP/s"),
        None => println!("FMA ceiling: not measured on this CPU"),
    }
}
