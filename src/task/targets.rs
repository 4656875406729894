//! The training-target generator: static points re-sampled during the episode and targets
//! moving along random straight segments at random speeds (0 to `max_speed_m_s`), all inside
//! the working region, so training covers what evaluation asks. Evaluation drives the target
//! itself along a path instead.

use super::region::WorkRegion;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The `[env.targets]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetParams {
    /// Highest speed of a moving target, m/s (the shipped paths move at 0.3 m/s).
    pub max_speed_m_s: f64,
    /// Probability that a new segment is a static point (else a moving segment).
    pub static_prob: f64,
    /// A static point is held for a uniform time in [min, max], s.
    pub static_hold_min_s: f64,
    pub static_hold_max_s: f64,
    /// A re-sampled static point lies within this distance of the previous target, m
    /// (bounded jumps keep most training near the target, where precision is learned).
    pub jump_max_m: f64,
    /// Episodes start with the target on the tip (else at a random point of the region).
    pub start_on_tip: bool,
}

impl Default for TargetParams {
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.5,
            static_prob: 0.5,
            static_hold_min_s: 2.0,
            static_hold_max_s: 8.0,
            jump_max_m: 100.0,
            start_on_tip: false,
        }
    }
}

/// The target P̂ and its velocity, with what is left of the current segment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    /// Control steps left in the current segment (an integer, so the target stops exactly on
    /// the segment's end and never outside the region).
    segment_left_steps: u64,
}

impl Target {
    /// A still target at `pos` whose next `advance` starts a new segment.
    pub fn at(pos: Vector3<f64>) -> Self {
        Self { pos, vel: Vector3::zeros(), segment_left_steps: 0 }
    }

    /// Move the target by one control period `dt_s` (drawing a new segment when one ends).
    pub fn advance(&mut self, p: &TargetParams, region: &WorkRegion, dt_s: f64, rng: &mut ChaCha8Rng) {
        if self.segment_left_steps == 0 {
            self.new_segment(p, region, dt_s, rng);
        }
        self.pos += self.vel * dt_s;
        self.segment_left_steps = self.segment_left_steps.saturating_sub(1);
    }

    /// A random hold time of a static target, in control steps (at least one).
    fn hold_steps(p: &TargetParams, dt_s: f64, rng: &mut ChaCha8Rng) -> u64 {
        let s = rng.random_range(p.static_hold_min_s..=p.static_hold_max_s);
        ((s / dt_s).round() as u64).max(1)
    }

    fn new_segment(&mut self, p: &TargetParams, region: &WorkRegion, dt_s: f64, rng: &mut ChaCha8Rng) {
        if rng.random_bool(p.static_prob) {
            let from = self.pos;
            self.pos = (0..64).map(|_| region.sample(rng)).find(|c| (c - from).norm() <= p.jump_max_m).unwrap_or(from);
            self.vel = Vector3::zeros();
            self.segment_left_steps = Self::hold_steps(p, dt_s, rng);
            return;
        }
        // a moving segment from the current target to a new point whose chord stays inside;
        // from a corner few chords do, so after some tries start from a fresh point instead
        let mut end = region.sample(rng);
        for _ in 0..32 {
            if region.contains_segment(&self.pos, &end) {
                break;
            }
            self.pos = region.sample(rng);
            end = region.sample(rng);
        }
        if !region.contains_segment(&self.pos, &end) {
            end = self.pos;
        }
        let speed = rng.random_range(0.0..=p.max_speed_m_s);
        let len = (end - self.pos).norm();
        let n_steps = (len / speed.max(1e-9) / dt_s).floor();
        if speed < 0.01 || n_steps < 1.0 {
            // too slow to matter: hold the current point instead
            self.vel = Vector3::zeros();
            self.segment_left_steps = Self::hold_steps(p, dt_s, rng);
        } else {
            self.vel = (end - self.pos) * (speed / len);
            // whole control periods, so the target stops on (not past) the end point
            self.segment_left_steps = n_steps as u64;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn run(p: &TargetParams, steps: usize, mut f: impl FnMut(&Target)) {
        let region = WorkRegion::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut t = Target::at(region.sample(&mut rng));
        for _ in 0..steps {
            t.advance(p, &region, 0.05, &mut rng);
            assert!(region.contains(&t.pos), "{:?}", t.pos);
            f(&t);
        }
    }

    #[test]
    fn targets_stay_in_region_move_and_rest() {
        let (mut moving, mut still, mut jumps, mut max_speed) = (0, 0, 0, 0.0f64);
        let mut last: Option<Vector3<f64>> = None;
        run(&TargetParams::default(), 300_000, |t| {
            if let Some(l) = last {
                let v = (t.pos - l).norm() / 0.05;
                if v > 1.0 {
                    jumps += 1
                } else if v > 1e-9 {
                    moving += 1;
                    max_speed = max_speed.max(v);
                } else {
                    still += 1
                }
            }
            last = Some(t.pos);
        });
        assert!(moving > 75_000 && still > 30_000 && jumps > 150, "{moving} {still} {jumps}");
        assert!(max_speed > 0.4 && max_speed <= 0.5 + 1e-9, "{max_speed}");
    }

    #[test]
    fn static_jumps_respect_jump_max() {
        let p = TargetParams { static_prob: 1.0, jump_max_m: 0.5, ..Default::default() };
        let (mut last, mut largest) = (None::<Vector3<f64>>, 0.0f64);
        run(&p, 20_000, |t| {
            if let Some(l) = last {
                largest = largest.max((t.pos - l).norm());
            }
            last = Some(t.pos);
        });
        assert!(largest <= 0.5 + 1e-12 && largest > 0.1, "{largest}");
    }
}
