//! The subcommands, one module each, over the library. Each takes plain options (the
//! binary's command-line parser fills them) and returns the crate's one `Error`.

pub mod bench;
pub mod compare;
pub mod eval;
pub mod paths;
pub mod train;

/// How a command prints its results on stdout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Aligned text for a terminal.
    Table,
    /// One JSON document.
    Json,
}
