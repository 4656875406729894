//! Per-episode randomisation of the machine (the `[randomize]` config section), so a policy
//! can be trained for "another excavator": each factor is drawn uniformly from its range at
//! every training episode and multiplies the nominal value (all ranges [1, 1] = off); the
//! effects beyond the first-order model are drawn as values (absent = the configured one).

use super::actuator::ActuatorParams;
use super::kinematics::ExcavatorParams;
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeParams {
    /// Boom, arm and bucket lengths (one common factor).
    pub link_factor: [f64; 2],
    /// Dead time.
    pub dead_time_factor: [f64; 2],
    /// Both first-order lags (one common factor).
    pub lag_factor: [f64; 2],
    /// All joint speed limits (one common factor).
    pub speed_factor: [f64; 2],
    /// The valve deadband (the action map keeps inverting the nominal one).
    pub deadband_factor: [f64; 2],
    /// `actuator.valve_exponent` k, drawn as a value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub valve_exponent: Option<[f64; 2]>,
    /// `actuator.pump_flow_l_min`, L/min, drawn as a value (above the joints' summed flows
    /// the pump never limits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pump_flow_l_min: Option<[f64; 2]>,
    /// `actuator.boom_load_factor` β, drawn as a value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub boom_load_factor: Option<[f64; 2]>,
    /// Arm and bucket retracting speed ratios (`excavator.*_speed_ratio_negative`), one
    /// common value drawn.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retract_speed_ratio: Option<[f64; 2]>,
}

impl Default for RandomizeParams {
    fn default() -> Self {
        Self {
            link_factor: [1.0; 2],
            dead_time_factor: [1.0; 2],
            lag_factor: [1.0; 2],
            speed_factor: [1.0; 2],
            deadband_factor: [1.0; 2],
            valve_exponent: None,
            pump_flow_l_min: None,
            boom_load_factor: None,
            retract_speed_ratio: None,
        }
    }
}

impl RandomizeParams {
    pub fn is_off(&self) -> bool {
        *self == Self::default()
    }

    fn ranges(&self) -> [(&'static str, [f64; 2]); 5] {
        [
            ("link_factor", self.link_factor),
            ("dead_time_factor", self.dead_time_factor),
            ("lag_factor", self.lag_factor),
            ("speed_factor", self.speed_factor),
            ("deadband_factor", self.deadband_factor),
        ]
    }

    /// The value ranges and the interval each must lie in (that of its own key).
    fn values(&self) -> [(&'static str, Option<[f64; 2]>, [f64; 2]); 4] {
        [
            ("valve_exponent", self.valve_exponent, [0.25, 4.0]),
            ("pump_flow_l_min", self.pump_flow_l_min, [0.0, 1e6]),
            ("boom_load_factor", self.boom_load_factor, [0.0, 0.9]),
            ("retract_speed_ratio", self.retract_speed_ratio, [0.05, 20.0]),
        ]
    }

    /// The first range that is not `0 < lo <= hi` (a value range: inside its key's bounds),
    /// as (key, reason).
    pub fn invalid(&self) -> Option<(&'static str, String)> {
        let factor = self.ranges().into_iter().find_map(|(k, [lo, hi])| {
            (!(lo > 0.0 && lo <= hi && hi.is_finite()))
                .then(|| (k, format!("must be [lo, hi] with 0 < lo <= hi, got [{lo}, {hi}]")))
        });
        factor.or_else(|| {
            self.values().into_iter().find_map(|(k, r, [a, b])| {
                let [lo, hi] = r?;
                (!(a <= lo && lo <= hi && hi <= b))
                    .then(|| (k, format!("must be [lo, hi] with {a} <= lo <= hi <= {b}, got [{lo}, {hi}]")))
            })
        })
    }

    /// A machine with the link lengths scaled by `f` (for validating the extremes).
    pub fn scaled_links(exc: &ExcavatorParams, f: f64) -> ExcavatorParams {
        ExcavatorParams { boom_m: exc.boom_m * f, arm_m: exc.arm_m * f, bucket_m: exc.bucket_m * f, ..exc.clone() }
    }

    /// Draw one machine.
    pub fn sample(
        &self,
        exc: &ExcavatorParams,
        act: &ActuatorParams,
        rng: &mut impl Rng,
    ) -> (ExcavatorParams, ActuatorParams) {
        let mut draw = |[lo, hi]: [f64; 2]| if lo < hi { rng.random_range(lo..=hi) } else { lo };
        let (fl, fd, fg, fs) =
            (draw(self.link_factor), draw(self.dead_time_factor), draw(self.lag_factor), draw(self.speed_factor));
        let mut e = Self::scaled_links(exc, fl);
        e.swing_speed_rad_s *= fs;
        e.boom_raise_speed_rad_s *= fs;
        e.boom_lower_speed_rad_s *= fs;
        e.arm_speed_rad_s *= fs;
        e.bucket_speed_rad_s *= fs;
        // drawn last: a range of [1, 1] draws nothing, so the other factors' draws are those
        // of a config without it
        let fb = draw(self.deadband_factor);
        let mut a = ActuatorParams {
            dead_time_s: act.dead_time_s * fd,
            lag_s: act.lag_s * fg,
            swing_lag_s: act.swing_lag_s * fg,
            deadband: act.deadband * fb,
            ..act.clone()
        };
        // the effects after: an absent range draws nothing
        let mut value = |r: Option<[f64; 2]>, x: &mut f64| {
            if let Some(r) = r {
                *x = draw(r);
            }
        };
        value(self.valve_exponent, &mut a.valve_exponent);
        value(self.pump_flow_l_min, &mut a.pump_flow_l_min);
        value(self.boom_load_factor, &mut a.boom_load_factor);
        value(self.retract_speed_ratio, &mut e.arm_speed_ratio_negative);
        e.bucket_speed_ratio_negative =
            if self.retract_speed_ratio.is_some() { e.arm_speed_ratio_negative } else { e.bucket_speed_ratio_negative };
        (e, a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn factors_stay_in_their_ranges_and_off_is_nominal() {
        let (exc, act) = (ExcavatorParams::default(), ActuatorParams::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        assert_eq!(RandomizeParams::default().sample(&exc, &act, &mut rng), (exc.clone(), act.clone()));
        let r = RandomizeParams { link_factor: [0.95, 1.05], dead_time_factor: [1.0, 2.0], ..Default::default() };
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for _ in 0..1000 {
            let (e, a) = r.sample(&exc, &act, &mut rng);
            let f = e.boom_m / exc.boom_m;
            assert!((0.95..=1.05).contains(&f) && ((e.arm_m / exc.arm_m) - f).abs() < 1e-12);
            let d = a.dead_time_s / act.dead_time_s;
            (lo, hi) = (lo.min(d), hi.max(d));
            assert_eq!(a.lag_s, act.lag_s);
        }
        assert!(lo < 1.05 && hi > 1.95, "{lo} {hi}");
        let r = RandomizeParams { deadband_factor: [1.0, 2.0], ..Default::default() };
        let (_, a) = r.sample(&exc, &act, &mut rng);
        assert!(a.deadband > act.deadband && a.deadband <= 2.0 * act.deadband && a.lag_s == act.lag_s);
        assert!(RandomizeParams { lag_factor: [2.0, 1.0], ..Default::default() }.invalid().is_some());
    }

    /// The effect ranges draw values inside them, after the factors (whose draws stay those of
    /// a config without them); out-of-bounds ranges are refused by key.
    #[test]
    fn effects_draw_values_after_the_factors() {
        let (exc, act) = (ExcavatorParams::default(), ActuatorParams::default());
        let factors = RandomizeParams { dead_time_factor: [1.0, 2.0], ..Default::default() };
        let effects = RandomizeParams {
            valve_exponent: Some([1.0, 1.8]),
            pump_flow_l_min: Some([350.0, 1500.0]),
            boom_load_factor: Some([0.0, 0.3]),
            retract_speed_ratio: Some([0.7, 1.0]),
            ..factors.clone()
        };
        let (mut r1, mut r2) = (rand_chacha::ChaCha8Rng::seed_from_u64(4), rand_chacha::ChaCha8Rng::seed_from_u64(4));
        for _ in 0..200 {
            let ((e1, a1), (e2, a2)) = (factors.sample(&exc, &act, &mut r1), effects.sample(&exc, &act, &mut r2));
            assert_eq!(a1.dead_time_s, a2.dead_time_s);
            assert!((1.0..=1.8).contains(&a2.valve_exponent) && (350.0..=1500.0).contains(&a2.pump_flow_l_min));
            assert!((0.0..=0.3).contains(&a2.boom_load_factor) && a2.check().is_ok() && e2.check().is_ok());
            assert!((0.7..=1.0).contains(&e2.arm_speed_ratio_negative));
            assert_eq!(e2.arm_speed_ratio_negative, e2.bucket_speed_ratio_negative);
            assert_eq!((a1.valve_exponent, e1.arm_speed_ratio_negative), (1.0, 1.0));
            r1 = r2.clone(); // realign: the effects drew four more numbers
        }
        let bad = RandomizeParams { boom_load_factor: Some([0.0, 1.5]), ..Default::default() };
        assert_eq!(bad.invalid().map(|(k, _)| k), Some("boom_load_factor"));
        assert!(!bad.is_off());
    }
}
