//! Replay: a log's commands free-run on a machine's model from each segment's first reading,
//! and how well the model explains the readings (the validation step of system
//! identification, MATLAB's `compare`): per joint the NRMSE fit
//! 100·(1 - ‖q - q̂‖ / ‖q - mean q‖) and the rmse.

use super::log::Log;
use crate::sim::kinematics::{JOINT_NAMES, wrap_angle};
use crate::sim::{Machine, N_JOINTS};
use serde::Serialize;

/// One joint's score.
#[derive(Clone, Debug, Serialize)]
pub struct JointFit {
    pub joint: &'static str,
    /// NRMSE fit, %: 100 is exact, 0 no better than the mean, negative worse; None when the
    /// joint does not move in the log.
    pub fit_percent: Option<f64>,
    pub rmse_rad: f64,
}

/// The free run of a log and its score per joint of the log.
#[derive(Clone, Debug, Serialize)]
pub struct Replay {
    pub rows: usize,
    pub segments: usize,
    pub joints: Vec<JointFit>,
    /// Per segment, per row: the model's reading, rad (the log's joints; the others at rest).
    #[serde(skip)]
    pub predicted: Vec<Vec<[f64; N_JOINTS]>>,
}

/// The angle a joint the log does not record rests at: mid-range (the swing at 0).
pub(crate) fn rest_angle(m: &Machine, j: usize) -> f64 {
    m.excavator.joint_range(j).map_or(0.0, |(lo, hi)| 0.5 * (lo + hi))
}

/// Free-run `log` on `m` at the log's sample period. Row r's command is held over the period
/// that ends at t_r; the readings lag the machine by `m.sensor.delay_s`.
pub fn replay(m: &Machine, log: &Log) -> Replay {
    replay_from(m, log, 0)
}

/// `replay` scored on the rows from `from` on (a row count over the whole log): the rows
/// before drive the channels' state (speeds, commands in flight), and the free run restarts
/// from the reading at row `from`, as from each later segment's first.
pub fn replay_from(m: &Machine, log: &Log, from: usize) -> Replay {
    let delay = m.sensor.delay_steps(log.dt_s);
    let on = |j: usize| log.joints[j];
    let mut first = 0; // the segment's first row in the whole log
    let mut scored = Vec::new(); // per segment, its first scored row
    let predicted: Vec<Vec<[f64; N_JOINTS]>> = log
        .segments
        .iter()
        .map(|s| {
            let start = from.saturating_sub(first).min(s.len());
            first += s.len();
            scored.push(start);
            let mut plant = m.plant(log.dt_s);
            plant.reset(std::array::from_fn(|j| if on(j) { s.q[0][j] } else { rest_angle(m, j) }));
            let mut states = vec![*plant.q()];
            // the reading at `start` shows the machine `delay` rows before (none to restart
            // from in a segment wholly before `from`)
            let at = (start > 0 && start < s.len()).then(|| start.saturating_sub(delay).max(1));
            for (r, u) in s.u.iter().enumerate().skip(1) {
                plant.step(&std::array::from_fn(|j| if on(j) { u[j] } else { 0.0 }));
                if Some(r) == at {
                    plant.place(std::array::from_fn(|j| if on(j) { s.q[start][j] } else { plant.q()[j] }));
                }
                states.push(*plant.q());
            }
            (0..s.len()).map(|r| states[r.saturating_sub(delay)]).collect()
        })
        .collect();
    let joints = (0..N_JOINTS)
        .filter(|&j| log.joints[j])
        .map(|j| {
            let q: Vec<f64> =
                log.segments.iter().zip(&scored).flat_map(|(s, &a)| s.q[a..].iter().map(move |q| q[j])).collect();
            let p: Vec<f64> =
                predicted.iter().zip(&scored).flat_map(|(p, &a)| p[a..].iter().map(move |q| q[j])).collect();
            let mean = q.iter().sum::<f64>() / q.len() as f64;
            let err: f64 = q.iter().zip(&p).map(|(a, b)| wrap_angle(a - b).powi(2)).sum();
            let spread: f64 = q.iter().map(|a| (a - mean).powi(2)).sum();
            let fit_percent = (spread > 1e-12 * q.len() as f64).then(|| 100.0 * (1.0 - (err / spread).sqrt()));
            JointFit { joint: JOINT_NAMES[j], fit_percent, rmse_rad: (err / q.len() as f64).sqrt() }
        })
        .collect();
    let n = scored.iter().zip(&log.segments).map(|(&a, s)| s.len() - a).sum();
    Replay { rows: n, segments: log.segments.len(), joints, predicted }
}

impl Replay {
    /// The scores as aligned text.
    pub fn table(&self) -> String {
        let mut s =
            format!("{} rows in {} segment(s), free run from each segment's first reading\n", self.rows, self.segments);
        s += &format!("{:<7} {:>11} {:>10}\n", "joint", "fit_percent", "rmse_rad");
        for j in &self.joints {
            let fit = j.fit_percent.map_or("-".to_string(), |f| format!("{f:.1}"));
            s += &format!("{:<7} {:>11} {:>10.4}\n", j.joint, fit, j.rmse_rad);
        }
        s
    }

    /// The free run beside the log, CSV: t_s, then per joint of the log q_J_rad and
    /// q_J_model_rad.
    pub fn to_csv(&self, log: &Log) -> String {
        let js: Vec<usize> = (0..N_JOINTS).filter(|&j| log.joints[j]).collect();
        let mut s = String::from("t_s");
        for &j in &js {
            s += &format!(",q_{0}_rad,q_{0}_model_rad", JOINT_NAMES[j]);
        }
        s += "\n";
        for (seg, pred) in log.segments.iter().zip(&self.predicted) {
            for ((t, q), p) in seg.t_s.iter().zip(&seg.q).zip(pred) {
                s += &t.to_string();
                for &j in &js {
                    s += &format!(",{},{}", q[j], p[j]);
                }
                s += "\n";
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::excite;
    use crate::sim::{ActuatorParams, PerJoint, SensorParams};

    /// The machine that wrote a log replays it exactly (fit 100 %); a wrong model scores less,
    /// and a log without the swing is scored on its joints only.
    #[test]
    fn the_true_machine_replays_its_log_and_a_wrong_one_does_not() {
        let m = Machine {
            actuator: ActuatorParams { dead_time_s: PerJoint::Four([0.1, 0.25, 0.2, 0.16]), ..Default::default() },
            sensor: SensorParams { delay_s: 0.05, ..Default::default() },
            ..Default::default()
        };
        let u = excite::commands(&m.excavator, &m.actuator, 0.05, 0).unwrap();
        let log = excite::answer(&m.excavator, &m.actuator, &m.sensor, 0.05, [0.0, 0.3, -1.6, -0.5], &u, 0);
        let r = replay(&m, &log);
        assert_eq!(r.joints.len(), 4);
        for j in &r.joints {
            assert!(j.fit_percent.unwrap() > 99.999 && j.rmse_rad < 1e-9, "{j:?}");
        }
        let slow = Machine { actuator: ActuatorParams { lag_s: 0.4.into(), ..m.actuator.clone() }, ..m.clone() };
        let r = replay(&slow, &log);
        assert!(r.joints.iter().skip(1).all(|j| j.fit_percent.unwrap() < 99.0), "{r:?}");
        let mut no_swing = log.clone();
        no_swing.joints[0] = false;
        let r = replay(&m, &Log::parse("l.csv", &no_swing.to_csv()).unwrap());
        assert_eq!(r.joints.iter().map(|j| j.joint).collect::<Vec<_>>(), ["boom", "arm", "bucket"]);
        assert!(r.joints.iter().all(|j| j.fit_percent.unwrap() > 99.9), "{}", r.table());
        // two segments, the readings late, scored from within the second: the first only drives
        let two = Log { segments: vec![log.segments[0].clone(), log.segments[0].clone()], ..log.clone() };
        let n = log.segments[0].len();
        let r = replay_from(&m, &two, n + 10);
        assert_eq!(r.rows, n - 10);
        assert!(r.joints.iter().all(|j| j.fit_percent.unwrap() > 99.9), "{}", r.table());
    }
}
