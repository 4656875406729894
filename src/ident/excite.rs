//! An excitation a user can replay on a machine in free space, and the simulator's answer.
//!
//! Each joint runs its own program, all four at once, offset in time: cycles of a slow
//! triangular ramp each way (where motion starts: the deadband), doublets of held commands
//! at several amplitudes (dead time, lag, speed limits) and a chirp of half-waves from 0.5 to
//! 2 Hz (the lag again). Each piece is sized on the given machine to move its joint at most
//! `STROKE_RAD` away and back: the half towards smaller angles lasts v+/v- of the other, so
//! on that machine each pair returns to where it started (v± its speed limits). Seed 0 holds
//! the designed levels; any other seed draws them (and the chirp's peak), so that a second log
//! is a different excitation, not the first one's commands again: a validation log.

use super::log::{Log, Segment};
use crate::sim::{ActuatorParams, Excavator, ExcavatorParams, N_JOINTS, SensorParams, Sensors};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest excursion a piece is sized for on the design machine, rad (17°).
pub const STROKE_RAD: f64 = 0.3;
/// Program cycles; `identify` holds out the last quarter of a log, about the last cycle.
const CYCLES: usize = 4;
/// Amplitudes of the held commands; cycle k uses three of them, rotated (seed 0).
const LEVELS: [f64; 5] = [0.12, 0.25, 0.45, 0.7, 1.0];
/// Where the other seeds draw a cycle's three held levels from, uniformly, one from each: low,
/// through a valve's rise, near its top (rotated over the cycles).
const DRAWN_LEVELS: [(f64, f64); 3] = [(0.1, 0.4), (0.4, 0.7), (0.7, 1.0)];
/// Peak command of the ramps and the chirp (seed 0; the others draw the chirp's from `DRAWN_CHIRP`).
const RAMP_PEAK: f64 = 0.3;
const CHIRP_PEAK: f64 = 0.45;
const DRAWN_CHIRP: (f64, f64) = (0.3, 0.6);
const REST_S: f64 = 0.5;
/// Largest ratio of a joint's two speed limits: a piece's return lasts v+/v- as long as it.
pub const MAX_SPEED_RATIO: f64 = 10.0;

/// One joint's commands, a piece at a time, at control period `dt_s`, sized on the design
/// machine's speed limits `v` (toward larger, smaller angles) and deadband (a linear valve:
/// sized on the machine's own curve, pieces on an S-shaped one get too short to identify it;
/// docs/identify.md).
struct Program {
    u: Vec<f64>,
    dt_s: f64,
    v: (f64, f64),
    deadband: f64,
}

impl Program {
    fn rest(&mut self, dur_s: f64) {
        self.piece(dur_s, |_| 0.0);
    }

    /// Commands `f(s)`, s ∈ (0, 1) the fraction of the piece, over `dur_s` in whole steps.
    fn piece(&mut self, dur_s: f64, f: impl Fn(f64) -> f64) -> Vec<f64> {
        let n = (dur_s / self.dt_s).round().max(1.0) as usize;
        let u: Vec<f64> = (0..n).map(|i| f((i as f64 + 0.5) / n as f64)).collect();
        self.u.extend(&u);
        u
    }

    /// Where `u` moves the joint on the design machine once settled, rad: Σ v·o(u)·dt.
    fn stroke(&self, u: &[f64]) -> f64 {
        let (vp, vn) = self.v;
        u.iter()
            .map(|&u| if u > 0.0 { vp * opening(u, self.deadband) } else { -vn * opening(-u, self.deadband) })
            .sum::<f64>()
            * self.dt_s
    }

    /// `shape` (peak 1) at `peak` over `dur_s`, then a rest, then the same shape the other way,
    /// lasting v+/v- as long, its peak solved (bisection) so that it moves the joint back by
    /// exactly as much.
    fn there_and_back(&mut self, shape: impl Fn(f64) -> f64 + Copy, peak: f64, dur_s: f64, rest_s: f64) {
        let out = self.piece(dur_s, |s| peak * shape(s));
        let want = self.stroke(&out);
        self.rest(rest_s);
        let n = (dur_s * self.v.0 / self.v.1 / self.dt_s).round().max(1.0) as usize;
        let back = |c: f64| (0..n).map(|i| -c * shape((i as f64 + 0.5) / n as f64)).collect::<Vec<f64>>();
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if -self.stroke(&back(mid)) < want { lo = mid } else { hi = mid }
        }
        self.u.extend(back(0.5 * (lo + hi)));
        self.rest(rest_s);
    }
}

/// Valve opening (a - δ)/(1 - δ) of a command a > 0 beyond the deadband δ.
fn opening(a: f64, deadband: f64) -> f64 {
    ((a - deadband) / (1.0 - deadband)).max(0.0)
}

/// The excitation commands for `exc`/`act` at `dt_s`, one row per control step, its levels
/// the designed ones (`seed` 0) or drawn from `seed`; the name of the joint whose speed limits
/// differ more than `MAX_SPEED_RATIO` (its return pieces would not end) or are not positive,
/// with the ratio, if one does.
pub fn commands(
    exc: &ExcavatorParams,
    act: &ActuatorParams,
    dt_s: f64,
    seed: u64,
) -> Result<Vec<[f64; N_JOINTS]>, (usize, f64)> {
    for j in 0..N_JOINTS {
        let (vp, vn) = exc.speed_limits(j);
        if !(vp > 0.0 && vn > 0.0 && vp / vn <= MAX_SPEED_RATIO && vn / vp <= MAX_SPEED_RATIO) {
            return Err((j, vp / vn));
        }
    }
    // a stream of its own: the sensors' noise draws from the same seed
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    let mut draw = |(lo, hi): (f64, f64), designed: f64| if seed == 0 { designed } else { rng.random_range(lo..hi) };
    let programs: Vec<Vec<f64>> = (0..N_JOINTS)
        .map(|j| {
            let db = act.deadband.of(j);
            let (vp, vn) = exc.speed_limits(j);
            let mut p = Program { u: Vec::new(), dt_s, v: (vp, vn), deadband: db };
            p.rest(1.0 + 0.35 * j as f64); // offset the joints' switching instants
            let triangle = |s: f64| 1.0 - (2.0 * s - 1.0).abs();
            let hold = |_: f64| 1.0;
            let half_sine = |s: f64| (std::f64::consts::PI * s).sin();
            for k in 0..CYCLES {
                // a triangle 0 -> RAMP_PEAK -> 0: its mean opening over the time above δ
                let ramp_open = opening(RAMP_PEAK, db) / 2.0 * (1.0 - db / RAMP_PEAK);
                p.there_and_back(triangle, RAMP_PEAK, (STROKE_RAD / (vp * ramp_open)).min(4.0), REST_S);
                for i in 0..3 {
                    let a = draw(DRAWN_LEVELS[(k + i) % 3], LEVELS[(k + 2 * i) % LEVELS.len()]);
                    p.there_and_back(hold, a, (STROKE_RAD / (vp * opening(a, db))).clamp(0.3, 1.5), REST_S);
                }
                let chirp = draw(DRAWN_CHIRP, CHIRP_PEAK);
                for w in 0..6 {
                    let f_hz = 0.5 * 4f64.powf(w as f64 / 5.0); // 0.5 .. 2 Hz
                    p.there_and_back(half_sine, chirp, 0.5 / f_hz, 0.0);
                }
                p.rest(REST_S);
            }
            p.u
        })
        .collect();
    let n = programs.iter().map(Vec::len).max().unwrap_or(0);
    Ok((0..n).map(|i| std::array::from_fn(|j| programs[j].get(i).copied().unwrap_or(0.0))).collect())
}

/// The machine's answer to `u`, from rest at `q0`, as its sensors read it: a log whose row 0 is
/// the rest state and row r the readings after command r (see `log`). `seed` seeds the noise.
pub fn answer(
    exc: &ExcavatorParams,
    act: &ActuatorParams,
    sensor: &SensorParams,
    dt_s: f64,
    q0: [f64; N_JOINTS],
    u: &[[f64; N_JOINTS]],
    seed: u64,
) -> Log {
    let mut m = Excavator::new(exc.clone(), act.clone(), dt_s);
    m.reset(q0);
    let mut sensors = Sensors::new(sensor.clone());
    sensors.reset(&m, seed);
    let mut seg = Segment::default();
    let mut push = |t: f64, u: [f64; N_JOINTS], s: &Sensors| {
        let r = s.read();
        seg.push(t, u, r.q, Some(r.pose.tip.into()));
    };
    push(0.0, [0.0; N_JOINTS], &sensors);
    for (i, ui) in u.iter().enumerate() {
        m.step(ui);
        sensors.record(&m);
        push((i + 1) as f64 * dt_s, *ui, &sensors);
    }
    Log { segments: vec![seg], dt_s, joints: [true; N_JOINTS], jitter_percent: 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the machine it is designed for, the excitation lasts 60-120 s, keeps every joint
    /// within its stroke of the start and inside its range, and uses both directions, at the
    /// designed levels and at drawn ones; a drawn one is another excitation.
    #[test]
    fn excitation_is_bounded_and_returns_on_its_design_machine() {
        let exc = ExcavatorParams::default();
        let act = ActuatorParams::default();
        assert_ne!(commands(&exc, &act, 0.05, 0).unwrap(), commands(&exc, &act, 0.05, 1).unwrap());
        assert_eq!(commands(&exc, &act, 0.05, 3).unwrap(), commands(&exc, &act, 0.05, 3).unwrap());
        for seed in [0, 1, 2] {
            bounded_and_returns(&exc, &act, seed);
        }
    }

    fn bounded_and_returns(exc: &ExcavatorParams, act: &ActuatorParams, seed: u64) {
        let q0 = exc.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
        let u = commands(exc, act, 0.05, seed).unwrap();
        let secs = u.len() as f64 * 0.05;
        assert!((60.0..=120.0).contains(&secs), "{secs} s");
        let log = answer(exc, act, &SensorParams::default(), 0.05, q0, &u, 0);
        let seg = &log.segments[0];
        for j in 0..N_JOINTS {
            let dev = seg.q.iter().map(|q| (q[j] - q0[j]).abs()).fold(0.0, f64::max);
            assert!(dev < 1.5 * STROKE_RAD, "joint {j} moves {dev} rad from its start");
            if let Some((lo, hi)) = exc.joint_range(j) {
                assert!(seg.q.iter().all(|q| q[j] > lo + 0.03 && q[j] < hi - 0.03), "joint {j} reaches a stop");
            }
            let end = (seg.q.last().unwrap()[j] - q0[j]).abs();
            assert!(end < 0.05, "joint {j} ends {end} rad from its start");
            assert!(u.iter().any(|r| r[j] > 0.7) && u.iter().any(|r| r[j] < -0.7), "joint {j}, seed {seed}");
        }
    }
}
