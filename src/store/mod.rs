//! What a run leaves on disk: policy files (the actor and what a deployment needs to feed
//! it) and training checkpoints (everything to resume bit for bit).

pub mod checkpoint;
pub mod policy;

/// The `format` metadata of a policy file.
pub const POLICY: &str = "excavator-rl/policy-v2";
/// Policy files from before the observation was a feature list: they still load, their
/// config translated by `policy::migrate_v1`.
pub const POLICY_V1: &str = "excavator-rl/policy-v1";
/// The `format` metadata of a training checkpoint.
pub const CHECKPOINT: &str = "excavator-rl/checkpoint-v5";
/// Checkpoints of the first format: their config is translated as a v1 policy's.
pub const CHECKPOINT_V1: &str = "excavator-rl/checkpoint-v1";
/// Checkpoints whose learner state (the batch drawn ahead, the sampling RNG inside the
/// agent's state) was saved another way.
pub const CHECKPOINT_V2: &str = "excavator-rl/checkpoint-v2";
/// Checkpoints whose environment held the assumed machine in parts (geometry, deadband and
/// valve exponent apart).
pub const CHECKPOINT_V3: &str = "excavator-rl/checkpoint-v3";
/// Checkpoints whose environment was a dump of its structs (derived values included) and
/// whose agent did not hold its actor's hold.
pub const CHECKPOINT_V4: &str = "excavator-rl/checkpoint-v4";
/// Earlier checkpoint formats: their state does not map onto today's components, so they
/// cannot be resumed; their actor still loads for eval.
pub const EARLIER_CHECKPOINTS: [&str; 4] = [CHECKPOINT_V1, CHECKPOINT_V2, CHECKPOINT_V3, CHECKPOINT_V4];
