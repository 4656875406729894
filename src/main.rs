//! The `excavator-rl` binary: parse the command line, run the subcommand, map the one error
//! type to the exit codes (0 success, 1 a threshold of `eval` exceeded, 2 bad input, 3 a
//! numeric fault in training or a non-finite action, 130 interrupted with a checkpoint written).

mod cli;
mod cmd;

use clap::FromArgMatches;
use std::io::Write;

fn main() {
    default_sigpipe();
    cmd::interrupt::install();
    // clap prints its own errors and help and exits (2 for a bad argument)
    let parsed = cli::Cli::from_arg_matches(&cli::command().get_matches()).unwrap_or_else(|e| e.exit());
    if let Err(e) = parsed.run() {
        // a full or closed stderr cannot take the message; the exit code still tells
        let msg = excavator_rl::limits::clip_message(&e.to_string());
        let _ = writeln!(std::io::stderr(), "error: {msg}");
        std::process::exit(e.exit_code());
    }
}

/// Gives SIGPIPE back its default action, which Rust's runtime sets to "ignore": a write to
/// a closed pipe (`excavator-rl eval | head -1`) then ends the process quietly, as it ends
/// other Unix tools, instead of failing in `println!` with a panic. A stop then, e.g. during
/// training, cannot leave a half-written model or checkpoint: those are written to a
/// temporary file and renamed.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any other thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
