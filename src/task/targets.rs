//! The training-target generator: static points re-sampled during the episode and targets
//! moving along random straight segments at random speeds (0 to `max_speed_m_s`), all inside
//! the working region, so training covers what evaluation asks; or (`paths = "task"`) the
//! task's own family of paths, as the paper trained. Evaluation drives the target itself
//! along a path instead.

use super::region::WorkRegion;
use super::traj::{self, task_path};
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
    /// Where the targets come from: random points and segments, or the task's paths.
    pub paths: PathSource,
    /// With `paths = "task"`: the probability that a path is one of the shipped ones as it
    /// is (the paper trained on those alone), else one drawn from their family.
    pub shipped_prob: f64,
}

/// The `env.targets.paths` choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathSource {
    /// Static points and straight segments anywhere in the working region.
    Random,
    /// The task's family (the paper, section IV-A: "parts of the pre-defined trajectory ...
    /// sequentially invoked"): pulls like the shipped linear and slope paths with their
    /// start, end, level, rise and speed drawn (`task_path`), each held at its start first,
    /// then at its end, then the next one.
    Task,
}

/// One of the shipped paths, uniformly: (start, end, speed m/s); a family path when that one
/// leaves `region`.
fn shipped_pull(region: &WorkRegion, rng: &mut ChaCha8Rng) -> (Vector3<f64>, Vector3<f64>, f64) {
    let pulls = traj::shipped_pulls();
    let (start, end) = pulls[rng.random_range(0..pulls.len())];
    match region.contains_segment(&start, &end) {
        true => (start, end, traj::SHIPPED_SPEED_M_S),
        false => task_path(region, rng),
    }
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
            paths: PathSource::Random,
            shipped_prob: 0.0,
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
    /// A task path's next leg after the current one (`PathSource::Task`).
    #[serde(default)]
    next_leg: Option<Leg>,
}

/// The legs of a task path after the hold at its start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Leg {
    Pull { end: Vector3<f64>, speed_m_s: f64 },
    HoldEnd,
}

impl Target {
    /// A still target at `pos` whose next `advance` starts a new segment.
    pub fn at(pos: Vector3<f64>) -> Self {
        Self { pos, vel: Vector3::zeros(), segment_left_steps: 0, next_leg: None }
    }

    /// Move the target by one control period `dt_s` (drawing a new segment when one ends).
    pub fn advance(&mut self, p: &TargetParams, region: &WorkRegion, dt_s: f64, rng: &mut ChaCha8Rng) {
        if self.segment_left_steps == 0 {
            self.new_segment(p, region, dt_s, rng);
        }
        self.pos += self.vel * dt_s;
        self.segment_left_steps = self.segment_left_steps.saturating_sub(1);
    }

    /// A hold of a uniform time in [min_s, max_s], in control steps (at least one).
    fn hold_steps(min_s: f64, max_s: f64, dt_s: f64, rng: &mut ChaCha8Rng) -> u64 {
        let s = rng.random_range(min_s..=max_s);
        ((s / dt_s).round() as u64).max(1)
    }

    /// Head for `end` at `speed_m_s` in whole control periods, so the target stops on (not
    /// past) it; false (and still) when that is not one period.
    fn move_to(&mut self, end: Vector3<f64>, speed_m_s: f64, dt_s: f64) -> bool {
        let len = (end - self.pos).norm();
        let n_steps = (len / speed_m_s.max(1e-9) / dt_s).floor();
        (self.vel, self.segment_left_steps) =
            if n_steps < 1.0 { (Vector3::zeros(), 0) } else { ((end - self.pos) * (speed_m_s / len), n_steps as u64) };
        n_steps >= 1.0
    }

    fn new_segment(&mut self, p: &TargetParams, region: &WorkRegion, dt_s: f64, rng: &mut ChaCha8Rng) {
        if p.paths == PathSource::Task {
            return self.next_task_leg(p.shipped_prob, region, dt_s, rng);
        }
        if rng.random_bool(p.static_prob) {
            let from = self.pos;
            self.pos = (0..64).map(|_| region.sample(rng)).find(|c| (c - from).norm() <= p.jump_max_m).unwrap_or(from);
            self.vel = Vector3::zeros();
            self.segment_left_steps = Self::hold_steps(p.static_hold_min_s, p.static_hold_max_s, dt_s, rng);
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
        if speed < 0.01 || !self.move_to(end, speed, dt_s) {
            // too slow to matter: hold the current point instead
            self.vel = Vector3::zeros();
            self.segment_left_steps = Self::hold_steps(p.static_hold_min_s, p.static_hold_max_s, dt_s, rng);
        }
    }
}

impl Target {
    /// A task path's next leg: a new path's start held 2-5 s (as `eval.settle_s` holds a
    /// path's), its pull, its end held 1-3 s; the path a shipped one with `shipped_prob`.
    fn next_task_leg(&mut self, shipped_prob: f64, region: &WorkRegion, dt_s: f64, rng: &mut ChaCha8Rng) {
        self.vel = Vector3::zeros();
        match self.next_leg.take() {
            Some(Leg::Pull { end, speed_m_s }) => {
                self.move_to(end, speed_m_s, dt_s);
                self.next_leg = Some(Leg::HoldEnd);
            }
            Some(Leg::HoldEnd) => self.segment_left_steps = Self::hold_steps(1.0, 3.0, dt_s, rng),
            None => {
                // no draw at 0, so the family alone stays the run it was
                let shipped = shipped_prob > 0.0 && rng.random_bool(shipped_prob);
                let (start, end, speed_m_s) = match shipped {
                    true => shipped_pull(region, rng),
                    false => task_path(region, rng),
                };
                self.pos = start;
                self.segment_left_steps = Self::hold_steps(2.0, 5.0, dt_s, rng);
                self.next_leg = Some(Leg::Pull { end, speed_m_s });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Task paths: held, pulled at 0.2-0.4 m/s along a straight line inside the region, held,
    /// then the next one; flat and rising ones, the shipped levels inside the drawn range.
    #[test]
    fn task_paths_hold_pull_and_hold_inside_the_region() {
        let p = TargetParams { paths: PathSource::Task, ..Default::default() };
        let (mut speeds, mut jumps, mut flat, mut rising) = (Vec::new(), 0, 0, 0);
        let mut last: Option<Target> = None;
        run(&p, 100_000, |t| {
            if let Some(l) = &last {
                let v = (t.pos - l.pos).norm() / 0.05;
                if v > 1.0 {
                    jumps += 1;
                } else if v > 1e-9 {
                    speeds.push(v);
                    let dir = (t.pos - l.pos).normalize();
                    // pulls go from far to near, towards -y, with a non-negative rise
                    assert!(dir.x < 0.0 && dir.y < 0.0 && dir.z > -1e-9, "{dir:?}");
                    if dir.z.abs() < 1e-9 { flat += 1 } else { rising += 1 }
                }
            }
            last = Some(t.clone());
        });
        let (lo, hi) = speeds.iter().fold((f64::MAX, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo >= 0.2 - 1e-9 && hi <= 0.4 + 1e-9 && hi - lo > 0.15, "{lo} {hi}");
        // a path lasts 3.5 m / 0.3 m/s + 2-5 s + 1-3 s, about 16 s: 5000 s give ~300
        assert!((200..500).contains(&jumps), "{jumps}");
        assert!(flat > 10_000 && rising > 10_000, "{flat} {rising}");
    }

    /// `shipped_prob`: at 1 every pull starts and ends where a shipped path does, at their 0.3
    /// m/s; at 0.5 about half do and the rest are the family's.
    #[test]
    fn shipped_prob_draws_the_shipped_pulls_as_they_are() {
        let pulls = traj::shipped_pulls();
        // the target stops on the last whole control period before the end: within 0.3 m/s x 0.05 s
        let is_shipped =
            |a: &Vector3<f64>, b: &Vector3<f64>| pulls.iter().any(|(s, e)| s == a && (e - b).norm() < 0.015);
        for (prob, lo, hi) in [(1.0, 1.0, 1.0), (0.5, 0.35, 0.65)] {
            let p = TargetParams { paths: PathSource::Task, shipped_prob: prob, ..Default::default() };
            let (mut pull_start, mut last, mut n, mut shipped) = (None, None::<Target>, 0, 0);
            run(&p, 100_000, |t| {
                let v = last.as_ref().map_or(0.0, |l| (t.pos - l.pos).norm() / 0.05);
                let pulling = v > 1e-9 && v < 1.0; // not held, not jumped to a new start
                match (pulling, pull_start) {
                    (true, None) => pull_start = last.as_ref().map(|l| (l.pos, v)),
                    (false, Some((start, speed))) => {
                        n += 1;
                        if is_shipped(&start, &last.as_ref().unwrap().pos) {
                            shipped += 1;
                            assert!((speed - traj::SHIPPED_SPEED_M_S).abs() < 1e-9, "{speed}");
                        }
                        pull_start = None;
                    }
                    _ => {}
                }
                last = Some(t.clone());
            });
            let share = shipped as f64 / n as f64;
            assert!(n > 200 && share >= lo && share <= hi, "{prob}: {shipped} of {n}");
        }
    }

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
