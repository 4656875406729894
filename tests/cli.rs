//! Integration tests that run the real binary.

mod common;
use common::*;

use std::path::Path;
use std::process::Output;

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

fn results(v: &serde_json::Value) -> Vec<(String, f64, f64, f64, u64)> {
    v["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["trajectory"].as_str().unwrap().to_string(),
                r["rmse_cm"].as_f64().unwrap(),
                r["max_err_cm"].as_f64().unwrap(),
                r["mean_err_cm"].as_f64().unwrap(),
                r["steps"].as_u64().unwrap(),
            )
        })
        .collect()
}

fn train_tiny(out: &Path, seed: &str) -> Output {
    run(&["train", "--config", &data("tiny.toml"), "--seed", seed, "--out", out.to_str().unwrap()])
}

#[test]
fn ik_reference_json_and_thresholds() {
    let o = run(&["eval", "--controller", "ik", "--traj", "linear", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = results(&json(&o));
    assert_eq!(
        r.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(),
        ["linear_lv0", "linear_lv1", "linear_lv2", "linear_lv3"]
    );
    assert!(r.iter().all(|x| x.1 < 1.0 && x.2 < 4.0 && x.3 <= x.1 && x.4 > 200), "{r:?}");
    // exit 1 names the trajectory that failed
    let o = run(&["eval", "--controller", "ik", "--traj", "slope_lv1", "--max-rmse-cm", "0.01"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("slope_lv1: rmse"), "{}", stderr(&o));
    let o = run(&["eval", "--controller", "ik", "--traj", "slope_lv1", "--max-rmse-cm", "5", "--max-err-cm", "10"]);
    assert_eq!(o.status.code(), Some(0));
    let o = run(&["eval", "--controller", "ik", "--model", "m.safetensors"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("either --model FILE or --controller ik"));
}

/// The IK reference designed on the nominal machine (`--controller-machine`) and run on
/// another: on the nominal plant it is the reference itself; with links +10 % its joint-space
/// plan misses the tip by tens of cm, where the reference handed the truth does not.
#[test]
fn ik_designed_on_another_machine() {
    let rmse = |args: &[&str]| {
        let mut a = vec!["eval", "--controller", "ik", "--traj", "linear_lv1", "--format", "json"];
        a.extend_from_slice(args);
        let o = run(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        results(&json(&o))[0].1
    };
    let nominal = ["--controller-machine", "machines/nominal"];
    assert_eq!(rmse(&nominal), rmse(&[]), "the nominal model on the nominal plant is the reference");
    let longer = ["--config", "robust_links_plus10"];
    let (truth, wrong) = (rmse(&longer), rmse(&[&nominal[..], &longer[..]].concat()));
    assert!(truth < 1.0 && wrong > 20.0, "true model {truth} cm, nominal model {wrong} cm");
    // the same model held in the config (`controller_machine`), as a training run saves it
    let d = tmp("controller_machine");
    let cfg = d.join("plant.toml");
    std::fs::write(&cfg, "base = \"robust_links_plus10\"\ncontroller_machine = \"machines/nominal\"\n").unwrap();
    assert_eq!(rmse(&["--config", cfg.to_str().unwrap()]), wrong, "the config's controller machine");
    // a policy assuming the machine it was trained on is the policy as it is; assuming the
    // longer machine on it, its IK view and action map follow the truth
    let policy = |args: &[&str]| {
        let o = run(&[&["eval", "--traj", "linear_lv1", "--format", "json"][..], args].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        results(&json(&o))[0].1
    };
    assert_eq!(policy(&nominal), policy(&[]));
    let assumed = policy(&[&longer[..], &["--controller-machine", "robust_links_plus10"][..]].concat());
    assert!(assumed < policy(&longer), "assuming the true links {assumed} cm");
}

/// A residual model on another machine without `--controller-machine` keeps the reference
/// of the machine it was trained on (19.7 cm on `machines/worn` where 0.73 was to be had):
/// it says so on stderr each time; on its own machine, or given the file, it does not.
#[test]
fn a_residual_on_another_machine_says_what_it_assumes() {
    let eval = |args: &[&str]| {
        let o = run(&[&["eval", "--model", "td3_independent_adaptive", "--traj", "linear_lv0"][..], args].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let said = "is a residual on a reference that assumes the machine it was trained on";
    assert!(eval(&["--config", "machines/worn"]).contains(said));
    assert!(!eval(&[]).contains(said));
    assert!(!eval(&["--config", "machines/worn", "--controller-machine", "machines/worn"]).contains(said));
    // a plain policy is not a model of the machine: nothing to say
    let o = run(&["eval", "--traj", "linear_lv0", "--config", "machines/worn"]);
    assert!(o.status.success() && !stderr(&o).contains(said));
}

/// Sensors on the eval plant: the IK reference handed the truth knows their delay and
/// predicts over it (its speed reading is late too, hence not exactly); designed without it, and the policy, fall behind; tip noise costs the
/// policy (it reads the tip) and not the IK (it reads only joints).
#[test]
fn eval_through_late_and_noisy_sensors() {
    let rmse = |args: &[&str]| {
        let mut a = vec!["eval", "--traj", "linear_lv1", "--format", "json"];
        a.extend_from_slice(args);
        let o = run(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        results(&json(&o))[0].1
    };
    let (ik, late, noisy) =
        (["--controller", "ik"], ["--set", "sensor.delay_s=0.1"], ["--set", "sensor.tip_noise_m=0.02"]);
    let ik_true = rmse(&ik);
    let ik_late = rmse(&[&ik[..], &late[..]].concat());
    assert!(
        (ik_late - ik_true).abs() < 0.02 * ik_true,
        "a known delay is predicted over: {ik_late} against {ik_true} cm"
    );
    let ik_nominal = rmse(&[&ik[..], &late[..], &["--controller-machine", "machines/nominal"]].concat());
    assert!(ik_nominal > 4.0 * ik_true, "unknown delay: {ik_nominal} against {ik_true} cm");
    assert_eq!(rmse(&[&ik[..], &noisy[..]].concat()), ik_true, "the IK never reads the tip");
    let policy = rmse(&[]);
    let (p_late, p_noisy) = (rmse(&late), rmse(&noisy));
    assert!(p_late > 2.0 * policy && p_noisy > 1.5 * policy, "{policy} cm; late {p_late}, noisy {p_noisy}");
    assert_eq!(rmse(&noisy), p_noisy, "the noise is seeded");
    let o = run(&["eval", "--set", "sensor.delay_s=11"]);
    assert!(
        o.status.code() == Some(2) && stderr(&o).contains("[sensor.delay_s] must be at most 10 s"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_input_exits_2_naming_file_and_place() {
    let d = tmp("bad");
    let cfg = d.join("bad.toml");
    std::fs::write(&cfg, "[actuator]\ndead_time_s = -1\n").unwrap();
    let o = run(&["train", "--config", cfg.to_str().unwrap(), "--out", d.join("r").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.toml: [actuator.dead_time_s] must be >= 0"), "{}", stderr(&o));
    std::fs::write(&cfg, "[agent]\nbatchsize = 3\n").unwrap();
    let o = run(&["train", "--config", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.toml") && stderr(&o).contains("unknown field `batchsize`"), "{}", stderr(&o));
    let o = run(&["train", "--config", "/nonexistent/x.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/x.toml: cannot read"));
    let csv = d.join("path.csv");
    std::fs::write(&csv, "t,x,y,z\n0,6,0,0\n0.5,6,0,oops\n").unwrap();
    let o = run(&["eval", "--controller", "ik", "--traj", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("path.csv: line 3: column z: `oops` is not a number"), "{}", stderr(&o));
    std::fs::write(&csv, "t,x,y,z\n0,6,0,0\n1,20,0,0\n").unwrap();
    let o = run(&["eval", "--controller", "ik", "--traj", csv.to_str().unwrap()]);
    assert!(stderr(&o).contains("line 3: point (20, 0, 0) m is unreachable"), "{}", stderr(&o));
    let o = run(&["eval", "--model", "/nonexistent/m.safetensors"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/m.safetensors: cannot read"));
    let junk = d.join("junk.safetensors");
    std::fs::write(&junk, b"this is not a model").unwrap();
    let o = run(&["eval", "--model", junk.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("junk.safetensors: not a valid safetensors file"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"));
}

/// Train on the tiny config; check the run directory; the model written by train gives the
/// same numbers in eval; user CSV trajectory; determinism across runs.
#[test]
fn train_then_eval_round_trip_and_determinism() {
    let d = tmp("train");
    let run_a = d.join("a");
    let o = train_tiny(&run_a, "5");
    assert!(o.status.success(), "{}", stderr(&o));
    for f in
        ["config.toml", "progress.csv", "checkpoint.safetensors", "best.safetensors", "final.safetensors", "eval.json"]
    {
        assert!(run_a.join(f).is_file(), "{f} missing");
    }
    let prog = std::fs::read_to_string(run_a.join("progress.csv")).unwrap();
    let mut lines = prog.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with(
        "step,episode,return,r_swg,r_bmarm,r_bkt,r_act,d_tip_m,critic_loss,actor_loss,eval_linear_rmse_cm"
    ));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6, "3000 steps of 500-step episodes");
    assert!(rows.last().unwrap().starts_with("3000,5,"));
    // the resolved config is complete and loads again
    let resolved = std::fs::read_to_string(run_a.join("config.toml")).unwrap();
    assert!(resolved.contains("seed = 5") && resolved.contains("[excavator]") && resolved.contains("boom_m = 5.7"));
    // eval of final.safetensors reproduces eval.json
    let model = run_a.join("final.safetensors");
    let o = run(&["eval", "--model", model.to_str().unwrap(), "--traj", "all", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_a.join("eval.json")).unwrap()).unwrap();
    assert_eq!(results(&json(&o)), results(&written));
    assert_eq!(results(&written).len(), 7);
    // a user CSV and --out with per-step CSV and plots
    let csv = d.join("mine.csv");
    std::fs::write(&csv, "# my path\nt,x,y,z\n0,6.0,1.0,0.0\n5,5.0,-0.5,0.3\n").unwrap();
    let plots = d.join("plots");
    let o = run(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--traj",
        csv.to_str().unwrap(),
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("mine"));
    for f in ["mine.csv", "mine_top.svg", "mine_side.svg", "mine_error.svg"] {
        assert!(plots.join(f).is_file(), "{f}");
    }
    let per_step = std::fs::read_to_string(plots.join("mine.csv")).unwrap();
    assert!(per_step.starts_with("t_s,target_x_m,target_y_m,target_z_m,tip_x_m"));
    // same seed: identical model bytes; other seed: different
    let run_b = d.join("b");
    assert!(train_tiny(&run_b, "5").status.success());
    let bytes = |p: &Path| std::fs::read(p).unwrap();
    assert!(bytes(&model) == bytes(&run_b.join("final.safetensors")), "same seed, different model file");
    assert!(bytes(&run_a.join("best.safetensors")) == bytes(&run_b.join("best.safetensors")), "same seed, best");
    // (a checkpoint also records the wall time; its learner state must agree)
    let ck = |p: &Path| {
        excavator_rl::store::checkpoint::load(&p.join("checkpoint.safetensors")).unwrap().1.agent.critics[1]
            .online
            .params
            .clone()
    };
    assert!(ck(&run_a) == ck(&run_b), "same seed, different critic");
    let weights = |p: &Path| excavator_rl::store::policy::load_policy(p).unwrap().actor.params;
    let run_c = d.join("c");
    assert!(train_tiny(&run_c, "6").status.success());
    assert!(weights(&model) != weights(&run_c.join("final.safetensors")), "other seed, same weights");
    let _ = std::fs::remove_dir_all(&d);
}

/// A run whose config names a `controller_machine` trains and evaluates assuming it, and its
/// model carries it: `eval` of the model is `eval --controller-machine` of that machine.
#[test]
fn a_run_assumes_its_controller_machine() {
    let d = tmp("assume");
    let cfg = d.join("assume.toml");
    // a residual: its reference is designed on the machine assumed
    let text = format!(
        "base = {:?}\ncontroller_machine = \"robust_links_plus10\"\n[env]\nresidual = true\nresidual_scale = 0.25\n\
         [env.obs]\nfeatures = [\"tip\", \"target\", \"joint_angles\", \"reference_action\"]\n",
        data("tiny.toml")
    );
    std::fs::write(&cfg, text).unwrap();
    let out = d.join("run");
    let o = run(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = out.join("final.safetensors");
    let eval = |args: &[&str]| {
        let o = run(&[&["eval", "--model", model.to_str().unwrap(), "--format", "json"][..], args].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        results(&json(&o))
    };
    let own = eval(&[]);
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    assert_eq!(own, results(&written), "the run's evaluation assumed it too");
    assert_eq!(own, eval(&["--controller-machine", "robust_links_plus10"]));
    assert_ne!(own, eval(&["--controller-machine", "machines/nominal"]), "a reference on other links");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn unwritable_output_is_detected_before_training() {
    let d = tmp("ro");
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    // a directory cannot be created below a regular file
    let o = run(&["train", "--config", &data("tiny.toml"), "--out", file.join("run").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot create output directory"), "{}", stderr(&o));
}

/// Every kind of bad config and trajectory file: exit 2, no panic, the message names the
/// file and the key (config) or the line (CSV).
#[test]
fn bad_configs_and_trajectories_table() {
    let d = tmp("table");
    let configs = [
        ("[env]\nepisode_steps = \"many\"\n", "line 2"),
        ("[env]\ncontrol_dt_s = -0.05\n", "[env.control_dt_s] must be in [0.001, 1] s, got -0.05"),
        ("[actuator]\nlag_s = -0.1\n", "[actuator.lag_s] must be >= 0"),
        ("[actuator]\ndead_time_s = -0.2\n", "[actuator.dead_time_s] must be >= 0"),
        ("[excavator]\nswing_speed_rad_s = 0\n", "[excavator.swing_speed_rad_s] must be > 0"),
        ("[excavator]\narm_min_rad = -0.5\narm_max_rad = -0.6\n", "[excavator.arm_min_rad]"),
        ("[agent]\ncritic1_hidden = [180, 0, 180]\n", "[agent.critic1_hidden] layer sizes must be in 1..=4096"),
        ("[agent]\nbatch_size = 512\n[train]\nbuffer_size = 256\n", "[train.buffer_size] must be >= agent.batch_size"),
        ("[agent.critic_adam]\nlr = -1e-3\n", "[agent.critic_adam.lr] must be > 0"),
        ("[reward]\nc2 = -0.5\n", "[reward.c2] must be >= 0"),
        ("[env]\nepisode_steps = 0\n", "[env.episode_steps] must be >= 1"),
        ("[env]\naction_scale = [0.2, 0.0, 0.5, 0.3]\n", "[env.action_scale] entry 1 must be in (0, 1]"),
        ("[train]\nlr_end_factor = 2.0\n", "[train.lr_end_factor] must be in (0, 1]"),
        ("[agent]\nactor_smooth_temporal = -1\n", "[agent.actor_smooth_temporal] must be >= 0"),
        ("[trian]\ntotal_steps = 5\n", "unknown field `trian`"),
    ];
    for (i, (text, want)) in configs.iter().enumerate() {
        let p = d.join(format!("c{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let o = run(&["train", "--config", p.to_str().unwrap(), "--out", d.join(format!("r{i}")).to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(&format!("c{i}.toml")) && err.contains(want), "{text}: {err}");
        assert!(!err.contains("panicked"));
    }
    let csvs = [
        ("", "line 1: header must be `t,x,y,z`"),
        ("time,x,y,z\n0,6,0,0\n1,6,0,0\n", "line 1: header must be `t,x,y,z`, found `time,x,y,z`"),
        ("t,x,y,z\n0,6,0,0\n1,six,0,0\n", "line 3: column x: `six` is not a number"),
        ("t,x,y,z\n0,6,0,0\n1,6,nan,0\n", "line 3: column y: `nan` is not finite"),
        ("t,x,y,z\n0,6,0,0\n1,6,0,-inf\n", "line 3: column z: `-inf` is not finite"),
        ("t,x,y,z\n0,6,0,0\n2,6,0,0\n1.5,6,0,0\n", "line 4: time must increase strictly"),
        ("t,x,y,z\n0,6,0,0\n1,2,0,0\n", "line 3: point (2, 0, 0) m is unreachable"),
        ("t,x,y,z\n0,6,0,0\n1,6,0\n", "line 3: expected 4 columns t,x,y,z, found 3"),
    ];
    for (i, (text, want)) in csvs.iter().enumerate() {
        let p = d.join(format!("p{i}.csv"));
        std::fs::write(&p, text).unwrap();
        let o = run(&["eval", "--controller", "ik", "--traj", p.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{text:?}: {err}");
        assert!(err.contains(&format!("p{i}.csv: {want}")), "{text:?}: {err}");
    }
}

/// The CI preset trains and visibly learns: the validation rmse falls, and the final policy
/// tracks the shipped paths far better than an actor that stays at its home pose (~200 cm).
#[test]
fn quick_preset_learns() {
    let d = tmp("quick");
    let cfg = format!("{}/configs/quick.toml", env!("CARGO_MANIFEST_DIR"));
    let o = run(&["train", "--config", &cfg, "--seed", "0", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let prog = std::fs::read_to_string(d.join("progress.csv")).unwrap();
    let mut lines = prog.lines();
    let col = lines.next().unwrap().split(',').position(|h| h == "eval_val_rmse_cm").unwrap();
    let val: Vec<f64> = lines.filter_map(|l| l.split(',').nth(col)?.parse().ok()).collect();
    assert!(val.len() >= 5, "{val:?}");
    let (first, last) = (val[0], *val.last().unwrap());
    // measured (seed 0, Zen 5): 499 cm at 10k steps, 3.3 cm at 92k steps
    assert!(last < 0.7 * first, "validation rmse {first:.0} -> {last:.0} cm");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eval.json")).unwrap()).unwrap();
    let linear: Vec<f64> = results(&written).iter().filter(|r| r.0.starts_with("linear")).map(|r| r.1).collect();
    let mean = linear.iter().sum::<f64>() / linear.len() as f64;
    // measured: 5.3 cm; an actor that does not move scores about 200 cm
    assert!(mean < 80.0, "linear rmse {mean:.1} cm");
}

/// `bench --config` measures that config's env and nets (the preset: 58 inputs, batch 128)
/// and its real train loop, and reports every figure as a positive rate, and the measured FMA
/// ceiling; a missing config is a bad input (exit 2).
#[test]
fn bench_json_for_a_config() {
    let cfg = format!("{}/configs/quick.toml", env!("CARGO_MANIFEST_DIR"));
    // 12,000 steps: past learning_starts and the first evaluation (10,240)
    let o = run(&["bench", "--reps", "1", "--format", "json", "--config", &cfg, "--loop-steps", "12000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json on stdout");
    assert_eq!(j["obs_dim"], 58);
    assert_eq!(j["batch_size"], 128);
    for key in [
        "plant_steps_per_s",
        "env_steps_per_s",
        "td3_updates_per_s_b256",
        "td3_updates_per_s_b100",
        "updates_per_s_config_batch",
        "train_steps_per_s",
        "gflops_b256",
        "real_loop_steps_per_s",
        "real_loop_over_update",
        "real_loop_eval_s",
    ] {
        let v = j[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {j}"));
        assert!(v.is_finite() && v > 0.0, "{key} = {v}");
    }
    assert_eq!(j["real_loop_steps"], 12000);
    assert!(j["real_loop_checkpoint_s"].as_f64().is_some_and(|c| c >= 0.0), "{j}");
    // the measured ceiling (null on a CPU without FMA vectors): no product runs above it
    // (margin for the noise between the two measurements)
    if let Some(peak) = j["fma_peak_gflops"].as_f64() {
        let frac = j["fraction_of_peak_b256"].as_f64().expect("fraction with a peak");
        assert!(peak > 0.0 && frac > 0.0 && frac < 1.5, "peak {peak}, fraction {frac}");
        assert!(j["ceiling_updates_per_s_b256"].as_f64().is_some_and(|c| c > 0.0), "{j}");
    }
    let o = run(&["bench", "--config", "/no/such/bench.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/no/such/bench.toml"), "{}", stderr(&o));
}

/// A reader that stops early (`excavator-rl eval | head -1`) closes the pipe before the
/// results are written: the process ends as Unix tools do, by SIGPIPE, and does not panic.
#[cfg(unix)]
#[test]
fn closed_stdout_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    // the reader is gone before the process starts, so no write can beat it
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let o = bin()
        .args(["eval", "--controller", "ik", "--traj", "linear"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("run");
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    assert_eq!(o.status.signal(), Some(libc::SIGPIPE), "status {:?}: {}", o.status, stderr(&o));
}
