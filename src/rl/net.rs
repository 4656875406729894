//! A network as the learner trains it: online weights, their target copy (Polyak-averaged),
//! the Adam state, and the buffers of a training batch.

use crate::error::Error;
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
