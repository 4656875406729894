//! The real-machine workflow through the binary: excite a simulated machine, identify it
//! from the log, and run the model-based reference designed on the identified file.

mod common;
use common::*;

fn rmse_mean(json: &[u8]) -> f64 {
    let v: serde_json::Value = serde_json::from_slice(json).unwrap();
    let r = v["results"].as_array().unwrap();
    r.iter().map(|t| t["rmse_cm"].as_f64().unwrap()).sum::<f64>() / r.len() as f64
}

/// On a machine with twice the dead time and lags, 10 % longer links and 20 % slower joints,
/// read through noisy sensors, IK designed on the identified file is within 1.3x of IK
/// designed on the true machine, and the file's keys are close to the truth.
#[test]
fn excite_identify_then_ik_on_the_identified_machine() {
    let dir = tmp("identify");
    let plant = dir.join("plant.toml");
    let combined =
        std::fs::read_to_string(format!("{}/configs/robust_combined.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    std::fs::write(&plant, combined + "\n[sensor]\njoint_noise_rad = 0.001\ntip_noise_m = 0.01\n").unwrap();
    let (log, machine) = (dir.join("log.csv"), dir.join("machine.toml"));
    let p = plant.to_str().unwrap();
    let o = run(&["excite", "--config", p, "--out", log.to_str().unwrap(), "--seed", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["identify", "--log", log.to_str().unwrap(), "--out", machine.to_str().unwrap(), "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((report["dead_time_s"].as_f64().unwrap() - 0.3).abs() <= 0.05, "{report}");
    let file: toml::Table = toml::from_str(&std::fs::read_to_string(&machine).unwrap()).unwrap();
    let arm = file["excavator"]["arm_m"].as_float().unwrap();
    assert!((arm - 3.19).abs() < 0.01, "arm_m {arm}");
    let eval = |extra: &[&str]| {
        let mut args = vec!["eval", "--controller", "ik", "--config", p, "--traj", "linear", "--format", "json"];
        args.extend(extra);
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        rmse_mean(&o.stdout)
    };
    let (truth, identified) = (eval(&[]), eval(&["--controller-machine", machine.to_str().unwrap()]));
    assert!(identified <= 1.3 * truth, "IK on the identified machine {identified} cm, on the true one {truth} cm");
}

/// A log without motion on a joint, or a malformed one, is refused with exit 2 naming it.
#[test]
fn bad_logs_are_refused() {
    let dir = tmp("identify-bad");
    let log = dir.join("log.csv");
    let mut text = String::from("t_s,u_swing,u_boom,u_arm,u_bucket,q_swing_rad,q_boom_rad,q_arm_rad,q_bucket_rad\n");
    for r in 0..1000 {
        let t = r as f64 * 0.05;
        let u = (t * 0.9).sin() * 0.6;
        text += &format!("{t},{u},{u},0,{u},{},{},-1.6,{}\n", (t * 0.9).cos(), 0.3 * (t * 0.9).cos(), (t * 0.9).cos());
    }
    std::fs::write(&log, &text).unwrap();
    let out = dir.join("m.toml");
    let o = run(&["identify", "--log", log.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("log.csv: arm: the joint moves 0.000 rad"), "{}", stderr(&o));
    assert!(!out.exists());
    std::fs::write(&log, text.replace("-1.6", "nan")).unwrap();
    let o = run(&["identify", "--log", log.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("line 2: column q_arm_rad: `nan` is not finite"), "{}", stderr(&o));
}

/// `train --init`: from a run directory (its checkpoint) or a shipped model; the new run's
/// config.toml records it; an observation that differs is refused naming it.
#[test]
fn warm_start_from_a_run_or_a_model() {
    let dir = tmp("init");
    let short = ["--set", "train.total_steps=600", "--set", "train.learning_starts=500", "--quiet"];
    let train = |extra: &[&str]| run_in(&dir, &[&["train", "--config", "quick"][..], &short[..], extra].concat());
    let o = train(&["--out", "a"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // the second takes td3_independent's action_scale: its actor's outputs then mean the same
    let quick_scale = "env.action_scale=[0.15, 0.3, 0.5, 0.3]";
    let shipped_scale = "env.action_scale=[0.25, 0.3, 0.5, 0.3]";
    for (init, out, scale) in [("a", "b", quick_scale), ("td3_independent", "c", shipped_scale)] {
        let o = train(&[
            "--out",
            out,
            "--init",
            init,
            "--set",
            "train.warmup=\"policy\"",
            "--set",
            "train.actor_hold_steps=50",
            "--set",
            scale,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let cfg = std::fs::read_to_string(dir.join(out).join("config.toml")).unwrap();
        assert!(cfg.starts_with(&format!("# warm start (train --init): {init}\n")), "{cfg}");
    }
    let o = train(&["--out", "d", "--init", "td3_independent", "--set", "env.obs.past_commands=2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--init td3_independent: its [env.obs] differs"), "{}", stderr(&o));
    assert!(!dir.join("d").exists(), "a refused warm start claims no run directory");
    let o = train(&["--out", "d", "--init", "td3_independent", "--set", "env.action_scale=[0.5, 1, 1, 1]"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--init td3_independent: its env.action_scale differs"), "{}", stderr(&o));
    let o = train(&["--out", "e", "--init", "no_such_dir_or_model"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!dir.join("e").exists());
    // networks that do not fit: refused before --force replaces the run already there
    let o = train(&["--out", "b", "--force", "--init", "a", "--set", "agent.actor_hidden=[16]"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--init a: its actor is"), "{}", stderr(&o));
    assert!(dir.join("b/final.safetensors").exists(), "the run in b is kept");
}

fn fits(json: &[u8]) -> Vec<(String, f64)> {
    let v: serde_json::Value = serde_json::from_slice(json).unwrap();
    let joints = v["joints"].as_array().unwrap().iter();
    joints.map(|j| (j["joint"].as_str().unwrap().to_string(), j["fit_percent"].as_f64().unwrap())).collect()
}

/// `replay` scores a model on a log: the machine that wrote it explains it (fit 100 %); on a
/// machine beyond the first-order class identify writes the hydraulic class from two
/// excitations (seeds 0 and 2), which explains a third, another excitation (seed 1), where the
/// first-order one does not; logs at 100 Hz are resampled and give the same class; logs
/// without the swing columns (four excitations: the swing's unseen draw on the pump costs two
/// of them the boom and arm's fit, 79 %) are scored on their three joints.
#[test]
fn replay_scores_the_model_on_a_log() {
    let dir = tmp("replay");
    let (log, m, free) = (dir.join("log.csv"), dir.join("m.toml"), dir.join("free.csv"));
    let (l, mp) = (log.to_str().unwrap(), m.to_str().unwrap());
    let o = run(&["excite", "--config", "machines/logged_like", "--out", l]);
    assert!(o.status.success(), "{}", stderr(&o));
    let replay = |machine: &str, log: &str| {
        let o =
            run(&["replay", "--machine", machine, "--log", log, "--format", "json", "--out", free.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        fits(&o.stdout)
    };
    let truth = replay("machines/logged_like", l);
    assert_eq!(truth.len(), 4);
    assert!(truth.iter().all(|(_, f)| *f > 99.99), "{truth:?}");
    let header = std::fs::read_to_string(&free).unwrap().lines().next().unwrap().to_string();
    assert!(header.starts_with("t_s,q_swing_rad,q_swing_model_rad,q_boom_rad"), "{header}");
    let excite = |seed: &str, dt: &str, name: &str| {
        let out = dir.join(name);
        let dt = format!("env.control_dt_s={dt}");
        let o = run(&[
            "excite",
            "--config",
            "machines/logged_like",
            "--seed",
            seed,
            "--set",
            &dt,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let (second, other) = (excite("1", "0.05", "log1.csv"), excite("2", "0.05", "log2.csv"));
    let identify = |logs: [&str; 2]| {
        let o = run(&["identify", "--log", logs[0], "--log", logs[1], "--out", mp, "--format", "json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["class"], "hydraulic", "{v}");
        let held_out = v["classes"][0]["held_out"].as_array().unwrap().iter();
        let first_order: Vec<f64> = held_out.filter_map(|j| j["fit_percent"].as_f64()).collect();
        assert!(first_order.iter().any(|f| *f < 50.0), "{first_order:?}");
        (v, replay(mp, second.to_str().unwrap()))
    };
    let (_, hydraulic) = identify([l, other.to_str().unwrap()]);
    assert!(hydraulic.iter().all(|(_, f)| *f > 80.0), "{hydraulic:?}");
    // where each valve's motion starts, between two knots of the grid, within 0.015 of |u|
    let table = |text: &str| -> toml::Table { toml::from_str(text).unwrap() };
    let (file, truth) =
        (table(&std::fs::read_to_string(&m).unwrap()), table(include_str!("../configs/machines/logged_like.toml")));
    for j in ["boom", "arm", "bucket"] {
        for dir in ["pos", "neg"] {
            let start = |t: &toml::Table| t["actuator"]["valve_table"][j][dir][0][0].as_float().unwrap();
            let (got, want) = (start(&file), start(&truth));
            assert!((got - want).abs() <= 0.015, "{j} {dir}: motion from {got} against {want}");
        }
    }
    let fast = [excite("0", "0.01", "fast0.csv"), excite("2", "0.01", "fast2.csv")];
    let (v, hydraulic) = identify(fast.each_ref().map(|f| f.to_str().unwrap()));
    assert_eq!(v["control_dt_s"], 0.05, "{v}");
    assert!(hydraulic.iter().all(|(_, f)| *f > 80.0), "{hydraulic:?}");
    // the same logs without the swing columns, identified with the swing of a base machine
    let (no_swing, second_no_swing) = (without_swing(&log, &dir), without_swing(&second, &dir));
    let more = [excite("3", "0.05", "log3.csv"), excite("4", "0.05", "log4.csv")];
    let fit_no_swing = [&log, &other, &more[0], &more[1]].map(|l| without_swing(l, &dir));
    let three = replay("machines/logged_like", no_swing.to_str().unwrap());
    assert_eq!(three.iter().map(|(j, _)| j.as_str()).collect::<Vec<_>>(), ["boom", "arm", "bucket"]);
    let base = dir.join("base.toml");
    std::fs::write(&base, "[excavator]\nswing_speed_rad_s = 0.9\n").unwrap();
    let mut args = vec!["identify", "--out", mp, "--base", base.to_str().unwrap()];
    args.extend(fit_no_swing.iter().flat_map(|l| ["--log", l.to_str().unwrap()]));
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(report.contains("swing: not in the log") && report.contains("base.toml"), "{report}");
    let file: toml::Table = toml::from_str(&std::fs::read_to_string(&m).unwrap()).unwrap();
    assert_eq!(file["excavator"]["swing_speed_rad_s"].as_float(), Some(0.9), "{file}");
    let hydraulic = replay(mp, second_no_swing.to_str().unwrap());
    assert!(hydraulic.iter().all(|(_, f)| *f > 80.0), "{hydraulic:?}");
}

/// A log in several files (a folder of them, or `--log` repeated) is one log of their
/// segments; files with other joints are refused naming both.
#[test]
fn many_small_files_are_one_log() {
    let dir = tmp("many-logs");
    let log = dir.join("log.csv");
    let o = run(&["excite", "--config", "robust_combined", "--out", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows: Vec<&str> = lines.collect();
    let parts = dir.join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    for (k, chunk) in rows.chunks(rows.len() / 8 + 1).enumerate() {
        std::fs::write(parts.join(format!("part{k}.csv")), format!("{header}\n{}\n", chunk.join("\n"))).unwrap();
    }
    let m = dir.join("m.toml");
    let o = run(&["identify", "--log", parts.to_str().unwrap(), "--out", m.to_str().unwrap(), "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["segments"], 8, "{v}");
    assert!((v["dead_time_s"].as_f64().unwrap() - 0.3).abs() <= 0.05, "{v}");
    let cut = without_swing(&parts.join("part1.csv"), &dir);
    let p0 = parts.join("part0.csv");
    let o =
        run(&["identify", "--log", p0.to_str().unwrap(), "--log", cut.to_str().unwrap(), "--out", m.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("are not those of") && stderr(&o).contains("part0.csv"), "{}", stderr(&o));
}

/// `log` without its swing columns, beside it in `dir`.
fn without_swing(log: &std::path::Path, dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(log).unwrap();
    let h: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..h.len()).filter(|&i| !h[i].contains("swing")).collect();
    let cut: String = text
        .lines()
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",") + "\n"
        })
        .collect();
    let out = dir.join(format!("no_swing_{}", log.file_name().unwrap().to_string_lossy()));
    std::fs::write(&out, cut).unwrap();
    out
}

/// An output that is an input, a device, a FIFO or a read-only file is refused with exit 2
/// before any work, and left as it was.
#[test]
fn outputs_never_replace_inputs_or_foreign_files() {
    let dir = tmp("outputs");
    let log = dir.join("log.csv");
    let l = log.to_str().unwrap();
    assert!(run(&["excite", "--config", "quick", "--out", l]).status.success());
    let before = std::fs::read(&log).unwrap();
    let refused = |args: &[&str], why: &str| {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{args:?}: {}", stderr(&o));
    };
    refused(&["identify", "--log", l, "--out", l], "is the input");
    refused(&["replay", "--machine", "quick", "--log", l, "--out", l], "is the input");
    let cfg = dir.join("m.toml");
    std::fs::write(&cfg, "[actuator]\nlag_s = 0.2\n").unwrap();
    let c = cfg.to_str().unwrap();
    refused(&["excite", "--config", c, "--out", c], "is the input");
    refused(&["identify", "--log", l, "--out", "/dev/null"], "not a regular file");
    let ro = dir.join("ro.toml");
    std::fs::write(&ro, "x").unwrap();
    let mut perm = std::fs::metadata(&ro).unwrap().permissions();
    perm.set_readonly(true);
    std::fs::set_permissions(&ro, perm).unwrap();
    refused(&["identify", "--log", l, "--out", ro.to_str().unwrap()], "read-only");
    assert_eq!(std::fs::read(&log).unwrap(), before);
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), "[actuator]\nlag_s = 0.2\n");
}

/// A controller driving the machine gives a log too: `eval --out`'s steps through
/// scripts/eval_to_log.sh replay on the machine that drove them at 100 % (without the rest
/// row the script adds the first command is lost: the nominal machine's boom replayed its own
/// `linear_lv0` at 48.9 %), and on a wrong machine below it.
#[test]
fn closed_loop_logs_from_eval_replay() {
    let dir = tmp("closed_loop");
    let o = run_in(
        &dir,
        &["eval", "--controller", "ik", "--config", "machines/worn", "--traj", "slope_lv1", "--out", "ev"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/eval_to_log.sh");
    let o = std::process::Command::new("bash").arg(script).arg(dir.join("ev/slope_lv1.csv")).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(dir.join("cl.csv"), &o.stdout).unwrap();
    let replay = |machine: &str| {
        let o = run_in(&dir, &["replay", "--machine", machine, "--log", "cl.csv", "--format", "json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        fits(&o.stdout)
    };
    assert!(replay("machines/worn").iter().all(|(_, f)| *f > 99.99), "{:?}", replay("machines/worn"));
    assert!(replay("machines/nominal").iter().any(|(_, f)| *f < 95.0), "the nominal machine is not worn's");
}

/// `identify --learned` writes the networks beside the machine file and names them in it;
/// the file works from another directory as a plant (`replay`, `eval`), and a damaged or
/// missing network file is refused with exit 2 naming it.
#[test]
fn learned_actuator_model_beside_the_machine_file() {
    let dir = tmp("learned");
    let logs: Vec<String> = ["0", "2", "1"]
        .iter()
        .map(|seed| {
            let out = dir.join(format!("log{seed}.csv"));
            let o =
                run(&["excite", "--config", "machines/logged_like", "--seed", seed, "--out", out.to_str().unwrap()]);
            assert!(o.status.success(), "{}", stderr(&o));
            out.to_str().unwrap().to_string()
        })
        .collect();
    let m = dir.join("sub/m.toml");
    std::fs::create_dir_all(m.parent().unwrap()).unwrap();
    let mp = m.to_str().unwrap();
    let o = run(&["identify", "--log", &logs[0], "--log", &logs[1], "--out", mp, "--learned", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["class"], "learned", "{v}");
    let classes: Vec<&str> = v["classes"].as_array().unwrap().iter().map(|c| c["class"].as_str().unwrap()).collect();
    assert_eq!(classes, ["first-order", "hydraulic", "learned"]);
    let text = std::fs::read_to_string(&m).unwrap();
    assert!(text.contains("learned = \"m.learned.safetensors\""), "{text}");
    let nets = dir.join("sub/m.learned.safetensors");
    assert!(nets.exists());
    // from another directory: the networks are found beside the file that names them
    let o = run_in(&dir, &["replay", "--machine", "sub/m.toml", "--log", &logs[2], "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let held = fits(&o.stdout);
    assert!(held.iter().all(|(_, f)| *f > 85.0), "{held:?}");
    let o = run(&["eval", "--controller", "ik", "--config", mp, "--traj", "linear", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(rmse_mean(&o.stdout) < 2.0, "{}", String::from_utf8_lossy(&o.stdout));
    // damaged, then missing
    let mut bytes = std::fs::read(&nets).unwrap();
    let at = bytes.len() - 5;
    bytes[at] ^= 0x10;
    std::fs::write(&nets, &bytes).unwrap();
    for _ in 0..2 {
        let o = run(&["replay", "--machine", mp, "--log", &logs[2]]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("m.toml") && e.contains("actuator.learned") && e.contains("m.learned.safetensors"), "{e}");
        std::fs::remove_file(&nets).unwrap_or(());
    }
}
