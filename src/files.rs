//! Files by name: what an argument names (a file on disk, else an embedded preset, model or
//! path set), and what this program writes, each through a temporary file of its own name in
//! the same directory, synced and renamed, so a crash never leaves a half-written file under
//! the final name, and a later run knows which leftovers are its own.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The temporary files being written now (`write_atomic`), for a process that must stop at
/// once to remove (`remove_in_flight`).
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Remove the temporary files of writes in progress (before an exit on Ctrl-C: the final
/// names keep their last complete version).
pub fn remove_in_flight() {
    let files = IN_FLIGHT.lock().map(|v| v.clone()).unwrap_or_default();
    for f in files {
        let _ = std::fs::remove_file(f);
    }
}

/// Whether anything is on disk at `path`, a broken link included (reading it then says what
/// is wrong, rather than a name standing in for it).
pub fn on_disk(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

/// The embedded entry of `table` that `spec` names when nothing is on disk there: `spec`'s
/// file name less `ext`, with `spec` bare or inside one of `dirs` (`models/NAME`). A file
/// always wins.
pub fn embedded<'a, T>(spec: &Path, dirs: &[&str], ext: &str, table: &'a [(&'a str, T)]) -> Option<&'a T> {
    let name = spec.file_name()?.to_str()?;
    let name = name.strip_suffix(ext).unwrap_or(name);
    if !in_name_place(spec, dirs) || on_disk(spec) {
        return None;
    }
    table.iter().find(|(n, _)| *n == name).map(|(_, t)| t)
}

/// Whether `spec` stands where an embedded entry's name would: bare, or inside one of `dirs`.
fn in_name_place(spec: &Path, dirs: &[&str]) -> bool {
    spec.parent().is_none_or(|p| p.as_os_str().is_empty() || dirs.iter().any(|d| p == Path::new(d)))
}

/// Whether `spec` is a name (`in_name_place`) with nothing on disk under it: one that is not
/// an embedded entry then gets `no_such_name`, a file path the OS's error.
pub fn is_missing_name(spec: &Path, dirs: &[&str]) -> bool {
    in_name_place(spec, dirs) && !on_disk(spec)
}

/// What to say of `spec`, which is neither on disk nor one of the embedded `names`: the
/// nearest name when it is a slip away (two edits, or a quarter of its letters), then all
/// of them.
pub fn no_such_name(spec: &Path, ext: &str, names: &[&str]) -> String {
    // the whole spec (`machines/wron`) and its file name (`configs/qiuck.toml`)
    let whole = spec.to_str().unwrap_or_default();
    let file = spec.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let given = [whole, file].map(|g| g.strip_suffix(ext).unwrap_or(g));
    let dist = |n: &str| given.iter().map(|g| edit_distance(g, n)).min().unwrap_or(usize::MAX);
    let near = names.iter().map(|n| (dist(n), *n)).min().filter(|(d, _)| *d <= (given[1].len() / 4).max(2));
    let near = near.map_or(String::new(), |(_, n)| format!("did you mean `{n}`? "));
    let head = format!("{near}the embedded names: ");
    format!("{head}{}", wrap_list(head.chars().count(), names))
}

/// `names` joined by ", ", on lines of about 90 characters (the first starting at column
/// `start`, the others indented), so that an error's line clipping never hides the last.
fn wrap_list(start: usize, names: &[&str]) -> String {
    let mut out = String::new();
    let mut width = start;
    for (i, n) in names.iter().enumerate() {
        if i > 0 {
            out.push(',');
            if width + n.len() > 90 {
                out.push_str("\n  ");
                width = 2;
            } else {
                out.push(' ');
                width += 2;
            }
        }
        out.push_str(n);
        width += n.len();
    }
    out
}

/// Levenshtein distance between two names (single-character insertions, deletions and
/// substitutions).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1).min(row[j] + 1).min(diag + usize::from(ca != cb));
            (diag, row[j + 1]) = (row[j + 1], next);
        }
    }
    row[b.len()]
}

/// The temporary file `write_atomic` writes `name` through: `.{name}.tmp{pid}`.
pub fn temp_name(name: &str) -> String {
    format!(".{name}.tmp{}", std::process::id())
}

/// Whether `file` is a temporary file of `write_atomic` for `name` (of any process).
pub fn is_temp_of(file: &str, name: &str) -> bool {
    let pid = file.strip_prefix('.').and_then(|f| f.strip_prefix(name)).and_then(|f| f.strip_prefix(".tmp"));
    pid.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
}

/// Why `out` may not be written as a command's output file, if it may not: something that is
/// not a regular file (a device, a FIFO, a directory, a link), a file the user may not write,
/// one of the command's `inputs`, or a file of a run directory (`run_files`, beside a `.lock`).
pub fn unwritable_output(out: &Path, inputs: &[&Path], run_files: &[&str]) -> Option<String> {
    let shown = out.display();
    if let Ok(meta) = std::fs::symlink_metadata(out) {
        if !meta.file_type().is_file() {
            return Some(format!(
                "{shown}: not a regular file (a device, FIFO, directory or link): refused as an output"
            ));
        }
        if meta.permissions().readonly() {
            return Some(format!("{shown}: read-only: refused as an output"));
        }
        let same = |p: &&&Path| std::fs::canonicalize(p).ok() == std::fs::canonicalize(out).ok();
        if let Some(input) = inputs.iter().find(same) {
            return Some(format!("{shown}: is the input {}: an output never replaces its input", input.display()));
        }
    }
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if run_files.contains(&name.as_str()) && dir.join(".lock").exists() {
        return Some(format!("{shown}: a run directory's {name}: refused as an output"));
    }
    None
}

/// Write `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(temp_name(&name));
    if let Ok(mut v) = IN_FLIGHT.lock() {
        v.push(tmp.clone());
    }
    let written = (|| {
        // create_new: never through a link left under that name; a leftover of an earlier
        // process with this pid (it cannot be this one's) is removed, the link not followed
        let create = || std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp);
        let mut f = match create() {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                std::fs::remove_file(&tmp)?;
                create()?
            }
            f => f?,
        };
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    if let Ok(mut v) = IN_FLIGHT.lock() {
        v.retain(|p| *p != tmp);
    }
    written?;
    // make the rename itself durable
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bare name, with or without its extension, or in a listed folder, names an entry;
    /// another folder, a file on disk or a broken link does not.
    #[test]
    fn names_resolve_to_entries_unless_something_is_on_disk() {
        let table = [("quick", 1), ("paper", 2)];
        let e = |s: &str| embedded(Path::new(s), &["models"], ".toml", &table).copied();
        assert_eq!((e("quick"), e("paper.toml"), e("models/quick")), (Some(1), Some(2), Some(1)));
        assert_eq!((e("configs2/quick"), e("nope"), e("quick.tomlx")), (None, None, None));
        let dir = std::env::temp_dir().join(format!("exrl-embedded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("quick");
        let _ = std::fs::remove_file(&link);
        #[cfg(unix)]
        std::os::unix::fs::symlink(&link, &link).unwrap(); // a loop
        #[cfg(unix)]
        assert_eq!(embedded(&link, &[dir.to_str().unwrap()], ".toml", &table), None);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A slip of a letter or two gets the nearest name; a different word only the list.
    #[test]
    fn a_misspelled_name_gets_the_nearest_one() {
        let names = ["td3_independent", "td3_euclidean", "quick"];
        let msg = |s: &str| no_such_name(Path::new(s), ".toml", &names);
        assert!(msg("td3_independant").starts_with("did you mean `td3_independent`?"));
        assert!(msg("qiuck.toml").starts_with("did you mean `quick`?"));
        assert!(msg("sac").starts_with("the embedded names: td3_independent, td3_euclidean, quick"));
        // every name shows, however many: no line reaches the error's clipping
        let many: Vec<String> = (0..60).map(|i| format!("name_{i:02}")).collect();
        let many: Vec<&str> = many.iter().map(String::as_str).collect();
        let m = no_such_name(Path::new("zzzzzzzzzz"), ".toml", &many);
        // (an error's lines are clipped at `limits::MAX_MESSAGE_LINE`, 300 characters)
        assert!(m.ends_with("name_59") && m.lines().all(|l| l.len() <= 100), "{m}");
        assert_eq!((edit_distance("", "ab"), edit_distance("kitten", "sitting")), (2, 3));
    }

    #[test]
    fn temp_names_are_recognised_and_nothing_else() {
        let t = temp_name("progress.csv");
        assert!(is_temp_of(&t, "progress.csv"));
        assert!(is_temp_of(".eval.json.tmp123", "eval.json"));
        for other in [".eval.json.tmp", ".eval.json.tmp12x", ".my.tmp1", "eval.json.tmp1", ".eval.json.tmp1/"] {
            assert!(!is_temp_of(other, "eval.json"), "{other}");
        }
    }
}
