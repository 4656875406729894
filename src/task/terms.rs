//! The signed errors the independent reward's terms measure (paper eqs. 7-12). The reward
//! (`reward.rs`) takes their sizes, the observation (`obs.rs`, feature `term_errors`) their
//! components; both read them from here, computed once per step by the env.

use crate::sim::Pose;
use crate::sim::kinematics::wrap_angle;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Target of the bucket pivot: the target's horizontal reach l̂_xy along the CURRENT swing
/// direction, lifted by the bucket length (eq. 8): (l̂_xy cos θ, l̂_xy sin θ, p̂_z + l^bkt).
pub fn arm_tip_target(target: &Vector3<f64>, swing_rad: f64, bucket_m: f64) -> Vector3<f64> {
    let l_xy = target.x.hypot(target.y); // eq. (7)
    let (s, c) = swing_rad.sin_cos();
    Vector3::new(l_xy * c, l_xy * s, target.z + bucket_m)
}

/// Signed errors of one pose to one target; their sizes are d^swg, d^{bm·arm} and d^bkt.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TermErrors {
    /// wrap(θ̂^swg - θ^swg), rad: the target's azimuth minus the swing, on the circle.
    pub swing_rad: f64,
    /// p̂^{bm·arm} - p^{bm·arm}, m.
    pub arm_tip_m: Vector3<f64>,
    /// p̂^bkt - P, m, with p̂^bkt straight below the ACTUAL bucket pivot (eq. 9).
    pub bucket_m: Vector3<f64>,
}

impl TermErrors {
    pub fn new(swing_rad: f64, pose: &Pose, target: &Vector3<f64>, bucket_m: f64) -> Self {
        let swing_target = target.y.atan2(target.x); // θ̂^swg, azimuth of the target
        let bkt_target = Vector3::new(pose.arm_tip.x, pose.arm_tip.y, pose.arm_tip.z - bucket_m);
        Self {
            swing_rad: wrap_angle(swing_target - swing_rad),
            arm_tip_m: arm_tip_target(target, swing_rad, bucket_m) - pose.arm_tip,
            bucket_m: bkt_target - pose.tip,
        }
    }
}
