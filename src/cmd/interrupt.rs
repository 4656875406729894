//! The process's one Ctrl-C / SIGTERM handler, installed first thing for every command. A
//! command that stops cleanly (`train`, `compare`) asks for `stop_flag`: the first signal
//! sets it, and its loops write a checkpoint and stop at their next step
//! (`Error::Interrupted`). Any other command, or a second signal, ends the process at once
//! with exit 130, removing the temporary files of writes in progress first.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
/// A command that polls `STOP` is running.
static POLLED: AtomicBool = AtomicBool::new(false);

/// Install the handler. If none can be installed, the signals keep their default action:
/// the process ends, and every final file is whole (writes go through temporary files).
pub fn install() {
    let _ = ctrlc::set_handler(|| {
        if POLLED.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
            return;
        }
        excavator_rl::files::remove_in_flight();
        let _ = std::io::Write::write_all(&mut std::io::stderr(), b"error: interrupted\n");
        std::process::exit(130);
    });
}

/// The stop flag of a command that stops cleanly on the first signal.
pub fn stop_flag() -> &'static AtomicBool {
    POLLED.store(true, Ordering::SeqCst);
    &STOP
}
