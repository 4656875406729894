//! What users of RL tools expect, through the real binary: the mission's commands from an
//! empty directory (embedded presets and models), batch evaluation, `--set` overrides.

mod common;
use common::*;

use std::process::Output;

fn names(o: &Output) -> Vec<String> {
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    v["results"].as_array().unwrap().iter().map(|r| r["trajectory"].as_str().unwrap().to_string()).collect()
}

#[test]
fn mission_commands_work_from_an_empty_directory() {
    let d = tmp("mission");
    // no --model: the recommended policy, embedded; the same numbers as the file in models/
    let o = run_in(&d, &["eval", "--traj", "slope", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&o), ["slope_lv0", "slope_lv1", "slope_lv2"]);
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/models/td3_independent.safetensors");
    let from_file = bin().args(["eval", "--model", file, "--traj", "slope", "--format", "json"]).output().unwrap();
    let results = |o: &Output| serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["results"].clone();
    assert_eq!(results(&o), results(&from_file));
    // shipped models and presets by name, and the README's own paths
    for model in ["ddpg_independent", "models/td3_independent.safetensors", "td3_euclidean.safetensors"] {
        let o = run_in(&d, &["eval", "--model", model, "--traj", "linear_lv0"]);
        assert!(o.status.success(), "{model}: {}", stderr(&o));
    }
    // the rmse of linear_lv0 as a number, to the two decimals the table prints
    let rmse = |o: &Output| format!("{:.2}", results(o)[0]["rmse_cm"].as_f64().expect("rmse_cm"));
    let ik = ["eval", "--controller", "ik", "--traj", "linear_lv0", "--format", "json", "--config"];
    let o = run_in(&d, &[&ik[..], &["robust_lag_x2"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(rmse(&o), "0.93", "the doubled lags");
    // a file wins over a name
    std::fs::write(d.join("robust_lag_x2.toml"), "[eval]\nsettle_s = 4.0\n").unwrap();
    let o = run_in(&d, &[&ik[..], &["robust_lag_x2.toml"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(rmse(&o), "0.36", "the file's machine: the nominal one");
    // a preset by name trains (quick's keys with a tiny budget)
    let o = run_in(
        &d,
        &["train", "--config", "quick", "--set", "train.total_steps=600", "--set", "train.learning_starts=500"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(d.join("runs/quick-s0/config.toml")).unwrap();
    assert!(cfg.contains("total_steps = 600") && cfg.contains("learning_starts = 500"), "--set is recorded");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn eval_takes_several_paths_and_folders() {
    let d = tmp("batch");
    let o = run_in(&d, &["paths", "--out", "lines", "--n", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_in(&d, &["eval", "--controller", "ik", "--traj", "lines", "--traj", "linear_lv0", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&o), ["random_00", "random_01", "random_02", "linear_lv0"]);
    let o = run_in(&d, &["eval", "--controller", "ik", "--traj", "slopee"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("--traj `slopee`: no such file or folder, and not a name: did you mean `slope`? the embedded names: linear, slope, all, unseen"),
        "{err}"
    );
    assert!(err.contains("slope_lv2"), "{err}");
    // a misspelled preset or model: the nearest name and the list
    for (args, want) in [
        (
            &["train", "--config", "td3_independant"][..],
            "did you mean `td3_independent`? the embedded names: td3_independent,",
        ),
        (&["eval", "--model", "td3_independent_adaptiv"][..], "did you mean `td3_independent_adaptive`?"),
        (&["eval", "--controller", "ik", "--config", "machines/wron"][..], "did you mean `machines/worn`?"),
    ] {
        let o = run_in(&d, args);
        assert!(o.status.code() == Some(2) && stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
    std::fs::create_dir_all(d.join("none")).unwrap();
    let o = run_in(&d, &["eval", "--controller", "ik", "--traj", "none"]);
    assert!(o.status.code() == Some(2) && stderr(&o).contains("no .csv trajectory files"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn paths_writes_the_shapes_set_that_eval_names() {
    let d = tmp("shapes");
    let args = ["paths", "--out", "mix", "--shape", "mixed", "--n", "40", "--seed", "2027", "--max-speed-m-s", "0.45"];
    let o = run_in(&d, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let rmse = |o: &std::process::Output| -> Vec<f64> {
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["results"].as_array().unwrap().iter().map(|r| r["rmse_cm"].as_f64().unwrap()).collect()
    };
    let files = run_in(&d, &["eval", "--controller", "ik", "--traj", "mix", "--format", "json"]);
    let named = run_in(&d, &["eval", "--controller", "ik", "--traj", "shapes", "--format", "json"]);
    assert!(files.status.success() && named.status.success(), "{}", stderr(&files));
    assert_eq!(names(&files)[7], "random_07_sweep");
    assert_eq!(names(&named)[7], "shapes_07_sweep");
    // the same paths, up to the CSV's rounding (0.1 ms, 10 µm)
    let (a, b) = (rmse(&files), rmse(&named));
    assert_eq!(a.len(), 40);
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 0.02), "{a:?} against {b:?}");
    let o = run_in(&d, &["paths", "--out", "x", "--shape", "spiral"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("spiral"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn set_overrides_are_validated_and_limited_where_they_must_be() {
    let d = tmp("set");
    // eval: the machine may change, the policy's training settings may not
    let o = run_in(&d, &["eval", "--traj", "linear_lv0", "--set", "actuator.dead_time_s=0.3", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["results"][0]["rmse_cm"].as_f64().unwrap() > 3.0, "twice the dead time costs centimetres: {v}");
    let o = run_in(&d, &["eval", "--traj", "linear_lv0", "--set", "agent.gamma=0.5"]);
    assert!(o.status.code() == Some(2) && stderr(&o).contains("eval --set changes the machine"), "{}", stderr(&o));
    for (set, want) in [
        ("agent.gama=0.9", "--set agent.gama=0.9: unknown field `gama`"),
        ("agent.gamma=7", "--set: [agent.gamma] must be in [0, 1], got 7"),
        ("nokey", "--set nokey: expected section.key=value"),
    ] {
        let o = run_in(&d, &["train", "--config", "quick", "--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set}");
        assert!(stderr(&o).contains(want), "{set}: {}", stderr(&o));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `act` answers each observation line at once with the action `eval` would take, and names
/// a bad line.
#[test]
fn act_drives_the_policy_line_by_line() {
    use std::io::{BufRead, BufReader, Write};
    let mut child = bin()
        .args(["act", "--model", "td3_independent"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (mut input, mut output) = (child.stdin.take().unwrap(), BufReader::new(child.stdout.take().unwrap()));
    for k in 0..3 {
        let obs: Vec<f64> = (0..58).map(|i| ((i + k) as f64 * 0.37).sin() * 0.5).collect();
        writeln!(input, "{}", serde_json::to_string(&obs).unwrap()).unwrap();
        input.flush().unwrap();
        let mut line = String::new();
        output.read_line(&mut line).unwrap(); // answered before the next line is sent
        let a: Vec<f64> = serde_json::from_str(&line).unwrap();
        assert!(a.len() == 4 && a.iter().all(|x| x.abs() <= 1.0), "{line}");
    }
    writeln!(input, "[1, 2, 3]").unwrap();
    drop(input);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("stdin line 4: expected 58 finite numbers"), "{}", stderr(&o));
}

/// `rollout` replays actions in one episode: the same CSV for the same seed, another for
/// another seed, the time-out flagged, and actions past the episode's end refused.
#[test]
fn rollout_replays_actions_in_one_episode() {
    use std::io::Write;
    let rollout = |seed: &str, lines: &str| {
        let mut child = bin()
            .args(["rollout", "--config", "td3_independent", "--set", "env.episode_steps=3", "--seed", seed])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        child.stdin.take().unwrap().write_all(lines.as_bytes()).unwrap();
        child.wait_with_output().unwrap()
    };
    let actions = "[0.5, -0.2, 0.1, 0]\n[0, 0, 0, 0]\n[-1, 1, -1, 1]\n";
    let (a, b, c) = (rollout("7", actions), rollout("7", actions), rollout("8", actions));
    assert!(a.status.success(), "{}", stderr(&a));
    assert_eq!(a.stdout, b.stdout);
    assert_ne!(a.stdout, c.stdout, "the seed picks the episode");
    let text = String::from_utf8(a.stdout).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 5, "header, the reset, 3 steps");
    assert!(rows[0].starts_with("step,reward,terminated,truncated,obs_0,") && rows[0].ends_with(",obs_57"));
    assert!(rows[4].starts_with("3,") && rows[4].split(',').nth(3) == Some("1"), "truncated at the end: {}", rows[4]);
    let o = rollout("7", &(actions.to_string() + "[0, 0, 0, 0]\n"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("stdin line 4: the episode ended at step 3"), "{}", stderr(&o));
    let o = rollout("7", "[0, 0]\n");
    assert!(o.status.code() == Some(2) && stderr(&o).contains("stdin line 1: expected 4 finite numbers"));
}

/// Without a terminal a run prints a plain progress line every --log-every-s; --quiet prints
/// nothing; every run draws its own learning curve.
#[test]
fn runs_report_progress_without_a_terminal() {
    let d = tmp("monitor");
    let tiny = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny.toml")).unwrap();
    std::fs::write(d.join("t.toml"), tiny.replace("total_steps = 3000", "total_steps = 12000")).unwrap();
    let o = run_in(&d, &["train", "--config", "t.toml", "--out", "a", "--log-every-s", "0.01"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("step ")).collect();
    assert!(!lines.is_empty(), "{err}");
    assert!(lines.iter().all(|l| l.contains("/12000") && l.contains("steps/s ETA")), "{lines:?}");
    let svg = std::fs::read_to_string(d.join("a/learning_curve.svg")).unwrap();
    assert!(svg.contains("validation paths") && svg.contains("10k"), "k ticks and the three curves");
    let o = run_in(&d, &["train", "--config", "t.toml", "--out", "b", "--quiet"]);
    assert!(o.status.success() && o.stderr.is_empty() && o.stdout.is_empty(), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

/// compare --plan prints independent train commands; run anywhere and merged with
/// compare --from, they give compare's own Table I.
#[test]
fn plan_run_merge_equals_compare() {
    let d = tmp("plan");
    let tiny = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny.toml");
    let o = run_in(&d, &["compare", "--config", tiny, "--seeds", "2", "--out", "planned", "--plan"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = plan.lines().collect();
    assert_eq!(lines.len(), 6, "3 methods x 2 seeds: {plan}");
    let mut dirs = Vec::new();
    for line in &lines {
        let args: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(args[0], "excavator-rl");
        let o = run_in(&d, &args[1..]);
        assert!(o.status.success(), "{line}: {}", stderr(&o));
        dirs.push(args[args.iter().position(|a| *a == "--out").unwrap() + 1].to_string());
    }
    let mut from = vec!["compare", "--out", "merged", "--from"];
    from.extend(dirs.iter().map(|s| s.as_str()));
    let merged = run_in(&d, &from);
    assert!(merged.status.success(), "{}", stderr(&merged));
    let direct = run_in(&d, &["compare", "--config", tiny, "--seeds", "2", "--out", "direct", "--jobs", "2"]);
    assert!(direct.status.success(), "{}", stderr(&direct));
    assert_eq!(String::from_utf8_lossy(&merged.stdout), String::from_utf8_lossy(&direct.stdout));
    assert!(String::from_utf8_lossy(&merged.stdout).contains("TD3-independent"));
    let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(read("merged/compare.csv"), read("direct/compare.csv"));
    // the `best` rows are what `eval --model RUN/best.safetensors` gives
    let (run, seed) = (&dirs[0], if dirs[0].ends_with("-s0") { "0" } else { "1" });
    let o = run_in(&d, &["eval", "--model", &format!("{run}/best.safetensors"), "--traj", "all", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let csv = read("merged/compare.csv");
    let method = if run.contains("DDPG") { "DDPG" } else { "TD3-" };
    for r in j["results"].as_array().unwrap() {
        let want = format!(",best,{seed},{},{:.4},", r["trajectory"].as_str().unwrap(), r["rmse_cm"].as_f64().unwrap());
        assert!(csv.lines().any(|l| l.starts_with(method) && l.contains(&want)), "{want} in\n{csv}");
    }
    assert_eq!(String::from_utf8_lossy(&merged.stdout).matches("TD3-independent").count(), 4, "two tables");
    assert!(d.join("merged/learning_curve.svg").exists());
    // the runs of some methods only: the others say so
    let some: Vec<&str> = dirs.iter().map(|s| s.as_str()).filter(|s| !s.contains("Euclidean")).collect();
    let part = run_in(&d, &[&["compare", "--out", "part", "--from"][..], &some[..]].concat());
    assert!(part.status.success(), "{}", stderr(&part));
    let table = String::from_utf8_lossy(&part.stdout).into_owned();
    let euc: Vec<&str> = table.lines().filter(|l| l.contains("TD3-Euclidean")).collect();
    assert!(euc.len() == 4 && euc.iter().all(|l| l.contains("no runs")), "{table}");
    assert!(!table.contains("NaN"), "{table}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Completions for the usual shells and a man page, from clap's own generators.
#[test]
fn completions_and_man_page() {
    let d = tmp("help");
    for (shell, want) in
        [("bash", "_excavator__rl()"), ("zsh", "#compdef excavator-rl"), ("fish", "complete -c excavator-rl")]
    {
        let o = run_in(&d, &["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains(want) && text.contains("max-rmse-cm"), "{shell}");
    }
    let o = run_in(&d, &["man"]);
    let man = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && man.contains(".TH excavator-rl 1") && man.contains("compare"), "{man}");
    // every page the top page's SEE ALSO names exists (it listed pages never written)
    let o = run_in(&d, &["man", "--dir", "man1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let listed: Vec<&str> = man.split("excavator\\-rl\\-").skip(1).filter_map(|s| s.split('(').next()).collect();
    assert!(listed.len() >= 10, "{man}");
    for sub in listed {
        let page = std::fs::read_to_string(d.join("man1").join(format!("excavator-rl-{sub}.1")));
        assert!(page.is_ok_and(|p| p.contains(".TH excavator-rl-")), "excavator-rl-{sub}.1");
    }
    let o = run_in(&d, &["eval", "--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("Examples:"));
}

/// eval --out --log-obs logs each step's observation and the action taken; fed back through
/// `act`, the observations give the logged actions bit for bit: the recommended policy's, and
/// the adaptive residual's (its correction added to the observation's `reference_action`).
#[test]
fn logged_observations_replay_through_act() {
    use std::io::Write;
    let d = tmp("obslog");
    for (model, inputs) in [("td3_independent", 58), ("td3_independent_adaptive", 82)] {
        let o = run_in(&d, &["eval", "--model", model, "--traj", "linear_lv0", "--out", model, "--log-obs"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = std::fs::read_to_string(d.join(format!("{model}/linear_lv0.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (a0, o0) = (column("action_0"), column("obs_0"));
        assert_eq!(header.len() - o0, inputs, "{model}'s inputs");
        let rows: Vec<Vec<&str>> = lines.take(50).map(|l| l.split(',').collect()).collect();
        let mut child = bin()
            .args(["act", "--model", model])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut input = child.stdin.take().unwrap();
        for r in &rows {
            writeln!(input, "[{}]", r[o0..].join(",")).unwrap();
        }
        drop(input);
        let out = child.wait_with_output().unwrap();
        let actions: Vec<Vec<f32>> =
            String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(actions.len(), rows.len());
        for (r, a) in rows.iter().zip(&actions) {
            let logged: Vec<f32> = r[a0..a0 + 4].iter().map(|v| v.parse().unwrap()).collect();
            assert_eq!(&logged, a, "{model}");
        }
    }
}

/// The binary run with `input` (and a newline) on its stdin, its output collected.
fn with_stdin(args: &[&str], input: &str) -> Output {
    use std::io::Write;
    let mut child = bin()
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    // the child may stop reading first (the path ended): a closed pipe is not a failure here
    let _ = writeln!(stdin, "{input}");
    drop(stdin);
    child.wait_with_output().unwrap()
}

/// `act --traj` closes the loop from readings alone: fed the joint angles `eval` logged (the
/// rest pose first, then each step's), it answers the valve commands eval sent, bit for bit,
/// for the whole path and no more; with the tip read too; with the speeds from the readings
/// (`env.speeds = "readings"`, one computation in both), the adaptive residual's reference
/// included, and the IK reference alone; a model trained on the lag state is refused.
#[test]
fn act_from_readings_closes_the_loop_as_eval_does() {
    let d = tmp("actread");
    // on a machine with a dead time, the first step's angles are the rest pose's
    let m = "machines/nominal";
    let nominal = format!("{}/configs/machines/nominal.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::write(d.join("ik_read.toml"), format!("base = {nominal:?}\n[env]\nspeeds = \"readings\"\n")).unwrap();
    let policy = |model: &'static str| (vec!["--model", model], vec!["--model", model]);
    let ik = (vec!["--controller", "ik", "--config", "ik_read.toml"], vec!["--controller", "ik"]);
    for ((who, act), tip) in [
        (policy("td3_independent_17"), false),
        (policy("td3_independent_17"), true),
        (policy("td3_independent"), false),
        (policy("td3_independent_adaptive"), false),
        (ik, false),
    ] {
        let name = act.join("_").replace("--", "");
        let mut eval = vec!["eval", "--traj", "slope_lv1", "--controller-machine", m];
        eval.extend(&who);
        if !who.contains(&"--config") {
            eval.extend(["--config", m]);
        }
        let dir = format!("ev_{name}_{tip}");
        let o = run_in(&d, &[&eval[..], &["--out", &dir]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        let text = std::fs::read_to_string(d.join(format!("{dir}/slope_lv1.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let rows: Vec<Vec<f64>> =
            lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
        let reading = |r: &[f64], t: f64| {
            let mut v = vec![t];
            v.extend(["q_swing_rad", "q_boom_rad", "q_arm_rad", "q_bucket_rad"].map(|c| r[col(c)]));
            if tip {
                v.extend(["tip_x_m", "tip_y_m", "tip_z_m"].map(|c| r[col(c)]));
            }
            serde_json::to_string(&v).unwrap()
        };
        // the rest before the first command: the first row's angles (the dead time holds them)
        let dt = rows[1][col("t_s")] - rows[0][col("t_s")];
        let mut input = vec![reading(&rows[0], rows[0][col("t_s")] - dt)];
        input.extend(rows.iter().map(|r| reading(r, r[col("t_s")])));
        input.push(input.last().unwrap().clone()); // one more than the path takes
        let args = [&["act", "--traj", "slope_lv1", "--machine", m][..], &act].concat();
        let out = with_stdin(&args, &input.join("\n"));
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let u: Vec<[f64; 4]> =
            String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(u.len(), rows.len(), "{name}: one command per step of the path");
        for (k, (r, u)) in rows.iter().zip(&u).enumerate() {
            let sent = ["u_swing", "u_boom", "u_arm", "u_bucket"].map(|c| r[col(c)]);
            assert_eq!(sent.map(f64::to_bits), u.map(f64::to_bits), "{name}, step {k}");
        }
    }
    // a run on the lag state (the shipped ones read their speeds)
    let o = run_in(
        &d,
        &[
            "train",
            "--config",
            "quick",
            "--set",
            "env.speeds=\"state\"",
            "--set",
            "train.total_steps=600",
            "--set",
            "train.learning_starts=500",
            "--out",
            "state",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bin()
        .current_dir(&d)
        .args(["act", "--model", "state/final.safetensors", "--traj", "slope_lv1"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("env.speeds = \"state\""), "{}", stderr(&o));
    // the IK reference reads the machine: no observations in, no model beside it
    for args in
        [&["act", "--controller", "ik"][..], &["act", "--controller", "ik", "--model", "x", "--traj", "slope_lv1"]]
    {
        let o = bin().args(args).stdin(std::process::Stdio::null()).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
    // a reading four periods after the first: a missed period is an error naming its line
    let o = with_stdin(
        &["act", "--model", "td3_independent_17", "--traj", "slope_lv1"],
        "[0, 0, 0.3, -1.7, 0.1]\n[0.2, 0, 0.3, -1.7, 0.1]",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("stdin line 2") && stderr(&o).contains("4.00 control periods"), "{}", stderr(&o));
    // angles in degrees are no reading of this machine
    let o = with_stdin(&["act", "--model", "td3_independent_17", "--traj", "slope_lv1"], "[0, 0, 17.2, -97.4, 5.7]");
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("stdin line 1: boom at 17.2 rad") && stderr(&o).contains("in degrees?"),
        "{}",
        stderr(&o)
    );
}

/// The README runs one binary one way (installed: `excavator-rl`, never
/// `./target/release/...`), and states the recommended training's time as `train --help`
/// does.
#[test]
fn readme_runs_the_installed_binary_and_agrees_with_help_on_the_time() {
    let readme = include_str!("../README.md");
    assert!(readme.contains("cargo install --locked --path ."), "the documented install");
    assert!(!readme.contains("./target/release/excavator-rl"), "one way to run the binary");
    let help = bin().args(["train", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout).into_owned();
    let line = help.lines().find(|l| l.contains("the recommended setting")).expect("help's recommended example");
    let time = line.split('(').nth(1).and_then(|t| t.split(" on ").next()).expect("a time in parentheses");
    assert!(readme.contains(&format!("excavator-rl train --config td3_independent    # {time} on")), "{time}");
}
