//! Multi-layer perceptron with hand-written backprop over a batch.
//!
//! Layout (docs/performance.md): the batch is the rows of a column-major matrix
//! X (B × n_in); layer l has W_l (n_in × n_out) and b_l (n_out), Y = X·W + 1·bᵀ.
//! Backward, with δ = ∂L/∂Y after the activation derivative:
//!   ∂L/∂W = Xᵀ·δ,  ∂L/∂b = 1ᵀ·δ,  ∂L/∂X = δ·Wᵀ.
//! All parameters live in one flat vector (W_1, b_1, W_2, b_2, ...) so Adam, Polyak averaging
//! and model files see one slice. Hidden layers use ReLU; the output is linear or tanh.

use super::gemm::{MatRef, affine, matmul};
use super::kernels::{self, Act};
use super::par::Par;
use crate::error::Error;
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::{DMatrix, RealField};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Scalars the MLP runs on (f32 for training, f64 for gradient checks).
pub trait Real: RealField + super::gemm::Element + kernels::Scalar {}
impl Real for f32 {}
impl Real for f64 {}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutAct {
    Linear,
    Tanh,
}

/// Weights and the shape of the network.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp<T: Real = f32> {
    /// Layer widths `[n_in, h_1, ..., n_out]`.
    pub sizes: Vec<usize>,
    pub out_act: OutAct,
    /// Flat parameters W_1, b_1, W_2, b_2, ... (each W column-major n_in × n_out).
    pub params: Vec<T>,
}

/// Per-batch-size buffers: activations and deltas of every layer, allocated once.
pub struct Workspace<T: Real = f32> {
    pub batch: usize,
    /// `acts[0]` is the input (B × n_in); `acts[l]` the output of layer l (B × sizes[l]).
    pub acts: Vec<DMatrix<T>>,
    /// `deltas[l]` = ∂L/∂(pre-activation of layer l) for l ≥ 1; `deltas[0]` = ∂L/∂input.
    pub deltas: Vec<DMatrix<T>>,
    /// A row of ones (1 × B): ∂L/∂b = 1ᵀ·δ as a product.
    ones: Vec<T>,
}

impl<T: Real> Workspace<T> {
    pub fn new(sizes: &[usize], batch: usize) -> Self {
        let mats = || sizes.iter().map(|&n| DMatrix::zeros(batch, n)).collect();
        Self { batch, acts: mats(), deltas: mats(), ones: vec![T::one(); batch] }
    }

    pub fn input_mut(&mut self) -> &mut DMatrix<T> {
        &mut self.acts[0]
    }

    pub fn output(&self) -> &DMatrix<T> {
        self.acts.last().expect("at least one layer")
    }

    /// ∂L/∂input after `backward`.
    pub fn input_grad(&self) -> &DMatrix<T> {
        &self.deltas[0]
    }
}

impl<T: Real> Mlp<T> {
    /// PyTorch's default `nn.Linear` initialisation: W, b ~ U(-1/√n_in, 1/√n_in).
    pub fn new(sizes: &[usize], out_act: OutAct, rng: &mut impl Rng) -> Self {
        assert!(sizes.len() >= 2 && sizes.iter().all(|&n| n > 0), "bad layer sizes {sizes:?}");
        let mut params = Vec::with_capacity(Self::count(sizes));
        for w in sizes.windows(2) {
            let bound = 1.0 / (w[0] as f64).sqrt();
            for _ in 0..(w[0] + 1) * w[1] {
                params.push(nalgebra::convert(rng.random_range(-bound..bound)));
            }
        }
        Self { sizes: sizes.to_vec(), out_act, params }
    }

    /// Number of parameters of a network with these widths.
    pub fn count(sizes: &[usize]) -> usize {
        sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum()
    }

    pub fn n_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Offsets of W_l and b_l (l counted from 0) in `params`.
    pub fn layer_offsets(&self, l: usize) -> (usize, usize) {
        let w_off = Self::count(&self.sizes[..=l]);
        (w_off, w_off + self.sizes[l] * self.sizes[l + 1])
    }

    /// (W_l, b_l) as slices.
    pub fn layer(&self, l: usize) -> (&[T], &[T]) {
        let (w, b) = self.layer_offsets(l);
        (&self.params[w..b], &self.params[b..b + self.sizes[l + 1]])
    }

    pub fn workspace(&self, batch: usize) -> Workspace<T> {
        Workspace::new(&self.sizes, batch)
    }

    /// Forward pass over `ws.acts[0]`; the result is `ws.output()`.
    pub fn forward(&self, ws: &mut Workspace<T>) {
        let last = self.n_layers() - 1;
        for l in 0..=last {
            let (w, b) = self.layer(l);
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (prev, rest) = ws.acts.split_at_mut(l + 1);
            let (x, y) = (&prev[l], &mut rest[0]);
            let act = match self.out_act {
                _ if l < last => Act::Relu,
                OutAct::Linear => Act::Linear,
                OutAct::Tanh => Act::Tanh,
            };
            affine(y.as_mut_slice(), x.into(), MatRef::col_major(w, n_in, n_out), b, act); // (B, n_out)
        }
    }

    /// The output for one input row `x` (`ws`: `workspace(1)`): the one-row forward every
    /// policy (the learner's, eval's, a loaded file's) runs.
    pub fn forward_row<'w>(&self, ws: &'w mut Workspace<T>, x: &[T]) -> &'w [T] {
        ws.input_mut().copy_from_slice(x);
        self.forward(ws);
        ws.output().as_slice()
    }

    /// Backward pass from `d_out` = ∂L/∂output (B × n_out) after a `forward` on the same `ws`.
    /// Writes ∂L/∂params into `grads` (overwriting) when given, and the columns `input_grad`
    /// of ∂L/∂input into the first B × len of `ws.deltas[0]` (the actor's ∂Q/∂a: only the
    /// action's columns of the critic's input). `par` runs each layer's two products.
    pub fn backward(
        &self,
        ws: &mut Workspace<T>,
        d_out: &DMatrix<T>,
        mut grads: Option<&mut [T]>,
        input_grad: Option<Range<usize>>,
        par: Par,
    ) {
        let last = self.n_layers();
        assert!(grads.as_ref().is_none_or(|g| g.len() == self.params.len()));
        // δ_L = d_out ⊙ act'(y)
        let y = &ws.acts[last];
        let delta = &mut ws.deltas[last];
        match self.out_act {
            OutAct::Linear => delta.copy_from(d_out),
            OutAct::Tanh => kernels::tanh_grad(delta.as_mut_slice(), d_out.as_slice(), y.as_slice()),
        }
        let ones = MatRef::col_major(&ws.ones, 1, ws.batch);
        for l in (0..last).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_off, b_off) = self.layer_offsets(l);
            let (d_lo, d_hi) = ws.deltas.split_at_mut(l + 1);
            let (delta, x) = (&d_hi[0], &ws.acts[l]); // (B, n_out), (B, n_in)
            let param_grads = grads.as_deref_mut().map(|g| g[w_off..b_off + n_out].split_at_mut(b_off - w_off));
            // ∂L/∂X = δ·Wᵀ (B, n_in), then through the ReLU of the layer below
            let dx = (l > 0 || input_grad.is_some()).then(|| &mut d_lo[l]);
            let w = MatRef::col_major(&self.params[w_off..b_off], n_in, n_out).t(); // (n_out, n_in)
            let w = match &input_grad {
                Some(cols) if l == 0 => w.cols(cols.clone()),
                _ => w,
            };
            // the two products of a layer are independent: side by side in a pool of two
            par.join(
                || {
                    if let Some((gw, gb)) = param_grads {
                        matmul(gw, MatRef::from(x).t(), delta.into()); // Xᵀ·δ (n_in, n_out)
                        matmul(gb, ones, delta.into()); // 1ᵀ·δ (1, n_out)
                    }
                },
                || {
                    if let Some(dx) = dx {
                        matmul(dx.as_mut_slice(), delta.into(), w);
                        if l > 0 {
                            kernels::relu_grad(dx.as_mut_slice(), x.as_slice());
                        }
                    }
                },
            );
        }
    }

    /// Polyak averaging θ' ← τθ + (1 - τ)θ'.
    pub fn polyak_from(&mut self, online: &Self, tau: T) {
        kernels::polyak(&mut self.params, &online.params, tau);
    }

    pub fn is_finite(&self) -> bool {
        self.params.iter().all(|p| p.is_finite())
    }
}

/// A network saves its layers as `{prefix}.{l}.weight` [out, in] and `{prefix}.{l}.bias`
/// [out] (PyTorch's `nn.Linear` layout) and loads them into its own widths.
impl State for Mlp {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        for l in 0..self.n_layers() {
            let (w, b) = self.layer(l);
            // column-major (in × out) storage is row-major (out × in)
            bag.put_f32(&format!("{prefix}.{l}.weight"), vec![self.sizes[l + 1], self.sizes[l]], w);
            bag.put_f32(&format!("{prefix}.{l}.bias"), vec![self.sizes[l + 1]], b);
        }
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        let mut params = Vec::with_capacity(self.params.len());
        for (l, w) in self.sizes.windows(2).enumerate() {
            params.extend(f.f32s(&format!("{prefix}.{l}.weight"), &[w[1], w[0]])?);
            params.extend(f.f32s(&format!("{prefix}.{l}.bias"), &[w[1]])?);
        }
        if !params.iter().all(|p| p.is_finite()) {
            return Err(f.content_err(format!("`{prefix}` has non-finite weights")));
        }
        self.params = params;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Central finite differences in f64 against backprop, for every weight and bias of all
    /// layers and for the input gradient, with a tanh and a linear head.
    #[test]
    fn finite_difference_gradient_check() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for out_act in [OutAct::Tanh, OutAct::Linear] {
            let sizes = [5, 7, 6, 3];
            let net = Mlp::<f64>::new(&sizes, out_act, &mut rng);
            let batch = 4;
            let mut ws = net.workspace(batch);
            let x = DMatrix::from_fn(batch, 5, |_, _| rng.random_range(-1.0..1.0));
            let target = DMatrix::from_fn(batch, 3, |_, _| rng.random_range(-1.0..1.0));
            // L = ½ Σ (y - t)²  →  ∂L/∂y = y - t
            let loss = |net: &Mlp<f64>, x: &DMatrix<f64>, ws: &mut Workspace<f64>| {
                ws.input_mut().copy_from(x);
                net.forward(ws);
                0.5 * (ws.output() - &target).norm_squared()
            };
            loss(&net, &x, &mut ws);
            let d_out = ws.output() - &target;
            let mut grads = vec![0.0; net.params.len()];
            net.backward(&mut ws, &d_out, Some(&mut grads), Some(0..5), Par::InOrder);
            let dx = ws.input_grad().clone();
            // a range of the input's columns: those columns, at the start of the buffer
            net.backward(&mut ws, &d_out, None, Some(2..4), Par::Pool);
            assert_eq!(&ws.input_grad().as_slice()[..2 * batch], &dx.as_slice()[2 * batch..4 * batch]);
            let h = 1e-6;
            for (i, &g) in grads.iter().enumerate() {
                let (mut p, mut m) = (net.clone(), net.clone());
                p.params[i] += h;
                m.params[i] -= h;
                let fd = (loss(&p, &x, &mut ws) - loss(&m, &x, &mut ws)) / (2.0 * h);
                assert!((fd - g).abs() < 1e-7 * (1.0 + fd.abs()), "param {i}: fd {fd} vs {g}");
            }
            for i in 0..x.len() {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let fd = (loss(&net, &xp, &mut ws) - loss(&net, &xm, &mut ws)) / (2.0 * h);
                assert!((fd - dx[i]).abs() < 1e-7 * (1.0 + fd.abs()), "input {i}: fd {fd} vs {}", dx[i]);
            }
        }
    }

    #[test]
    fn layout_and_init_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = Mlp::<f32>::new(&[17, 180, 180, 180, 4], OutAct::Tanh, &mut rng);
        assert_eq!(net.params.len(), 18 * 180 + 181 * 180 * 2 + 181 * 4);
        assert_eq!(net.layer_offsets(1), (18 * 180, 18 * 180 + 180 * 180));
        let (w0, _) = net.layer(0);
        assert!(w0.iter().all(|w| w.abs() <= 1.0 / 17f32.sqrt()));
    }

    #[test]
    fn forward_matches_hand_computation() {
        // 2 → 2 → 1: W1 = [[1, -1], [2, 0.5]] (rows = inputs), b1 = [0, -3], W2 = [1, 2], b2 = 0.5
        let net = Mlp::<f64> {
            sizes: vec![2, 2, 1],
            out_act: OutAct::Linear,
            params: vec![1.0, 2.0, -1.0, 0.5, 0.0, -3.0, 1.0, 2.0, 0.5],
        };
        let mut ws = net.workspace(1);
        ws.input_mut().copy_from_slice(&[1.0, 1.0]);
        net.forward(&mut ws);
        // h = relu([1 + 2, -1 + 0.5 - 3]) = [3, 0];  y = 3 + 0 + 0.5
        assert_eq!(ws.output()[0], 3.5);
    }
}
