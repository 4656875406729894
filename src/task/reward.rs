//! Rewards of the point-chasing task (paper eqs. 7-14, in the frame of docs/architecture.md):
//! the paper's independent per-joint terms, or its Euclidean baseline on the tip distance.

use super::terms::TermErrors;
use crate::limits::{Bad, non_negative, positive};
use serde::{Deserialize, Serialize};

/// Which reward the environment gives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardKind {
    /// Per-joint terms: swing angle, boom+arm point, bucket point (the paper's method).
    Independent,
    /// One term on the tip distance ||P̂ - P|| (the paper's "Euc." baseline).
    Euclidean,
}

/// The `[reward]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardParams {
    pub kind: RewardKind,
    /// Weight c1 of the swing term r^swg (not given in the paper).
    pub c1: f64,
    /// Weight c2 of the boom+arm term r^{bm·arm} (not given in the paper).
    pub c2: f64,
    /// Opt-in (not in the paper; 0 = off): cost λ·Σ u_j² on the normalised commands, added
    /// to either reward. It makes Q concave in the action, so the actor settles on small
    /// commands near the target instead of saturating into bang-bang (docs/results.md).
    pub action_cost: f64,
    /// Opt-in (not in the paper; 0 = off): weight w of a precision term -w·ln(1 + d/σ) added
    /// to each distance's shaping (the swing's as the arc d^swg·l̂_xy at the target's reach).
    /// Eq. (13) falls by only 8 per metre near d = 0, so 2 and 6 cm differ by 0.3 per step;
    /// this term's slope is w/(σ + d): steep at the centimetre scale, gentle far away.
    pub precision_weight: f64,
    /// σ of the precision term, m.
    pub precision_scale_m: f64,
}

impl RewardParams {
    /// The `[reward]` section's own checks.
    pub fn check(&self) -> Result<(), Bad> {
        non_negative(self.c1, "reward.c1")?;
        non_negative(self.c2, "reward.c2")?;
        non_negative(self.action_cost, "reward.action_cost")?;
        non_negative(self.precision_weight, "reward.precision_weight")?;
        positive(self.precision_scale_m, "reward.precision_scale_m")
    }
}

impl Default for RewardParams {
    fn default() -> Self {
        Self {
            kind: RewardKind::Independent,
            c1: 1.0,
            c2: 1.0,
            action_cost: 0.0,
            precision_weight: 0.0,
            precision_scale_m: 0.02,
        }
    }
}

/// Shaping of one distance: r^k = -(d^k)² if d^k > 1, else 4(d^k - 1)² - 1 (eq. 13).
/// +3 at d = 0, 0 at d = 0.5, -1 at d = 1 (continuous there).
pub fn shaping(d: f64) -> f64 {
    if d > 1.0 { -d * d } else { 4.0 * (d - 1.0) * (d - 1.0) - 1.0 }
}

impl RewardParams {
    /// One term: eq. (13) of the distance d plus the opt-in precision term of its length
    /// d_m, m (d_m = d for the point terms); with w = 0 it subtracts +0, so eq. (13) is kept
    /// bit for bit.
    fn term(&self, d: f64, d_m: f64) -> f64 {
        shaping(d) + self.precision(self.precision_weight, d_m)
    }

    /// The precision term -w·ln(1 + d_m/σ) of a length d_m, m. Off (w = 0, the paper's
    /// reward) it is a zero with the sign of -w for every d_m ≥ 0, returned without the
    /// logarithm: four `ln_1p` calls were 13 % of an env step.
    fn precision(&self, w: f64, d_m: f64) -> f64 {
        if w == 0.0 {
            return -w * 0.0;
        }
        -w * (d_m / self.precision_scale_m).ln_1p()
    }
}

/// Distances and partial rewards of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RewardTerms {
    /// d^swg, rad (on the circle).
    pub d_swg: f64,
    /// d^{bm·arm}, m.
    pub d_bmarm: f64,
    /// d^bkt, m.
    pub d_bkt: f64,
    pub r_swg: f64,
    pub r_bmarm: f64,
    pub r_bkt: f64,
    /// ||P̂ - P||, m.
    pub d_tip: f64,
    /// -λ·Σ u², the opt-in action cost.
    pub r_act: f64,
    /// The reward the agent receives.
    pub reward: f64,
}

impl RewardTerms {
    /// The reward as a sum of terms (one critic output each with `agent.critic_per_term`):
    /// independent [c1·r^swg, c2·r^{bm·arm}, r^bkt, r_act] (eq. 14 split: Table I's critics
    /// have 4 outputs), Euclidean [r(d_tip), r_act]. Returns the array and how many are used.
    pub fn split(&self, p: &RewardParams) -> ([f64; 4], usize) {
        match p.kind {
            RewardKind::Independent => ([p.c1 * self.r_swg, p.c2 * self.r_bmarm, self.r_bkt, self.r_act], 4),
            RewardKind::Euclidean => ([self.reward - self.r_act, self.r_act, 0.0, 0.0], 2),
        }
    }
}

/// The reward selected by `p.kind` for a pose reached under the commands `u`: `e` are the
/// pose's term errors, `d_tip` = ||P̂ - P|| and `reach_m` = l̂_xy (eq. 7), m.
pub fn evaluate(p: &RewardParams, e: &TermErrors, d_tip: f64, reach_m: f64, u: &[f64; 4]) -> RewardTerms {
    let d_swg = e.swing_rad.abs(); // eq. (10), on the circle
    let d_bmarm = e.arm_tip_m.norm(); // eq. (11)
    let d_bkt = e.bucket_m.norm(); // eq. (12)
    let (r_swg, r_bmarm, r_bkt) = (p.term(d_swg, d_swg * reach_m), p.term(d_bmarm, d_bmarm), p.term(d_bkt, d_bkt));
    let r_act = -p.action_cost * u.iter().map(|x| x * x).sum::<f64>();
    let r_task = match p.kind {
        RewardKind::Independent => p.c1 * r_swg + p.c2 * r_bmarm + r_bkt, // eq. (14)
        RewardKind::Euclidean => p.term(d_tip, d_tip),
    };
    let reward = r_act + r_task;
    RewardTerms { d_swg, d_bmarm, d_bkt, r_swg, r_bmarm, r_bkt, d_tip, r_act, reward }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ExcavatorParams, Pose};
    use crate::task::terms::arm_tip_target;
    use nalgebra::Vector3;

    /// `evaluate` of a pose and target as the env has them (swing angle, bucket length in m).
    fn of_pose(
        p: &RewardParams,
        swing_rad: f64,
        pose: &Pose,
        target: &Vector3<f64>,
        bucket_m: f64,
        u: &[f64; 4],
    ) -> RewardTerms {
        let e = TermErrors::new(swing_rad, pose, target, bucket_m);
        evaluate(p, &e, (target - pose.tip).norm(), target.x.hypot(target.y), u)
    }

    /// Off, the precision term skips its logarithm and still gives the bits of -w·ln(1 + d/σ).
    #[test]
    fn precision_term_off_is_the_formula_bit_for_bit() {
        let p = RewardParams::default();
        for w in [0.0, -0.0] {
            for i in 0..2000 {
                let d = if i == 0 { 0.0 } else { 1e-9 * 1.02f64.powi(i) }; // 1e-9 m .. 1e8 m
                let formula = -w * (d / p.precision_scale_m).ln_1p();
                assert_eq!(p.precision(w, d).to_bits(), formula.to_bits(), "w {w}, d {d}");
            }
        }
    }

    #[test]
    fn shaping_peaks_at_three_and_is_minus_one_at_one_from_both_sides() {
        assert_eq!(shaping(0.0), 3.0);
        assert_eq!(shaping(1.0), -1.0);
        assert!((shaping(1.0 - 1e-9) + 1.0).abs() < 1e-7);
        assert!((shaping(1.0 + 1e-9) + 1.0).abs() < 1e-7);
        assert_eq!(shaping(0.5), 0.0);
        assert_eq!(shaping(2.0), -4.0);
        // monotone decreasing in d
        let mut last = f64::INFINITY;
        for i in 0..300 {
            let r = shaping(i as f64 * 0.01);
            assert!(r < last);
            last = r;
        }
    }

    #[test]
    fn swing_error_is_taken_on_the_circle() {
        let exc = ExcavatorParams::default();
        let q = [1f64.to_radians(), 0.3, -1.6, 0.0];
        let pose = exc.forward(&q);
        let th = 359f64.to_radians();
        let target = Vector3::new(6.0 * th.cos(), 6.0 * th.sin(), 0.0);
        let t = of_pose(&RewardParams::default(), q[0], &pose, &target, exc.bucket_m, &[0.0; 4]);
        assert!((t.d_swg - 2f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn hand_computed_pose() {
        // swing 0, arm tip at (6, 0, 1), tip at (6.5, 0, 0); target (0, 5, -0.2) (azimuth 90°).
        let pose =
            Pose { boom_tip: Vector3::zeros(), arm_tip: Vector3::new(6.0, 0.0, 1.0), tip: Vector3::new(6.5, 0.0, 0.0) };
        let target = Vector3::new(0.0, 5.0, -0.2);
        let p = RewardParams { kind: RewardKind::Independent, c1: 2.0, c2: 0.5, ..Default::default() };
        let t = of_pose(&p, 0.0, &pose, &target, 1.5, &[0.0; 4]);
        // p̂^{bm·arm} = (5, 0, 1.3): reach 5 along the CURRENT swing direction +x
        assert_eq!(arm_tip_target(&target, 0.0, 1.5), Vector3::new(5.0, 0.0, 1.3));
        assert!((t.d_swg - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((t.d_bmarm - (1.0f64 + 0.09).sqrt()).abs() < 1e-12);
        // p̂^{bkt} = (6, 0, -0.5): below the actual pivot
        assert!((t.d_bkt - (0.25f64 + 0.25).sqrt()).abs() < 1e-12);
        let want = 2.0 * shaping(std::f64::consts::FRAC_PI_2) + 0.5 * shaping(1.09f64.sqrt()) + shaping(0.5f64.sqrt());
        assert!((t.reward - want).abs() < 1e-12);
        let e = of_pose(&RewardParams { kind: RewardKind::Euclidean, ..p }, 0.0, &pose, &target, 1.5, &[0.0; 4]);
        assert!((e.reward - shaping((6.5f64.powi(2) + 25.0 + 0.04).sqrt())).abs() < 1e-12);
        // the opt-in action cost: -λ Σ u²
        let c = of_pose(&RewardParams { action_cost: 0.5, ..p }, 0.0, &pose, &target, 1.5, &[1.0, -0.5, 0.0, 0.2]);
        assert!((c.reward - (want - 0.5 * 1.29)).abs() < 1e-12 && (c.r_act + 0.645).abs() < 1e-12);
        // the opt-in precision term: -w ln(1 + d/σ) per distance, the swing's as an arc at reach 5
        let q = RewardParams { precision_weight: 0.5, precision_scale_m: 0.1, ..p };
        let t2 = of_pose(&q, 0.0, &pose, &target, 1.5, &[0.0; 4]);
        let prec = |d: f64| -0.5 * (1.0 + d / 0.1).ln();
        assert!(
            (t2.r_swg - (shaping(std::f64::consts::FRAC_PI_2) + prec(5.0 * std::f64::consts::FRAC_PI_2))).abs() < 1e-12
        );
        assert!((t2.r_bkt - (shaping(0.5f64.sqrt()) + prec(0.5f64.sqrt()))).abs() < 1e-12);
        let want2 = 2.0 * t2.r_swg + 0.5 * (shaping(1.09f64.sqrt()) + prec(1.09f64.sqrt())) + t2.r_bkt;
        assert!((t2.reward - want2).abs() < 1e-12);
    }

    /// Reference values computed independently from the paper's equations in our frame.
    #[test]
    fn matches_golden_independent_reward() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden_independent_reward.csv");
        let text = std::fs::read_to_string(path).expect("golden file");
        let mut rows = 0;
        for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
            let v: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
            let pose = Pose {
                boom_tip: Vector3::zeros(),
                arm_tip: Vector3::new(v[1], v[2], v[3]),
                tip: Vector3::new(v[4], v[5], v[6]),
            };
            let target = Vector3::new(v[7], v[8], v[9]);
            let p = RewardParams { kind: RewardKind::Independent, c1: v[11], c2: v[12], ..Default::default() };
            let t = of_pose(&p, v[0], &pose, &target, v[10], &[0.0; 4]);
            let got = [t.d_swg, t.d_bmarm, t.d_bkt, t.r_swg, t.r_bmarm, t.r_bkt, t.reward, t.d_tip];
            for (g, w) in got.iter().zip(&v[13..21]) {
                assert!((g - w).abs() < 1e-6 * (1.0 + w.abs()), "row {rows}: {got:?} vs {:?}", &v[13..]);
            }
            let e = of_pose(&RewardParams { kind: RewardKind::Euclidean, ..p }, v[0], &pose, &target, v[10], &[0.0; 4]);
            assert!((e.reward - v[21]).abs() < 1e-6 * (1.0 + v[21].abs()));
            rows += 1;
        }
        assert!(rows >= 60, "golden rows read: {rows}");
    }
}
