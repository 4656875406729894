//! The interface the learner sees: vectors in, vectors out (the excavator's environment is
//! `task::env`; two small ones with known answers test the learner, `testenv`).

/// Outcome of one step. The observation is written into the caller's buffer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub reward: f64,
    /// A true end (failure or goal): the value of the next state is not bootstrapped.
    pub terminated: bool,
    /// A time-out: the episode is cut but the next state still has a value.
    pub truncated: bool,
}

/// A continuous-control environment with actions normalised to [-1, 1].
pub trait Env {
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Start an episode; all randomness of the episode comes from `seed`.
    fn reset(&mut self, seed: u64, obs: &mut [f32]);
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step;
    /// Names of the reward components logged per step (may be empty).
    fn component_names(&self) -> &'static [&'static str] {
        &[]
    }
    /// Reward components of the last step, in the order of `component_names`.
    fn components(&self) -> &[f64] {
        &[]
    }
    /// The last step's reward split into terms that sum to it (a critic with one output per
    /// term learns from them: `agent.critic_per_term`). Empty: the reward is its only term.
    /// The number of terms is fixed for an environment.
    fn reward_terms(&self) -> &[f64] {
        &[]
    }
}
