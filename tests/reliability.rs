//! Interruption, resume, crash safety and numeric faults, through the real binary.

mod common;
use common::*;

use excavator_rl::run::tensorboard;
use excavator_rl::store::policy::policy_meta;
use excavator_rl::tensors::{State, TensorBag};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The tiny test config with a longer budget, so a run lasts a few seconds; `agent` adds
/// keys to its `[agent]` section.
fn long_tiny(dir: &Path, agent: &str) -> PathBuf {
    let base = std::fs::read_to_string(format!("{}/tests/data/tiny.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let text = base
        .replace("total_steps = 3000", "total_steps = 60000")
        .replace("checkpoint_every_steps = 1000", "checkpoint_every_steps = 2000")
        .replace("[agent]\n", &format!("[agent]\n{agent}\n"));
    let p = dir.join("long.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The steps of a run's progress.csv rows.
fn progress_steps(dir: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect()
}

/// Waits until the run in `dir` has logged an evaluation at or after `step`.
fn wait_logged(dir: &Path, step: u64) {
    wait_until(&format!("{}: no evaluation at step {step}", dir.display()), || {
        let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap_or_default();
        // a half-written last row reads as a smaller step, never a larger one
        text.lines().skip(1).filter_map(|l| l.split(',').next()?.parse::<u64>().ok()).any(|s| s >= step)
    });
}

fn weights(p: &Path) -> Vec<f32> {
    excavator_rl::store::policy::load_policy(p).unwrap().actor.params
}

fn signal(pid: u32, sig: &str) {
    assert!(Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success());
}

/// Ctrl-C checkpoints and exits 130 with a resume hint; the resumed run ends bit-identical to
/// an uninterrupted one (replay, RNGs, Adam moments, noise, env mid-episode, counters), with
/// the state of the opt-in learners too (per-term rewards, n-step, the averaged actor).
#[test]
fn sigint_then_resume_is_bit_identical() {
    let d = tmp("resume");
    let cfg = long_tiny(&d, "critic_per_term = true\nn_step = 3\nactor_average_tau = 0.001");
    let full = d.join("full");
    let o = bin()
        .args(["train", "--config", cfg.to_str().unwrap(), "--seed", "3", "--out", full.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (i, (sig, at_step)) in [("-INT", 10_000u64), ("-TERM", 30_000)].into_iter().enumerate() {
        let part = d.join(format!("part{i}"));
        let child = bin()
            .args(["train", "--config", cfg.to_str().unwrap(), "--seed", "3", "--out", part.to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_logged(&part, at_step);
        signal(child.id(), sig);
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(130), "{sig}: the run must still be going when signalled: {err}");
        assert!(err.contains(&format!("excavator-rl train --resume {}", part.display())), "{err}");
        assert!(!part.join("final.safetensors").exists());
        // the event file deleted (INT) or overwritten (TERM): resume rebuilds it from progress.csv
        let events = part.join(tensorboard::FILE);
        if i == 0 {
            std::fs::remove_file(&events).unwrap()
        } else {
            std::fs::write(&events, [7u8; 100]).unwrap()
        }
        let o = bin().args(["train", "--resume", part.to_str().unwrap()]).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            weights(&full.join("final.safetensors")) == weights(&part.join("final.safetensors")),
            "{sig}: resumed run differs"
        );
        // progress.csv has each episode once
        let prog = std::fs::read_to_string(part.join("progress.csv")).unwrap();
        let full_prog = std::fs::read_to_string(full.join("progress.csv")).unwrap();
        assert_eq!(prog.lines().count(), full_prog.lines().count());
        assert_eq!(tensorboard::steps(&part), progress_steps(&part), "{sig}: events once per row");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// SIGKILL at random moments never leaves a corrupt checkpoint under the final name.
#[test]
fn sigkill_at_random_moments_leaves_a_loadable_checkpoint() {
    let d = tmp("kill");
    let cfg = long_tiny(&d, "");
    let mut loaded = 0;
    for (i, ms) in [350u64, 900, 1300, 610, 1710, 2200].into_iter().enumerate() {
        let out = d.join(format!("k{i}"));
        let mut child = bin()
            .args(["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let ck = out.join("checkpoint.safetensors");
        if ck.exists() {
            let (_, t, _) = excavator_rl::store::checkpoint::load(&ck).unwrap_or_else(|e| panic!("kill {i}: {e}"));
            assert!(t.step > 0 && t.agent.is_finite());
            loaded += 1;
            // and the run continues from it
            if i == 0 {
                let o = bin().args(["train", "--resume", out.to_str().unwrap()]).output().unwrap();
                assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                // the rows after the checkpoint were dropped from both logs, then written once
                assert_eq!(tensorboard::steps(&out), progress_steps(&out));
            }
        }
    }
    assert!(loaded >= 3, "only {loaded} kills happened after a first checkpoint");
    let _ = std::fs::remove_dir_all(&d);
}

/// Train the tiny config made to diverge (absurd learning rates and reward scale blow the
/// critic up within a few updates), checkpointing every `every` steps: the run directory
/// and what the process printed.
fn diverging_run(name: &str, every: u64) -> (PathBuf, std::process::Output) {
    let d = tmp(name);
    let cfg = d.join("nan.toml");
    let base = std::fs::read_to_string(format!("{}/tests/data/tiny.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let text = base
        .replace(
            "[train]",
            "[agent.critic_adam]\nlr = 1e30\n\n[agent.actor_adam]\nlr = 1e30\n\n[train]\nreward_scale = 1e30",
        )
        .replace("checkpoint_every_steps = 1000", &format!("checkpoint_every_steps = {every}"));
    std::fs::write(&cfg, text).unwrap();
    let out = d.join("run");
    let o = bin().args(["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    (out, o)
}

/// A diverging run stops with exit 3 naming the step, keeps its last good checkpoint and
/// writes no model with NaNs.
#[test]
fn numeric_fault_stops_cleanly() {
    let (out, o) = diverging_run("nan", 500);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("training stopped at step") && err.contains("non-finite"), "{err}");
    assert!(err.contains("the last good checkpoint is kept in") && !err.contains("Some("), "{err}");
    assert!(!out.join("final.safetensors").exists());
    let ck = out.join("checkpoint.safetensors");
    assert!(ck.exists(), "the checkpoint before learning started is kept");
    assert!(excavator_rl::store::checkpoint::load(&ck).unwrap().1.agent.is_finite());
    if out.join("best.safetensors").exists() {
        assert!(excavator_rl::store::policy::load_policy(&out.join("best.safetensors")).is_ok());
    }
}

/// A fault before the first checkpoint says so, and claims no checkpoint.
#[test]
fn numeric_fault_before_any_checkpoint_claims_none() {
    let (out, o) = diverging_run("nan-early", 100_000);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("no checkpoint had been written yet") && !err.contains("Some("), "{err}");
    assert!(!out.join("checkpoint.safetensors").exists());
}

/// Model files with the wrong content are rejected by name, exit 2, no panic.
#[test]
fn bad_model_files_are_named() {
    let d = tmp("models");
    let out = d.join("run");
    let tiny = format!("{}/tests/data/tiny.toml", env!("CARGO_MANIFEST_DIR"));
    assert!(
        bin().args(["train", "--config", &tiny, "--out", out.to_str().unwrap()]).output().unwrap().status.success()
    );
    let good = std::fs::read(out.join("final.safetensors")).unwrap();
    let eval =
        |p: &Path| bin().args(["eval", "--model", p.to_str().unwrap(), "--traj", "linear_lv0"]).output().unwrap();
    let trunc = d.join("trunc.safetensors");
    std::fs::write(&trunc, &good[..good.len() / 2]).unwrap();
    let o = eval(&trunc);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("trunc.safetensors: not a valid safetensors file"));
    // a policy whose config promises another observation size than its tensors have
    let p = excavator_rl::store::policy::load_policy(&out.join("final.safetensors")).unwrap();
    let mut cfg = p.config.clone();
    cfg.env.obs.features.push(excavator_rl::task::obs::FeatureId::by_name("tip_error").unwrap());
    let other = d.join("other.safetensors");
    let mut bag = TensorBag::with_meta(policy_meta(&cfg, 20, 4));
    p.actor.save_state("actor", &mut bag);
    bag.write(&other).unwrap();
    let o = eval(&other);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("other.safetensors")
            && err.contains("tensor `actor.0.weight` is F32 [32, 17], expected F32 [32, 20]"),
        "{err}"
    );
    // wrong tensor names
    let renamed = d.join("renamed.safetensors");
    let mut bag = TensorBag::with_meta(policy_meta(&p.config, 17, 4));
    p.actor.save_state("policy", &mut bag);
    bag.write(&renamed).unwrap();
    let err = String::from_utf8_lossy(&eval(&renamed).stderr).into_owned();
    assert!(err.contains("renamed.safetensors") && err.contains("actor"), "{err}");
    assert!(!err.contains("panicked"));
}

/// compare on Ctrl-C: every interrupted run is named, none is started after it, and the same
/// command again keeps the finished runs, resumes the others and gives the Table I of an
/// uninterrupted compare.
#[test]
fn interrupted_compare_resumes_to_the_same_table() {
    let d = tmp("compare");
    let cfg = long_tiny(&d, "");
    let text = std::fs::read_to_string(&cfg).unwrap().replace("total_steps = 60000", "total_steps = 16000");
    std::fs::write(&cfg, text).unwrap();
    let c = cfg.to_str().unwrap();
    let args = |out: &str| ["compare", "--config", c, "--seeds", "1", "--jobs", "2", "--out", out].map(String::from);
    let o = bin().args(args("full")).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let child = bin().args(args("part")).current_dir(&d).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    // signalled once a run has started its log: the runs take well under a second
    let part = d.join("part");
    wait_until("no run of the compare started", || {
        part.exists() && walk(&part).iter().any(|n| n.ends_with("progress.csv"))
    });
    signal(child.id(), "-INT");
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("compare interrupted") && err.contains("run the same command again"), "{err}");
    let named = err.matches(": checkpointed at step ").count() + err.matches(": not started").count();
    assert!(named >= 2, "every run not finished is named: {err}");
    let o = bin().args(args("part")).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(read("part/compare.csv"), read("full/compare.csv"));
    let _ = std::fs::remove_dir_all(&d);
}

/// SIGINT and SIGTERM end each command within 2 s in its slow phase, with exit 130, and
/// leave no temporary file of a write in progress.
#[test]
fn signals_end_every_command_within_two_seconds() {
    let d = tmp("signals");
    let cfg = long_tiny(&d, "");
    let c = cfg.to_str().unwrap();
    // a path of 8 h at 20 Hz: its rollout and its per-step CSV take seconds
    std::fs::write(d.join("long.csv"), "t,x,y,z\n0,6,0,0\n30000,6.5,0,0\n").unwrap();
    // identify's fit of a 100 s log takes seconds; excite and replay end in well under a second
    let o = bin().args(["excite", "--config", "quick", "--out", "log.csv"]).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // each with the time to reach its slow phase: `paths` writes from the start and takes about
    // 0.6 s in all (a signal during its exit would find it done, with exit 0)
    let commands: [(&[&str], u64); 8] = [
        (&["identify", "--log", "log.csv", "--out", "m.toml"], 700),
        (&["rollout", "--config", "quick"], 300),
        (&["eval", "--controller", "ik", "--traj", "long.csv", "--out", "ev"], 700),
        (&["bench", "--reps", "50"], 700),
        (&["act", "--model", "td3_independent"], 700),
        (&["train", "--config", c, "--out", "tr"], 700),
        (&["compare", "--config", c, "--seeds", "1", "--out", "cmp"], 700),
        (&["paths", "--n", "10000", "--out", "pa"], 100),
    ];
    for (i, (args, wait_ms)) in commands.iter().enumerate() {
        let sig = if i % 2 == 0 { "-INT" } else { "-TERM" };
        let mut child = bin()
            .args(*args)
            .current_dir(&d)
            .stdin(Stdio::piped()) // act and rollout wait on it, open
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(*wait_ms));
        if let Ok(Some(s)) = child.try_wait() {
            // finished before the signal: nothing to check for this command
            eprintln!("{}: done before the signal ({s})", args[0]);
            continue;
        }
        let sent = std::time::Instant::now();
        signal(child.id(), sig);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(sent.elapsed() < Duration::from_secs(2), "{} {sig}: still running 2 s after the signal", args[0]);
            std::thread::sleep(Duration::from_millis(20));
        };
        assert_eq!(status.code(), Some(130), "{} {sig}: {status}", args[0]);
    }
    assert!(!d.join("m.toml").exists(), "an interrupted identify wrote its machine file");
    let leftovers: Vec<String> = walk(&d).into_iter().filter(|n| n.contains(".tmp")).collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Every file name under `dir`.
fn walk(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push(e.path().display().to_string());
        }
    }
    out
}
