//! Bounds on every input that sizes memory or time, checked before any work starts. They are
//! generous for real use (a path hours long, a replay of tens of millions of transitions) and
//! stop what would allocate terabytes or never end. docs/limits.md lists them with their
//! messages.

use crate::error::Error;
use std::io::Read;
use std::path::Path;

/// A config file, bytes (each file of a `base` chain).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Files in a `base` chain.
pub const MAX_BASE_DEPTH: usize = 32;
/// A trajectory CSV file, bytes.
pub const MAX_TRAJECTORY_BYTES: u64 = 256 << 20;
/// Trajectory files of one `--traj` folder.
pub const MAX_TRAJECTORY_FILES: usize = 10_000;
/// Rows of a trajectory.
pub const MAX_TRAJECTORY_ROWS: usize = 4_000_000;
/// Control steps of one evaluation rollout (settle + path): 27 h at 20 Hz, 290 MB of records.
pub const MAX_EVAL_STEPS: f64 = 2e6;
/// A model file or checkpoint, bytes.
pub const MAX_MODEL_BYTES: u64 = 64 << 30;
/// `paths --n`.
pub const MAX_PATHS: usize = 10_000;
/// `paths` speeds, m/s.
pub const PATH_SPEED_M_S: (f64, f64) = (0.01, 10.0);
/// Control period, s.
pub const CONTROL_DT_S: (f64, f64) = (1e-3, 1.0);
/// Physics sub-steps per control step.
pub const MAX_SUBSTEPS: usize = 1000;
/// Slots of the actuator's dead-time line: dead time / sub-step.
pub const MAX_DELAY_SLOTS: f64 = 1e5;
/// Longest sensor delay, s: the readings in flight are held one per control step.
pub const MAX_SENSOR_DELAY_S: f64 = 10.0;
/// Environment steps of a training run.
pub const MAX_TOTAL_STEPS: u64 = 10_000_000_000;
/// Hidden layers of a network, and units of one.
pub const MAX_HIDDEN_LAYERS: usize = 16;
pub const MAX_WIDTH: usize = 4096;
/// Transitions of a batch.
pub const MAX_BATCH: usize = 65_536;
/// n of n-step targets; updates per env step.
pub const MAX_N_STEP: usize = 1000;
pub const MAX_UPDATES_PER_STEP: usize = 1000;
/// Characters of an offending value quoted in a message.
pub const MAX_QUOTE_CHARS: usize = 40;
/// Characters of one line of an error message, and lines of one.
pub const MAX_MESSAGE_LINE: usize = 300;
pub const MAX_MESSAGE_LINES: usize = 30;

/// A number for a message: plain, or in exponent form when that is shorter (1e-300 is not
/// written with 300 zeros).
pub fn num(x: f64) -> String {
    let (plain, exp) = (format!("{x}"), format!("{x:e}"));
    if exp.len() < plain.len() { exp } else { plain }
}

/// A short excerpt of `s` for a message: its first characters, marked when cut.
pub fn quote(s: &str) -> String {
    let escaped: String =
        s.chars().flat_map(|c| if c.is_control() { c.escape_default().collect() } else { vec![c] }).collect();
    let mut it = escaped.chars();
    let head: String = it.by_ref().take(MAX_QUOTE_CHARS).collect();
    if it.next().is_some() { format!("{head}...") } else { head }
}

/// A message bounded in size, every line clipped: what reaches the terminal stays small
/// whatever the input was.
pub fn clip_message(msg: &str) -> String {
    let mut out = Vec::new();
    // control characters of the input (ESC, CR, ...) are shown escaped, never sent to the terminal
    let msg: String = msg
        .chars()
        .flat_map(|c| {
            let shown: Vec<char> = if c.is_control() && c != '\n' { c.escape_default().collect() } else { vec![c] };
            shown
        })
        .collect();
    for (i, line) in msg.lines().enumerate() {
        if i == MAX_MESSAGE_LINES {
            out.push("...".to_string());
            break;
        }
        let mut it = line.chars();
        let head: String = it.by_ref().take(MAX_MESSAGE_LINE).collect();
        out.push(if it.next().is_some() { format!("{head}...") } else { head });
    }
    out.join("\n")
}

/// Memory this process may use, bytes: the machine's available memory, and no more than
/// its address-space limit (`ulimit -v`); none where the system says neither.
pub fn available_memory_bytes() -> Option<f64> {
    let machine = (|| {
        let info = std::fs::read_to_string("/proc/meminfo").ok()?;
        let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
        let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb * 1024.0)
    })();
    #[cfg(unix)]
    let limit = {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit writes the struct it is given
        let ok = unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } == 0;
        (ok && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur as f64)
    };
    #[cfg(not(unix))]
    let limit = None;
    match (machine, limit) {
        (Some(m), Some(l)) => Some(m.min(l)),
        (m, l) => m.or(l),
    }
}

/// Open for reading without blocking on a named pipe or a device with no writer (the
/// regular-file check that follows then refuses it); regular files read as usual.
pub fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    let mut o = std::fs::OpenOptions::new();
    o.read(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::custom_flags(&mut o, libc::O_NONBLOCK);
    o.open(path)
}

/// Read a regular file of at most `max` bytes, and no more than the machine's available
/// memory (checked before reading, and again while reading, for a file that grows); `what`
/// names it in messages.
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<Vec<u8>, Error> {
    let file = path.display();
    let cannot = |e: std::io::Error| Error::Input(format!("{file}: cannot read: {e}"));
    let too_big = || Error::Input(format!("{file}: larger than the {} MiB a {what} may have", max >> 20));
    let f = open_nonblocking(path).map_err(cannot)?;
    let meta = f.metadata().map_err(cannot)?;
    if meta.is_dir() {
        return Err(Error::Input(format!("{file}: is a directory, not a {what}")));
    }
    if !meta.is_file() {
        return Err(Error::Input(format!("{file}: not a regular file (a device or a pipe), not a {what}")));
    }
    if meta.len() > max {
        return Err(too_big());
    }
    if let Some(have) = available_memory_bytes().filter(|&have| meta.len() as f64 > have) {
        let (len, have) = (meta.len() as f64 / 2f64.powi(30), have / 2f64.powi(30));
        return Err(Error::Input(format!("{file}: {len:.1} GiB, more than the {have:.1} GiB of memory available")));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(max + 1).read_to_end(&mut bytes).map_err(cannot)?;
    if bytes.len() as u64 > max {
        return Err(too_big());
    }
    Ok(bytes)
}

/// `read_bounded` as UTF-8 text.
pub fn read_text_bounded(path: &Path, max: u64, what: &str) -> Result<String, Error> {
    let bytes = read_bounded(path, max, what)?;
    String::from_utf8(bytes).map_err(|e| Error::Input(format!("{}: not UTF-8 text: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_and_messages_are_bounded() {
        assert_eq!(quote("short"), "short");
        let long = "x".repeat(10_000);
        assert_eq!(quote(&long).len(), MAX_QUOTE_CHARS + 3);
        let msg = format!("{long}\n").repeat(1000);
        let clipped = clip_message(&msg);
        assert!(clipped.len() < (MAX_MESSAGE_LINE + 4) * (MAX_MESSAGE_LINES + 1), "{}", clipped.len());
    }

    #[cfg(unix)]
    #[test]
    fn devices_directories_and_large_files_are_refused() {
        let e = read_bounded(Path::new("/dev/zero"), 1 << 20, "config").unwrap_err().to_string();
        assert!(e.contains("/dev/zero: not a regular file"), "{e}");
        let big = std::env::temp_dir().join(format!("exrl-limits-{}", std::process::id()));
        std::fs::write(&big, vec![b'#'; (1 << 20) + 1]).unwrap();
        let e = read_bounded(&big, 1 << 20, "config").unwrap_err().to_string();
        assert!(e.contains("larger than the 1 MiB a config may have"), "{e}");
        std::fs::remove_file(&big).unwrap();
        let e = read_bounded(Path::new("/"), 1 << 20, "config").unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
    }
}
