//! The `excavator-rl` binary: parse the command line, run it, map failures to exit codes.

use clap::Parser;

fn main() {
    excavator_rl::cli::default_sigpipe();
    let cli = excavator_rl::cli::Cli::parse();
    if let Err(f) = excavator_rl::cli::run(cli) {
        eprintln!("error: {}", f.msg);
        std::process::exit(f.code);
    }
}
