//! What a controller reads of the machine (the `[sensor]` config section): joint angles and
//! speeds and the pose computed from them, with optional Gaussian noise and a delay. The
//! machine itself (and so the reward and the scoring) stays the true one.

use super::excavator::Excavator;
use super::kinematics::{N_JOINTS, Pose};
use crate::limits::{Bad, check, non_negative};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The `[sensor]` config section; all zero (the default) = the true state, at once.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// Standard deviation of the noise on each joint angle reading, rad (an encoder's error);
    /// the pose is computed from the noisy angles.
    pub joint_noise_rad: f64,
    /// Standard deviation of a further noise on each coordinate of the tip position, m (a tip
    /// tracker's error on top of the angles').
    pub tip_noise_m: f64,
    /// Age of every reading, s, rounded to control steps: the controller acts on the state
    /// this long ago.
    pub delay_s: f64,
}

impl SensorParams {
    /// The `[sensor]` section's own checks; the line holds one reading per control step of
    /// the delay.
    pub fn check(&self) -> Result<(), Bad> {
        non_negative(self.joint_noise_rad, "sensor.joint_noise_rad")?;
        non_negative(self.tip_noise_m, "sensor.tip_noise_m")?;
        non_negative(self.delay_s, "sensor.delay_s")?;
        let max = crate::limits::MAX_SENSOR_DELAY_S;
        let got = crate::limits::num(self.delay_s);
        check(self.delay_s <= max, "sensor.delay_s", format!("must be at most {max} s, got {got}"))
    }
}

impl Default for SensorParams {
    fn default() -> Self {
        Self { joint_noise_rad: 0.0, tip_noise_m: 0.0, delay_s: 0.0 }
    }
}

impl SensorParams {
    pub fn is_ideal(&self) -> bool {
        *self == Self::default()
    }

    /// Delay in control steps of `dt_s`.
    pub fn delay_steps(&self, dt_s: f64) -> usize {
        (self.delay_s / dt_s).round() as usize
    }
}

/// One reading of the machine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// Joint angles, rad.
    pub q: [f64; N_JOINTS],
    /// Joint speeds, rad/s (delayed, not noised).
    pub qdot: [f64; N_JOINTS],
    /// Forward kinematics of `q`, the tip with its own noise.
    pub pose: Pose,
}

impl Reading {
    /// The true state.
    pub fn of(m: &Excavator) -> Self {
        Self { q: *m.q(), qdot: *m.qdot(), pose: *m.pose() }
    }
}

/// What sensors hold beyond their parameters (what a checkpoint saves).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorState {
    pub rng: ChaCha8Rng,
    /// Oldest first; the first is what is read.
    pub in_flight: Vec<Reading>,
}

/// The sensors of one machine: their noise source and the readings in flight.
#[derive(Clone, Debug)]
pub struct Sensors {
    pub params: SensorParams,
    rng: ChaCha8Rng,
    /// The last `delay_steps + 1` readings, oldest first; the front is what is read.
    line: VecDeque<Reading>,
}

impl Default for Sensors {
    fn default() -> Self {
        Self::new(SensorParams::default())
    }
}

impl Sensors {
    pub fn new(params: SensorParams) -> Self {
        Self { params, rng: ChaCha8Rng::seed_from_u64(0), line: VecDeque::new() }
    }

    /// A machine at rest: the line holds only readings of its state now, the noise restarts
    /// from `seed`.
    pub fn reset(&mut self, m: &Excavator, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.line.clear();
        let n = self.params.delay_steps(m.control_dt_s) + 1;
        for _ in 0..n {
            let r = self.sample(m);
            self.line.push_back(r);
        }
    }

    /// Take the machine's state after a step into the line.
    pub fn record(&mut self, m: &Excavator) {
        let r = self.sample(m);
        if self.line.len() > self.params.delay_steps(m.control_dt_s) {
            self.line.pop_front();
        }
        self.line.push_back(r);
    }

    /// The noise source and the readings in flight, oldest first.
    pub fn state(&self) -> SensorState {
        SensorState { rng: self.rng.clone(), in_flight: self.line.iter().copied().collect() }
    }

    /// Continue from `s`, saved of sensors with these parameters at control period `dt_s`;
    /// why not, if it cannot (no reading, more than the delay holds, a value not finite).
    pub fn set_state(&mut self, s: &SensorState, dt_s: f64) -> Result<(), String> {
        let n = s.in_flight.len();
        if n == 0 {
            return Err("no sensor reading (the line was never reset)".into());
        }
        if n > self.params.delay_steps(dt_s) + 1 {
            return Err(format!("{n} sensor readings in flight, more than the delay holds"));
        }
        let finite = |r: &Reading| r.q.iter().chain(&r.qdot).chain(r.pose.tip.iter()).all(|v| v.is_finite());
        if !s.in_flight.iter().all(finite) {
            return Err("a sensor reading that is not finite".into());
        }
        self.rng = s.rng.clone();
        self.line = s.in_flight.iter().copied().collect();
        Ok(())
    }

    /// `r` as the one reading in flight: what is read now (a machine read from outside).
    pub fn hold(&mut self, r: Reading) {
        self.line.clear();
        self.line.push_back(r);
    }

    /// No reading yet (never reset).
    pub fn is_empty(&self) -> bool {
        self.line.is_empty()
    }

    /// What the controller reads now (the state `delay_s` ago, with its noise).
    pub fn read(&self) -> &Reading {
        self.line.front().expect("reset before reading")
    }

    fn sample(&mut self, m: &Excavator) -> Reading {
        let p = &self.params;
        if p.joint_noise_rad == 0.0 && p.tip_noise_m == 0.0 {
            return Reading::of(m);
        }
        let mut normal =
            |sd: f64| if sd > 0.0 { Normal::new(0.0, sd).expect("sd > 0").sample(&mut self.rng) } else { 0.0 };
        let q: [f64; N_JOINTS] = std::array::from_fn(|j| m.q()[j] + normal(p.joint_noise_rad));
        let mut pose = if p.joint_noise_rad > 0.0 { m.params.forward(&q) } else { *m.pose() };
        pose.tip += nalgebra::Vector3::from_fn(|_, _| normal(p.tip_noise_m));
        Reading { q, qdot: *m.qdot(), pose }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ActuatorParams, ExcavatorParams};

    /// A saved line without a reading is refused (reading it would panic), one longer than
    /// the delay holds or not finite too; a reset one restores.
    #[test]
    fn a_restored_line_must_hold_a_reading() {
        let mut s = Sensors::new(SensorParams { delay_s: 0.1, ..Default::default() });
        let empty = s.state();
        assert!(s.set_state(&empty, 0.05).unwrap_err().contains("no sensor reading"));
        s.reset(&Excavator::new(ExcavatorParams::default(), ActuatorParams::default(), 0.05), 0);
        let mut saved = s.state();
        assert_eq!(s.set_state(&saved, 0.05), Ok(()));
        assert_eq!(s.state(), saved);
        saved.in_flight.push(saved.in_flight[0]);
        assert!(s.set_state(&saved, 0.05).unwrap_err().contains("more than the delay"));
        saved.in_flight.truncate(1);
        saved.in_flight[0].pose.tip.x = f64::NAN;
        assert!(s.set_state(&saved, 0.05).unwrap_err().contains("not finite"));
    }

    fn machine() -> Excavator {
        let mut m = Excavator::new(ExcavatorParams::default(), ActuatorParams::default(), 0.05);
        m.reset([0.1, 0.3, -1.6, 0.2]);
        m
    }

    #[test]
    fn ideal_sensors_read_the_true_state() {
        let mut m = machine();
        let mut s = Sensors::new(SensorParams::default());
        s.reset(&m, 7);
        for _ in 0..5 {
            m.step(&[0.5, -0.3, 0.4, 0.2]);
            s.record(&m);
            assert_eq!(*s.read(), Reading::of(&m));
        }
    }

    /// A delay of d steps reads the state of d steps before, exactly.
    #[test]
    fn delayed_readings_are_the_state_of_delay_steps_ago() {
        let mut m = machine();
        let mut s = Sensors::new(SensorParams { delay_s: 0.1, ..Default::default() });
        s.reset(&m, 7);
        let mut truth = vec![Reading::of(&m); 2];
        for k in 0..8 {
            m.step(&[0.5, -0.3, 0.4, (k as f64 * 0.7).sin()]);
            s.record(&m);
            truth.push(Reading::of(&m));
            assert_eq!(*s.read(), truth[truth.len() - 3], "step {k}");
        }
    }

    /// The noise has the configured spread, the pose follows the noisy angles, the speeds
    /// stay exact, and a seed gives the same sequence again.
    #[test]
    fn noise_has_its_standard_deviation_and_repeats_with_its_seed() {
        let m = machine();
        let params = SensorParams { joint_noise_rad: 0.002, tip_noise_m: 0.01, delay_s: 0.0 };
        let mut s = Sensors::new(params);
        s.reset(&m, 3);
        let n = 4000;
        let (mut sq_q, mut sq_tip) = (0.0, 0.0);
        let mut first = Vec::new();
        for _ in 0..n {
            s.record(&m);
            let r = *s.read();
            first.push(r);
            sq_q += (r.q[1] - m.q()[1]).powi(2);
            let fk_tip = m.params.forward(&r.q).tip;
            sq_tip += (r.pose.tip - fk_tip).x.powi(2);
            assert_eq!(r.pose.arm_tip, m.params.forward(&r.q).arm_tip);
            assert_eq!(r.qdot, *m.qdot());
        }
        let (sd_q, sd_tip) = ((sq_q / n as f64).sqrt(), (sq_tip / n as f64).sqrt());
        assert!((sd_q / 0.002 - 1.0).abs() < 0.05, "{sd_q}");
        assert!((sd_tip / 0.01 - 1.0).abs() < 0.05, "{sd_tip}");
        s.reset(&m, 3);
        for r in &first[..10] {
            s.record(&m);
            assert_eq!(s.read(), r);
        }
    }
}
