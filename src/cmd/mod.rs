//! The subcommands, one module each, over the library. Each takes plain options (the
//! binary's command-line parser fills them) and returns the crate's one `Error`.

pub mod act;
pub mod bench;
pub mod compare;
pub mod eval;
pub mod paths;
pub mod train;

use crate::error::Error;
use std::io::Write;

/// `writeln!` into a `String`, which cannot fail.
macro_rules! line {
    ($s:expr, $($t:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($s, $($t)*);
    }};
}
pub(crate) use line;

/// Write a command's results to stdout. A full or failing stdout is an error naming it (a
/// closed pipe ends the process by SIGPIPE before that, as with other Unix tools).
pub fn out(text: &str) -> Result<(), Error> {
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes()).and_then(|()| o.flush()).map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))
}

/// A status line for the user on stderr; a failing stderr is an error too (the exit code
/// tells what the message cannot).
pub fn note(text: &str) -> Result<(), Error> {
    writeln!(std::io::stderr(), "{text}").map_err(|e| Error::Io(format!("stderr: cannot write: {e}")))
}

/// How a command prints its results on stdout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Aligned text for a terminal.
    Table,
    /// One JSON document.
    Json,
}
