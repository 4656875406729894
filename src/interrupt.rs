//! The process's one Ctrl-C / SIGTERM handler. It only sets a flag, which training loops
//! poll: at the next step they write a checkpoint and stop (`Error::Interrupted`).

use std::sync::Once;
use std::sync::atomic::AtomicBool;

static STOP: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// The stop flag, with the handler installed on first use.
pub fn stop_flag() -> &'static AtomicBool {
    INSTALL.call_once(|| {
        // if no handler can be installed, Ctrl-C keeps its default action: the process ends,
        // and the run directory holds the last checkpoint (every file is written atomically)
        let _ = ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::SeqCst));
    });
    &STOP
}
