//! The run directory: its files, the lock that gives it to one process, and opening it for
//! a new run or a resume.

use super::{progress, tensorboard};
use crate::config::Config;
use crate::error::Error;
use crate::rl::Trainer;
use crate::rl::agent::WarmStart;
use crate::setup;
use crate::store::checkpoint::{self, RunState};
use crate::task::env::ExcavatorEnv;
use std::path::{Path, PathBuf};

/// The files a run writes into its directory.
pub const RUN_FILES: [&str; 9] = [
    "config.toml",
    "progress.csv",
    "checkpoint.safetensors",
    "best.safetensors",
    "final.safetensors",
    "eval.json",
    "learning_curve.svg",
    "learning_curve.png",
    tensorboard::FILE,
];

/// Take the run directory for this process: create it, check it can be written, lock it for
/// the run's life (a second process on it is refused), and remove the temporary files an
/// interrupted write of a run file left behind (`files::temp_name`; no other file). The
/// returned file holds the lock.
fn claim(dir: &Path) -> Result<std::fs::File, Error> {
    let d = dir.display();
    std::fs::create_dir_all(dir).map_err(|e| Error::Input(format!("{d}: cannot create output directory: {e}")))?;
    // a FIFO or device where a run file goes would block its open or read (and ignore SIGTERM)
    for name in RUN_FILES.iter().chain(&[".lock"]) {
        let p = dir.join(name);
        if std::fs::symlink_metadata(&p).is_ok() && !std::fs::metadata(&p).is_ok_and(|m| m.is_file()) {
            return Err(Error::Input(format!(
                "{}: not a regular file (a FIFO, device, directory or dangling link): a run directory holds its own \
                 files only",
                p.display()
            )));
        }
    }
    let lock_path = dir.join(".lock");
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| Error::Input(format!("{d}: output directory not writable: {e}")))?;
    lock.try_lock().map_err(|e| match e {
        std::fs::TryLockError::WouldBlock => {
            Error::Input(format!("{d}: another excavator-rl process is training in this run directory"))
        }
        std::fs::TryLockError::Error(e) => Error::Input(format!("{d}: cannot lock the run directory: {e}")),
    })?;
    let entries = std::fs::read_dir(dir).map_err(|e| Error::Input(format!("{d}: cannot read: {e}")))?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if RUN_FILES.iter().any(|f| crate::files::is_temp_of(&name, f)) {
            let p = entry.path();
            std::fs::remove_file(&p).map_err(|e| Error::io("remove the stale temporary file", &p, e))?;
        }
    }
    Ok(lock)
}

/// An opened run directory: the config, trainer, bookkeeping, directory and its lock.
pub struct Opened {
    pub cfg: Config,
    pub trainer: Trainer<ExcavatorEnv>,
    pub state: RunState,
    pub dir: PathBuf,
    pub lock: std::fs::File,
}

/// A new run's warm start (`train --init`): what it starts from, and where that came from
/// (recorded at the top of config.toml).
pub struct Init {
    pub from: WarmStart,
    pub source: PathBuf,
}

/// A new run directory for `cfg` (config.toml and the progress header written): `out`, or
/// `runs/<config stem>-s<seed>`. One that holds a run is refused unless `force`; a warm start
/// that does not fit the config's networks is refused before any file of it is replaced.
pub fn start(
    cfg: Config,
    config_path: &Path,
    out: Option<PathBuf>,
    force: bool,
    init: Option<Init>,
) -> Result<Opened, Error> {
    setup::check_memory(&cfg, 1, &config_path.display().to_string())?;
    let stem = config_path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let dir = out.unwrap_or_else(|| PathBuf::from(format!("runs/{stem}-s{}", cfg.train.seed)));
    let lock = claim(&dir)?;
    let existing: Vec<&str> = RUN_FILES.into_iter().filter(|f| dir.join(f).exists()).collect();
    if !existing.is_empty() && !force {
        let d = dir.display();
        let how = if dir.join("checkpoint.safetensors").exists() {
            format!("continue it with `excavator-rl train --resume {d}`, or start over in it with --force")
        } else {
            "it ended before its first checkpoint, so it cannot be resumed: start over in it with --force".into()
        };
        return Err(Error::Input(format!("{d}: already holds a run ({}); {how}", existing.join(", "))));
    }
    let mut trainer = setup::trainer(&cfg);
    let mut header = String::new();
    if let Some(Init { from, source }) = init {
        let src = source.display().to_string();
        trainer.agent.warm_start(from).map_err(|e| Error::Input(format!("--init {src}: {e}")))?;
        header = format!("# warm start (train --init): {}\n", crate::limits::quote(&src));
    }
    for f in existing {
        let p = dir.join(f);
        std::fs::remove_file(&p).map_err(|e| Error::io("remove", &p, e))?;
    }
    let cfg_path = dir.join("config.toml");
    let text = header + &cfg.to_toml();
    crate::files::write_atomic(&cfg_path, text.as_bytes()).map_err(|e| Error::io("write", &cfg_path, e))?;
    let prog = dir.join("progress.csv");
    crate::files::write_atomic(&prog, progress::header().as_bytes()).map_err(|e| Error::io("write", &prog, e))?;
    tensorboard::create(&dir)?;
    let state = RunState {
        best_val_rmse_cm: None,
        wall_s: 0.0,
        next_eval_step: cfg.train.eval_every_steps,
        next_checkpoint_step: cfg.train.checkpoint_every_steps,
    };
    Ok(Opened { cfg, trainer, state, dir, lock })
}

/// The interrupted run in `dir`, from its checkpoint. Its config.toml must still be the
/// config the checkpoint was trained with but for `train.total_steps`, the budget;
/// `total_steps` (else config.toml's budget) extends or shortens the run.
pub fn resume(dir: &Path, total_steps: Option<u64>) -> Result<Opened, Error> {
    let lock = claim(dir)?;
    let ck = dir.join("checkpoint.safetensors");
    if !ck.exists() && dir.join("config.toml").exists() {
        return Err(Error::Input(format!(
            "{}: the run ended before its first checkpoint: nothing to resume; start it again with \
             `excavator-rl train --config {} --out {} --force`",
            dir.display(),
            dir.join("config.toml").display(),
            dir.display()
        )));
    }
    let (mut cfg, mut trainer, state) = checkpoint::load(&ck)?;
    let cfg_path = dir.join("config.toml");
    let mut total_steps = total_steps;
    if cfg_path.exists() {
        let edited = Config::load(&cfg_path)?;
        // the budget is not what the checkpoint was trained with: config.toml's is the run's (a
        // resume with --total-steps killed before its next checkpoint left it changed alone)
        if total_steps.is_none() && edited.train.total_steps != cfg.train.total_steps {
            total_steps = Some(edited.train.total_steps);
        }
        let changed: Vec<String> =
            config_changes(&cfg, &edited).into_iter().filter(|k| k != "train.total_steps").collect();
        if !changed.is_empty() {
            let d = dir.display();
            return Err(Error::Input(format!(
                "{}: differs from the config the checkpoint was trained with ({}); restore it, or start \
                 a new run (`train --resume {d} --total-steps N` changes the budget)",
                cfg_path.display(),
                changed.join(", ")
            )));
        }
    }
    if let Some(n) = total_steps {
        if n < trainer.step {
            return Err(Error::Input(format!("--total-steps {n}: the run is already at step {}", trainer.step)));
        }
        cfg.train.total_steps = n;
        Config::parse("--total-steps", &cfg.to_toml())?;
        trainer.params.total_steps = n;
        crate::files::write_atomic(&cfg_path, cfg.to_toml().as_bytes())
            .map_err(|e| Error::io("write", &cfg_path, e))?;
    }
    progress::truncate(&dir.join("progress.csv"), trainer.step)?;
    tensorboard::truncate(dir, trainer.step)?;
    Ok(Opened { cfg, trainer, state, dir: dir.to_path_buf(), lock })
}

/// The dotted keys whose values differ between two configs.
fn config_changes(a: &Config, b: &Config) -> Vec<String> {
    fn walk(a: &toml::Table, b: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, va) in a {
            match (va, b.get(k)) {
                (toml::Value::Table(ta), Some(toml::Value::Table(tb))) => walk(ta, tb, &format!("{prefix}{k}."), out),
                (va, vb) if vb != Some(va) => out.push(format!("{prefix}{k}")),
                _ => {}
            }
        }
        out.extend(b.keys().filter(|k| !a.contains_key(*k)).map(|k| format!("{prefix}{k}")));
    }
    let table = |c: &Config| toml::from_str::<toml::Table>(&c.to_toml()).expect("a config is a table");
    let mut out = Vec::new();
    walk(&table(a), &table(b), "", &mut out);
    out
}
