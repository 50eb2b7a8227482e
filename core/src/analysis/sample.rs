//! Seeded random numbers and sample poses for benchmarks, load runs and tests (no external
//! RNG needed).

use crate::frame::Frames;
use crate::pose::Pose;
use nalgebra::{UnitQuaternion, Vector3};

/// A small deterministic generator (SplitMix64).
#[derive(Clone, Debug)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform(f64::MIN_POSITIVE, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `n` poses around the home pose: positions within ±`reach` mm per axis, rotations of up
/// to `tilt` rad about random axes. Seeded, so every run sees the same poses.
pub fn sample_poses(n: usize, seed: u64, reach: f64, tilt: f64) -> Vec<Pose> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            let p = Vector3::new(rng.uniform(-reach, reach), rng.uniform(-reach, reach), rng.uniform(-reach, reach));
            let axis = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
            let angle = rng.uniform(0.0, tilt);
            let r = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
            Pose::new(p, r)
        })
        .collect()
}

/// Structure-of-arrays columns (column-major `n × 7`) of a list of poses.
pub fn pose_columns(poses: &[Pose]) -> Vec<f64> {
    let n = poses.len();
    let mut out = vec![0.0; 7 * n];
    for (r, p) in poses.iter().enumerate() {
        for (k, x) in p.to_array().into_iter().enumerate() {
            out[k * n + r] = x;
        }
    }
    out
}

/// Random world and tool frames: the base anywhere within ±2 m of the world origin, the TCP
/// within ±150 mm of the platform point, both rotated about random axes by any angle.
pub fn sample_frames(seed: u64) -> Frames {
    let mut rng = SplitMix(seed);
    let mut frame = |reach: f64| {
        let p = [rng.uniform(-reach, reach), rng.uniform(-reach, reach), rng.uniform(-reach, reach)];
        let axis = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        let q = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.uniform(0.0, std::f64::consts::PI));
        Pose::new(Vector3::new(p[0], p[1], p[2]), q).to_array()
    };
    Frames { base_in_world: frame(2000.0), tool: frame(150.0) }
}
