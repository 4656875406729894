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
pub const CHECKPOINT: &str = "excavator-rl/checkpoint-v2";
/// Checkpoints of the first format: their state does not map onto today's components, so
/// they cannot be resumed; their actor still loads for eval.
pub const CHECKPOINT_V1: &str = "excavator-rl/checkpoint-v1";
