//! `excavator-rl train`: one training run into its run directory (`run`), with its progress
//! on stderr.

use excavator_rl::error::Error;
use excavator_rl::eval;
use excavator_rl::run::{self, Finished, Status, TrainOptions};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// How `train` shows its progress.
pub struct Show {
    /// No progress at all (no bar, no lines).
    pub quiet: bool,
    /// When stderr is not a terminal: a plain progress line every this many seconds (0: none).
    pub log_every_s: f64,
}

pub fn train(opts: TrainOptions, show: Show) -> Result<(), Error> {
    let mut monitor = Monitor::new(&show);
    let done = run::train(&opts, super::interrupt::stop_flag(), &mut |s| monitor.tick(s));
    monitor.bar.finish_and_clear();
    let Finished { dir, metrics, steps, wall_s, phases: p } = done?;
    if !show.quiet {
        super::note(&format!(
            "trained {steps} steps in {wall_s:.0} s (of it evaluation {:.1} s, checkpoints {:.1} s, learning curve \
             {:.1} s); run directory {}",
            p.eval_s,
            p.checkpoint_s,
            p.curve_s,
            dir.display()
        ))?;
    }
    if show.quiet {
        return Ok(());
    }
    super::out(&eval::table(&format!("final model: {}", dir.join("final.safetensors").display()), &metrics))
}

/// What the user sees while a run trains: a bar on a terminal (it fits 80 columns), else a
/// plain line every `log_every_s` (for nohup and batch schedulers); nothing when quiet.
struct Monitor {
    bar: ProgressBar,
    /// Seconds between plain lines; none on a terminal or when quiet.
    plain_every_s: Option<f64>,
    /// When and at which step this process's share of the run started (at the first report).
    started: Option<(Instant, u64)>,
    last_line: Instant,
}

impl Monitor {
    fn new(show: &Show) -> Self {
        let terminal = !show.quiet && std::io::stderr().is_terminal();
        let bar = if terminal {
            ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(ProgressStyle::with_template("{bar:20} {pos}/{len} {msg}").expect("valid template"));
        let plain_every_s = (!show.quiet && !terminal && show.log_every_s > 0.0).then_some(show.log_every_s);
        Self { bar, plain_every_s, started: None, last_line: Instant::now() }
    }

    /// Steps per second since this process started (or resumed) the run and the time left, as text.
    fn rate_eta(&self, s: &Status) -> String {
        let (t0, step0) = self.started.unwrap_or((Instant::now(), s.step));
        let (done, elapsed_s) = (s.step - step0.min(s.step), t0.elapsed().as_secs_f64());
        // no rate before this process's first step: the first frame has no ETA to show
        if done == 0 || elapsed_s <= 0.0 {
            return "- steps/s ETA -".to_string();
        }
        let rate = done as f64 / elapsed_s;
        let left = (s.total_steps - s.step.min(s.total_steps)) as f64 / rate;
        let (m, sec) = ((left / 60.0) as u64, (left % 60.0) as u64);
        format!("{rate:.0} steps/s ETA {m}m{sec:02}s")
    }

    fn tick(&mut self, s: &Status) -> Result<(), Error> {
        if self.started.is_none() {
            // the first report comes 64 steps or fewer into this process's share
            self.started = Some((Instant::now(), s.step));
            self.bar.set_length(s.total_steps);
        }
        let mut status = s.last_return.map_or(String::new(), |r| format!("return {r:.0}"));
        if let Some([lin, slo, val]) = s.last_eval_cm {
            status += &format!(" rmse lin {lin:.1} slope {slo:.1} val {val:.1} cm");
        }
        self.bar.set_position(s.step);
        self.bar.set_message(format!("{} {status}", self.rate_eta(s)));
        if self.plain_every_s.is_some_and(|every| self.last_line.elapsed().as_secs_f64() >= every) {
            self.last_line = Instant::now();
            let line = format!("step {}/{} {} {status}", s.step, s.total_steps, self.rate_eta(s));
            super::note(line.trim_end())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first frame, before any step of this process, shows no ETA (it showed
    /// "ETA 332266666666m40s"); a later one the time left at the rate measured.
    #[test]
    fn eta_waits_for_a_rate() {
        let mut m = Monitor::new(&Show { quiet: true, log_every_s: 0.0 });
        let at = |step| Status { step, total_steps: 1_000_000, last_return: None, last_eval_cm: None };
        m.started = Some((Instant::now(), 64));
        assert_eq!(m.rate_eta(&at(64)), "- steps/s ETA -");
        m.started = Some((Instant::now() - std::time::Duration::from_secs(10), 64));
        let later = m.rate_eta(&at(10_064));
        // 989,936 steps left at 1,000 steps/s: 16 min 29 s
        assert!(later.ends_with("steps/s ETA 16m29s") || later.ends_with("steps/s ETA 16m28s"), "{later}");
    }
}
