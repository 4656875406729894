//! `excavator-rl rollout`: one training episode of a config's environment driven by actions
//! read from stdin (one JSON array of 4 numbers in [-1, 1] per line), as CSV on stdout: the
//! reset's observation (step 0), then each step's reward, end flags and observation. Replays
//! logged actions in the simulator, and lets another implementation (the Python binding) be
//! checked against this one bit for bit: every number is printed in its shortest exact form.

use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::rl::env::Env;
use excavator_rl::setup;
use std::io::Write;
use std::path::Path;

pub fn rollout(config: &Path, sets: &[String], seed: u64) -> Result<(), Error> {
    let cfg = Config::load(config)?.with_overrides(sets)?;
    let mut env = setup::env(&cfg);
    let mut obs = vec![0.0f32; env.obs_dim()];
    env.reset(seed, &mut obs);
    let stdout = std::io::stdout();
    let mut output = stdout.lock();
    let mut write = |line: String| {
        writeln!(output, "{line}")
            .and_then(|()| output.flush())
            .map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))
    };
    let mut header = "step,reward,terminated,truncated".to_string();
    (0..obs.len()).for_each(|j| header += &format!(",obs_{j}"));
    write(header)?;
    let row = |step: usize, reward: f64, term: bool, trunc: bool, obs: &[f32]| {
        let mut s = format!("{step},{reward},{},{}", term as u8, trunc as u8);
        obs.iter().for_each(|v| s += &format!(",{v}"));
        s
    };
    write(row(0, 0.0, false, false, &obs))?;
    let mut step = 0;
    let mut ended = false;
    super::json_rows(&[env.act_dim()], "swing, boom, arm, bucket actions", |n, action: &[f32]| {
        if ended {
            return Err(Error::Input(format!(
                "stdin line {n}: the episode ended at step {step}; give at most {step} actions"
            )));
        }
        let s = env.step(action, &mut obs);
        step += 1;
        write(row(step, s.reward, s.terminated, s.truncated, &obs))?;
        ended = s.terminated || s.truncated;
        Ok(true)
    })
}
