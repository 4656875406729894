//! The subcommands, one module each, over the library. Each takes plain options (the
//! binary's command-line parser fills them) and returns the crate's one `Error`.

pub mod act;
pub mod bench;
pub mod compare;
pub mod eval;
pub mod excite;
pub mod identify;
pub mod interrupt;
pub mod paths;
pub mod replay;
pub mod rollout;
pub mod train;

use excavator_rl::error::Error;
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

/// The longest stdin line of `act` and `rollout`, bytes.
const MAX_LINE: u64 = 1 << 20;

/// A number of a stdin row: f32 (observations, actions) or f64 (readings).
pub trait Number: serde::de::DeserializeOwned + Copy {
    fn finite(self) -> bool;
}
impl Number for f32 {
    fn finite(self) -> bool {
        self.is_finite()
    }
}
impl Number for f64 {
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// Feed `f` each non-blank stdin line as finite numbers (a JSON array) of one of `widths`,
/// with its line number, until the input ends or `f` says stop (`Ok(false)`). `what` names a
/// line's content in errors.
pub fn json_rows<T: Number>(
    widths: &[usize],
    what: &str,
    mut f: impl FnMut(usize, &[T]) -> Result<bool, Error>,
) -> Result<(), Error> {
    use std::io::{BufRead, Read};
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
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
        let width = widths.iter().map(|w| w.to_string()).collect::<Vec<_>>().join(" or ");
        let row: Vec<T> = serde_json::from_str(text.trim()).map_err(|e| {
            Error::Input(format!(
                "stdin line {n}: expected a JSON array of {width} numbers ({e}): {}",
                excavator_rl::limits::quote(&text)
            ))
        })?;
        if !widths.contains(&row.len()) || !row.iter().all(|x| x.finite()) {
            return Err(Error::Input(format!(
                "stdin line {n}: expected {width} finite numbers ({what}), got {}",
                row.len()
            )));
        }
        if !f(n, &row)? {
            return Ok(());
        }
    }
    Ok(())
}

/// Refuse an `--out` file that is not a regular file, read-only, one of the command's
/// `inputs` or a run directory's file (`files::unwritable_output`), before any work.
pub fn check_output(out: &std::path::Path, inputs: &[&std::path::Path]) -> Result<(), Error> {
    let why = excavator_rl::files::unwritable_output(out, inputs, &excavator_rl::run::RUN_FILES);
    why.map_or(Ok(()), |w| Err(Error::Input(format!("--out {w}"))))
}

/// How messages name the logs given: the one path, or the first and how many more.
pub fn logs_name(logs: &[std::path::PathBuf]) -> String {
    match logs {
        [one] => one.display().to_string(),
        [first, rest @ ..] => format!("{} (+{} more)", first.display(), rest.len()),
        [] => String::new(),
    }
}

/// Every manual page of `cmd` into `dir` (created): the top page and one per subcommand,
/// named as the top page's SEE ALSO lists them (`excavator-rl-train.1`), each written whole.
pub fn man_pages(cmd: clap::Command, dir: &std::path::Path) -> Result<(), Error> {
    let d = dir.display();
    std::fs::create_dir_all(dir).map_err(|e| Error::Input(format!("--dir {d}: cannot create: {e}")))?;
    let mut cmd = cmd.disable_help_subcommand(true);
    cmd.build();
    let mut pages = vec![cmd.clone()];
    pages.extend(cmd.get_subcommands().filter(|s| !s.is_hide_set()).cloned());
    for page in pages {
        let man = clap_mangen::Man::new(page);
        let mut buf = Vec::new();
        man.render(&mut buf).map_err(|e| Error::Io(format!("man page: {e}")))?;
        let path = dir.join(man.get_filename());
        excavator_rl::files::write_atomic(&path, &buf).map_err(|e| Error::io("write", &path, e))?;
    }
    note(&format!("manual pages written to {d}"))
}
