//! From a config to the objects it describes: the excavator env and its trainer.

use crate::config::Config;
use crate::rl::Trainer;
use crate::task::env::ExcavatorEnv;

/// The env of a config; training episodes draw machines per `[randomize]`, evaluation
/// (`reset_to`) always uses the nominal one.
pub fn env(cfg: &Config) -> ExcavatorEnv {
    ExcavatorEnv::new(cfg.excavator.clone(), cfg.actuator.clone(), cfg.env.clone(), cfg.reward.clone())
        .with_randomize(cfg.randomize.clone())
}

/// A fresh trainer for a config (seed from `cfg.train.seed`).
pub fn trainer(cfg: &Config) -> Trainer<ExcavatorEnv> {
    Trainer::new(env(cfg), cfg.agent.clone(), cfg.train.clone(), cfg.train.seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `agent.critic_per_term` on the excavator: critics with Table I's 4 outputs, a replay of
    /// the 4 terms summing to the logged reward, finite updates.
    #[test]
    fn per_term_critic_learns_the_four_independent_terms() {
        let mut cfg = Config::default();
        cfg.agent.critic_per_term = true;
        (cfg.agent.actor_hidden, cfg.agent.critic1_hidden, cfg.agent.critic2_hidden) = (vec![16], vec![16], vec![16]);
        cfg.agent.batch_size = 32;
        (cfg.train.learning_starts, cfg.train.buffer_size) = (100, 1_000);
        let mut t = trainer(&cfg);
        assert!(t.agent.critics.iter().all(|c| *c.online.sizes.last().unwrap() == 4));
        assert_eq!(t.replay.rew_dim, 4);
        let mut last = None;
        for _ in 0..300 {
            let ret_before = t.ep_return;
            last = t.step().update.or(last);
            let stored: f32 =
                t.replay.rew[(t.replay.head + t.replay.capacity - 1) % t.replay.capacity * 4..][..4].iter().sum();
            assert!((stored as f64 - (t.ep_return - ret_before)).abs() < 1e-4);
        }
        assert!(last.is_some_and(|u| u.critic_loss.is_finite()) && t.agent.is_finite());
    }
}
