//! Exploration noise in the normalised action space; the noisy action is clipped to [-1, 1].

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    /// a + σ·N(0, 1), independent each step.
    Gaussian,
    /// Ornstein-Uhlenbeck: x ← x + θ(0 - x) + σ·N(0, 1) (per control step), reset per episode.
    OrnsteinUhlenbeck,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    pub kind: NoiseKind,
    pub sigma: f32,
    pub theta: f32,
    /// OU state per action dimension.
    pub state: Vec<f32>,
}

impl Noise {
    pub fn new(kind: NoiseKind, sigma: f32, theta: f32, act_dim: usize) -> Self {
        Self { kind, sigma, theta, state: vec![0.0; act_dim] }
    }

    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|x| *x = 0.0);
    }

    /// Add noise to `action` in place and clip to [-1, 1].
    pub fn apply(&mut self, action: &mut [f32], rng: &mut impl Rng) {
        let sigma = self.sigma;
        for (a, x) in action.iter_mut().zip(self.state.iter_mut()) {
            let n: f32 = rng.sample(StandardNormal);
            let eps = match self.kind {
                NoiseKind::Gaussian => sigma * n,
                NoiseKind::OrnsteinUhlenbeck => {
                    *x += -self.theta * *x + sigma * n;
                    *x
                }
            };
            *a = (*a + eps).clamp(-1.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn gaussian_has_sigma_and_clips() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut n = Noise::new(NoiseKind::Gaussian, 0.3, 0.0, 1);
        let mut s2 = 0.0;
        for _ in 0..20_000 {
            let mut a = [0.0];
            n.apply(&mut a, &mut rng);
            s2 += a[0] * a[0];
        }
        assert!(((s2 / 20_000.0f32).sqrt() - 0.3).abs() < 0.01);
        let mut a = [0.99];
        let mut big = Noise::new(NoiseKind::Gaussian, 10.0, 0.0, 1);
        for _ in 0..100 {
            big.apply(&mut a, &mut rng);
            assert!((-1.0..=1.0).contains(&a[0]));
        }
    }

    #[test]
    fn ou_is_correlated_and_resets() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut n = Noise::new(NoiseKind::OrnsteinUhlenbeck, 0.2, 0.15, 1);
        let (mut prev, mut cov, mut var) = (0.0, 0.0, 0.0);
        for _ in 0..20_000 {
            let mut a = [0.0];
            n.apply(&mut a, &mut rng);
            cov += a[0] * prev;
            var += a[0] * a[0];
            prev = a[0];
        }
        assert!(cov / var > 0.7, "lag-1 correlation {}", cov / var);
        n.reset();
        assert_eq!(n.state, vec![0.0]);
    }
}
