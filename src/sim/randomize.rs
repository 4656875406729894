//! Per-episode randomisation of the machine (the `[randomize]` config section), so a policy
//! can be trained for "another excavator": each factor is drawn uniformly from its range at
//! every training episode and multiplies the nominal value. All ranges [1, 1] = off.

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
}

impl Default for RandomizeParams {
    fn default() -> Self {
        Self {
            link_factor: [1.0; 2],
            dead_time_factor: [1.0; 2],
            lag_factor: [1.0; 2],
            speed_factor: [1.0; 2],
            deadband_factor: [1.0; 2],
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

    /// The `[randomize]` section's own checks: every range `0 < lo <= hi`.
    pub fn check(&self) -> Result<(), crate::limits::Bad> {
        for (k, [lo, hi]) in self.ranges() {
            let why = format!("must be [lo, hi] with 0 < lo <= hi, got [{lo}, {hi}]");
            crate::limits::check(lo > 0.0 && lo <= hi && hi.is_finite(), &format!("randomize.{k}"), why)?;
        }
        Ok(())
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
        let a = ActuatorParams {
            dead_time_s: act.dead_time_s.scaled(fd),
            lag_s: act.lag_s.scaled(fg),
            swing_lag_s: act.swing_lag_s * fg,
            deadband: act.deadband.scaled(fb),
            ..act.clone()
        };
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
            let d = a.dead_time(1) / act.dead_time(1);
            (lo, hi) = (lo.min(d), hi.max(d));
            assert_eq!(a.lag(1), act.lag(1));
        }
        assert!(lo < 1.05 && hi > 1.95, "{lo} {hi}");
        let r = RandomizeParams { deadband_factor: [1.0, 2.0], ..Default::default() };
        let (_, a) = r.sample(&exc, &act, &mut rng);
        assert!(
            a.deadband.of(1) > act.deadband.of(1)
                && a.deadband.of(1) <= 2.0 * act.deadband.of(1)
                && a.lag(1) == act.lag(1)
        );
        let bad = RandomizeParams { lag_factor: [2.0, 1.0], ..Default::default() }.check().unwrap_err();
        assert_eq!(bad.0, "randomize.lag_factor");
    }
}
