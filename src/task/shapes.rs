//! Random paths of eight shapes in the working region: straight lines, swing arcs, circles,
//! zigzags, stop-and-go lines, rise-and-fall profiles, steep 3D diagonals and grading sweeps
//! (pull in, swing over, push out). Each is a polyline at one speed, holds aside, drawn by
//! rejection until every segment stays inside the region; `traj` times them into the
//! `shapes` evaluation set.

use super::region::WorkRegion;
use nalgebra::Vector3;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// The shapes, in the order a mixed set cycles through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Line,
    Arc,
    Circle,
    Zigzag,
    StopAndGo,
    RiseFall,
    Diagonal,
    Sweep,
}

impl Shape {
    pub const ALL: [Shape; 8] = [
        Shape::Line,
        Shape::Arc,
        Shape::Circle,
        Shape::Zigzag,
        Shape::StopAndGo,
        Shape::RiseFall,
        Shape::Diagonal,
        Shape::Sweep,
    ];

    /// `n` shapes, the eight in turn (a mixed set).
    pub fn in_turn(n: usize) -> Vec<Shape> {
        Shape::ALL.into_iter().cycle().take(n).collect()
    }

    /// The shape of a name (`line`, `arc`, ..., as `name` gives them).
    pub fn from_name(s: &str) -> Option<Shape> {
        Shape::ALL.into_iter().find(|k| k.name() == s)
    }

    pub fn name(self) -> &'static str {
        match self {
            Shape::Line => "line",
            Shape::Arc => "arc",
            Shape::Circle => "circle",
            Shape::Zigzag => "zigzag",
            Shape::StopAndGo => "stop_and_go",
            Shape::RiseFall => "rise_fall",
            Shape::Diagonal => "diagonal",
            Shape::Sweep => "sweep",
        }
    }
}

/// A path before timing: vertices (m), the hold at each (s) and one speed (m/s).
pub struct Polyline {
    pub shape: Shape,
    pub points: Vec<Vector3<f64>>,
    pub holds: Vec<f64>,
    pub speed_m_s: f64,
}

/// One polyline per entry of `kinds`, at a speed drawn in `[v_min, v_max]` m/s each.
/// Seeded: the same arguments give the same paths.
pub fn random_shapes(region: &WorkRegion, seed: u64, kinds: &[Shape], v_min: f64, v_max: f64) -> Vec<Polyline> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    kinds
        .iter()
        .map(|&shape| {
            let speed_m_s = rng.random_range(v_min..=v_max);
            loop {
                let (points, holds) = draw(shape, region, &mut rng);
                if points.len() >= 2 && points.windows(2).all(|w| region.contains_segment(&w[0], &w[1])) {
                    break Polyline { shape, points, holds, speed_m_s };
                }
            }
        })
        .collect()
}

/// A candidate's vertices and, per vertex, the hold there (s); the caller checks the region.
fn draw(k: Shape, r: &WorkRegion, rng: &mut ChaCha8Rng) -> (Vec<Vector3<f64>>, Vec<f64>) {
    let cyl = |reach: f64, az: f64, z: f64| Vector3::new(reach * az.cos(), reach * az.sin(), z);
    let unit_h = |a: f64| Vector3::new(a.cos(), a.sin(), 0.0);
    let pts = match k {
        Shape::Line => {
            let (a, b) = (r.sample(rng), r.sample(rng));
            if (b - a).norm() < 1.5 {
                return (vec![], vec![]);
            }
            vec![a, b]
        }
        // constant reach and height, 30-80 degrees of swing, a vertex every 2 degrees
        Shape::Arc => {
            let (reach, z) =
                (rng.random_range(r.reach_min_m + 0.2..=r.reach_max_m), rng.random_range(r.z_min_m..=r.z_max_m));
            let span = rng.random_range(30f64..=80.0).to_radians() * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let a0 = rng.random_range(r.azimuth_min_rad..=r.azimuth_max_rad);
            let n = (span.abs() / 2f64.to_radians()).ceil() as usize;
            (0..=n).map(|i| cyl(reach, a0 + span * i as f64 / n as f64, z)).collect()
        }
        // one loop of radius 0.3-0.7 m, horizontal or vertical (radial or tangential plane)
        Shape::Circle => {
            let (c, rho) = (r.sample(rng), rng.random_range(0.3..=0.7));
            let az = c.y.atan2(c.x);
            let (e1, e2) = match rng.random_range(0..3) {
                0 => (unit_h(az), unit_h(az + PI / 2.0)),
                1 => (unit_h(az), Vector3::z()),
                _ => (unit_h(az + PI / 2.0), Vector3::z()),
            };
            let (phase, dir) = (rng.random_range(0.0..TAU), if rng.random_bool(0.5) { 1.0 } else { -1.0 });
            (0..=48)
                .map(|i| {
                    let th = phase + dir * TAU * i as f64 / 48.0;
                    c + (e1 * th.cos() + e2 * th.sin()) * rho
                })
                .collect()
        }
        // 4-6 legs advancing 0.4-0.8 m each along a horizontal direction, 0.3-0.6 m across
        Shape::Zigzag => {
            let (a, heading) = (r.sample(rng), rng.random_range(0.0..TAU));
            let (d, n) = (unit_h(heading), unit_h(heading + PI / 2.0));
            let (legs, width) = (rng.random_range(4..=6), rng.random_range(0.3..=0.6));
            let mut p = vec![a];
            for i in 0..legs {
                let side = if i % 2 == 0 { 1.0 } else { -1.0 };
                let last = *p.last().expect("a start");
                p.push(last + d * rng.random_range(0.4..=0.8) + n * (side * width));
            }
            p
        }
        // a line of at least 1.5 m with two stops of 1-2 s at a third and two thirds
        Shape::StopAndGo => {
            let (a, b) = (r.sample(rng), r.sample(rng));
            if (b - a).norm() < 1.5 {
                return (vec![], vec![]);
            }
            let holds = vec![0.0, rng.random_range(1.0..=2.0), rng.random_range(1.0..=2.0), 0.0];
            return (vec![a, a + (b - a) / 3.0, a + (b - a) * (2.0 / 3.0), b], holds);
        }
        // up (or down) 0.8-1.5 m over a horizontal run, then back: a bank or a ditch
        Shape::RiseFall => {
            let (a, heading) = (r.sample(rng), rng.random_range(0.0..TAU));
            let (run, dz) = (rng.random_range(0.6..=1.2), rng.random_range(0.8..=1.5));
            let dz = if rng.random_bool(0.5) { dz } else { -dz };
            let d = unit_h(heading);
            vec![a, a + d * run + Vector3::z() * dz, a + d * (2.0 * run)]
        }
        // a straight line climbing or falling at least 1.2 m over at least 1 m of horizontal run
        Shape::Diagonal => {
            let (a, b) = (r.sample(rng), r.sample(rng));
            if (b.z - a.z).abs() < 1.2 || (b - a).xy().norm() < 1.0 {
                return (vec![], vec![]);
            }
            vec![a, b]
        }
        // grading: pull in along a radius, swing over at the short reach, push back out
        Shape::Sweep => {
            let (far, z) =
                (rng.random_range(r.reach_max_m - 1.5..=r.reach_max_m), rng.random_range(r.z_min_m..=r.z_max_m));
            let near = rng.random_range(r.reach_min_m + 0.2..=far - 1.0);
            let (a0, span) =
                (rng.random_range(r.azimuth_min_rad..=r.azimuth_max_rad), rng.random_range(10f64..=25.0).to_radians());
            let a1 = if rng.random_bool(0.5) { a0 + span } else { a0 - span };
            let n = 8;
            let mut p = vec![cyl(far, a0, z)];
            p.extend((0..=n).map(|i| cyl(near, a0 + (a1 - a0) * i as f64 / n as f64, z)));
            p.push(cyl(far, a1, z));
            p
        }
    };
    let holds = vec![0.0; pts.len()];
    (pts, holds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::ExcavatorParams;

    #[test]
    fn shapes_are_inside_reachable_and_have_their_geometry() {
        let (r, exc) = (WorkRegion::default(), ExcavatorParams::default());
        let set = random_shapes(&r, 3, &Shape::in_turn(80), 0.2, 0.3);
        for l in &set {
            assert!(l.points.windows(2).all(|w| r.contains_segment(&w[0], &w[1])));
            assert!(l.points.iter().all(|p| exc.inverse_vertical(p).is_ok()));
            assert!((0.2..=0.3).contains(&l.speed_m_s) && l.holds.len() == l.points.len());
        }
        let reach = |p: &Vector3<f64>| p.xy().norm();
        for l in set.iter().filter(|l| l.shape == Shape::Arc) {
            let (r0, z0) = (reach(&l.points[0]), l.points[0].z);
            assert!(
                l.points.iter().all(|p| (reach(p) - r0).abs() < 1e-9 && p.z == z0),
                "an arc keeps reach and height"
            );
        }
        for l in set.iter().filter(|l| l.shape == Shape::Circle) {
            assert!((l.points[0] - l.points[l.points.len() - 1]).norm() < 1e-9, "a circle closes");
        }
        for l in set.iter().filter(|l| l.shape == Shape::StopAndGo) {
            assert_eq!(l.holds.iter().filter(|&&h| (1.0..=2.0).contains(&h)).count(), 2);
        }
        for l in set.iter().filter(|l| l.shape == Shape::Diagonal) {
            assert!((l.points[1].z - l.points[0].z).abs() >= 1.2);
        }
        for l in set.iter().filter(|l| l.shape == Shape::Sweep) {
            assert!(reach(&l.points[0]) - reach(&l.points[1]) >= 1.0 - 1e-9, "a sweep pulls in 1 m or more");
        }
        assert!(Shape::ALL.iter().all(|&k| Shape::from_name(k.name()) == Some(k)));
    }
}
