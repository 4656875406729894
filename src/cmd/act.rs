//! `excavator-rl act`: the policy as a filter, for programs that drive it without Rust (a ROS
//! node, a PLC bridge). One observation per stdin line, a JSON array of `obs_dim` numbers laid
//! out as the model's `obs_layout`; one action per stdout line, a JSON array of 4 numbers in
//! [-1, 1] (swing, boom, arm, bucket), flushed at once. A residual policy's action is its
//! correction added to the observation's `reference_action` (`env.residual`).

use excavator_rl::error::Error;
use excavator_rl::nn::Workspace;
use excavator_rl::store::policy;
use std::io::Write;
use std::path::Path;

pub fn act(model: &Path) -> Result<(), Error> {
    let p = policy::load_policy(model)?;
    let obs_dim = p.actor.sizes[0];
    let mut ws: Workspace = p.actor.workspace(1);
    let stdout = std::io::stdout();
    let mut output = stdout.lock();
    super::json_rows(obs_dim, "the model's obs_layout", |n, obs| {
        let Some(action) = p.act(&mut ws, obs) else {
            return Err(Error::NonFinite(format!(
                "stdin line {n}: the policy's action is not finite (an input far outside the observation's scale \
                 overflows the network); nothing written for it"
            )));
        };
        let action = serde_json::to_string(&action).expect("numbers serialise");
        writeln!(output, "{action}")
            .and_then(|()| output.flush())
            .map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))
    })
}
