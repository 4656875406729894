//! Tests of `task::env`.

use super::*;
use crate::sim::{ActuatorParams, ExcavatorParams, SensorParams};
use crate::task::region::WorkRegion;
use crate::tensors::{Loaded, State, TensorBag};

const TABLE_I: [&str; 5] = ["tip", "target", "commands", "joint_angles", "arm_tip"];

fn env(params: EnvParams) -> ExcavatorEnv {
    ExcavatorEnv::new(Machine::default(), params, RewardParams::default())
}

/// `reset_to` a fixed pose and target, both returned (to drive and reset again with).
fn at_rest(e: &mut ExcavatorEnv, obs: &mut [f32]) -> ([f64; N_JOINTS], Vector3<f64>) {
    let (q, tgt) = ([0.2, 0.3, -1.7, 0.1], Vector3::new(6.0, 1.0, -0.5));
    e.reset_to(q, tgt, obs);
    (q, tgt)
}

#[test]
fn action_scale_joint_speeds_and_past_commands() {
    let mut p = with_features(&[&TABLE_I[..], &["joint_speeds", "past_commands"]].concat());
    (p.obs.past_commands, p.action_scale) = (2, [0.5, 0.25, 1.0, 1.0]);
    let mut e = env(p);
    assert_eq!(e.obs_dim(), 17 + 4 + 8);
    let mut obs = vec![0.0f32; 29];
    let (q, tgt) = at_rest(&mut e, &mut obs);
    assert_eq!(&obs[17..29], &[0.0; 12]);
    let a1 = [1.0f32, 1.0, -0.5, 0.0];
    e.step_driven(&a1, tgt, Vector3::zeros(), &mut obs);
    // the machine gets the scaled command; U and the history are in actor units
    assert_eq!(e.machine().u, [0.5, 0.25, -0.5, 0.0]);
    assert_eq!(&obs[6..10], &a1);
    assert_eq!(&obs[21..29], &[0.0; 8]);
    let a2 = [0.0f32, -1.0, 0.0, 0.5];
    for _ in 0..10 {
        e.step_driven(&a2, tgt, Vector3::zeros(), &mut obs);
    }
    assert_eq!(&obs[21..25], &a2, "newest past command first");
    let exc = ExcavatorParams::default();
    let boom_speed = e.machine().qdot()[1] / exc.boom_raise_speed_rad_s;
    assert!((obs[18] as f64 - boom_speed).abs() < 1e-6 && boom_speed < -0.2, "{boom_speed}");
    e.reset_to(q, tgt, &mut obs);
    assert_eq!(&obs[17..29], &[0.0; 12], "a reset clears speeds and history");
}

#[test]
fn deadband_compensation_makes_speed_proportional_to_the_action() {
    let params = EnvParams { deadband_compensation: true, action_scale: [0.5; 4], ..Default::default() };
    let mut e = env(params.clone());
    let mut obs = vec![0.0f32; 17];
    let q = [0.2, 0.3, -1.7, 0.1];
    let tgt = Vector3::new(6.0, 1.0, -0.5);
    let m = |e: &ExcavatorEnv, a: f64| e.machine().speed_target(2, e.command_for_action(2, a));
    let full = m(&e, 1.0);
    assert!((full - 0.5 * ExcavatorParams::default().arm_speed_rad_s).abs() < 1e-12);
    for a in [-0.7, -0.01, 0.01, 0.3] {
        assert!((m(&e, a) - a * full).abs() < 1e-12, "a = {a}");
        let u = e.command_for_action(2, a);
        assert!((e.action_for_command(2, u) - a).abs() < 1e-12);
    }
    assert_eq!(e.command_for_action(2, 0.0), 0.0);
    // a small action moves the joint (without compensation it would sit in the deadband)
    e.reset_to(q, tgt, &mut obs);
    for _ in 0..20 {
        e.step_driven(&[0.0, 0.0, 0.05, 0.0], tgt, Vector3::zeros(), &mut obs);
    }
    assert!(e.machine().q()[2] > -1.7 + 0.01, "{}", e.machine().q()[2]);
    let mut plain = env(EnvParams { action_scale: [0.5; 4], ..Default::default() });
    plain.reset_to(q, tgt, &mut obs);
    for _ in 0..20 {
        plain.step_driven(&[0.0, 0.0, 0.05, 0.0], tgt, Vector3::zeros(), &mut obs);
    }
    assert_eq!(plain.machine().q()[2], -1.7);
    // through a progressive valve the map inverts its curve too: the configured machine's,
    // or the assumed one's
    let curved = ActuatorParams { valve_exponent: 1.6, ..Default::default() };
    let on_curved = ExcavatorEnv::new(
        Machine { actuator: curved.clone(), ..Default::default() },
        params.clone(),
        RewardParams::default(),
    );
    let mut assuming = env(params.clone());
    assuming.assume(Machine { excavator: ExcavatorParams::default(), actuator: curved.clone(), ..Default::default() });
    let valve = Excavator::new(ExcavatorParams::default(), curved, 0.05);
    for e in [&on_curved, &assuming] {
        for a in [-0.7, -0.01, 0.01, 0.3] {
            let got = valve.speed_target(2, e.command_for_action(2, a));
            assert!((got - a * full).abs() < 1e-12, "a = {a}: {got}");
            assert!((e.action_for_command(2, e.command_for_action(2, a)) - a).abs() < 1e-12);
        }
    }
}

#[test]
fn reward_terms_sum_to_the_reward() {
    for (kind, n) in [(reward::RewardKind::Independent, 4), (reward::RewardKind::Euclidean, 2)] {
        let reward = RewardParams { kind, c1: 0.7, c2: 1.3, action_cost: 0.5, ..Default::default() };
        let mut e = ExcavatorEnv::new(Machine::default(), EnvParams::default(), reward);
        let mut obs = vec![0.0f32; 17];
        e.reset(4, &mut obs);
        assert_eq!(e.reward_terms().len(), n, "{kind:?}: fixed from the start");
        for k in 0..50 {
            let a = (k as f32 * 0.3).sin();
            let s = e.step(&[a, -a, 0.4, 0.2], &mut obs);
            let t = e.reward_terms();
            assert_eq!(t.len(), n);
            assert!((t.iter().sum::<f64>() - s.reward).abs() < 1e-12, "{kind:?}: {t:?} vs {}", s.reward);
            assert_eq!(t[n - 1], e.terms().r_act);
            assert!(t[n - 1] < 0.0, "action cost is the last term");
        }
    }
}

#[test]
fn training_targets_stay_in_region() {
    let mut e = env(EnvParams::default());
    let mut obs = vec![0.0f32; 17];
    e.reset(3, &mut obs);
    for k in 0..20_000 {
        if e.step(&[0.0; 4], &mut obs).truncated {
            e.reset(k, &mut obs);
        }
        assert!(e.params.region.contains(e.target()), "{:?}", e.target());
    }
}

#[test]
fn same_seed_same_episode() {
    let run = |seed| {
        let mut e = env(EnvParams::default());
        let mut obs = vec![0.0f32; 17];
        e.reset(seed, &mut obs);
        let mut sum = 0.0;
        for k in 0..500 {
            let a = [(k as f32 * 0.1).sin(), 0.3, -0.2, 0.1];
            sum += e.step(&a, &mut obs).reward;
        }
        (sum, obs)
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5).0, run(6).0);
}

#[test]
fn truncates_after_episode_steps() {
    let mut e = env(EnvParams { episode_steps: 10, ..Default::default() });
    let mut obs = vec![0.0f32; 17];
    e.reset(1, &mut obs);
    for k in 1..=10 {
        let s = e.step(&[0.0; 4], &mut obs);
        assert_eq!(s.truncated, k == 10);
        assert!(!s.terminated);
    }
}

#[test]
fn randomized_episodes_draw_machines_and_evaluation_uses_the_nominal_one() {
    let r = RandomizeParams { link_factor: [0.97, 1.03], dead_time_factor: [1.0, 2.0], ..Default::default() };
    let mut e = env(EnvParams::default()).with_randomize(r);
    let mut obs = vec![0.0f32; 17];
    let mut booms = Vec::new();
    for seed in 0..5 {
        e.reset(seed, &mut obs);
        booms.push(e.machine().params.boom_m);
        assert!((5.7 * 0.97..=5.7 * 1.03).contains(&e.machine().params.boom_m));
    }
    booms.dedup();
    assert_eq!(booms.len(), 5, "each episode its own machine");
    let q = ExcavatorParams::default().inverse_vertical(&Vector3::new(6.0, 0.0, 0.0)).unwrap();
    e.reset_to(q, Vector3::new(6.0, 0.0, 0.0), &mut obs);
    assert_eq!(e.machine().params, ExcavatorParams::default());
    assert_eq!(e.machine().actuator, ActuatorParams::default());
}

#[test]
fn region_corners_are_reachable() {
    let r = WorkRegion::default();
    let exc = ExcavatorParams::default();
    for reach in [r.reach_min_m, r.reach_max_m] {
        for az in [r.azimuth_min_rad, r.azimuth_max_rad] {
            for z in [r.z_min_m, r.z_max_m] {
                let p = Vector3::new(reach * az.cos(), reach * az.sin(), z);
                assert!(exc.inverse_vertical(&p).is_ok(), "{p:?}");
            }
        }
    }
}

/// With `target_preview` a training episode's target reaches, `preview_steps` later,
/// the point the feature showed; the observation holds P̂(t + preview) - P̂(t).
#[test]
fn the_preview_is_where_the_target_goes() {
    let mut p = with_features(&["tip", "target", "target_preview"]);
    p.targets.static_prob = 0.0; // moving segments: the preview differs from the target
    let mut e = ExcavatorEnv::new(Machine::default(), p, RewardParams::default());
    let n = e.preview_steps();
    assert_eq!(n, 9, "0.45 s at 0.05 s");
    let mut obs = vec![0.0f32; e.obs_dim()];
    e.reset(3, &mut obs);
    let mut seen = vec![e.ep.preview];
    let mut moved = 0.0f64;
    for k in 0..300 {
        e.step(&[0.0; 4], &mut obs);
        let shown = Vector3::new(obs[6] as f64, obs[7] as f64, obs[8] as f64) * super::super::obs::ERR_SCALE_M;
        assert!((shown - (e.ep.preview - e.ep.target.pos)).norm() < 1e-6);
        seen.push(e.ep.preview);
        if k + 1 >= n {
            assert_eq!(e.ep.target.pos, seen[k + 1 - n], "step {k}");
        }
        moved = moved.max((e.ep.preview - e.ep.target.pos).norm());
    }
    assert!(moved > 0.01, "the target moved ahead of itself: {moved}");
}

/// With `env.residual` in training, the reference reads the generator's own future: its plan
/// points are where the target is T_d + τ_j (and one step more) later; the preview is unchanged
/// by the longer look-ahead; the machine gets a_ref + ρ·the actor's output.
#[test]
fn the_residual_reference_reads_the_targets_ahead_and_adds_to_the_action() {
    let mut p = with_features(&["tip", "target", "target_preview", "reference_action"]);
    p.targets.static_prob = 0.0;
    (p.residual, p.residual_scale) = (true, 0.5);
    let mut e = env(p);
    let ahead = e.ahead_steps();
    // swing: 0.15 s dead time + 0.3 s lag + one step = 10 steps; the queue holds 0.5 s more
    assert_eq!((e.preview_steps(), ahead), (9, 11));
    let mut obs = vec![0.0f32; e.obs_dim()];
    e.reset(3, &mut obs);
    let (mut plans, mut targets, mut previews) = (vec![], vec![], vec![e.ep.preview]);
    for k in 0..200 {
        plans.push(e.residual.as_ref().unwrap().plan);
        let a_ref = e.reference_action();
        let a = [0.1f32, -0.2, 0.0, 0.05];
        e.step(&a, &mut obs);
        for j in 0..N_JOINTS {
            let want = (a_ref[j] + 0.5 * a[j] as f64).clamp(-1.0, 1.0);
            assert!((e.action()[j] - want).abs() < 1e-12, "step {k}, joint {j}");
        }
        targets.push(e.ep.target.pos);
        previews.push(e.ep.preview);
        assert_eq!(&obs[9..13], &e.reference_action().map(|x| x as f32)[..]);
        if k >= 9 {
            assert_eq!(e.ep.target.pos, previews[k - 8], "the preview is still 9 steps ahead");
        }
    }
    // targets[i] is the target i + 1 steps after plans[0] was made; plan times 0.45, 0.5 s for
    // the swing, 0.3, 0.35 s for the others
    for (k, plan) in plans.iter().enumerate().take(150) {
        let points = [plan[0][0], plan[0][1], plan[1][0], plan[1][1], plan[3][0], plan[3][1]];
        for (point, steps) in points.iter().zip([9, 10, 6, 7, 6, 7]) {
            assert!((point - targets[k + steps - 1]).norm() < 1e-9, "step {k}");
        }
    }
}

/// A delayed sensor shows the machine-state features of `delay` steps before, while the
/// commands, the target and the reward stay current and true.
#[test]
fn delayed_sensors_show_the_past_state_and_leave_the_reward_true() {
    let p = with_features(&[&TABLE_I[..], &["tip_error", "term_errors", "joint_speeds"]].concat());
    let n = p.obs.obs_dim();
    let (mut ideal, mut late) = (
        env(p.clone()),
        ExcavatorEnv::new(
            Machine { sensor: SensorParams { delay_s: 0.1, ..Default::default() }, ..Default::default() },
            p,
            RewardParams::default(),
        ),
    );
    let (mut o1, mut o2) = (vec![0.0f32; n], vec![0.0f32; n]);
    let (_, tgt) = at_rest(&mut ideal, &mut o1);
    at_rest(&mut late, &mut o2);
    assert_eq!(o1, o2, "at rest the past is the present");
    let mut seen = vec![o1.clone(); 2];
    for k in 0..12 {
        let a = [(k as f32 * 0.4).sin(), 0.6, -0.5, 0.3];
        let target = tgt + Vector3::new(0.0, 0.02 * k as f64, 0.0);
        let (s1, s2) = (
            ideal.step_driven(&a, target, Vector3::zeros(), &mut o1),
            late.step_driven(&a, target, Vector3::zeros(), &mut o2),
        );
        assert_eq!((s1.reward, e_tip(&ideal)), (s2.reward, e_tip(&late)), "the machine and its reward are the same");
        seen.push(o1.clone());
        let old = &seen[seen.len() - 3];
        let state = |o: &[f32]| [&o[0..3], &o[10..17], &o[n - 4..]].concat(); // tip, q, arm tip, speeds
        assert_eq!(state(&o2), state(old), "step {k}");
        assert_eq!(&o2[3..10], &o1[3..10], "target and commands are current");
    }
    assert_ne!(late.reading().q, *late.machine().q(), "moving, the reading lags the machine");
}

fn e_tip(e: &ExcavatorEnv) -> Vector3<f64> {
    e.machine().pose().tip
}

/// The saved state (noisy, late sensors, the residual's reference, a drawn machine with its
/// own dead-time line) restored into a fresh env of the same config mid-episode goes on
/// bit for bit, across episode ends; a state the config cannot hold is refused by name.
#[test]
fn the_saved_state_resumes_mid_episode_exactly() {
    let sensors = SensorParams { joint_noise_rad: 0.002, tip_noise_m: 0.01, delay_s: 0.1 };
    let mut p = with_features(&[&TABLE_I[..], &["tip_error", "reference_action"]].concat());
    (p.residual, p.residual_model, p.episode_steps) = (true, ResidualModel::Episode, 30);
    let r = RandomizeParams { dead_time_factor: [1.0, 2.5], speed_factor: [0.8, 1.2], ..Default::default() };
    let build = |r: RandomizeParams| {
        let m = Machine { sensor: sensors.clone(), ..Default::default() };
        ExcavatorEnv::new(m, p.clone(), RewardParams::default()).with_randomize(r)
    };
    let mut e = build(r.clone());
    let mut obs = vec![0.0f32; e.obs_dim()];
    e.reset(3, &mut obs);
    let a = |k: usize| [(k as f32 * 0.2).sin(), 0.4, -0.3, 0.2];
    let mut seed = 4;
    let run = |e: &mut ExcavatorEnv, obs: &mut Vec<f32>, ks: std::ops::Range<usize>, seed: &mut u64| {
        ks.map(|k| {
            let s = e.step(&a(k), obs);
            if s.truncated {
                *seed += 1;
                e.reset(*seed, obs);
            }
            (obs.clone(), s.reward.to_bits())
        })
        .collect::<Vec<_>>()
    };
    run(&mut e, &mut obs, 0..40, &mut seed);
    let saved = {
        let mut bag = TensorBag::with_meta(Default::default());
        e.save_state("env", &mut bag);
        Loaded::from_bytes("ck".into(), bag.to_bytes().unwrap()).unwrap()
    };
    let mut restored = build(r.clone());
    restored.load_state("env", &saved).unwrap();
    let (mut o2, mut seed2) = (obs.clone(), seed);
    assert_eq!(run(&mut e, &mut obs, 40..100, &mut seed), run(&mut restored, &mut o2, 40..100, &mut seed2));
    assert_ne!(obs[0] as f64, e.machine().pose().tip.x / 5.0, "the tip read is not the tip");
    // without [randomize] the drawn machine has no place
    let err = build(RandomizeParams::default()).load_state("env", &saved).unwrap_err().to_string();
    assert!(err.contains("ck") && err.contains("drawn machine"), "{err}");
}

/// `residual_model = "episode"`: each training episode's reference is designed on the drawn
/// machine; an evaluation's on the assumed one again.
#[test]
fn an_episode_reference_is_designed_on_the_drawn_machine() {
    let mut p = with_features(&[&TABLE_I[..], &["reference_action"]].concat());
    (p.residual, p.residual_model) = (true, ResidualModel::Episode);
    let r = RandomizeParams { dead_time_factor: [1.5, 2.5], speed_factor: [0.8, 1.2], ..Default::default() };
    let mut e = env(p).with_randomize(r.clone());
    let mut obs = vec![0.0f32; e.obs_dim()];
    for seed in 0..3 {
        e.reset(seed, &mut obs);
        let m = &e.residual.as_ref().unwrap().model;
        assert_eq!((&m.excavator, &m.actuator), (&e.machine().params, &e.machine().actuator));
        assert!(m.actuator.dead_time(1) >= 0.15 * 1.5, "a drawn machine");
        assert_eq!(e.ahead_steps(), ((m.actuator.dead_time(1) + 0.3 + 0.05) / 0.05).ceil() as usize + 1);
    }
    at_rest(&mut e, &mut obs);
    let m = &e.residual.as_ref().unwrap().model;
    assert_eq!((&m.excavator, &m.actuator), (&ExcavatorParams::default(), &ActuatorParams::default()));
    // on a machine beyond the first-order model the reference gets its first-order part
    let heavy =
        ActuatorParams { valve_exponent: 1.6, pump_flow_l_min: 430.0, boom_load_factor: 0.2, ..Default::default() };
    let mut p = e.params.clone();
    p.residual_model = ResidualModel::Episode;
    let mut e =
        ExcavatorEnv::new(Machine { actuator: heavy.clone(), ..Default::default() }, p, RewardParams::default())
            .with_randomize(r);
    e.reset(5, &mut obs);
    let (m, drawn) = (&e.residual.as_ref().unwrap().model.actuator, &e.machine().actuator);
    assert_eq!((m.valve_exponent, m.pump_flow_l_min, m.boom_load_factor), (1.0, 0.0, 0.0));
    assert_eq!((m.dead_time(1), drawn.valve_exponent), (drawn.dead_time(1), 1.6));
}
