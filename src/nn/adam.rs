//! Adam (Kingma & Ba 2015) with bias correction, in the form of `torch.optim.Adam`:
//!
//! ```text
//! m ← β1·m + (1-β1)·g          v ← β2·v + (1-β2)·g²
//! θ ← θ - lr/(1-β1^t) · m / (sqrt(v)/sqrt(1-β2^t) + ε)
//! ```

use super::kernels::multiversion;
use crate::error::Error;
use crate::limits::{Bad, check, num, positive};
use crate::tensors::{Loaded, State, TensorBag};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamParams {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl AdamParams {
    /// Checks of an optimiser's keys under `key` (`agent.actor_adam`).
    pub fn check(&self, key: &str) -> Result<(), Bad> {
        positive(self.lr, &format!("{key}.lr"))?;
        for (b, k) in [(self.beta1, "beta1"), (self.beta2, "beta2")] {
            check((0.0..1.0).contains(&b), &format!("{key}.{k}"), format!("must be in [0, 1), got {}", num(b)))?;
        }
        positive(self.eps, &format!("{key}.eps"))
    }
}

impl Default for AdamParams {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Moments below this are set to zero (see `Adam::step`).
const TINY: f32 = 1e-30;

/// Optimiser state for one flat parameter vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub p: AdamParams,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    pub fn new(p: AdamParams, n: usize) -> Self {
        Self { p, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One step on `params` with gradient `grads`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        self.t += 1;
        let (b1, b2) = (self.p.beta1 as f32, self.p.beta2 as f32);
        // 1 - β in f64: 1 - 0.999f32 is off by 5e-5 relative
        let (c1, c2) = ((1.0 - self.p.beta1) as f32, (1.0 - self.p.beta2) as f32);
        let step = (self.p.lr / (1.0 - self.p.beta1.powi(self.t as i32))) as f32;
        let inv_bc2 = (1.0 / (1.0 - self.p.beta2.powi(self.t as i32)).sqrt()) as f32;
        let eps = self.p.eps as f32;
        let k = Coefs { b1, b2, c1, c2, step, inv_bc2, eps };
        adam_step(params, grads, &mut self.m, &mut self.v, k);
    }
}

/// One step's scalars: β1, β2, 1-β1, 1-β2, lr/(1-β1^t), 1/sqrt(1-β2^t), ε.
#[derive(Clone, Copy)]
struct Coefs {
    b1: f32,
    b2: f32,
    c1: f32,
    c2: f32,
    step: f32,
    inv_bc2: f32,
    eps: f32,
}

multiversion! {
    fn adam_step(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], k: Coefs) {
        let n = params.len();
        let (grads, m, v) = (&grads[..n], &mut m[..n], &mut v[..n]);
        for i in 0..n {
            let g = grads[i];
            // moments of parameters whose gradient vanishes decay geometrically into subnormal
            // floats, whose arithmetic is far slower on x86 (docs/performance.md,
            // "Subnormals"). Flush them to zero (far below ε).
            let mi = k.b1 * m[i] + k.c1 * g;
            let vi = k.b2 * v[i] + k.c2 * g * g;
            m[i] = if mi.abs() < TINY { 0.0 } else { mi };
            v[i] = if vi < TINY { 0.0 } else { vi };
            params[i] -= k.step * m[i] / (v[i].sqrt() * k.inv_bc2 + k.eps);
        }
    }
}

/// The moments as tensors `{prefix}.m`, `{prefix}.v`, the step count as metadata.
impl State for Adam {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        bag.put_f32(&format!("{prefix}.m"), vec![self.m.len()], &self.m);
        bag.put_f32(&format!("{prefix}.v"), vec![self.v.len()], &self.v);
        bag.put_json(&format!("{prefix}.t"), &self.t);
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.m = f.f32s(&format!("{prefix}.m"), &[self.m.len()])?;
        self.v = f.f32s(&format!("{prefix}.v"), &[self.v.len()])?;
        self.t = f.json(&format!("{prefix}.t"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two steps by hand from the formula of `torch.optim.Adam` (PyTorch docs, algorithm box):
    /// θ0 = 1, g1 = 0.5, g2 = -0.25, lr = 0.1, β = (0.9, 0.999), ε = 1e-8.
    #[test]
    fn two_steps_match_hand_computation() {
        let mut adam = Adam::new(AdamParams { lr: 0.1, ..Default::default() }, 1);
        let mut th = [1.0f32];
        adam.step(&mut th, &[0.5]);
        // m1 = 0.05, v1 = 0.00025; m̂ = 0.5, v̂ = 0.25 → θ1 = 1 - 0.1·0.5/(0.5 + 1e-8)
        let th1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-8);
        assert!((th[0] as f64 - th1).abs() < 1e-7, "{} vs {th1}", th[0]);
        adam.step(&mut th, &[-0.25]);
        let m2: f64 = 0.9 * 0.05 + 0.1 * -0.25;
        let v2: f64 = 0.999 * 0.00025 + 0.001 * 0.0625;
        let th2 = th1 - 0.1 / (1.0 - 0.81) * m2 / (v2.sqrt() / (1.0 - 0.999f64.powi(2)).sqrt() + 1e-8);
        assert!((th[0] as f64 - th2).abs() < 1e-6, "{} vs {th2}", th[0]);
    }

    #[test]
    fn vanished_gradients_leave_no_subnormal_moments() {
        let mut adam = Adam::new(AdamParams::default(), 1);
        let mut x = [1.0f32];
        adam.step(&mut x, &[1e-3]);
        for _ in 0..200_000 {
            adam.step(&mut x, &[0.0]);
            assert!(adam.m[0] == 0.0 || adam.m[0].is_normal());
            assert!(adam.v[0] == 0.0 || adam.v[0].is_normal());
        }
        assert_eq!((adam.m[0], adam.v[0]), (0.0, 0.0));
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut adam = Adam::new(AdamParams { lr: 0.05, ..Default::default() }, 2);
        let mut x = [3.0f32, -2.0];
        for _ in 0..2000 {
            let g = [2.0 * x[0], 20.0 * x[1]];
            adam.step(&mut x, &g);
        }
        assert!(x[0].abs() < 1e-2 && x[1].abs() < 1e-2, "{x:?}");
    }
}
