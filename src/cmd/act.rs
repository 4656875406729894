//! `excavator-rl act`: the policy as a filter, for programs that drive it without Rust (a ROS
//! node, a PLC bridge). One observation per stdin line, a JSON array of `obs_dim` numbers laid
//! out as the model's `obs_layout`; one action per stdout line, a JSON array of 4 numbers in
//! [-1, 1] (swing, boom, arm, bucket), flushed at once.

use crate::error::Error;
use crate::limits;
use crate::nn::Workspace;
use crate::store::policy;
use std::io::{BufRead, Read, Write};
use std::path::Path;

/// The longest input line, bytes.
const MAX_LINE: u64 = 1 << 20;

pub fn act(model: &Path) -> Result<(), Error> {
    let p = policy::load_policy(model)?;
    let obs_dim = p.actor.sizes[0];
    let mut ws: Workspace = p.actor.workspace(1);
    let (stdin, stdout) = (std::io::stdin(), std::io::stdout());
    let (mut input, mut output) = (stdin.lock(), stdout.lock());
    let mut line = Vec::new();
    for n in 1.. {
        line.clear();
        let read = input.by_ref().take(MAX_LINE + 1).read_until(b'\n', &mut line);
        match read.map_err(|e| Error::Io(format!("stdin: cannot read: {e}")))? {
            0 => return Ok(()),
            len if len as u64 > MAX_LINE => {
                return Err(Error::Input(format!("stdin line {n}: longer than {MAX_LINE} bytes")));
            }
            _ => {}
        }
        let text = String::from_utf8_lossy(&line);
        if text.trim().is_empty() {
            continue;
        }
        let obs: Vec<f32> = serde_json::from_str(text.trim()).map_err(|e| {
            Error::Input(format!(
                "stdin line {n}: expected a JSON array of {obs_dim} numbers ({e}): {}",
                limits::quote(&text)
            ))
        })?;
        if obs.len() != obs_dim || !obs.iter().all(|x| x.is_finite()) {
            return Err(Error::Input(format!(
                "stdin line {n}: expected {obs_dim} finite numbers (the model's obs_layout), got {}",
                obs.len()
            )));
        }
        ws.input_mut().copy_from_slice(&obs);
        p.actor.forward(&mut ws);
        let action = serde_json::to_string(ws.output().as_slice()).expect("numbers serialise");
        writeln!(output, "{action}")
            .and_then(|()| output.flush())
            .map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))?;
    }
    Ok(())
}
