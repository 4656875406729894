//! docs/architecture.md's layer table against the code: every module imports only the
//! modules its row lists, and each of those sits above it in the table (no cycle); outside
//! the binary, nothing writes to the terminal or handles signals.

use std::collections::BTreeSet;
use std::path::Path;

/// The table's rows, in order: (module, the modules it may use).
fn layers() -> Vec<(String, BTreeSet<String>)> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/architecture.md")).unwrap();
    let section = doc.split("## Layers").nth(1).expect("a Layers section");
    let block = section.split("```text").nth(1).and_then(|b| b.split("```").next()).expect("its table");
    block
        .lines()
        .filter_map(|l| l.split_once(':'))
        .map(|(m, deps)| (m.trim().to_string(), deps.split_whitespace().map(String::from).collect()))
        .collect()
}

/// The top-level module of a source file (`main` for the binary's files).
fn module_of(rel: &Path) -> String {
    let first = rel.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
    match first.trim_end_matches(".rs") {
        "main" | "cli" | "cmd" => "main".into(),
        m => m.into(),
    }
}

/// The crate's top-level modules named by `crate::` or `excavator_rl::` paths in `text`.
fn imports(text: &str, own: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let word = |s: &str| -> String { s.chars().take_while(|c| c.is_ascii_lowercase() || *c == '_').collect() };
    for prefix in ["crate::", "excavator_rl::"] {
        for (i, _) in text.match_indices(prefix) {
            let rest = &text[i + prefix.len()..];
            let mut names = vec![word(rest)];
            // a grouped import, `crate::{sim::Machine, nn}`: each item at the braces' top level
            if let Some(inner) = rest.strip_prefix('{') {
                let (mut depth, mut start) = (0usize, 0usize);
                for (k, c) in inner.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => {
                            names.push(word(inner[start..k].trim_start()));
                            break;
                        }
                        '}' => depth -= 1,
                        ',' if depth == 0 => {
                            names.push(word(inner[start..k].trim_start()));
                            start = k + 1;
                        }
                        _ => {}
                    }
                }
            }
            for name in names {
                if !name.is_empty() && name != own {
                    out.insert(name);
                }
            }
        }
    }
    if own == "main" {
        for m in ["cmd", "cli"] {
            out.remove(m);
        }
    }
    out
}

/// The parser reads plain and grouped paths.
#[test]
fn imports_are_read_grouped_or_not() {
    let got = imports("use crate::{sim::{Machine, N_JOINTS}, nn};\nuse crate::rl::Agent;\nx(crate::task::y)", "eval");
    assert_eq!(got, ["nn", "rl", "sim", "task"].map(String::from).into_iter().collect());
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn imports_follow_the_documented_layers_and_only_the_binary_prints() {
    let table = layers();
    assert!(table.len() > 10, "the table has its rows: {table:?}");
    for (k, (m, deps)) in table.iter().enumerate() {
        let above: BTreeSet<String> = table[..k].iter().map(|r| r.0.clone()).collect();
        assert!(deps.is_subset(&above), "{m} lists a module not above it: {:?}", deps.difference(&above));
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut problems = Vec::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        if rel == Path::new("lib.rs") {
            continue;
        }
        let m = module_of(rel);
        let Some((_, allowed)) = table.iter().find(|r| r.0 == m) else {
            problems.push(format!("{}: module `{m}` has no row in docs/architecture.md", rel.display()));
            continue;
        };
        let text = std::fs::read_to_string(&f).unwrap();
        // the library's own code (its tests may print) writes nothing to the terminal
        let code = text.split("#[cfg(test)]").next().unwrap_or("");
        for word in ["println!", "eprintln!", "print!(", "eprint!(", "io::stdout", "io::stderr", "ctrlc", "indicatif"] {
            if m != "main" && code.contains(word) {
                problems.push(format!("{}: the library uses `{word}`", rel.display()));
            }
        }
        for used in imports(&text, &m).difference(allowed) {
            problems.push(format!("{}: `{m}` uses `{used}`, which its row does not list", rel.display()));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
