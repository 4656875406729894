//! TD3 learns gymnasium's Pendulum-v1 (exact port) in 20,000 steps with the paper's Table I
//! network sizes: mean evaluation return better than -250 for each of 2 seeds.
//! Settings of the RL Baselines3 Zoo for TD3 on Pendulum-v1 (γ 0.98, lr 1e-3, σ 0.1), with
//! learning_starts 5,000 instead of 10,000 to leave more of the 20,000-step budget to learning.

use excavator_rl::env::pendulum::Pendulum;
use excavator_rl::nn::AdamParams;
use excavator_rl::rl::trainer::evaluate_return;
use excavator_rl::rl::{AgentParams, TrainParams, Trainer};

fn train(seed: u64) -> f64 {
    let adam = AdamParams { lr: 1e-3, ..Default::default() };
    let ap = AgentParams { gamma: 0.98, actor_adam: adam.clone(), critic_adam: adam, ..Default::default() };
    let lp = TrainParams { learning_starts: 5_000, buffer_size: 200_000, ..Default::default() };
    let mut t = Trainer::new(Pendulum::default(), ap, lp, seed);
    for _ in 0..20_000 {
        t.step();
    }
    evaluate_return(&mut t.agent, &mut Pendulum::default(), 10, 10_000 + seed)
}

#[test]
fn td3_learns_pendulum_in_20k_steps_for_two_seeds() {
    let handles: Vec<_> = [1u64, 2].into_iter().map(|s| std::thread::spawn(move || (s, train(s)))).collect();
    for h in handles {
        let (seed, ret) = h.join().unwrap();
        eprintln!("pendulum seed {seed}: mean eval return {ret:.1}");
        assert!(ret > -250.0, "seed {seed}: {ret}");
    }
}
