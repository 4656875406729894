//! A network as the learner trains it: online weights, their target copy (Polyak-averaged),
//! the Adam state, and the buffers of a training batch.

use crate::error::Error;
use crate::nn::par::Par;
use crate::nn::{Adam, AdamParams, Mlp, OutAct, Workspace};
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::DMatrix;
use rand::Rng;

/// A network with its target copy, optimiser and buffers.
pub struct Net {
    pub online: Mlp,
    pub target: Mlp,
    pub(super) adam: Adam,
    pub(super) grads: Vec<f32>,
    /// Workspace for the online net on a training batch.
    pub(super) ws: Workspace,
    /// Workspace for the target net on a training batch.
    pub(super) ws_target: Workspace,
    /// ∂L/∂output on a training batch (B × n_out).
    pub(super) d_out: DMatrix<f32>,
}

impl Net {
    pub(super) fn new(sizes: &[usize], out: OutAct, adam: &AdamParams, batch: usize, rng: &mut impl Rng) -> Self {
        let online = Mlp::new(sizes, out, rng);
        let n = online.params.len();
        Self {
            target: online.clone(),
            ws: online.workspace(batch),
            ws_target: online.workspace(batch),
            d_out: DMatrix::zeros(batch, *sizes.last().expect("layers")),
            adam: Adam::new(adam.clone(), n),
            grads: vec![0.0; n],
            online,
        }
    }

    pub(super) fn step(&mut self) {
        self.adam.step(&mut self.online.params, &self.grads);
    }

    /// A critic's Q(s, a) on the batch into `ws`'s output (B, n_out).
    pub(super) fn forward_on(&mut self, s: &DMatrix<f32>, a: &DMatrix<f32>) {
        write_critic_input(&mut self.ws, s, a, 0);
        self.online.forward(&mut self.ws);
    }

    /// A critic's target Q'(s', a') on the batch into `ws_target`'s output (B, n_out).
    pub(super) fn target_on(&mut self, s: &DMatrix<f32>, a: &DMatrix<f32>) {
        write_critic_input(&mut self.ws_target, s, a, 0);
        self.target.forward(&mut self.ws_target);
    }

    /// L = mean_B Σ_terms (Q - y)² after `forward_on`, its gradient and Adam step; returns L.
    pub(super) fn regress_to(&mut self, y: &DMatrix<f32>, par: Par) -> f64 {
        let b = y.nrows() as f32;
        let mut loss = 0.0f64;
        for ((d, &q), &y) in self.d_out.iter_mut().zip(self.ws.output().iter()).zip(y.iter()) {
            let e = q - y;
            loss += (e * e) as f64;
            *d = 2.0 * e / b; // ∂L/∂q
        }
        self.online.backward(&mut self.ws, &self.d_out, Some(&mut self.grads), None, par);
        self.step();
        loss / b as f64
    }

    /// θ' ← θ' + τ(θ - θ').
    pub(super) fn polyak(&mut self, tau: f32) {
        self.target.polyak_from(&self.online, tau);
    }
}

/// Copy rows r0..r0 + h of [s | a] into a critic input (h × (o + a), h = `ws.batch`): in
/// column-major layout each input column is a run of a column of s or of a.
pub(super) fn write_critic_input(ws: &mut Workspace, s: &DMatrix<f32>, a: &DMatrix<f32>, r0: usize) {
    let (h, b, o) = (ws.batch, s.nrows(), s.ncols());
    for (j, col) in ws.input_mut().as_mut_slice().chunks_exact_mut(h).enumerate() {
        let (src, c) = if j < o { (s, j) } else { (a, j - o) };
        col.copy_from_slice(&src.as_slice()[c * b + r0..][..h]);
    }
}

/// A net saves its online and target weights and its Adam state: `{prefix}.*` (the online
/// net, so an actor's checkpoint is a policy file), `{prefix}_target.*`, `{prefix}.adam.*`.
impl State for Net {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        self.online.save_state(prefix, bag);
        self.target.save_state(&format!("{prefix}_target"), bag);
        self.adam.save_state(&format!("{prefix}.adam"), bag);
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.online.load_state(prefix, f)?;
        self.target.load_state(&format!("{prefix}_target"), f)?;
        self.adam.load_state(&format!("{prefix}.adam"), f)
    }
}
