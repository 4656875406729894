//! Tests of the TD3/DDPG update: targets by hand, regularisers, the optimised update against
//! a plain f64 reference, and determinism over one and two threads.

use super::*;
use crate::rl::learner::Learner;
use crate::rl::replay::Replay;
use rand::Rng;
use rand_distr::StandardNormal;

/// An agent and its learner, as the trainer builds them.
fn agent(p: AgentParams, o: usize, a: usize, k: usize, init: u64, seed: u64) -> (Agent, Learner) {
    let ag = Agent::new(p, o, a, k, init);
    let l = Learner::new(&ag, seed);
    (ag, l)
}

fn tiny(algo: Algo) -> AgentParams {
    AgentParams {
        algo,
        actor_hidden: vec![8],
        critic1_hidden: vec![8],
        critic2_hidden: vec![6],
        batch_size: 4,
        ..Default::default()
    }
}

/// Terminal masking and no masking on truncation, for both algorithms.
#[test]
fn target_masks_terminal_but_not_truncated() {
    for algo in [Algo::Td3, Algo::Ddpg] {
        let (mut ag, mut l) = agent(tiny(algo), 2, 1, 1, 1, 2);
        let mut rb = Replay::new(4, 2, 1, 1);
        // two rows: the first terminated, the second truncated only
        rb.push(&[0.1, 0.2], &[0.5], &[1.0], &[0.3, -0.4], true, false);
        rb.push(&[0.5, 0.6], &[-0.5], &[-2.0], &[0.7, 0.8], false, true);
        ag.params.policy_noise = 0.3;
        ag.params.noise_clip = 0.1;
        l.update(&mut ag, &rb, None);
        let y = ag.last_targets().to_vec();
        for (row, &idx) in l.batch().idx.iter().enumerate() {
            let r = rb.rew[idx];
            if rb.terminated[idx] {
                assert_eq!(y[row], r, "terminal: no bootstrap");
            } else {
                assert_ne!(y[row], r, "truncated: bootstrapped");
            }
        }
    }
}

/// Exact numbers: with zeroed last layers every Q' is its bias, so y is known by hand.
#[test]
fn target_uses_min_of_twins_and_clipped_smoothing() {
    let (mut ag, mut l) = agent(tiny(Algo::Td3), 2, 1, 1, 1, 2);
    for (k, bias) in [(0, 3.0f32), (1, -1.5)] {
        let t = &mut ag.critics[k].target;
        let (w_off, b_off) = t.layer_offsets(t.n_layers() - 1);
        t.params[w_off..b_off].iter_mut().for_each(|w| *w = 0.0);
        t.params[b_off] = bias;
    }
    let mut rb = Replay::new(2, 2, 1, 1);
    rb.push(&[0.0, 0.0], &[0.0], &[0.5], &[0.0, 0.0], false, true);
    l.update(&mut ag, &rb, None);
    let want = 0.5 + 0.99 * -1.5; // min(3, -1.5)
    assert!(ag.last_targets().iter().all(|&y| (y - want).abs() < 1e-6), "{:?}", ag.last_targets());
}

/// Per-term critics: every term bootstraps from the twin of lower TOTAL Q' (not the
/// element-wise minimum), and each term keeps its own reward.
#[test]
fn per_term_targets_take_all_terms_from_the_twin_of_lower_total() {
    let p = AgentParams { critic_per_term: true, ..tiny(Algo::Td3) };
    let (mut ag, mut l) = agent(p, 2, 1, 2, 1, 2);
    for (k, bias) in [(0, [3.0f32, -1.0]), (1, [-2.0, 1.5])] {
        let t = &mut ag.critics[k].target;
        assert_eq!(*t.sizes.last().unwrap(), 2);
        let (w_off, b_off) = t.layer_offsets(t.n_layers() - 1);
        t.params[w_off..b_off].iter_mut().for_each(|w| *w = 0.0);
        t.params[b_off..b_off + 2].copy_from_slice(&bias);
    }
    let mut rb = Replay::new(2, 2, 1, 2);
    rb.push(&[0.0, 0.0], &[0.0], &[0.5, -0.25], &[0.0, 0.0], false, true);
    l.update(&mut ag, &rb, None);
    // totals 2 and -0.5: twin 2 gives both terms (element-wise min would give -2, -1)
    let want = [0.5 + 0.99 * -2.0, -0.25 + 0.99 * 1.5];
    let b = ag.params.batch_size;
    for (j, w) in want.iter().enumerate() {
        assert!(ag.last_targets()[j * b..(j + 1) * b].iter().all(|&y| (y - w).abs() < 1e-6), "{:?}", ag.last_targets());
    }
}

/// An agent (2 inputs, 1 action) whose critic is frozen (negligible learning rate) and
/// blind to the action (zero output weights, ∂Q/∂a = 0), its actor updated every step:
/// only the actor's own regularisers move it.
fn with_blind_critic(p: AgentParams) -> (Agent, Learner) {
    let frozen = AdamParams { lr: 1e-30, ..Default::default() };
    let (mut ag, l) = agent(AgentParams { policy_delay: 1, critic_adam: frozen, ..p }, 2, 1, 1, 1, 2);
    let c = &mut ag.critics[0].online;
    let (w_off, b_off) = c.layer_offsets(c.n_layers() - 1);
    c.params[w_off..b_off].iter_mut().for_each(|w| *w = 0.0);
    (ag, l)
}

#[test]
fn temporal_smoothness_pulls_successive_actions_together() {
    // only the CAPS term moves the actor
    let run = |lambda: f64| {
        let (mut ag, mut l) = with_blind_critic(AgentParams { actor_smooth_temporal: lambda, ..tiny(Algo::Td3) });
        let (s, s_next) = ([0.8f32, -0.5], [-0.8f32, 0.5]);
        let mut rb = Replay::new(4, 2, 1, 1);
        for _ in 0..4 {
            rb.push(&s, &[0.0], &[0.0], &s_next, false, false);
            rb.push(&s_next, &[0.0], &[0.0], &s, false, false);
        }
        let gap = |ag: &mut Agent| {
            let (mut a, mut b) = ([0.0f32], [0.0f32]);
            ag.act(&s, &mut a);
            ag.act(&s_next, &mut b);
            (a[0] - b[0]).abs()
        };
        let before = gap(&mut ag);
        for _ in 0..300 {
            l.update(&mut ag, &rb, None);
        }
        (before, gap(&mut ag))
    };
    let (before, after) = run(1.0);
    assert!(before > 0.05 && after < 0.5 * before, "{before} -> {after}");
    let (before, after) = run(0.0);
    assert_eq!(before, after);
}

/// With a critic blind to the action, TD3+BC's term alone pulls the actor's output to 0.
#[test]
fn bc_term_pulls_the_actor_to_the_zero_action() {
    let (mut ag, mut l) = with_blind_critic(AgentParams { bc_alpha: 2.5, ..tiny(Algo::Td3) });
    let s = [0.8f32, -0.5];
    let mut rb = Replay::new(4, 2, 1, 1);
    for _ in 0..4 {
        rb.push(&s, &[0.0], &[0.0], &s, false, false);
    }
    let out = |ag: &mut Agent| {
        let mut a = [0.0f32];
        ag.act(&s, &mut a);
        a[0].abs()
    };
    let before = out(&mut ag);
    for _ in 0..300 {
        l.update(&mut ag, &rb, None);
    }
    let after = out(&mut ag);
    assert!(before > 0.05 && after < 0.2 * before, "{before} -> {after}");
}

/// θ̄ follows the online actor by τ̄ per actor update: with τ̄ = 1 it is the actor, with
/// τ̄ = 0.5 it lies strictly between its old value and the actor; it never explores.
#[test]
fn averaged_actor_follows_the_online_actor() {
    let run = |tau: f64| {
        let p = AgentParams { actor_average_tau: tau, policy_delay: 1, ..tiny(Algo::Td3) };
        let (mut ag, mut l) = agent(p, 2, 1, 1, 1, 2);
        let mut rb = Replay::new(8, 2, 1, 1);
        for k in 0..8 {
            rb.push(&[k as f32 * 0.1, -0.2], &[0.3], &[k as f32], &[0.1, 0.0], false, false);
        }
        let before = ag.policy().params.clone();
        l.update(&mut ag, &rb, None);
        (before, ag.policy().params.clone(), ag.actor.online.params.clone())
    };
    let (_, avg, online) = run(1.0);
    assert_eq!(avg, online);
    let (before, avg, online) = run(0.5);
    let mut moved = 0;
    for ((b, a), o) in before.iter().zip(&avg).zip(&online) {
        assert!((a - 0.5 * (b + o)).abs() < 1e-6);
        moved += (b != o) as usize;
    }
    assert!(moved > 0);
    let (ag, _) = agent(tiny(Algo::Td3), 2, 1, 1, 1, 2);
    assert!(ag.actor_avg.is_none() && std::ptr::eq(ag.policy(), &ag.actor.online), "off by default");
}

/// A plain f64 forward pass: every layer's activation, Z = A·W + 1·bᵀ, ReLU / output act.
fn plain_forward(net: &Mlp, x: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
    let mut acts = vec![x.clone()];
    for l in 0..net.n_layers() {
        let (w, b) = net.layer(l);
        let w = DMatrix::from_iterator(net.sizes[l], net.sizes[l + 1], w.iter().map(|&v| v as f64));
        let mut z = acts[l].clone() * w;
        for (j, mut col) in z.column_iter_mut().enumerate() {
            col.add_scalar_mut(b[j] as f64);
        }
        let last = l + 1 == net.n_layers();
        acts.push(z.map(|v| match (last, net.out_act) {
            (false, _) => v.max(0.0),
            (true, OutAct::Tanh) => v.tanh(),
            (true, OutAct::Linear) => v,
        }));
    }
    acts
}

/// The plain backward pass of `plain_forward`: flat ∂L/∂params and ∂L/∂input.
fn plain_backward(net: &Mlp, acts: &[DMatrix<f64>], d_out: &DMatrix<f64>) -> (Vec<f64>, DMatrix<f64>) {
    let n = net.n_layers();
    let mut delta = match net.out_act {
        OutAct::Tanh => d_out.component_mul(&acts[n].map(|y| 1.0 - y * y)),
        OutAct::Linear => d_out.clone(),
    };
    let mut grads = vec![0.0; net.params.len()];
    for l in (0..n).rev() {
        let (w_off, b_off) = net.layer_offsets(l);
        let gw = acts[l].transpose() * &delta;
        grads[w_off..b_off].copy_from_slice(gw.as_slice());
        for j in 0..net.sizes[l + 1] {
            grads[b_off + j] = delta.column(j).sum();
        }
        let w = DMatrix::from_iterator(net.sizes[l], net.sizes[l + 1], net.layer(l).0.iter().map(|&v| v as f64));
        let dx = &delta * w.transpose();
        delta = if l > 0 { dx.zip_map(&acts[l], |d, a| if a > 0.0 { d } else { 0.0 }) } else { dx };
    }
    (grads, delta)
}

fn close(got: &[f32], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len());
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!((g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()), "{what}[{i}]: {g} vs {w}");
    }
}

/// The optimised update (GEMM kernels, transposes as strides, the batch halves, tasks
/// side by side on two threads) against the same maths written plainly in f64: TD3's
/// targets with smoothing noise, both critics' gradients, the actor's gradient through
/// the updated Q_1, and Polyak averaging.
#[test]
fn update_agrees_with_a_plain_f64_reference() {
    update_agrees_with_plain_f64(0.0);
    // TD3+BC's actor loss toward the zero action
    update_agrees_with_plain_f64(2.5);
}

fn update_agrees_with_plain_f64(bc_alpha: f64) {
    let p =
        AgentParams { policy_delay: 1, batch_size: 7, policy_noise: 0.3, noise_clip: 0.4, bc_alpha, ..tiny(Algo::Td3) };
    let (o, a) = (3, 2);
    let (mut ag, mut l) = agent(p, o, a, 1, 5, 6);
    let mut rb = Replay::new(40, o, a, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for k in 0..40 {
        let s: Vec<f32> = (0..o).map(|_| rng.random_range(-1.0..1.0)).collect();
        let u: Vec<f32> = (0..a).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s2: Vec<f32> = (0..o).map(|_| rng.random_range(-1.0..1.0)).collect();
        rb.push(&s, &u, &[rng.random_range(-2.0..3.0)], &s2, k % 13 == 12, false);
    }
    // the learner's RNG (seed 6): the batch's rows, then ε
    let (before, mut rng0) = ((ag.actor.target.clone(), ag.actor.online.clone()), ChaCha8Rng::seed_from_u64(6));
    let critics: Vec<(Mlp, Mlp)> = ag.critics.iter().map(|c| (c.online.clone(), c.target.clone())).collect();
    crate::rl::with_threads(2, || l.update(&mut ag, &rb, None)).expect("pool");

    let mut batch = Batch::new(7, o, a, 1);
    rb.sample(&mut rng0, &mut batch, 1, 0.99);
    let f64m = |m: &DMatrix<f32>| m.map(|v| v as f64);
    let (s, u, s2) = (f64m(&batch.obs), f64m(&batch.act), f64m(&batch.next_obs));
    let mut a2 = plain_forward(&before.0, &s2).pop().unwrap();
    for v in a2.iter_mut() {
        let n: f32 = rng0.sample(StandardNormal);
        *v = (*v + ((0.3 * n).clamp(-0.4, 0.4)) as f64).clamp(-1.0, 1.0);
    }
    let cat = |x: &DMatrix<f64>, y: &DMatrix<f64>| DMatrix::from_iterator(7, o + a, x.iter().chain(y.iter()).copied());
    let q_next: Vec<DMatrix<f64>> =
        critics.iter().map(|c| plain_forward(&c.1, &cat(&s2, &a2)).pop().unwrap()).collect();
    let y = DMatrix::from_fn(7, 1, |i, _| {
        batch.rew[(i, 0)] as f64 + batch.discount[i] as f64 * q_next[0][i].min(q_next[1][i])
    });
    for (k, c) in critics.iter().enumerate() {
        let acts = plain_forward(&c.0, &cat(&s, &u));
        let d = (acts.last().unwrap() - &y) * (2.0 / 7.0); // ∂ mean (Q - y)²
        close(&ag.critics[k].grads, &plain_backward(&c.0, &acts, &d).0, &format!("critic {k} grads"));
    }
    let pi = plain_forward(&before.1, &s);
    let q1 = &ag.critics[0].online; // after its step, as TD3 uses it
    let qa = plain_forward(q1, &cat(&s, pi.last().unwrap()));
    let (_, dx) = plain_backward(q1, &qa, &DMatrix::from_element(7, 1, -1.0 / 7.0));
    let mut d_pi = dx.columns(o, a).into_owned();
    if bc_alpha > 0.0 {
        // L = -(α/mean|Q|)·mean Q + mean ||π||²
        let mean_abs_q = qa.last().unwrap().iter().map(|q| q.abs()).sum::<f64>() / 7.0;
        d_pi = d_pi * (bc_alpha / mean_abs_q) + pi.last().unwrap() * (2.0 / 7.0);
    }
    close(&ag.actor.grads, &plain_backward(&before.1, &pi, &d_pi).0, "actor grads");
    let polyak = |t: &Mlp, on: &Mlp| -> Vec<f64> {
        t.params.iter().zip(&on.params).map(|(&t, &o)| t as f64 + 0.005 * (o as f64 - t as f64)).collect()
    };
    close(&ag.actor.target.params, &polyak(&before.0, &ag.actor.online), "actor target");
    close(&ag.critics[1].target.params, &polyak(&critics[1].1, &ag.critics[1].online), "critic 1 target");
}

#[test]
fn smoothing_noise_is_clipped() {
    // a' must lie within ±noise_clip of π'(s') (before the [-1, 1] clip)
    let (mut ag, _) = agent(AgentParams { noise_clip: 0.05, policy_noise: 5.0, ..tiny(Algo::Td3) }, 2, 1, 1, 3, 4);
    let mut b = Batch::new(4, 2, 1, 1);
    b.next_obs.column_mut(0).fill(0.2);
    b.next_obs.column_mut(1).fill(0.1);
    let mut ws = ag.actor.target.workspace(1);
    ws.input_mut().copy_from_slice(&[0.2, 0.1]);
    ag.actor.target.forward(&mut ws);
    let clean = ws.output()[0];
    let eps = DMatrix::from_column_slice(4, 1, &[1.0, -1.0, 0.3, -2.0]); // σ̃ε = 5, -5, 1.5, -10
    ag.update(&b, &eps, Exec::IN_ORDER);
    for &a in ag.actor.ws_target.output().iter() {
        assert!((a - clean).abs() <= 0.05 + 1e-6 && a != clean);
    }
}

#[test]
fn same_seed_same_weights_different_seed_different() {
    let run = |seed: u64| {
        let (mut ag, mut l) = agent(tiny(Algo::Td3), 2, 1, 1, seed, seed + 100);
        let mut rb = Replay::new(50, 2, 1, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..50 {
            let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            rb.push(&s, &[rng.random_range(-1.0..1.0)], &[s[0]], &[s[1], s[0]], false, false);
        }
        for _ in 0..20 {
            l.update(&mut ag, &rb, None);
        }
        (ag.actor.online.params.clone(), ag.critics[1].online.params.clone())
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
    // the twin critics on two threads or one: the same weights, bit for bit
    let on = |threads| crate::rl::with_threads(threads, || run(1)).expect("pool");
    assert_eq!(on(2), on(1));
    assert_eq!(on(2), run(1));
}

/// Rows gathered ahead, beside the previous update, with a transition pushed in between
/// (3-step samples, a ring that wraps, episode ends): the weights of updates without, bit
/// for bit, on one thread and on two; so with a wrong length announced (gathered in vain).
#[test]
fn batches_gathered_ahead_are_those_of_a_plain_sample() {
    let run = |ahead: Option<bool>| {
        let p = AgentParams { n_step: 3, critic_per_term: true, ..tiny(Algo::Td3) };
        let (mut ag, mut l) = agent(p, 2, 1, 2, 4, 5);
        let mut rb = Replay::new(9, 2, 1, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for k in 0..40 {
            let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            rb.push(&s, &[rng.random_range(-1.0..1.0)], &[s[0], s[1]], &[s[1], s[0]], k % 7 == 6, k % 11 == 10);
            if k >= 2 {
                l.update(&mut ag, &rb, ahead.map(|wrong| if wrong { rb.len + 1 } else { rb.len_after_push() }));
            }
        }
        (ag.actor.online.params.clone(), ag.critics[1].online.params.clone())
    };
    let on = |threads, ahead| crate::rl::with_threads(threads, || run(ahead)).expect("pool");
    assert_eq!(on(1, Some(false)), on(1, None));
    assert_eq!(on(2, Some(false)), on(1, None));
    assert_eq!(on(2, Some(true)), on(1, None));
}

/// On two threads the learner times gathering ahead against in line over its first 1,000
/// updates, switching between them, and keeps one: the weights are those of one thread.
#[test]
fn the_gather_probe_decides_and_changes_no_number() {
    let run = || {
        let (mut ag, mut l) = agent(tiny(Algo::Td3), 2, 1, 1, 4, 5);
        let mut rb = Replay::new(64, 2, 1, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for k in 0..1_100 {
            let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            rb.push(&s, &[rng.random_range(-1.0..1.0)], &[s[0]], &[s[1], s[0]], k % 7 == 6, false);
            l.update(&mut ag, &rb, Some(rb.len_after_push()));
        }
        (l.probed(), ag.actor.online.params.clone(), ag.critics[1].online.params.clone())
    };
    let (one, two) = (crate::rl::with_threads(1, run).expect("pool"), crate::rl::with_threads(2, run).expect("pool"));
    assert!(!one.0 && two.0, "the probe runs on two threads only, and ends");
    assert_eq!((one.1, one.2), (two.1, two.2));
}

/// A row reads slots i..i+n-1: it changes when those meet the slots written since it was
/// gathered or the newest slot of then (where its walk stopped).
#[test]
fn rows_that_read_newly_written_slots_are_changed() {
    let mut rb = Replay::new(10, 1, 1, 1);
    for _ in 0..6 {
        rb.push(&[0.0], &[0.0], &[0.0], &[0.0], false, false);
    }
    let head_then = rb.head; // 6; newest then 5
    rb.push(&[0.0], &[0.0], &[0.0], &[0.0], false, false); // writes slot 6
    let changed: Vec<usize> = (0..10).filter(|&i| rb.changed_since(i, head_then, 3)).collect();
    assert_eq!(changed, vec![3, 4, 5, 6]);
    // across the ring's end: slot 0 written, slot 9 the newest then
    let mut rb = Replay::new(10, 1, 1, 1);
    for _ in 0..10 {
        rb.push(&[0.0], &[0.0], &[0.0], &[0.0], false, false);
    }
    rb.push(&[0.0], &[0.0], &[0.0], &[0.0], false, false);
    let changed: Vec<usize> = (0..10).filter(|&i| rb.changed_since(i, 0, 2)).collect();
    assert_eq!(changed, vec![0, 8, 9]);
}

/// A warm start from a policy takes its actor everywhere (online, target, average) and keeps
/// fresh critics; from an agent it takes the critics and their Adam moments too. A held
/// actor stays put over updates while the critics and their targets move; shapes that differ
/// are refused by name.
#[test]
fn warm_start_and_held_actor() {
    let p = AgentParams { actor_average_tau: 0.01, ..tiny(Algo::Td3) };
    let mut rb = Replay::new(8, 2, 1, 1);
    for i in 0..8 {
        let x = i as f32 / 8.0;
        rb.push(&[x, -x], &[0.5 - x], &[x], &[x, 0.1], false, false);
    }
    let train = || {
        let (mut ag, mut l) = agent(p.clone(), 2, 1, 1, 1, 2);
        for _ in 0..6 {
            l.update(&mut ag, &rb, None);
        }
        ag
    };
    let trained = train();
    let (mut fresh, _) = agent(p.clone(), 2, 1, 1, 7, 2);
    let critic0 = fresh.critics[0].online.params.clone();
    fresh.warm_start(WarmStart::Policy(trained.policy().clone())).unwrap();
    assert_eq!(fresh.actor.online, *trained.policy());
    assert_eq!(fresh.actor.target, *trained.policy());
    assert_eq!(fresh.policy(), trained.policy());
    assert_eq!(fresh.critics[0].online.params, critic0, "a policy brings no critics");

    let (mut whole, mut l2) = agent(p.clone(), 2, 1, 1, 7, 2);
    whole.warm_start(WarmStart::Agent(Box::new(train()))).unwrap();
    assert_eq!(whole.critics[1].online, trained.critics[1].online);
    assert_eq!(whole.critics[1].adam.m, trained.critics[1].adam.m);
    whole.hold_actor_for(4);
    let (actor, target, critic) =
        (whole.actor.online.clone(), whole.critics[0].target.clone(), whole.critics[0].online.clone());
    for _ in 0..4 {
        l2.update(&mut whole, &rb, None);
    }
    assert_eq!(whole.actor.online, actor, "held");
    assert_eq!(*whole.policy(), *trained.policy(), "the average too");
    assert_ne!(whole.critics[0].online, critic);
    assert_ne!(whole.critics[0].target, target, "the critics' targets follow");

    let (mut wide, _) = agent(AgentParams { actor_hidden: vec![16], ..p }, 2, 1, 1, 7, 2);
    let err = wide.warm_start(WarmStart::Policy(trained.policy().clone())).unwrap_err();
    assert!(err.contains("actor is [2, 8, 1]"), "{err}");
}

/// `actor_output_init` shrinks only the actor's last layer: its first policy is near zero,
/// its hidden layers and the critics are those of the default draw.
#[test]
fn a_small_output_init_starts_the_policy_near_zero() {
    let p = AgentParams { actor_hidden: vec![16, 16], ..tiny(Algo::Td3) };
    let small = AgentParams { actor_output_init: Some(3e-3), ..p.clone() };
    let (a, b) = (Agent::new(p, 6, 3, 1, 7), Agent::new(small, 6, 3, 1, 7));
    let (w_off, _) = a.actor.online.layer_offsets(2);
    assert_eq!(a.actor.online.params[..w_off], b.actor.online.params[..w_off]);
    assert!(b.actor.online.params[w_off..].iter().all(|w| w.abs() <= 3e-3));
    assert!(a.actor.online.params[w_off..].iter().any(|w| w.abs() > 0.1), "the default draw is wider");
    for (c, d) in a.critics.iter().zip(&b.critics) {
        assert_eq!(c.online.params, d.online.params);
    }
    assert_eq!(b.actor.target.params, b.actor.online.params);
    let (mut ws, obs) = (b.policy().workspace(1), [0.5f32, -1.0, 0.3, 2.0, 0.0, 1.0]);
    ws.input_mut().copy_from_slice(&obs);
    b.policy().forward(&mut ws);
    assert!(ws.output().iter().all(|a| a.abs() < 0.05), "{:?}", ws.output());
}

/// The contract between the maths and its execution: the learner's accelerated updates
/// (the next rows gathered ahead, the gather probe, the spinning helper, tasks side by side
/// or in order) give the weights of the plain loop (a sample, ε, `Exec::IN_ORDER`), bit for
/// bit, on one thread and on two, for TD3 and DDPG.
#[test]
fn accelerated_updates_equal_the_plain_loop_on_one_and_two_threads() {
    let p = |algo| AgentParams { n_step: 3, critic_per_term: true, policy_delay: 2, ..tiny(algo) };
    let weights = |ag: &Agent| -> Vec<Vec<f32>> {
        ag.nets().flat_map(|n| [n.online.params.clone(), n.target.params.clone()]).collect()
    };
    // a replay that fills (and wraps) while updating, as in training
    let transitions = |k: usize, rng: &mut ChaCha8Rng| {
        let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        (s, [rng.random_range(-1.0f32..1.0)], [s[0], s[1]], [s[1], s[0]], k % 7 == 6, k % 11 == 10)
    };
    const UPDATES: usize = 1_100; // past the probe's 1,000
    for algo in [Algo::Td3, Algo::Ddpg] {
        let plain = {
            let (mut ag, _) = agent(p(algo), 2, 1, 2, 4, 5);
            let (mut rb, mut rng, mut data) = (Replay::new(64, 2, 1, 2), ChaCha8Rng::seed_from_u64(5), rng3());
            let mut batch = Batch::new(4, 2, 1, 2);
            let mut eps = if ag.params.smoothing() { DMatrix::zeros(4, 1) } else { DMatrix::zeros(0, 0) };
            for k in 0..UPDATES {
                let (s, a, r, s2, term, trunc) = transitions(k, &mut data);
                rb.push(&s, &a, &r, &s2, term, trunc);
                rb.sample(&mut rng, &mut batch, 3, ag.params.gamma as f32);
                eps.iter_mut().for_each(|e| *e = rng.sample(StandardNormal));
                ag.update(&batch, &eps, Exec::IN_ORDER);
            }
            weights(&ag)
        };
        for threads in [1, 2] {
            for side_by_side in [false, true] {
                let run = || {
                    let (mut ag, mut l) = agent(p(algo), 2, 1, 2, 4, 5);
                    l.set_side_by_side(side_by_side);
                    let (mut rb, mut data) = (Replay::new(64, 2, 1, 2), rng3());
                    for k in 0..UPDATES {
                        let (s, a, r, s2, term, trunc) = transitions(k, &mut data);
                        rb.push(&s, &a, &r, &s2, term, trunc);
                        l.update(&mut ag, &rb, Some(rb.len_after_push()));
                    }
                    weights(&ag)
                };
                let got = crate::rl::with_threads(threads, run).expect("pool");
                assert!(got == plain, "{algo:?} on {threads} thread(s), side by side {side_by_side}");
            }
        }
    }
}

fn rng3() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(3)
}
