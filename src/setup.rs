//! From a config to the objects it describes: the excavator env and its trainer.

use crate::config::Config;
use crate::error::Error;
use crate::nn::Mlp;
use crate::rl::Trainer;
use crate::sim::N_JOINTS;
use crate::task::env::ExcavatorEnv;

/// The env of a config; training episodes draw machines per `[randomize]`, evaluation
/// (`reset_to`) always uses the nominal one; the controller side assumes `controller`.
pub fn env(cfg: &Config) -> ExcavatorEnv {
    let mut env = ExcavatorEnv::new(cfg.machine(), cfg.env.clone(), cfg.reward.clone())
        .with_randomize(cfg.randomize.clone())
        .with_reference_gain(cfg.eval.ik_gain_per_s);
    env.assume(cfg.assumed_machine());
    env
}

/// A fresh trainer for a config (seed from `cfg.train.seed`).
pub fn trainer(cfg: &Config) -> Trainer<ExcavatorEnv> {
    Trainer::new(env(cfg), cfg.agent.clone(), cfg.train.clone(), cfg.train.seed)
}

/// Bytes a training run of `cfg` holds at its peak: the replay (observation, next
/// observation, action and reward terms as f32, two flags per transition) three times while
/// a checkpoint is written (the live buffer, its tensors and the file's bytes), and each
/// network with its target, Adam moments, gradients and batch workspaces.
pub fn memory_estimate_bytes(cfg: &Config) -> f64 {
    let (o, a) = (cfg.env.obs.obs_dim() as f64, N_JOINTS as f64);
    let k = if cfg.agent.critic_per_term { 4.0 } else { 1.0 };
    let replay = cfg.train.buffer_size as f64 * (4.0 * (2.0 * o + a + k) + 2.0);
    let p = &cfg.agent;
    let (obs, act, rew) = (o as usize, N_JOINTS, k as usize);
    let mut nets = vec![p.actor_sizes(obs, act)];
    nets.extend((0..p.n_critics()).map(|c| p.critic_sizes(c, obs, act, rew)));
    let net_bytes: f64 = nets
        .iter()
        .map(|s| {
            let params = Mlp::<f32>::count(s) as f64;
            let units: f64 = s.iter().map(|&n| n as f64).sum();
            4.0 * (5.0 * params + 6.0 * p.batch_size as f64 * units)
        })
        .sum();
    3.0 * replay + net_bytes
}

/// Bytes one env of `cfg` holds at most: the plant's dead-time line (a slot of four speed
/// targets per sub-step of the longest dead time a `[randomize]` draw can give), the readings
/// in flight of the sensor's delay, and the observation buffers.
pub fn env_memory_bytes(cfg: &Config) -> f64 {
    let act = &cfg.actuator;
    let h = cfg.env.control_dt_s / act.substeps as f64;
    let factor = cfg.randomize.dead_time_factor[1].max(1.0);
    let slots = (act.max_dead_time_s() * factor / h).ceil();
    let readings = cfg.sensor.delay_s / cfg.env.control_dt_s + 1.0;
    32.0 * slots + 256.0 * readings + 32.0 * cfg.env.obs.obs_dim() as f64 + 16_384.0
}

/// Refuse `n` envs of `cfg` that the machine's memory cannot hold (more than half of it),
/// before any is built; `file` names the config in the message.
pub fn check_env_memory(cfg: &Config, n: usize, file: &str) -> Result<(), Error> {
    let need = env_memory_bytes(cfg) * n as f64;
    match crate::limits::available_memory_bytes() {
        Some(have) if need > 0.5 * have => Err(Error::Input(format!(
            "{file}: {n} env(s) of this config need about {:.1} GiB (the dead-time line of the longest \
             [actuator] dead_time_s, at every sub-step), more than half of the {:.1} GiB available",
            need / 2f64.powi(30),
            have / 2f64.powi(30)
        ))),
        _ => Ok(()),
    }
}

/// Refuse, before any work, `runs` training runs of `cfg` at once that the machine's memory
/// cannot hold; `file` names the config in the message.
pub fn check_memory(cfg: &Config, runs: usize, file: &str) -> Result<(), Error> {
    let need = memory_estimate_bytes(cfg) * runs as f64;
    match crate::limits::available_memory_bytes() {
        Some(have) if need > have => Err(Error::Input(format!(
            "{file}: {} training run(s) of this config need about {:.1} GiB ({} transitions of replay, \
             [train] buffer_size, and the networks), this machine has {:.1} GiB available",
            runs,
            need / 2f64.powi(30),
            cfg.train.buffer_size,
            have / 2f64.powi(30)
        ))),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The estimate grows with the dead-time line: 499 s at 5 ms sub-steps is about 3.2 MB.
    #[test]
    fn env_memory_counts_the_dead_time_line() {
        let mut cfg = Config::default();
        cfg.actuator.dead_time_s = 499.0.into();
        let est = env_memory_bytes(&cfg);
        assert!((3.1e6..3.4e6).contains(&est), "{est}");
        let big = check_env_memory(&cfg, 65_536, "VectorEnv").unwrap_err().to_string();
        assert!(big.contains("VectorEnv: 65536 env(s) of this config need about"), "{big}");
        assert!(check_env_memory(&Config::default(), 1024, "VectorEnv").is_ok());
    }

    #[test]
    fn memory_estimate_counts_the_replay_and_the_nets() {
        let mut cfg = Config::default();
        cfg.train.buffer_size = 1_000_000;
        let est = memory_estimate_bytes(&cfg);
        // 17 inputs: 4·(34 + 4 + 1) + 2 = 158 bytes per transition, three times over
        assert!((est - 3.0 * 158e6).abs() < 0.1 * est, "{est}");
        cfg.train.buffer_size = 1_000_000_000_000;
        let e = check_memory(&cfg, 1, "big.toml").unwrap_err().to_string();
        assert!(e.contains("big.toml") && e.contains("GiB") && e.contains("buffer_size"), "{e}");
    }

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
