//! The working region where training targets live and evaluation paths are drawn.

use nalgebra::Vector3;
use rand::Rng;

/// The working region where training targets live and evaluation paths are drawn:
/// cylindrical coordinates about the swing axis, every point reachable with the bucket vertical.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkRegion {
    /// Horizontal reach from the swing axis, m.
    pub reach_min_m: f64,
    pub reach_max_m: f64,
    /// Azimuth (swing direction of the target), rad.
    pub azimuth_min_rad: f64,
    pub azimuth_max_rad: f64,
    /// Tip height, m.
    pub z_min_m: f64,
    pub z_max_m: f64,
}

impl Default for WorkRegion {
    fn default() -> Self {
        Self {
            reach_min_m: 4.5,
            reach_max_m: 8.0,
            azimuth_min_rad: -45f64.to_radians(),
            azimuth_max_rad: 45f64.to_radians(),
            z_min_m: -1.0,
            z_max_m: 1.5,
        }
    }
}

impl WorkRegion {
    /// A uniform random point (uniform in reach, azimuth and height).
    pub fn sample(&self, rng: &mut impl Rng) -> Vector3<f64> {
        let r = rng.random_range(self.reach_min_m..=self.reach_max_m);
        let a = rng.random_range(self.azimuth_min_rad..=self.azimuth_max_rad);
        let z = rng.random_range(self.z_min_m..=self.z_max_m);
        Vector3::new(r * a.cos(), r * a.sin(), z)
    }

    /// Is `p` inside (with a tolerance of 1 mm)?
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let (r, a) = (p.x.hypot(p.y), p.y.atan2(p.x));
        let tol = 1e-3;
        r >= self.reach_min_m - tol
            && r <= self.reach_max_m + tol
            && a >= self.azimuth_min_rad - tol
            && a <= self.azimuth_max_rad + tol
            && p.z >= self.z_min_m - tol
            && p.z <= self.z_max_m + tol
    }

    /// Does the straight segment a → b stay inside? The region is the intersection of a
    /// wedge (convex while its azimuth span is below π), a disk, a slab — all convex, so the
    /// ends decide — and the outside of the inner disk, which a chord can cut: there the
    /// point of the segment closest to the swing axis decides.
    pub fn contains_segment(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let (a2, d2) = (a.xy(), (b - a).xy());
        let s = if d2.norm_squared() > 0.0 { (-a2.dot(&d2) / d2.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        let closest = (a2 + d2 * s).norm();
        self.azimuth_max_rad - self.azimuth_min_rad < std::f64::consts::PI
            && self.contains(a)
            && self.contains(b)
            && closest >= self.reach_min_m - 1e-3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_test_catches_chords_through_the_inner_disk() {
        let r = WorkRegion::default();
        let a = Vector3::new(4.6 * 0.7f64.cos(), 4.6 * 0.7f64.sin(), 0.0);
        let b = Vector3::new(4.6 * (-0.7f64).cos(), 4.6 * (-0.7f64).sin(), 0.0);
        assert!(r.contains(&a) && r.contains(&b));
        assert!(!r.contains_segment(&a, &b), "the chord passes 3.5 m from the axis");
        let c = Vector3::new(7.5, 0.5, 1.0);
        assert!(r.contains_segment(&a, &c));
        for k in 0..=1000 {
            assert!(r.contains(&(a + (c - a) * (k as f64 / 1000.0))));
        }
    }
}
