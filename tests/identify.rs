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
    for (init, out) in [("a", "b"), ("td3_independent", "c")] {
        let o = train(&[
            "--out",
            out,
            "--init",
            init,
            "--set",
            "train.warmup=\"policy\"",
            "--set",
            "train.actor_hold_steps=50",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let cfg = std::fs::read_to_string(dir.join(out).join("config.toml")).unwrap();
        assert!(cfg.starts_with(&format!("# warm start (train --init): {init}\n")), "{cfg}");
    }
    let o = train(&["--out", "d", "--init", "td3_independent", "--set", "env.obs.past_commands=2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--init td3_independent: its [env.obs] differs"), "{}", stderr(&o));
    assert!(!dir.join("d").exists(), "a refused warm start claims no run directory");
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

/// `replay` scores a model on a log: the machine that wrote it explains it (fit 100 %), the
/// first-order file identified from it explains less on a machine beyond that class; a log
/// without the swing columns is scored on its three joints.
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
    let o = run(&["identify", "--log", l, "--out", mp]);
    assert!(o.status.success(), "{}", stderr(&o));
    let first_order = replay(mp, l);
    assert!(first_order.iter().skip(1).any(|(_, f)| *f < 95.0), "{first_order:?}");
    // the same log without the swing columns
    let text = std::fs::read_to_string(&log).unwrap();
    let keep: Vec<usize> = {
        let h: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        (0..h.len()).filter(|&i| !h[i].contains("swing")).collect()
    };
    let cut: String = text
        .lines()
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",") + "\n"
        })
        .collect();
    let no_swing = dir.join("no_swing.csv");
    std::fs::write(&no_swing, cut).unwrap();
    let three = replay("machines/logged_like", no_swing.to_str().unwrap());
    assert_eq!(three.iter().map(|(j, _)| j.as_str()).collect::<Vec<_>>(), ["boom", "arm", "bucket"]);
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
