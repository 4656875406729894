//! `excavator-rl train`: one training run into its run directory (`run`).

use crate::error::Error;
use crate::eval;
use crate::run::{self, Finished, TrainOptions};

pub fn train(opts: TrainOptions) -> Result<(), Error> {
    let Finished { dir, metrics, steps, wall_s, phases: p } = run::train(&opts, crate::interrupt::stop_flag())?;
    if !opts.quiet {
        super::note(&format!(
            "trained {steps} steps in {wall_s:.0} s (of it evaluation {:.1} s, checkpoints {:.1} s, learning curve \
             {:.1} s); run directory {}",
            p.eval_s,
            p.checkpoint_s,
            p.curve_s,
            dir.display()
        ))?;
    }
    super::out(&eval::table(&format!("final model: {}", dir.join("final.safetensors").display()), &metrics))
}
