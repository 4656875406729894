//! Hostile input through the real binary, under a memory limit: every row must exit with its
//! code, name the problem, print no panic and keep stderr small. docs/limits.md lists the
//! bounds these rows cross.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Virtual memory the binary may map, KiB: an allocation of terabytes aborts the process
/// (and fails its row) instead of the machine.
const ULIMIT_KB: u64 = 8 << 20;
/// The most stderr any row may print, bytes.
const MAX_STDERR: usize = 4096;

/// The binary with `args` in `dir`, under `ulimit -v`, stdout to `stdout` (a file path).
fn run_in(dir: &Path, args: &[&str], stdout: &str) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{}'", a.replace('\'', "'\\''"))).collect();
    let script = format!("ulimit -v {ULIMIT_KB}; exec '{BIN}' {} > {stdout}", quoted.join(" "));
    Command::new("sh").arg("-c").arg(script).current_dir(dir).stdin(Stdio::null()).output().expect("sh runs")
}

fn tiny() -> String {
    std::fs::read_to_string(format!("{}/tests/data/tiny.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn check(name: &str, o: &Output, code: i32, want: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{name}: status {:?}, stderr: {}", o.status, &err[..err.len().min(2000)]);
    assert!(err.contains(want), "{name}: stderr lacks `{want}`: {}", &err[..err.len().min(2000)]);
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{name}: {err}");
    assert!(o.stderr.len() <= MAX_STDERR, "{name}: {} bytes of stderr", o.stderr.len());
}

/// (name, files to write, arguments, exit code, text the message must hold)
type Row = (&'static str, Vec<(&'static str, String)>, Vec<&'static str>, i32, &'static str);

fn rows() -> Vec<Row> {
    let csv = |rows: &str| format!("t,x,y,z\n0,6,0,0\n{rows}\n");
    let cfg = |text: &str| text.to_string();
    let deep_base: Vec<(&'static str, String)> = (0..40)
        .map(|i| {
            let name: &'static str = Box::leak(format!("b{i}.toml").into_boxed_str());
            (name, format!("base = \"b{}.toml\"\n", i + 1))
        })
        .chain([("b40.toml", String::new())])
        .collect();
    vec![
        // trajectories
        (
            "t 1e9 s",
            vec![("p.csv", csv("1e9,6,0,0"))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "at most 2e6 per rollout",
        ),
        (
            "t 1e308 s",
            vec![("p.csv", csv("1e308,6,0,0"))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "control steps",
        ),
        (
            "t inf",
            vec![("p.csv", csv("inf,6,0,0"))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "p.csv: line 3: column t: `inf` is not finite",
        ),
        (
            "t backwards",
            vec![("p.csv", csv("-1,6,0,0"))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "line 3: time must increase",
        ),
        (
            "one row",
            vec![("p.csv", "t,x,y,z\n0,6,0,0\n".into())],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "needs at least 2 rows",
        ),
        (
            "long field",
            vec![("p.csv", csv(&format!("1,6,0,{}", "9".repeat(2_000_000) + "x")))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "column z: `99999",
        ),
        (
            "bad header",
            vec![("p.csv", format!("{}\n0,6,0,0\n", "h".repeat(100_000)))],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "header must be `t,x,y,z`",
        ),
        (
            "not utf-8",
            vec![("p.csv", "t,x,y,z\n0,6,0,\u{FFFD}\n".into())],
            vec!["eval", "--controller", "ik", "--traj", "p.csv"],
            2,
            "p.csv: line 2",
        ),
        (
            "traj an empty folder",
            vec![],
            vec!["eval", "--controller", "ik", "--traj", "."],
            2,
            ".: no .csv trajectory files in this folder",
        ),
        ("traj a device", vec![], vec!["eval", "--controller", "ik", "--traj", "/dev/zero"], 2, "not a regular file"),
        // configs that size memory or time
        (
            "dead time 1e5 s",
            vec![("c.toml", cfg("[actuator]\ndead_time_s = 1e5\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[actuator.dead_time_s] 100000 s is 2.000e7 sub-steps",
        ),
        (
            "control period 1e-9 s",
            vec![("c.toml", cfg("[env]\ncontrol_dt_s = 1e-9\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[env.control_dt_s] must be in [0.001, 1] s",
        ),
        (
            "1e9 sub-steps",
            vec![("c.toml", cfg("[actuator]\nsubsteps = 1000000000\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[actuator.substeps] must be in 1..=1000",
        ),
        (
            "replay 1e12",
            vec![("c.toml", cfg("[train]\nbuffer_size = 1000000000000\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "GiB (1000000000000 transitions of replay",
        ),
        (
            "hidden 100000",
            vec![("c.toml", cfg("[agent]\nactor_hidden = [100000]\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[agent.actor_hidden] layer sizes must be in 1..=4096",
        ),
        (
            "100 layers",
            vec![("c.toml", format!("[agent]\ncritic1_hidden = [{}]\n", vec!["8"; 100].join(", ")))],
            vec!["train", "--config", "c.toml"],
            2,
            "[agent.critic1_hidden] 100 layers, at most 16",
        ),
        (
            "batch 1e9",
            vec![("c.toml", cfg("[agent]\nbatch_size = 1000000000\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[agent.batch_size] must be in 1..=65536",
        ),
        (
            "n-step 1e9",
            vec![("c.toml", cfg("[agent]\nn_step = 1000000000\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[agent.n_step] must be in 1..=1000",
        ),
        (
            "settle 1e12 s",
            vec![("c.toml", cfg("[eval]\nsettle_s = 1e12\n"))],
            vec!["eval", "--controller", "ik", "--config", "c.toml"],
            2,
            "[eval.settle_s]",
        ),
        (
            "total steps 1e15",
            vec![("c.toml", cfg("[train]\ntotal_steps = 1000000000000000\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[train.total_steps] must be in 1..=10000000000",
        ),
        (
            "NaN gamma",
            vec![("c.toml", cfg("[agent]\ngamma = nan\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[agent.gamma] must be in [0, 1]",
        ),
        ("base chain 40 deep", deep_base, vec!["train", "--config", "b0.toml"], 2, "`base` chain longer than 32 files"),
        (
            "base loop",
            vec![("l1.toml", cfg("base = \"l2.toml\"\n")), ("l2.toml", cfg("base = \"l1.toml\"\n"))],
            vec!["train", "--config", "l1.toml"],
            2,
            "`base` chain loops back",
        ),
        // controller_machine loops overflowed the stack: one bound and one loop check with base
        (
            "controller_machine names itself",
            vec![("s.toml", cfg("controller_machine = \"s.toml\"\n"))],
            vec!["eval", "--controller", "ik", "--config", "s.toml"],
            2,
            "s.toml: controller_machine = \"s.toml\": ",
        ),
        (
            "controller_machine A -> base B -> A",
            vec![("a.toml", cfg("controller_machine = \"b.toml\"\n")), ("b.toml", cfg("base = \"a.toml\"\n"))],
            vec!["eval", "--controller", "ik", "--config", "a.toml"],
            2,
            "chain loops back to a.toml",
        ),
        (
            "base -> controller_machine loop",
            vec![("c.toml", cfg("base = \"d.toml\"\n")), ("d.toml", cfg("controller_machine = \"c.toml\"\n"))],
            vec!["eval", "--controller", "ik", "--config", "c.toml"],
            2,
            "chain loops back to c.toml",
        ),
        (
            "--controller-machine: a file with more than a machine",
            vec![("s.toml", cfg("controller_machine = \"s.toml\"\n"))],
            vec!["eval", "--controller", "ik", "--controller-machine", "s.toml"],
            2,
            "s.toml: [controller_machine] is not a machine's",
        ),
        (
            "config 2 MiB",
            vec![("c.toml", format!("# {}\n", "x".repeat(2 << 20)))],
            vec!["train", "--config", "c.toml"],
            2,
            "larger than the 1 MiB a config may have",
        ),
        ("config a device", vec![], vec!["train", "--config", "/dev/zero"], 2, "not a regular file"),
        (
            "long bad value",
            vec![("c.toml", format!("[env]\nepisode_steps = \"{}\"\n", "a".repeat(900_000)))],
            vec!["train", "--config", "c.toml"],
            2,
            "c.toml: TOML parse error",
        ),
        (
            "unknown feature",
            vec![("c.toml", format!("[env.obs]\nfeatures = [\"{}\"]\n", "f".repeat(100_000)))],
            vec!["train", "--config", "c.toml"],
            2,
            "unknown observation feature `ffff",
        ),
        (
            "feature twice",
            vec![("c.toml", cfg("[env.obs]\nfeatures = [\"tip\", \"tip\"]\n"))],
            vec!["train", "--config", "c.toml"],
            2,
            "[env.obs.features] lists `tip` twice",
        ),
        // models
        ("model a device", vec![], vec!["eval", "--model", "/dev/zero"], 2, "not a regular file"),
        (
            "model junk",
            vec![("m.safetensors", "\u{1}".repeat(64))],
            vec!["eval", "--model", "m.safetensors"],
            2,
            "m.safetensors: not a valid safetensors file",
        ),
        (
            "model huge header",
            vec![("m.safetensors", "\u{7f}".repeat(8) + "{}")],
            vec!["eval", "--model", "m.safetensors"],
            2,
            "not a valid safetensors file",
        ),
        // flags
        (
            "seed 2^63",
            vec![],
            vec!["train", "--config", "c.toml", "--seed", "9223372036854775808"],
            2,
            "must be at most 9223372036854775807",
        ),
        (
            "threshold NaN",
            vec![],
            vec!["eval", "--controller", "ik", "--max-rmse-cm", "NaN"],
            2,
            "must be a finite number >= 0 cm",
        ),
        (
            "threshold inf",
            vec![],
            vec!["eval", "--controller", "ik", "--max-err-cm", "inf"],
            2,
            "must be a finite number >= 0 cm",
        ),
        ("bench reps 0", vec![], vec!["bench", "--reps", "0"], 2, "0 is not in 1..=1000"),
        (
            "compare seeds 1e18",
            vec![],
            vec!["compare", "--config", "c.toml", "--seeds", "1000000000000000000"],
            2,
            "not in 1..=1000",
        ),
        (
            "paths speed inf",
            vec![],
            vec!["paths", "--out", "p", "--max-speed-m-s", "inf"],
            2,
            "must satisfy 0.01 <= min <= max <= 10",
        ),
        (
            "paths speed tiny",
            vec![],
            vec!["paths", "--out", "p", "--min-speed-m-s", "1e-300"],
            2,
            "must satisfy 0.01 <= min",
        ),
        (
            "paths n 1e11",
            vec![],
            vec!["paths", "--out", "p", "--n", "100000000000"],
            2,
            "--n 100000000000 must be in 1..=10000",
        ),
        // excite: a return piece that would not end (640 GB), an answer that overflows
        (
            "excite speed ratio 1e-9",
            vec![],
            vec!["excite", "--config", "quick", "--set", "excavator.arm_speed_ratio_negative=1e-9", "--out", "l.csv"],
            2,
            "quick: arm: speed limits",
        ),
        (
            "excite noise 1e308",
            vec![],
            vec!["excite", "--config", "quick", "--set", "sensor.tip_noise_m=1e308", "--out", "l.csv"],
            2,
            "quick: the machine's answer is not finite at t = ",
        ),
        (
            "identify sensor delay 1e300",
            vec![],
            vec!["identify", "--log", "l.csv", "--out", "m.toml", "--sensor-delay-s", "1e300"],
            2,
            "--sensor-delay-s 1e300: must be at most 10 s",
        ),
        (
            "resume nothing",
            vec![],
            vec!["train", "--resume", "nowhere"],
            2,
            "nowhere/checkpoint.safetensors: cannot read",
        ),
        (
            "total steps without resume",
            vec![],
            vec!["train", "--config", "c.toml", "--total-steps", "5"],
            2,
            "--resume",
        ),
    ]
}

#[test]
fn hostile_inputs_exit_2_with_a_short_message_naming_the_problem() {
    let rows = rows();
    for (i, (name, files, args, code, want)) in rows.iter().enumerate() {
        let d = tmp(&format!("row{i}"));
        for (f, text) in files {
            std::fs::write(d.join(f), text).unwrap();
        }
        let o = run_in(&d, args, "/dev/null");
        check(name, &o, *code, want);
        let _ = std::fs::remove_dir_all(&d);
    }
    assert!(rows.len() >= 40, "{} rows", rows.len());
}

/// A full stdout or stderr ends each command with a message or a non-zero exit, no panic.
#[test]
fn full_output_is_an_error_not_a_panic() {
    let d = tmp("full");
    std::fs::write(d.join("tiny.toml"), tiny().replace("total_steps = 3000", "total_steps = 1200")).unwrap();
    let commands: [&[&str]; 3] = [
        &["eval", "--controller", "ik", "--traj", "linear"],
        &["train", "--config", "tiny.toml", "--out", "run"],
        &["bench", "--reps", "1", "--config", "tiny.toml", "--loop-steps", "1200"],
    ];
    for args in commands {
        let o = run_in(&d, args, "/dev/full");
        check(args[0], &o, 2, "stdout: cannot write: No space left on device");
        let _ = std::fs::remove_dir_all(d.join("run"));
        // stderr full too: nothing can be said, the exit code still tells
        let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
        let script = format!("exec '{BIN}' {} > /dev/full 2> /dev/full", quoted.join(" "));
        let s = Command::new("sh").arg("-c").arg(&script).current_dir(&d).status().unwrap();
        assert_eq!(s.code(), Some(2), "{}: {s:?}", args[0]);
        let _ = std::fs::remove_dir_all(d.join("run"));
    }
}

/// A run directory is never shared, overwritten silently, resumed against an edited config,
/// or left with temporary files.
#[test]
fn run_directories_are_guarded() {
    let d = tmp("rundir");
    let long = tiny().replace("total_steps = 3000", "total_steps = 400000");
    std::fs::write(d.join("long.toml"), long).unwrap();
    std::fs::write(d.join("tiny.toml"), tiny()).unwrap();
    // a second process on the same directory
    let mut first = Command::new(BIN)
        .args(["train", "--config", "long.toml", "--out", "busy"])
        .current_dir(&d)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_until("the first run did not start", || d.join("busy/progress.csv").exists());
    let o = run_in(&d, &["train", "--config", "long.toml", "--out", "busy", "--force"], "/dev/null");
    first.kill().unwrap();
    first.wait().unwrap();
    check("second process", &o, 2, "busy: another excavator-rl process is training in this run directory");
    // an existing run is not overwritten without --force
    let o = run_in(&d, &["train", "--config", "tiny.toml", "--out", "r"], "/dev/null");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run_in(&d, &["train", "--config", "tiny.toml", "--out", "r"], "/dev/null");
    check("existing run", &o, 2, "r: already holds a run");
    assert!(String::from_utf8_lossy(&o.stderr).contains("excavator-rl train --resume r"));
    let o = run_in(&d, &["train", "--config", "tiny.toml", "--out", "r", "--force"], "/dev/null");
    assert!(o.status.success(), "--force: {}", String::from_utf8_lossy(&o.stderr));
    // --resume refuses an edited config.toml, names the key, and accepts --total-steps
    let cfg_path = d.join("r/config.toml");
    let text = std::fs::read_to_string(&cfg_path).unwrap();
    std::fs::write(&cfg_path, text.replace("gamma = 0.99", "gamma = 0.9")).unwrap();
    let o = run_in(&d, &["train", "--resume", "r"], "/dev/null");
    check("edited config", &o, 2, "differs from the config the checkpoint was trained with (agent.gamma)");
    std::fs::write(&cfg_path, &text).unwrap();
    // stale temporary files go on resume
    std::fs::write(d.join("r/.final.safetensors.tmp4242"), b"half").unwrap();
    let o = run_in(&d, &["train", "--resume", "r", "--total-steps", "3200"], "/dev/null");
    assert!(o.status.success(), "resume: {}", String::from_utf8_lossy(&o.stderr));
    assert!(!d.join("r/.final.safetensors.tmp4242").exists());
    assert!(std::fs::read_to_string(&cfg_path).unwrap().contains("total_steps = 3200"));
    let o = run_in(&d, &["train", "--resume", "r", "--total-steps", "100"], "/dev/null");
    check("shorter than done", &o, 2, "--total-steps 100: the run is already at step 3200");
    // a resume with --total-steps killed before its next checkpoint leaves config.toml's
    // budget changed alone: the run resumes to it, with or without --total-steps
    let text = std::fs::read_to_string(&cfg_path).unwrap();
    std::fs::write(&cfg_path, text.replace("total_steps = 3200", "total_steps = 3400")).unwrap();
    let o = run_in(&d, &["train", "--resume", "r"], "/dev/null");
    assert!(o.status.success(), "budget in config.toml: {}", String::from_utf8_lossy(&o.stderr));
    let o = run_in(&d, &["train", "--resume", "r", "--total-steps", "100"], "/dev/null");
    check("resumed to the budget", &o, 2, "the run is already at step 3400");
    // a FIFO in place of a run file blocked the resume's open: refused at once, by name
    for name in ["progress.csv", ".lock", "events.out.tfevents.excavator-rl"] {
        let p = d.join("r").join(name);
        let kept = std::fs::read(&p).unwrap();
        std::fs::remove_file(&p).unwrap();
        assert!(Command::new("mkfifo").arg(&p).status().unwrap().success());
        let o = run_bounded(&d, &["train", "--resume", "r", "--total-steps", "3300"]);
        check(name, &o, 2, &format!("r/{name}: not a regular file"));
        std::fs::remove_file(&p).unwrap();
        std::fs::write(&p, kept).unwrap();
    }
}

/// A relative `--config` from a working directory whose path is longer than PATH_MAX.
#[cfg(target_os = "linux")]
#[test]
fn a_working_directory_longer_than_path_max() {
    let d = tmp("deep");
    let name = "d".repeat(200);
    // bash with physical cd (`set -P`): each cd is a chdir into one short component
    let mut script = String::from("set -eP; ");
    for _ in 0..25 {
        script += &format!("mkdir {name}; cd {name}; ");
    }
    script += &format!(
        "printf '[eval]\\nsettle_s = 4.0\\n' > c.toml; exec '{BIN}' eval --controller ik --traj linear_lv0 --config c.toml"
    );
    let o = Command::new("bash").arg("-c").arg(&script).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("linear_lv0"));
    let _ = Command::new("rm").arg("-rf").arg(&d).status();
}

/// The binary with `args` in `dir` under `ulimit -v` and a 30 s timeout (a hang fails the
/// row with status 124 instead of blocking the suite).
fn run_bounded(dir: &Path, args: &[&str]) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{}'", a.replace('\'', "'\\''"))).collect();
    let script = format!("ulimit -v {ULIMIT_KB}; exec timeout -s KILL 30 '{BIN}' {} > /dev/null", quoted.join(" "));
    Command::new("sh").arg("-c").arg(script).current_dir(dir).stdin(Stdio::null()).output().expect("sh runs")
}

/// Named pipes where files are expected, damaged run files and results that must not pass:
/// each refused at once, by name, and nothing hangs.
#[test]
fn pipes_damaged_runs_and_bad_scores_are_refused() {
    let d = tmp("second");
    std::fs::write(d.join("tiny.toml"), tiny()).unwrap();
    let fifo = |name: &str| {
        let s = Command::new("mkfifo").arg(d.join(name)).status().unwrap();
        assert!(s.success());
    };
    fifo("pipe.toml");
    fifo("pipe.csv");
    fifo("pipe.safetensors");
    std::fs::create_dir_all(d.join("paths")).unwrap();
    std::fs::copy(format!("{}/trajectories/linear_lv0.csv", env!("CARGO_MANIFEST_DIR")), d.join("paths/a.csv"))
        .unwrap();
    let s = Command::new("mkfifo").arg(d.join("paths/b.csv")).status().unwrap();
    assert!(s.success());
    let rows: [(&str, &[&str], &str); 5] = [
        ("config pipe", &["train", "--config", "pipe.toml", "--out", "r"], "pipe.toml: not a regular file"),
        ("traj pipe", &["eval", "--controller", "ik", "--traj", "pipe.csv"], "pipe.csv: not a regular file"),
        ("model pipe", &["eval", "--model", "pipe.safetensors", "--traj", "linear_lv0"], "not a regular file"),
        ("act pipe", &["act", "--model", "pipe.safetensors"], "not a regular file"),
        ("pipe in a folder", &["eval", "--controller", "ik", "--traj", "paths"], "paths/b.csv: not a regular file"),
    ];
    for (name, args, want) in rows {
        check(name, &run_bounded(&d, args), 2, want);
    }
    // a --set value over two lines, control bytes in a name, a link that loops
    let o = run_bounded(&d, &["eval", "--controller", "ik", "--traj", "linear_lv0", "--set", "eval.settle_s=4\nx=1"]);
    check("set with a newline", &o, 2, "a line break or control character");
    let o = run_bounded(&d, &["eval", "--controller", "ik", "--traj", "\u{1b}[31mred\r"]);
    check("control bytes", &o, 2, "\\u{1b}[31mred\\r");
    assert!(!o.stderr.contains(&0x1b) && !o.stderr.contains(&b'\r'), "control bytes echoed");
    std::os::unix::fs::symlink("loop.csv", d.join("loop.csv")).unwrap();
    check("link loop", &run_bounded(&d, &["eval", "--controller", "ik", "--traj", "loop.csv"]), 2, "symbolic links");
    // a folder whose paths would not fit in memory (sparse files: no disk used), refused
    // before any is read
    std::fs::create_dir_all(d.join("big")).unwrap();
    for i in 0..40 {
        let f = std::fs::File::create(d.join(format!("big/p{i:02}.csv"))).unwrap();
        f.set_len(256 << 20).unwrap();
    }
    let o = run_bounded(&d, &["eval", "--controller", "ik", "--traj", "big"]);
    check("folder too large for memory", &o, 2, "more than half the");
    // an input that overflows the network: an error, not `null`
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "echo '[{}]' | exec timeout -s KILL 30 '{BIN}' act --model td3_independent",
            ["3e38"; 58].join(",")
        ))
        .current_dir(&d)
        .output()
        .unwrap();
    check("overflowing act input", &o, 3, "the policy's action is not finite");
    assert!(o.stdout.is_empty(), "nothing printed for it: {}", String::from_utf8_lossy(&o.stdout));
    // two paths of one name into one --out folder
    let o =
        run_bounded(&d, &["eval", "--controller", "ik", "--traj", "linear_lv0", "--traj", "linear_lv0", "--out", "o"]);
    check("same stem twice", &o, 2, "two paths are named `linear_lv0`");

    // a run whose progress.csv lost its header resumes and finishes
    let o = run_bounded(&d, &["train", "--config", "tiny.toml", "--out", "r", "--total-steps", "5"]);
    check("total steps on a new run", &o, 2, "--resume");
    let long = tiny().replace("total_steps = 3000", "total_steps = 1500");
    std::fs::write(d.join("short.toml"), long).unwrap();
    std::fs::write(d.join("r.notes.tmp"), "mine").unwrap();
    std::fs::create_dir_all(d.join("r")).unwrap();
    std::fs::write(d.join("r/.notes.tmp1"), "mine").unwrap();
    let o = run_bounded(&d, &["train", "--config", "short.toml", "--out", "r"]);
    assert!(o.status.success(), "train: {}", String::from_utf8_lossy(&o.stderr));
    assert!(d.join("r/.notes.tmp1").exists(), "a file of the user's was removed");
    let prog = d.join("r/progress.csv");
    let text = std::fs::read_to_string(&prog).unwrap();
    std::fs::write(&prog, text.lines().skip(1).collect::<Vec<_>>().join("\n")).unwrap();
    let o = run_bounded(&d, &["train", "--resume", "r", "--total-steps", "2100"]);
    assert!(o.status.success(), "resume without a header: {:?} {}", o.status, String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&prog).unwrap().starts_with("step,episode,"));

    // a checkpoint with one data byte changed is refused, naming the checksum
    let ck = d.join("r/checkpoint.safetensors");
    let mut bytes = std::fs::read(&ck).unwrap();
    let n = bytes.len();
    bytes[n - 100] ^= 0x01;
    std::fs::write(&ck, bytes).unwrap();
    let o = run_bounded(&d, &["train", "--resume", "r", "--total-steps", "2600"]);
    check("flipped byte", &o, 2, "checksum does not match");

    // compare --from: one run given twice, and a run without its scores
    let o = run_bounded(&d, &["compare", "--from", "r", "--from", "r/../r", "--out", "c"]);
    check("from twice", &o, 2, "given twice to --from");
    std::fs::write(d.join("r/eval.json"), r#"{"model": "x", "results": []}"#).unwrap();
    let o = run_bounded(&d, &["compare", "--from", "r", "--out", "c"]);
    check("from without scores", &o, 2, "no linear path in `results`");

    // a run stopped before its first checkpoint is not told to resume
    std::fs::remove_file(&ck).unwrap();
    let o = run_bounded(&d, &["train", "--config", "short.toml", "--out", "r"]);
    check("no checkpoint", &o, 2, "ended before its first checkpoint");
    let o = run_bounded(&d, &["train", "--resume", "r"]);
    check("resume without checkpoint", &o, 2, "nothing to resume");
    let _ = std::fs::remove_dir_all(&d);
}
