//! The one error type of the crate; `main` maps it to the exit codes.

use std::path::PathBuf;

/// Why a command failed.
#[derive(Debug)]
pub enum Error {
    /// Bad input: a config, trajectory or model file, a flag, an output directory (exit 2).
    /// The message names the file, line or key and the problem.
    Input(String),
    /// A gate of `eval` failed: an rmse or max error above its threshold (exit 1).
    Threshold(String),
    /// Training met a non-finite loss or weight (exit 3); the last good checkpoint, if one
    /// was written, is kept in `checkpoint`'s directory.
    Numeric { step: u64, what: String, checkpoint: Option<PathBuf> },
    /// A model gave a non-finite output for finite input (exit 3), e.g. an action of `act`.
    NonFinite(String),
    /// Ctrl-C or SIGTERM (exit 130); the run was checkpointed and can be resumed.
    Interrupted { step: u64, dir: PathBuf },
    /// Ctrl-C or SIGTERM during a command of several runs (exit 130); the message says what
    /// was kept and how to continue.
    Stopped(String),
    /// Writing an output failed (exit 2).
    Io(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Threshold(_) => 1,
            Error::Input(_) | Error::Io(_) => 2,
            Error::Numeric { .. } | Error::NonFinite(_) => 3,
            Error::Interrupted { .. } | Error::Stopped(_) => 130,
        }
    }

    /// `what` failed on `path`: an output error naming the file.
    pub fn io(what: &str, path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Error::Io(format!("{}: cannot {what}: {e}", path.display()))
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Input(m) | Error::Threshold(m) | Error::Io(m) | Error::NonFinite(m) | Error::Stopped(m) => {
                f.write_str(m)
            }
            Error::Numeric { step, what, checkpoint: Some(dir) } => write!(
                f,
                "training stopped at step {step}: {what}; the last good checkpoint is kept in {}",
                dir.display()
            ),
            Error::Numeric { step, what, checkpoint: None } => {
                write!(f, "training stopped at step {step}: {what}; no checkpoint had been written yet")
            }
            Error::Interrupted { step, dir } => write!(
                f,
                "interrupted at step {step}; checkpoint written to {}; continue with: excavator-rl train --resume {}",
                dir.join("checkpoint.safetensors").display(),
                dir.display()
            ),
        }
    }
}

impl std::error::Error for Error {}
