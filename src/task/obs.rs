//! The observation, declared once: each feature's name, width, scale and the code that
//! writes it. `obs_dim`, the model file's `obs_layout`, config validation and the feature
//! table of docs/config.md all derive from `FEATURES`.
//!
//! A config lists the features its observation holds (`[env.obs] features`); the observation
//! is their values in that order. Table I's 17 inputs are the first five features.

use super::terms::TermErrors;
use crate::limits::Bad;
use crate::sim::kinematics::joint_delta;
use crate::sim::{ExcavatorParams, N_JOINTS, Reading};
use nalgebra::Vector3;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::cell::Cell;
use std::f64::consts::PI;

/// Observation scale of positions, m (positions are divided by it).
pub const POS_SCALE_M: f64 = 5.0;
/// Observation scale of angles, rad.
pub const ANGLE_SCALE_RAD: f64 = PI;
/// Observation scale of target velocities, m/s.
pub const VEL_SCALE_M_S: f64 = 0.5;
/// Observation scale of the tip error P̂ - P, m: finer than `POS_SCALE_M` (1 cm → 0.02).
pub const ERR_SCALE_M: f64 = 0.5;

/// The `[env.obs]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObsParams {
    /// The features, in order (names of `FEATURES`).
    pub features: Vec<FeatureId>,
    /// tanh scale of `fine_error` and `term_errors`, m: tanh(e / scale).
    pub fine_error_scale_m: f64,
    /// tanh scale of the joint errors of `joint_target`, rad.
    pub joint_target_scale_rad: f64,
    /// How many past commands `past_commands` holds.
    pub past_commands: usize,
    /// How far ahead `target_preview` looks, s (rounded to control steps).
    pub preview_s: f64,
}

impl Default for ObsParams {
    fn default() -> Self {
        Self {
            features: FEATURES[..5].iter().map(|f| FeatureId::by_name(f.name).expect("declared")).collect(),
            fine_error_scale_m: 0.05,
            joint_target_scale_rad: 0.01,
            past_commands: 3,
            preview_s: 0.45,
        }
    }
}

impl ObsParams {
    pub fn obs_dim(&self) -> usize {
        self.features.iter().map(|f| (f.feature().width)(self)).sum()
    }

    pub fn has(&self, id: FeatureId) -> bool {
        self.features.contains(&id)
    }

    /// The layout a model file carries: one entry per feature, widths summing to `obs_dim`.
    pub fn layout(&self) -> Vec<LayoutEntry> {
        self.features
            .iter()
            .map(|id| {
                let f = id.feature();
                LayoutEntry { name: f.name, width: (f.width)(self), scale: (f.scale)(self), unit: f.unit, doc: f.doc }
            })
            .collect()
    }

    /// Write the observation of `v` into `obs` (`obs_dim` values).
    pub fn write(&self, v: &View, obs: &mut [f32]) {
        let mut k = 0;
        for id in &self.features {
            let f = id.feature();
            let w = (f.width)(self);
            (f.write)(v, self, &mut obs[k..k + w]);
            k += w;
        }
    }

    /// The `[env.obs]` section's own checks.
    pub fn check(&self) -> Result<(), Bad> {
        if self.features.is_empty() {
            return Err(Bad("env.obs.features".into(), "needs at least one feature".into()));
        }
        for (i, f) in self.features.iter().enumerate() {
            if self.features[..i].contains(f) {
                return Err(Bad("env.obs.features".into(), format!("lists `{}` twice", f.feature().name)));
            }
        }
        let positive = |x: f64| x > 0.0 && x.is_finite();
        if !positive(self.fine_error_scale_m) {
            return Err(Bad(
                "env.obs.fine_error_scale_m".into(),
                format!("must be > 0, got {}", self.fine_error_scale_m),
            ));
        }
        if !positive(self.joint_target_scale_rad) {
            let got = self.joint_target_scale_rad;
            return Err(Bad("env.obs.joint_target_scale_rad".into(), format!("must be > 0, got {got}")));
        }
        if !(1..=16).contains(&self.past_commands) {
            return Err(Bad("env.obs.past_commands".into(), format!("must be in 1..=16, got {}", self.past_commands)));
        }
        // the generator runs this far ahead of the target: a few seconds at most
        if !(self.preview_s > 0.0 && self.preview_s <= 10.0) {
            return Err(Bad("env.obs.preview_s".into(), format!("must be in (0, 10] s, got {}", self.preview_s)));
        }
        Ok(())
    }
}

/// What the features read: the sensors' reading of the machine, the target and the
/// commands, after a step.
pub struct View<'a> {
    /// The machine as the sensors read it (`[sensor]`: possibly noisy and late).
    pub reading: &'a Reading,
    /// Control period, s.
    pub control_dt_s: f64,
    pub target: &'a Vector3<f64>,
    pub target_vel: &'a Vector3<f64>,
    /// The target `preview_s` ahead, P̂(t + preview_s).
    pub preview: &'a Vector3<f64>,
    /// The reward's term errors of the read pose (computed once per step by the env).
    pub errors: &'a TermErrors,
    /// The current action U, actor units.
    pub action: &'a [f64; N_JOINTS],
    /// The actions before U, newest first (`past_commands` of them).
    pub past: &'a [[f64; N_JOINTS]],
    /// The reference's action for the next step, actor units (`env.residual`).
    pub reference: &'a [f64; N_JOINTS],
    /// The machine the controller side assumes: the joint-space view's IK geometry and the
    /// speed limits that scale the joint speeds (never a randomised episode's variant).
    pub model: &'a ExcavatorParams,
    /// The last IK of `joint_target`, kept by the env between steps.
    pub ik: &'a IkMemo,
}

/// One IK result of `model` kept with the bits of its point. `joint_target` solves for P̂ and
/// P̂ + v̂·dt, and the target moves by exactly v̂·dt (`Target::advance`) or holds still, so
/// the step after asks for the point just solved: half the IK calls (each two atan2, an acos)
/// become a lookup, bit for bit. The owner clears it when `model` changes.
#[derive(Clone, Debug, Default)]
pub struct IkMemo(Cell<Option<IkEntry>>);

/// A point's bits and its IK (None: out of reach).
type IkEntry = ([u64; 3], Option<[f64; N_JOINTS]>);

impl IkMemo {
    /// `model.vertical_angles(p)`, None out of reach.
    pub fn vertical_angles(&self, model: &ExcavatorParams, p: &Vector3<f64>) -> Option<[f64; N_JOINTS]> {
        let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        match self.0.get() {
            Some((k, q)) if k == key => q,
            _ => {
                let q = model.vertical_angles(p).ok();
                self.0.set(Some((key, q)));
                q
            }
        }
    }

    pub fn clear(&self) {
        self.0.set(None);
    }
}

/// One feature of the observation.
pub struct Feature {
    /// Its name in configs (`env.obs.features`) and in the model file's `obs_layout`.
    pub name: &'static str,
    /// What it holds and how it is scaled.
    pub doc: &'static str,
    /// The unit of `scale`.
    pub unit: &'static str,
    pub width: fn(&ObsParams) -> usize,
    /// The one number the values are divided by (inside the tanh, for the fine views).
    pub scale: fn(&ObsParams) -> Option<f64>,
    pub write: fn(&View, &ObsParams, &mut [f32]),
}

fn put(o: &mut [f32], vals: impl IntoIterator<Item = f64>) {
    o.iter_mut().zip(vals).for_each(|(o, v)| *o = v as f32);
}

/// Every feature there is, in the order of the recommended preset's observation.
pub const FEATURES: [Feature; 14] = [
    Feature {
        name: "tip",
        doc: "bucket tip position P (x, y, z) / scale",
        unit: "m",
        width: |_| 3,
        scale: |_| Some(POS_SCALE_M),
        write: |v, _, o| put(o, v.reading.pose.tip.iter().map(|x| x / POS_SCALE_M)),
    },
    Feature {
        name: "target",
        doc: "target P̂ (x, y, z) / scale",
        unit: "m",
        width: |_| 3,
        scale: |_| Some(POS_SCALE_M),
        write: |v, _, o| put(o, v.target.iter().map(|x| x / POS_SCALE_M)),
    },
    Feature {
        name: "commands",
        doc: "current commands U (swing, boom, arm, bucket), actor units in [-1, 1]",
        unit: "",
        width: |_| N_JOINTS,
        scale: |_| None,
        write: |v, _, o| put(o, v.action.iter().copied()),
    },
    Feature {
        name: "joint_angles",
        doc: "joint angles q (swing, boom, arm, bucket) / scale",
        unit: "rad",
        width: |_| N_JOINTS,
        scale: |_| Some(ANGLE_SCALE_RAD),
        write: |v, _, o| put(o, v.reading.q.iter().map(|q| q / ANGLE_SCALE_RAD)),
    },
    Feature {
        name: "arm_tip",
        doc: "arm tip (bucket pivot) p^{bm·arm} (x, y, z) / scale",
        unit: "m",
        width: |_| 3,
        scale: |_| Some(POS_SCALE_M),
        write: |v, _, o| put(o, v.reading.pose.arm_tip.iter().map(|x| x / POS_SCALE_M)),
    },
    Feature {
        name: "target_velocity",
        doc: "target velocity (x, y, z) / scale",
        unit: "m/s",
        width: |_| 3,
        scale: |_| Some(VEL_SCALE_M_S),
        write: |v, _, o| put(o, v.target_vel.iter().map(|x| x / VEL_SCALE_M_S)),
    },
    Feature {
        name: "tip_error",
        doc: "tip error P̂ - P (x, y, z) / scale",
        unit: "m",
        width: |_| 3,
        scale: |_| Some(ERR_SCALE_M),
        write: |v, _, o| put(o, (v.target - v.reading.pose.tip).iter().map(|x| x / ERR_SCALE_M)),
    },
    Feature {
        name: "fine_error",
        doc: "fine view of the tip error, tanh((P̂ - P) / scale) (x, y, z)",
        unit: "m",
        width: |_| 3,
        scale: |p| Some(p.fine_error_scale_m),
        write: |v, p, o| {
            let e = v.target - v.reading.pose.tip;
            put(o, e.iter().map(|x| (x / p.fine_error_scale_m).tanh()))
        },
    },
    Feature {
        name: "term_errors",
        doc: "the reward terms' own errors, each tanh(e / scale): the swing's arc \
              wrap(θ̂ - θ)·l̂_xy, the bucket pivot's error to p̂^{bm·arm} along the reach and in \
              height, the tip's error to p̂^{bkt} along the reach and in height",
        unit: "m",
        width: |_| 5,
        scale: |p| Some(p.fine_error_scale_m),
        write: |v, p, o| {
            let (e, swing) = (v.errors, v.reading.q[0]);
            let radial = Vector3::new(swing.cos(), swing.sin(), 0.0); // current swing direction
            let arc = e.swing_rad * v.target.xy().norm(); // d^swg · l̂_xy, signed
            let (arm, bkt) = (e.arm_tip_m, e.bucket_m);
            let vals = [arc, arm.dot(&radial), arm.z, bkt.dot(&radial), bkt.z];
            put(o, vals.map(|x| (x / p.fine_error_scale_m).tanh()))
        },
    },
    Feature {
        name: "joint_target",
        doc: "the target in joint space through the analytic IK with the bucket vertical, \
              q̂ = IK(P̂): the joint errors tanh(wrap(q̂ - q) / scale), then the joint speeds \
              that follow the target (IK(P̂ + v̂·dt) - q̂)/dt / the raising speed limit; zero \
              for a target out of reach",
        unit: "rad",
        width: |_| 2 * N_JOINTS,
        scale: |p| Some(p.joint_target_scale_rad),
        write: |v, p, o| {
            let (q, exc, dt) = (&v.reading.q, v.model, v.control_dt_s);
            let ahead = v.target + v.target_vel * dt;
            let (err, vel) = match (v.ik.vertical_angles(exc, v.target), v.ik.vertical_angles(exc, &ahead)) {
                (Some(qt), Some(qa)) => {
                    let err: [f64; N_JOINTS] = std::array::from_fn(|j| joint_delta(j, qt[j], q[j]));
                    let vel: [f64; N_JOINTS] =
                        std::array::from_fn(|j| joint_delta(j, qa[j], qt[j]) / dt / exc.speed_limits(j).0);
                    (err, vel)
                }
                _ => ([0.0; N_JOINTS], [0.0; N_JOINTS]),
            };
            put(&mut o[..N_JOINTS], err.map(|e| (e / p.joint_target_scale_rad).tanh()));
            put(&mut o[N_JOINTS..], vel);
        },
    },
    Feature {
        name: "joint_speeds",
        doc: "joint speeds q̇ (`env.speeds`: the actuators' lag state, or the read angles' change over a \
              period), each / its raising speed limit",
        unit: "",
        width: |_| N_JOINTS,
        scale: |_| None,
        write: |v, _, o| put(o, (0..N_JOINTS).map(|j| v.reading.qdot[j] / v.model.speed_limits(j).0)),
    },
    Feature {
        name: "past_commands",
        doc: "the last N commands before U (N = `env.obs.past_commands`), newest first, \
              actor units: with the dead time, the commands still in flight",
        unit: "",
        width: |p| N_JOINTS * p.past_commands,
        scale: |_| None,
        write: |v, _, o| put(o, v.past.iter().flatten().copied()),
    },
    Feature {
        name: "target_preview",
        doc: "where the target goes next, (P̂(t + `env.obs.preview_s`) - P̂(t)) / scale: the \
              path ahead by about the dead time plus the lag, as the IK reference previews it",
        unit: "m",
        width: |_| 3,
        scale: |_| Some(ERR_SCALE_M),
        write: |v, _, o| put(o, (v.preview - v.target).iter().map(|x| x / ERR_SCALE_M)),
    },
    Feature {
        name: "reference_action",
        doc: "the model-based reference's action a_ref for the next step, which the actor's \
              output corrects (`env.residual`), actor units",
        unit: "",
        width: |_| N_JOINTS,
        scale: |_| None,
        write: |v, _, o| put(o, v.reference.iter().copied()),
    },
];

/// The feature table of docs/config.md (a Markdown table, at the default settings).
pub fn feature_table() -> String {
    let p = ObsParams::default();
    let mut s = String::from("| feature | width | scale | what it holds |\n|---|---|---|---|\n");
    for f in &FEATURES {
        let scale = (f.scale)(&p).map_or("-".to_string(), |x| format!("{x} {}", f.unit));
        s += &format!("| `{}` | {} | {scale} | {} |\n", f.name, (f.width)(&p), f.doc);
    }
    s
}

/// A feature of `FEATURES`, written in configs by its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FeatureId(usize);

impl FeatureId {
    /// Features the environment reads settings of, checked when compiling.
    pub const PAST_COMMANDS: Self = Self::declared("past_commands");
    pub const TARGET_PREVIEW: Self = Self::declared("target_preview");
    pub const REFERENCE_ACTION: Self = Self::declared("reference_action");
    /// The feature of the joint speeds (`env.speeds`: the lag state, which no reading gives).
    pub const JOINT_SPEEDS: Self = Self::declared("joint_speeds");

    /// The feature of that name; a name not in `FEATURES` does not compile.
    const fn declared(name: &str) -> Self {
        let (want, mut i) = (name.as_bytes(), 0);
        while i < FEATURES.len() {
            let have = FEATURES[i].name.as_bytes();
            let mut k = 0;
            while k < have.len() && k < want.len() && have[k] == want[k] {
                k += 1;
            }
            if k == have.len() && k == want.len() {
                return Self(i);
            }
            i += 1;
        }
        panic!("not a feature of FEATURES");
    }

    pub fn by_name(name: &str) -> Option<Self> {
        FEATURES.iter().position(|f| f.name == name).map(Self)
    }

    pub fn feature(self) -> &'static Feature {
        &FEATURES[self.0]
    }
}

impl Serialize for FeatureId {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.feature().name)
    }
}

impl<'de> Deserialize<'de> for FeatureId {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Self::by_name(&name).ok_or_else(|| {
            let names: Vec<&str> = FEATURES.iter().map(|f| f.name).collect();
            let shown: String = name.chars().take(40).collect();
            serde::de::Error::custom(format!("unknown observation feature `{shown}`, expected one of {names:?}"))
        })
    }
}

/// One entry of a model file's `obs_layout` (JSON).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LayoutEntry {
    pub name: &'static str,
    pub width: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    #[serde(skip_serializing_if = "str::is_empty")]
    pub unit: &'static str,
    pub doc: &'static str,
}

#[cfg(test)]
mod tests;
