//! The command line (clap types only): each subcommand's flags, turned into the options of
//! its `cmd` module.

use crate::cmd::compare::Mode;
use crate::cmd::eval::EvalCommand;
use crate::cmd::{self, Format};
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use excavator_rl::evaluate::{ControllerKind, EvalOptions};
use excavator_rl::run::TrainOptions;
use excavator_rl::task::{shapes, traj};
use excavator_rl::{Error, rl};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "excavator-rl", version, about = "RL controllers (TD3/DDPG) for a 4-DOF hydraulic excavator")]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// The command line, the help of the arguments that take an embedded name listing them from
/// where they are declared (`config::PRESETS`, `config::MACHINES`, `policy::SHIPPED_MODELS`).
pub fn command() -> clap::Command {
    use excavator_rl::config::{MACHINES, PRESETS};
    let join = |names: Vec<String>| names.join(", ");
    let presets = join(PRESETS.iter().map(|(n, _)| n.to_string()).collect());
    let machines = join(MACHINES.iter().map(|(n, _)| format!("machines/{n}")).collect());
    let models = join(excavator_rl::store::policy::SHIPPED_MODELS.iter().map(|(n, _)| n.to_string()).collect());
    let config = format!(
        "Experiment config (TOML), or an embedded preset by name: {presets}; or a machine preset: {machines} (a \
         file wins over a name)"
    );
    let model = format!(
        "Policy file (safetensors) written by train (final/best/checkpoint), or a shipped model by name: {models} \
         (default td3_independent)"
    );
    Cli::command()
        .mut_subcommand("train", |c| c.mut_arg("config", |a| a.help(config.clone())))
        .mut_subcommand("eval", |c| c.mut_arg("model", |a| a.help(model)))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Table,
    Json,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ControllerArg {
    /// The trained actor of --model.
    Policy,
    /// Model-based reference: analytic IK + feed-forward + feedback.
    Ik,
}

/// `eval`'s arguments.
#[derive(Args)]
pub struct EvalArgs {
    /// Policy file (safetensors) written by train (final/best/checkpoint), or a shipped
    /// model by name (listed by `command`)
    #[arg(long)]
    model: Option<PathBuf>,
    /// policy: the trained actor of --model; ik: the model-based reference
    #[arg(long, value_enum, default_value = "policy")]
    controller: ControllerArg,
    /// Paths to follow, repeatable: a CSV file, a folder of them, or a name: linear, slope,
    /// all, unseen, fast, reversed, shapes, family, linear_lv0..3, slope_lv0..2 (a file wins
    /// over a name)
    #[arg(long, default_value = "all")]
    traj: Vec<String>,
    /// Machine, actuator, sensor and eval sections to evaluate on (another excavator).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The machine the controller assumes (file or preset name, e.g. an identify output)
    /// instead of its own: ik is designed on its [excavator] and [actuator] (not the
    /// plant's); a policy's IK view, speed scales and action map take its geometry, speeds
    /// and deadband (not the trained machine's)
    #[arg(long, value_name = "FILE")]
    controller_machine: Option<PathBuf>,
    /// table: aligned text; json: one JSON document on stdout
    #[arg(long, value_enum, default_value = "table")]
    format: FormatArg,
    /// Write per-step CSVs and SVG plots here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// With --out: the per-step CSVs also hold each step's observation, obs_0 .. obs_{n-1}
    /// (the policy's raw action is always there, action_0 .. action_3)
    #[arg(long, requires = "out")]
    log_obs: bool,
    /// Exit 1 when any trajectory's rmse exceeds this, cm.
    #[arg(long, value_parser = threshold_arg)]
    max_rmse_cm: Option<f64>,
    /// Exit 1 when any trajectory's max error exceeds this, cm.
    #[arg(long, value_parser = threshold_arg)]
    max_err_cm: Option<f64>,
    /// Override a machine or protocol key, repeatable: --set actuator.dead_time_s=0.3
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    sets: Vec<String>,
}

impl From<EvalArgs> for EvalCommand {
    fn from(a: EvalArgs) -> Self {
        let controller = match a.controller {
            ControllerArg::Policy => ControllerKind::Policy,
            ControllerArg::Ik => ControllerKind::Ik,
        };
        let eval = EvalOptions {
            model: a.model,
            controller,
            traj: a.traj,
            config: a.config,
            out: a.out,
            log_obs: a.log_obs,
            sets: a.sets,
            controller_machine: a.controller_machine,
        };
        EvalCommand { eval, format: a.format.into(), max_rmse_cm: a.max_rmse_cm, max_err_cm: a.max_err_cm }
    }
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Train a policy; writes a run directory.
    #[command(after_help = "Examples:
  excavator-rl train --config td3_independent            the recommended setting (6.5 min on 2 Zen 3 cores)
  excavator-rl train --config quick --seed 3 --out runs/q3
  excavator-rl train --config my.toml --set agent.gamma=0.9
  excavator-rl train --config on_my_machine.toml --init td3_independent   a warm start
  excavator-rl train --resume runs/q3                    after Ctrl-C
  excavator-rl train --resume runs/q3 --total-steps 200000")]
    Train {
        /// Experiment config (TOML), or an embedded preset by name (listed by `command`)
        #[arg(long)]
        config: Option<PathBuf>,
        /// Master seed (overrides [train] seed; 0 to 2^63 - 1, what TOML can hold).
        #[arg(long, value_parser = seed_arg)]
        seed: Option<u64>,
        /// Run directory (default runs/<config stem>-s<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the interrupted run in DIR.
        #[arg(long, conflicts_with_all = ["config", "seed", "out", "force"])]
        resume: Option<PathBuf>,
        /// Warm start a new run: from a run directory (its checkpoint's actor, critics and
        /// Adam moments) or a policy file or shipped model name (the actor; fresh critics).
        /// The observation must be the same; the replay buffer, step count and learning-rate
        /// schedule start anew
        #[arg(long, value_name = "MODEL_OR_RUN", conflicts_with = "resume")]
        init: Option<PathBuf>,
        /// Start over in an --out directory that already holds a run (its files are replaced).
        #[arg(long)]
        force: bool,
        /// Override a config key, repeatable: --set agent.gamma=0.9 (recorded in config.toml)
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE", conflicts_with = "resume")]
        sets: Vec<String>,
        /// Nothing but errors: no progress, no summary, no final table (the run's eval.json
        /// holds it)
        #[arg(long)]
        quiet: bool,
        /// When stderr is not a terminal (nohup, a batch job): a progress line every this many
        /// seconds (0: none)
        #[arg(long, default_value_t = 10.0, value_parser = seconds_arg)]
        log_every_s: f64,
        /// With --resume: train to this many steps instead of the run's train.total_steps.
        #[arg(long, requires = "resume", value_parser = clap::value_parser!(u64).range(1..))]
        total_steps: Option<u64>,
        /// Threads: 2 gathers the next batch beside each update and, for large nets, runs the
        /// update's independent tasks side by side (same results; default 2 when the machine
        /// has two cores or more, else 1).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64))]
        threads: Option<u16>,
    },
    /// Evaluate a policy (or the IK reference) along trajectories.
    #[command(after_help = "Examples:
  excavator-rl eval --traj slope                          the shipped recommended policy
  excavator-rl eval --model runs/q3/final.safetensors --traj all --format json
  excavator-rl eval --controller ik --traj my_paths/ --traj linear_lv0
  excavator-rl eval --model td3_independent --config robust_dead_time_x2
  excavator-rl eval --traj all --max-rmse-cm 1.55 --max-err-cm 5.88   a regression gate")]
    Eval(EvalArgs),
    /// Train DDPG, TD3-Euclidean and TD3-independent on one budget and seeds; Table I.
    #[command(after_help = "Examples:
  excavator-rl compare --config td3_independent --seeds 3 --jobs 2
  excavator-rl compare --config td3_independent --seeds 5 --out sweep --plan > plan.txt
  excavator-rl compare --out sweep --from sweep/*-s*")]
    Compare {
        /// Base config (file or preset name); compare sets agent.algo and reward.kind per method.
        #[arg(long, required_unless_present = "from")]
        config: Option<PathBuf>,
        /// Override a config key of every run, repeatable: --set train.total_steps=100000
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
        /// Seeds per method ([train] seed, seed + 1, ...).
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=1000))]
        seeds: u64,
        /// Output directory (default runs/compare-<config stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs trained at the same time (default: the number of cores).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
        jobs: Option<u16>,
        /// Print each run's train command, one per line, instead of training (for xargs -P,
        /// GNU parallel or a Slurm array); the derived configs are written to --out
        #[arg(long, conflicts_with = "jobs")]
        plan: bool,
        /// Table I from finished run directories (e.g. a plan's runs, wherever they ran)
        #[arg(long, num_args = 1.., value_name = "DIR", conflicts_with_all = ["config", "plan", "jobs", "sets"])]
        from: Vec<PathBuf>,
    },
    /// Throughput: env steps/s, TD3 updates/s, training-loop steps/s, GFLOP/s.
    #[command(after_help = "Examples:
  excavator-rl bench --reps 5 --threads 2
  excavator-rl bench --config td3_independent --format json")]
    Bench {
        /// table: aligned text; json: one JSON document on stdout
        #[arg(long, value_enum, default_value = "table")]
        format: FormatArg,
        /// Timed repetitions per figure (the median is reported).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=1000))]
        reps: u16,
        /// Threads for the update and training-loop figures (2: the update split in two).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
        threads: u16,
        /// Measure this config's env, observation, nets and batch (default: Table I nets).
        #[arg(long)]
        config: Option<PathBuf>,
        /// With --config: also time the real `train` loop for this many steps (its evaluations
        /// and checkpoints at the config's intervals) in a temporary run directory; 0: skip it
        #[arg(long, default_value_t = 100_000, requires = "config", value_parser = clap::value_parser!(u64).range(0..=10_000_000))]
        loop_steps: u64,
    },
    /// Drive the policy from another program: observations in on stdin, actions out on stdout.
    ///
    /// One observation per line, a JSON array of obs_dim numbers laid out as the model's
    /// obs_layout metadata; one action per line, a JSON array of 4 numbers in [-1, 1] (swing,
    /// boom, arm, bucket), flushed after each line. With --traj the machine's readings instead,
    /// and the valve commands out (the observation built from the readings, the commands and
    /// the path; a model trained on the actuators' lag state, env.speeds = "state", is refused
    /// where it reads it: joint_speeds or a residual's reference). --controller ik drives the
    /// IK reference so, designed on --machine.
    #[command(after_help = "Examples:
  python my_robot.py | excavator-rl act --model runs/q3/final.safetensors | python my_valves.py
  my_logger | excavator-rl act --model td3_independent_adaptive --traj slope_lv1 --machine machine.toml | my_valves
  my_logger | excavator-rl act --controller ik --traj slope_lv1 --machine machine.toml | my_valves")]
    Act {
        /// Policy file, or a shipped model by name (default td3_independent)
        #[arg(long)]
        model: Option<PathBuf>,
        /// policy: the trained actor of --model; ik (with --traj): the model-based reference,
        /// designed on --machine, its speeds from the readings
        #[arg(long, value_enum, default_value = "policy")]
        controller: ControllerArg,
        /// Read the machine instead, one reading per control period ([t_s, 4 joint angles in rad,
        /// optionally the tip in m]), and answer the valve commands along this path (a file or a
        /// shipped name), in eval's timing: settling on its first point, then the path; ends with it
        #[arg(long)]
        traj: Option<String>,
        /// With --traj: the machine the policy assumes (identify's file; default the model's)
        #[arg(long, requires = "traj")]
        machine: Option<PathBuf>,
    },
    /// Replay actions in one training episode of a config's environment, as CSV.
    ///
    /// Actions on stdin, one JSON array of 4 numbers in [-1, 1] per line (swing, boom, arm,
    /// bucket); on stdout a header, the reset's observation as step 0, then per step
    /// step,reward,terminated,truncated,obs_0..obs_{n-1}, each number in its shortest exact
    /// form. More actions than the episode has steps is an error.
    #[command(after_help = "Example:
  python3 -c 'for _ in range(3): print([0.5, 0, 0, 0])' | excavator-rl rollout --config td3_independent --seed 7")]
    Rollout {
        /// Config file, or an embedded preset by name
        #[arg(long, default_value = "td3_independent")]
        config: PathBuf,
        /// Override a config key, section.key=value (repeatable)
        #[arg(long = "set", value_name = "K=V")]
        sets: Vec<String>,
        /// Seed of the episode (its target and start), as the environment's reset(seed)
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Write random paths in the working region as CSV files (seeded): lines, arcs, circles, ...
    #[command(after_help = "Examples:
  excavator-rl paths --out lines --n 50 && excavator-rl eval --traj lines
  excavator-rl paths --out mix --shape mixed --n 40 --seed 2027 --max-speed-m-s 0.45   (eval's `shapes` set)")]
    Paths {
        /// Folder to write random_00.csv, random_01.csv, ... (random_00_arc.csv, ... for shapes) into
        #[arg(long)]
        out: PathBuf,
        /// line; arc (constant reach and height); circle; zigzag; stop_and_go (two stops);
        /// rise_fall (a bank or a ditch); diagonal (climbing or falling); sweep (pull in, swing
        /// over, push out); mixed (the eight in turn)
        #[arg(long, default_value = "line", value_parser = shape_names())]
        shape: String,
        /// Seed of the paths (the default gives eval's `unseen` set)
        #[arg(long, default_value_t = traj::UNSEEN_SEED)]
        seed: u64,
        /// How many paths (1 to 10,000)
        #[arg(long, default_value_t = 20)]
        n: usize,
        /// Slowest path speed, m/s (0.01 to 10)
        #[arg(long, default_value_t = 0.1)]
        min_speed_m_s: f64,
        /// Fastest path speed, m/s (0.01 to 10)
        #[arg(long, default_value_t = 0.4)]
        max_speed_m_s: f64,
    },
    /// An excitation sequence for identify, and the config's machine's answer to it, as a log.
    ///
    /// Every joint at once: slow ramps each way, held commands at several amplitudes, a chirp
    /// of 0.5-2 Hz; about 110 s from rest at the eval home pose. Each piece is sized on the
    /// config's machine to move its joint about 0.3 rad and back (the summary line gives each
    /// joint's largest excursion). The log has the columns
    /// identify reads (t_s, u_*, q_*_rad, tip_*_m), the readings through [sensor].
    #[command(after_help = "Examples:
  excavator-rl excite --config robust_combined --out log.csv && excavator-rl identify --log log.csv --out m.toml
  excavator-rl excite --config td3_independent --out commands.csv   (the u_* columns to replay on a machine)")]
    Excite {
        /// The machine (config file or preset name): its [excavator], [actuator], [sensor]
        #[arg(long, default_value = "td3_independent")]
        config: PathBuf,
        /// Override a machine key, repeatable: --set actuator.dead_time_s=0.3
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
        /// Seed of the sensor noise and, other than 0, of the held levels and the chirp's
        /// peak (0: the designed ones): another seed gives another excitation, a log to
        /// validate on
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The log file to write (CSV)
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit a machine file ([excavator] speeds and links, [actuator] dead time, lags,
    /// deadband) to a log of commands and joint angles.
    ///
    /// The log: CSV with t_s, u_swing..u_bucket (the commands held over the period ending at
    /// t_s, in [-1, 1]), q_swing_rad..q_bucket_rad (read at t_s), optionally tip_x_m..tip_z_m
    /// (then the links are fitted too); extra columns are ignored, repeated headers or a t_s
    /// that goes back start a new segment. The last quarter is held out to score the fit.
    #[command(after_help = "Examples:
  excavator-rl identify --log log.csv --out machine.toml
  excavator-rl eval --controller ik --controller-machine machine.toml --config machine.toml
  excavator-rl train --config my_task.toml   (with base = \"machine.toml\")")]
    Identify {
        /// The log (CSV), repeatable: files or folders of *.csv files, joined as segments
        #[arg(long, required = true)]
        log: Vec<PathBuf>,
        /// The machine file to write (TOML)
        #[arg(long)]
        out: PathBuf,
        /// Latency of the angle readings, s, if known: a log shows only the delay from
        /// command to reading; this part of it is written as [sensor] delay_s, the rest as
        /// the actuator's dead time (what a controller's preview needs)
        #[arg(long, default_value_t = 0.0, value_parser = seconds_arg)]
        sensor_delay_s: f64,
        /// What the log does not show: the joints it has no columns for, the links when it
        /// has no tip, the sensor's noise (a machine file or a preset name; default: the
        /// nominal machine)
        #[arg(long)]
        base: Option<PathBuf>,
        /// Also fit a learned actuator model over the class: a network per joint correcting
        /// its free run, written beside OUT as STEM.learned.safetensors and named in the file
        /// (`[actuator] learned`); kept for the joints whose held-out fit it betters
        #[arg(long)]
        learned: bool,
        /// table: aligned text; json: one JSON document on stdout
        #[arg(long, value_enum, default_value = "table")]
        format: FormatArg,
    },
    /// Free-run a log's commands on a machine's model from each segment's first reading and
    /// score it per joint of the log: the NRMSE fit, 100·(1 - |q - q̂| / |q - mean q|) %, and
    /// the rmse, rad (the validation of an identified machine).
    #[command(after_help = "Examples:
  excavator-rl replay --machine m.toml --log held_out.csv
  excavator-rl replay --machine machines/heavy_hydraulic --log log.csv --format json --out free_run.csv
  excavator-rl replay --machine m.toml --log second_log.csv --min-fit-percent 90   (exit 1 below)")]
    Replay {
        /// The machine (a machine file, an identify output or a preset name)
        #[arg(long)]
        machine: PathBuf,
        /// The log (CSV, the format identify reads; joints without columns are left out),
        /// repeatable: files or folders of *.csv files, joined as segments
        #[arg(long, required = true)]
        log: Vec<PathBuf>,
        /// Also write the free run beside the log: t_s, q_J_rad, q_J_model_rad (CSV)
        #[arg(long)]
        out: Option<PathBuf>,
        /// Exit 1 when a joint's fit is below this, % (a regression gate)
        #[arg(long, value_parser = percent_arg)]
        min_fit_percent: Option<f64>,
        /// table: aligned text; json: {"joints": [{"joint", "fit_percent", "rmse_rad"}, ...]}
        #[arg(long, value_enum, default_value = "table")]
        format: FormatArg,
    },
    /// Shell completions on stdout.
    #[command(after_help = "Example:
  excavator-rl completions bash > ~/.local/share/bash-completion/completions/excavator-rl")]
    Completions {
        /// The shell to complete for
        shell: clap_complete::Shell,
    },
    /// The manual pages (roff): the top page on stdout, or every page into a folder.
    #[command(after_help = "Examples:
  excavator-rl man > excavator-rl.1 && man ./excavator-rl.1
  excavator-rl man --dir man1 && man ./man1/excavator-rl-train.1")]
    Man {
        /// Write excavator-rl.1 and a page per subcommand (excavator-rl-train.1, ...) here
        #[arg(long)]
        dir: Option<PathBuf>,
    },
}

impl Cli {
    /// Run the parsed command line.
    pub fn run(self) -> Result<(), Error> {
        match self.cmd {
            Cmd::Train { config, seed, out, resume, force, sets, total_steps, threads, quiet, log_every_s, init } => {
                // the update splits into two independent halves: a third thread has nothing to do
                let threads = threads.map_or(rl::cores().min(2), usize::from);
                cmd::train::train(
                    TrainOptions { config, seed, out, resume, force, total_steps, sets, threads, init },
                    cmd::train::Show { quiet, log_every_s },
                )
            }
            Cmd::Eval(args) => cmd::eval::eval(args.into()),
            Cmd::Compare { config, sets, seeds, out, jobs, plan, from } => match config {
                None => cmd::compare::merge(&from, out),
                Some(config) => {
                    let mode = if plan { Mode::Plan } else { Mode::Run { jobs: jobs.map(usize::from) } };
                    cmd::compare::compare(&config, &sets, seeds, out, mode)
                }
            },
            Cmd::Bench { format, reps, threads, config, loop_steps } => cmd::bench::bench(
                format == FormatArg::Json,
                reps.into(),
                threads.into(),
                config.as_deref().map(|c| (c, loop_steps)),
            ),
            Cmd::Act { model, controller, traj, machine } => {
                let ik = controller == ControllerArg::Ik;
                cmd::act::act(model.as_deref(), ik, traj.as_deref(), machine.as_deref())
            }
            Cmd::Rollout { config, sets, seed } => cmd::rollout::rollout(&config, &sets, seed),
            Cmd::Excite { config, sets, seed, out } => cmd::excite::excite(&config, &sets, seed, &out),
            Cmd::Identify { log, out, sensor_delay_s, base, learned, format } => {
                cmd::identify::identify(&log, &out, sensor_delay_s, base.as_deref(), learned, format.into())
            }
            Cmd::Replay { machine, log, out, min_fit_percent, format } => {
                cmd::replay::replay(&machine, &log, out.as_deref(), min_fit_percent, format.into())
            }
            Cmd::Completions { shell } => {
                let mut buf = Vec::new();
                clap_complete::generate(shell, &mut command(), "excavator-rl", &mut buf);
                cmd::out(&String::from_utf8_lossy(&buf))
            }
            Cmd::Man { dir: Some(dir) } => cmd::man_pages(command(), &dir),
            Cmd::Man { dir: None } => {
                let mut buf = Vec::new();
                // as `man --dir` writes them: no page for clap's `help`, so none listed
                clap_mangen::Man::new(command().disable_help_subcommand(true))
                    .render(&mut buf)
                    .map_err(|e| Error::Io(format!("man page: {e}")))?;
                cmd::out(&String::from_utf8_lossy(&buf))
            }
            Cmd::Paths { seed, n, min_speed_m_s, max_speed_m_s, shape, out } => {
                cmd::paths::paths(seed, n, min_speed_m_s, max_speed_m_s, &shape, &out)
            }
        }
    }
}

/// `paths --shape` values: `mixed` and the shapes' own names.
fn shape_names() -> clap::builder::PossibleValuesParser {
    let names = shapes::Shape::ALL.iter().map(|k| k.name());
    clap::builder::PossibleValuesParser::new(std::iter::once("mixed").chain(names))
}

/// A seed TOML can hold (an i64): what `train` writes into config.toml must read back.
fn seed_arg(s: &str) -> Result<u64, String> {
    let n: u64 = s.parse().map_err(|e| format!("{e}"))?;
    if n > i64::MAX as u64 { Err(format!("must be at most {} (2^63 - 1)", i64::MAX)) } else { Ok(n) }
}

/// A period in seconds: finite, >= 0.
fn seconds_arg(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if x.is_finite() && x >= 0.0 { Ok(x) } else { Err(format!("must be a finite number >= 0 s, got {x}")) }
}

/// A threshold in cm: a finite number >= 0 (NaN would turn the gate off).
fn threshold_arg(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if x.is_finite() && x >= 0.0 { Ok(x) } else { Err(format!("must be a finite number >= 0 cm, got {x}")) }
}

/// A fit threshold in %: finite, at most 100 (NaN would turn the gate off).
fn percent_arg(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if x.is_finite() && x <= 100.0 { Ok(x) } else { Err(format!("must be a finite number <= 100 %, got {x}")) }
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Table => Format::Table,
            FormatArg::Json => Format::Json,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every flag of every subcommand is described, and every subcommand's help has examples.
    #[test]
    fn help_describes_every_flag_and_shows_examples() {
        let cli = command();
        cli.clone().debug_assert();
        for sub in cli.get_subcommands().filter(|s| s.get_name() != "help") {
            for arg in sub.get_arguments().filter(|a| !["help", "version"].contains(&a.get_id().as_str())) {
                assert!(arg.get_help().is_some(), "{} --{} has no description", sub.get_name(), arg.get_id());
            }
            let after = sub.get_after_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(after.contains("excavator-rl"), "{} has no example", sub.get_name());
        }
        // the lists of names are the embedded ones, every one of them
        let help = |sub: &str, arg: &str| {
            let s = cli.find_subcommand(sub).unwrap();
            s.get_arguments().find(|a| a.get_id() == arg).unwrap().get_help().unwrap().to_string()
        };
        let (config, model) = (help("train", "config"), help("eval", "model"));
        assert!(excavator_rl::config::PRESETS.iter().all(|(n, _)| config.contains(n)), "{config}");
        assert!(config.contains("machines/logged_like"), "{config}");
        assert!(excavator_rl::store::policy::SHIPPED_MODELS.iter().all(|(n, _)| model.contains(n)), "{model}");
    }
}
