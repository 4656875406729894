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
/// A learned actuator file (`[actuator] learned`), bytes: four networks of 2,000 weights.
pub const MAX_LEARNED_BYTES: u64 = 16 << 20;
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

/// A config value that fails its check: the dotted key (`section.key`) and why. Each params
/// struct checks its own fields (`check`); the config checks what spans sections.
#[derive(Debug, PartialEq)]
pub struct Bad(pub String, pub String);

pub fn check(ok: bool, key: &str, reason: impl Into<String>) -> Result<(), Bad> {
    if ok { Ok(()) } else { Err(Bad(key.to_string(), reason.into())) }
}

pub fn positive(x: f64, key: &str) -> Result<(), Bad> {
    check(x > 0.0 && x.is_finite(), key, format!("must be > 0, got {}", num(x)))
}

pub fn non_negative(x: f64, key: &str) -> Result<(), Bad> {
    check(x >= 0.0 && x.is_finite(), key, format!("must be >= 0, got {}", num(x)))
}

pub fn probability(x: f64, key: &str) -> Result<(), Bad> {
    check((0.0..=1.0).contains(&x), key, format!("must be in [0, 1], got {}", num(x)))
}

/// `lo < hi` for the keys of a range's two ends.
pub fn range(lo: f64, hi: f64, key_lo: &str, key_hi: &str) -> Result<(), Bad> {
    let (a, b) = (num(lo), num(hi));
    check(lo < hi, key_lo, format!("{key_lo} = {a} must be below {key_hi} = {b} (empty range)"))
}

/// An integer key in 1..=max.
pub fn count(n: usize, max: usize, key: &str) -> Result<(), Bad> {
    check((1..=max).contains(&n), key, format!("must be in 1..={max}, got {n}"))
}

/// A network's hidden layer sizes.
pub fn hidden(h: &[usize], key: &str) -> Result<(), Bad> {
    check(!h.is_empty(), key, "needs at least one hidden layer")?;
    let n = h.len();
    check(n <= MAX_HIDDEN_LAYERS, key, format!("{n} layers, at most {MAX_HIDDEN_LAYERS} allowed"))?;
    let widths = (1..=MAX_WIDTH).contains(&h.iter().copied().max().unwrap_or(1)) && h.iter().all(|&w| w > 0);
    check(widths, key, format!("layer sizes must be in 1..={MAX_WIDTH}, got {}", quote(&format!("{h:?}"))))
}

/// `s` with its control characters (ESC, CR, ...) escaped (`\u{1b}`, `\r`), so that input
/// quoted in a message never drives the terminal; line breaks kept when `keep_lines`.
fn escape_controls(s: &str, keep_lines: bool) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_control() && !(keep_lines && c == '\n') {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// A CSV field of column `col` as a finite number, or why it is not one (for a message
/// that adds the file and line).
pub fn finite_field(field: &str, col: &str) -> Result<f64, String> {
    let x: f64 = field.parse().map_err(|_| format!("column {col}: `{}` is not a number", quote(field)))?;
    if x.is_finite() { Ok(x) } else { Err(format!("column {col}: `{}` is not finite", quote(field))) }
}

/// A short excerpt of `s` for a message: its first characters, marked when cut.
pub fn quote(s: &str) -> String {
    let escaped = escape_controls(s, false);
    let mut it = escaped.chars();
    let head: String = it.by_ref().take(MAX_QUOTE_CHARS).collect();
    if it.next().is_some() { format!("{head}...") } else { head }
}

/// A message bounded in size, every line clipped: what reaches the terminal stays small
/// whatever the input was.
pub fn clip_message(msg: &str) -> String {
    let mut out = Vec::new();
    let msg = escape_controls(msg, true);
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

    /// `n` with thousands separators, as docs/limits.md writes it.
    fn grouped(n: u64) -> String {
        let s = n.to_string();
        let mut out = String::new();
        for (i, c) in s.chars().enumerate() {
            if i > 0 && (s.len() - i).is_multiple_of(3) {
                out.push(',');
            }
            out.push(c);
        }
        out
    }

    /// docs/limits.md's Bounds table states these constants: each row's bound holds its
    /// value as written here, and every row is one of these or of the bounds set elsewhere.
    #[test]
    fn the_bounds_table_states_the_constants() {
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/limits.md")).unwrap();
        let table = doc.split("## Bounds").nth(1).unwrap().split("\n## ").next().unwrap();
        let rows: Vec<(String, String)> = table
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| input") && !l.starts_with("|---"))
            .map(|l| {
                let cells: Vec<&str> = l.split(" | ").collect();
                (cells[0].trim_start_matches("| ").to_string(), cells[1].to_string())
            })
            .collect();
        let (lo, hi) = CONTROL_DT_S;
        let (slo, shi) = PATH_SPEED_M_S;
        let want: Vec<(&str, String)> = vec![
            ("config file (each of a `base` chain)", format!("{} MiB", MAX_CONFIG_BYTES >> 20)),
            ("`base` and `controller_machine` chain", format!("{MAX_BASE_DEPTH} files together")),
            (
                "trajectory file",
                format!("{} MiB, {} rows", MAX_TRAJECTORY_BYTES >> 20, grouped(MAX_TRAJECTORY_ROWS as u64)),
            ),
            ("trajectory folder (`--traj DIR`)", format!("{} `.csv` files", grouped(MAX_TRAJECTORY_FILES as u64))),
            ("one evaluation rollout", format!("{} control steps", grouped(MAX_EVAL_STEPS as u64))),
            ("model file or checkpoint", format!("{} GiB", MAX_MODEL_BYTES >> 30)),
            ("learned actuator file (`actuator.learned`)", format!("{} MiB", MAX_LEARNED_BYTES >> 20)),
            ("`env.control_dt_s`", format!("{lo}-{hi} s")),
            ("`actuator.substeps`", format!("1-{MAX_SUBSTEPS}")),
            (
                "dead-time line (`actuator.dead_time_s` / sub-step)",
                format!("{} slots", grouped(MAX_DELAY_SLOTS as u64)),
            ),
            ("`sensor.delay_s`", format!("0-{MAX_SENSOR_DELAY_S} s")),
            ("`train.total_steps`", format!("1 to 10^{}", (MAX_TOTAL_STEPS as f64).log10())),
            ("network hidden layers / units per layer", format!("{MAX_HIDDEN_LAYERS} / {MAX_WIDTH}")),
            ("`agent.batch_size`", format!("1-{}", grouped(MAX_BATCH as u64))),
            ("`agent.n_step`, `train.updates_per_step`", format!("1-{MAX_N_STEP}")),
            ("`paths --n` / speeds", format!("1-{} / {slo}-{shi} m/s", grouped(MAX_PATHS as u64))),
            (
                "a value quoted in a message",
                format!(
                    "{MAX_QUOTE_CHARS} characters; a message is at most {MAX_MESSAGE_LINES} lines of {MAX_MESSAGE_LINE} characters"
                ),
            ),
        ];
        assert_eq!(MAX_N_STEP, MAX_UPDATES_PER_STEP, "one row states both");
        // bounds set elsewhere (the machine, clap's value parsers)
        let elsewhere = [
            "a run's memory",
            "`train --seed`",
            "`eval --max-rmse-cm`, `--max-err-cm`",
            "`bench --reps`",
            "`compare --seeds` / `--jobs`",
            "Python `VectorEnv(n, ...)`",
            // checked beside their constants (ident/tests.rs)
            "`excite`: a joint's two speed limits",
            "log: boom, arm and bucket angles / the tip / `t_s`",
            "log: a step of `t_s`",
            // the sweep's, in python/excavator_rl/sweep.py (MAX_SPACE_BYTES)
            "sweep `--space` file",
            "run directory files (`progress.csv`, `.lock`, the event file, ...)",
            "`excite`: the machine's answer",
            "`identify`: fitted speeds / link lengths",
            "`identify`: a value at its search's bound (lag 3 s, dead time 1 s, deadband 0.5, valve exponent 0.25-4)",
        ];
        for (input, bound) in &rows {
            match want.iter().find(|(i, _)| i == input) {
                Some((_, text)) => {
                    assert!(bound.contains(text.as_str()), "docs/limits.md, {input}: `{bound}` lacks `{text}`")
                }
                None => {
                    assert!(elsewhere.contains(&input.as_str()), "docs/limits.md: the row `{input}` is checked nowhere")
                }
            }
        }
        for (input, _) in &want {
            assert!(rows.iter().any(|(i, _)| i == input), "docs/limits.md has no row `{input}`");
        }
    }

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
