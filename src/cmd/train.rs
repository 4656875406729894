//! `excavator-rl train`: one training run into its run directory (`run`).

use crate::error::Error;
use crate::eval;
use crate::run::{self, Finished, TrainOptions};

pub fn train(opts: TrainOptions) -> Result<(), Error> {
    let Finished { dir, metrics, steps, wall_s } = run::train(&opts, crate::interrupt::stop_flag())?;
    if !opts.quiet {
        super::note(&format!("trained {steps} steps in {wall_s:.0} s; run directory {}", dir.display()))?;
    }
    super::out(&eval::table(&format!("final model: {}", dir.join("final.safetensors").display()), &metrics))
}
