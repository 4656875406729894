//! The machine: kinematics plus one hydraulic channel per joint, stepped at the control rate.

use super::actuator::{ActuatorParams, Hydraulics};
use super::kinematics::{ExcavatorParams, N_JOINTS, Pose, wrap_angle};
use super::learned::{HISTORY, LearnedActuator};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A simulated excavator. Knows nothing of targets, rewards or learning.
#[derive(Clone, Debug)]
pub struct Excavator {
    pub params: ExcavatorParams,
    pub actuator: ActuatorParams,
    hyd: Hydraulics,
    /// Control period, s.
    pub control_dt_s: f64,
    /// Last commands applied, normalised [-1, 1] (the paper's U).
    pub u: [f64; N_JOINTS],
    pose: Pose,
    /// The learned actuator's state (`[actuator] learned`), none on the parametric plant.
    learned: Option<Box<LearnedState>>,
}

/// The learned correction beside the parametric channels (sim/learned.rs): the commands the
/// networks read, the integrated corrections c_j and the angles and speeds they give.
#[derive(Clone, Debug)]
struct LearnedState {
    model: Arc<LearnedActuator>,
    /// The last `HISTORY` commands; `head` is the newest.
    hist: [[f64; N_JOINTS]; HISTORY],
    head: usize,
    offset: [f64; N_JOINTS],
    q: [f64; N_JOINTS],
    v: [f64; N_JOINTS],
    /// Scratch of the networks' forward pass.
    x: Vec<f32>,
    buf: Vec<f32>,
}

/// What a learned plant holds beyond the parametric one's motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnedMotion {
    /// The last commands, newest first.
    pub hist: Vec<[f64; N_JOINTS]>,
    /// The integrated corrections c_j, rad.
    pub offset: [f64; N_JOINTS],
}

/// What a machine in motion holds beyond its parameters (what a checkpoint saves): the last
/// commands, the joints' angles and speeds, and the speed targets still in the dead time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub u: [f64; N_JOINTS],
    pub q: [f64; N_JOINTS],
    pub qdot: [f64; N_JOINTS],
    /// One per sub-step of the longest dead time, oldest first.
    pub in_flight: Vec<[f64; N_JOINTS]>,
    /// A learned plant's command history and corrections (`q`, `qdot` are then its
    /// parametric channels').
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learned: Option<LearnedMotion>,
}

impl Excavator {
    pub fn motion(&self) -> Motion {
        let learned = self
            .learned
            .as_ref()
            .map(|l| LearnedMotion { hist: (0..HISTORY).map(|k| l.hist_at(k)).collect(), offset: l.offset });
        Motion { u: self.u, q: self.hyd.q, qdot: self.hyd.v, in_flight: self.hyd.in_flight(), learned }
    }

    /// Continue from `m`, saved of a machine with these parameters; why not, if it cannot (a
    /// dead-time line of another length, a value not finite or out of range).
    pub fn set_motion(&mut self, m: &Motion) -> Result<(), String> {
        if !m.u.iter().all(|u| u.is_finite() && u.abs() <= 1.0) {
            return Err("a command that is not finite or outside [-1, 1]".into());
        }
        self.hyd.set_state(m.q, m.qdot, &m.in_flight)?;
        match (&mut self.learned, &m.learned) {
            (None, None) => {}
            (Some(l), Some(lm)) => {
                let finite = lm.offset.iter().chain(lm.hist.iter().flatten()).all(|x| x.is_finite());
                if lm.hist.len() != HISTORY || !finite {
                    return Err(format!(
                        "a learned plant's history of {} commands (expected {HISTORY}) or a value not finite",
                        lm.hist.len()
                    ));
                }
                for (k, u) in lm.hist.iter().enumerate() {
                    l.hist[slot(l.head, k)] = *u;
                }
                l.offset = lm.offset;
                l.settle(&self.hyd.q, &self.hyd.v, &self.params, &[0.0; N_JOINTS]);
            }
            _ => return Err("a learned plant's state where the machine has none, or none where it has".into()),
        }
        self.u = m.u;
        self.pose = self.params.forward(self.q());
        Ok(())
    }

    pub fn new(params: ExcavatorParams, actuator: ActuatorParams, control_dt_s: f64) -> Self {
        let hyd = Hydraulics::new(&params, &actuator, control_dt_s);
        let pose = params.forward(&hyd.q);
        let learned = actuator.learned.as_ref().map(|l| {
            let model = l.model.clone().expect("a learned actuator is read with its config");
            let (x, buf) = model.scratch();
            let z = [0.0; N_JOINTS];
            Box::new(LearnedState { model, hist: [z; HISTORY], head: 0, offset: z, q: z, v: z, x, buf })
        });
        Self { params, actuator, hyd, control_dt_s, u: [0.0; N_JOINTS], pose, learned }
    }

    /// Place the machine at rest at joint angles `q`, rad.
    pub fn reset(&mut self, q: [f64; N_JOINTS]) {
        self.hyd.reset(q);
        self.u = [0.0; N_JOINTS];
        if let Some(l) = &mut self.learned {
            l.hist = [[0.0; N_JOINTS]; HISTORY];
            l.offset = [0.0; N_JOINTS];
            l.settle(&self.hyd.q, &self.hyd.v, &self.params, &[0.0; N_JOINTS]);
        }
        self.pose = self.params.forward(&self.hyd.q);
    }

    /// Move the joints to `q`, rad, keeping the channels' state (speeds, commands in flight):
    /// a free run restarted from a reading.
    pub fn place(&mut self, q: [f64; N_JOINTS]) {
        self.hyd.q = q;
        self.hyd.q[0] = wrap_angle(q[0]);
        if let Some(l) = &mut self.learned {
            l.offset = [0.0; N_JOINTS];
            l.settle(&self.hyd.q, &self.hyd.v, &self.params, &[0.0; N_JOINTS]);
        }
        self.pose = self.params.forward(&self.hyd.q);
    }

    /// Apply the commands for one control period.
    pub fn step(&mut self, u: &[f64; N_JOINTS]) {
        self.u = u.map(|x| x.clamp(-1.0, 1.0));
        let Some(l) = &mut self.learned else {
            self.hyd.step(&self.u, self.actuator.substeps);
            self.pose = self.params.forward(&self.hyd.q);
            return;
        };
        // r_j from the channel's state before the step, then θ = θ^c + c (sim/learned.rs)
        l.head = (l.head + 1) % HISTORY;
        l.hist[l.head] = self.u;
        let r = l.corrections(&self.hyd.q, &self.hyd.v);
        self.hyd.step(&self.u, self.actuator.substeps);
        for (c, r) in l.offset.iter_mut().zip(&r) {
            *c += self.control_dt_s * r;
        }
        l.settle(&self.hyd.q, &self.hyd.v, &self.params, &r);
        self.pose = self.params.forward(&l.q);
    }

    /// Joint angles, rad.
    pub fn q(&self) -> &[f64; N_JOINTS] {
        self.learned.as_ref().map_or(&self.hyd.q, |l| &l.q)
    }

    /// Joint speeds, rad/s.
    pub fn qdot(&self) -> &[f64; N_JOINTS] {
        self.learned.as_ref().map_or(&self.hyd.v, |l| &l.v)
    }

    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Speed target (after deadband and limits) a command would give on joint `j`, rad/s.
    pub fn speed_target(&self, j: usize, u: f64) -> f64 {
        self.hyd.speed_target(j, u)
    }
}

/// The slot of the command `k` periods back in a history whose newest is at `head`.
fn slot(head: usize, k: usize) -> usize {
    (head + HISTORY - k) % HISTORY
}

impl LearnedState {
    /// The command `k` periods back.
    fn hist_at(&self, k: usize) -> [f64; N_JOINTS] {
        self.hist[slot(self.head, k)]
    }

    /// r_j of each joint with a network at the channel's angles `q` and speeds `v`, rad/s.
    fn corrections(&mut self, q: &[f64; N_JOINTS], v: &[f64; N_JOINTS]) -> [f64; N_JOINTS] {
        let mut r = [0.0; N_JOINTS];
        let (hist, head) = (self.hist, self.head);
        let at = |k: usize| hist[slot(head, k)];
        for (j, net) in self.model.nets.iter().enumerate() {
            let Some(net) = net else { continue };
            super::learned::features(&self.model.inputs, at, q[j], v[j], &mut self.x);
            r[j] = net.correction(&self.x, &mut self.buf);
        }
        r
    }

    /// θ = θ^c + c within each joint's range (a correction past an end stop is dropped, so
    /// that it does not wind up), and the speeds v^c + r.
    fn settle(&mut self, qc: &[f64; N_JOINTS], vc: &[f64; N_JOINTS], e: &ExcavatorParams, r: &[f64; N_JOINTS]) {
        for j in 0..N_JOINTS {
            let q = qc[j] + self.offset[j];
            self.q[j] = match e.joint_range(j) {
                Some((lo, hi)) => q.clamp(lo, hi),
                None => wrap_angle(q),
            };
            if self.q[j] != q && e.joint_range(j).is_some() {
                self.offset[j] = self.q[j] - qc[j];
            }
            self.v[j] = vc[j] + r[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::learned::{JointNet, Learned, n_inputs};

    /// A learned plant whose networks are random (not zero), all joints' commands as inputs.
    fn learned_plant(zero: bool) -> Excavator {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let inputs = [true; N_JOINTS];
        let n_in = n_inputs(&inputs);
        let count = crate::sim::learned::param_count(n_in);
        let net = |rng: &mut rand::rngs::StdRng| {
            let params = (0..count).map(|_| if zero { 0.0 } else { rng.random_range(-0.3..0.3) }).collect();
            JointNet::new(params, vec![0.0; n_in], vec![1.0; n_in], 0.2)
        };
        let model = LearnedActuator { inputs, nets: std::array::from_fn(|_| Some(net(&mut rng))) };
        let act = ActuatorParams {
            learned: Some(Learned { path: "x".into(), model: Some(Arc::new(model)) }),
            ..Default::default()
        };
        Excavator::new(ExcavatorParams::default(), act, 0.05)
    }

    fn drive(m: &mut Excavator, steps: std::ops::Range<usize>) -> Vec<[f64; N_JOINTS]> {
        steps
            .map(|k| {
                let t = k as f64 * 0.05;
                m.step(&[0.6 * t.sin(), 0.8 * (0.7 * t).cos(), -0.5 * (1.3 * t).sin(), 0.9 * (0.4 * t).sin()]);
                *m.q()
            })
            .collect()
    }

    /// Networks of zero output are the parametric plant bit for bit.
    #[test]
    fn zero_networks_are_the_parametric_plant() {
        let q0 = [0.1, 0.5, -1.2, -0.8];
        let (mut a, mut b) =
            (learned_plant(true), Excavator::new(ExcavatorParams::default(), ActuatorParams::default(), 0.05));
        a.reset(q0);
        b.reset(q0);
        for (x, y) in drive(&mut a, 0..200).iter().zip(drive(&mut b, 0..200)) {
            assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        }
    }

    /// Without commands a learned plant stays at rest; driven, it leaves the parametric
    /// plant; saved and restored mid-run, it goes on bit for bit.
    #[test]
    fn learned_plant_rests_moves_and_resumes() {
        let q0 = [0.1, 0.5, -1.2, -0.8];
        let mut m = learned_plant(false);
        m.reset(q0);
        for _ in 0..50 {
            m.step(&[0.0; N_JOINTS]);
        }
        assert_eq!(*m.q(), q0);
        let mut plain = Excavator::new(ExcavatorParams::default(), ActuatorParams::default(), 0.05);
        plain.reset(q0);
        let (got, parametric) = (drive(&mut m, 0..100), drive(&mut plain, 0..100));
        assert!((got[99][1] - parametric[99][1]).abs() > 1e-3, "{:?} {:?}", got[99], parametric[99]);
        let saved: Motion = serde_json::from_str(&serde_json::to_string(&m.motion()).unwrap()).unwrap();
        let mut resumed = learned_plant(false);
        resumed.set_motion(&saved).unwrap();
        assert_eq!(resumed.q(), m.q());
        let (a, b) = (drive(&mut m, 100..200), drive(&mut resumed, 100..200));
        assert_eq!(a, b);
        // a parametric plant's state on a learned plant is refused, as the reverse
        let mut other = learned_plant(false);
        assert!(other.set_motion(&plain.motion()).is_err());
    }
}
