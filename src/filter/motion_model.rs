//! GMapping's odometry motion model (`MotionModel::drawFromMotion` in openslam_gmapping;
//! Grisetti et al. 2007, eq. (5)'s p(x_t | x_{t-1}, u_{t-1})).
//!
//! For the odometry step d = o_prev⁻¹ ⊕ o_now, each component of d gets Gaussian noise:
//!
//! ```text
//! sigma_x     = srr·|dx| + str·|dθ| + 0.3·srr·|dy|
//! sigma_y     = srr·|dy| + str·|dθ| + 0.3·srr·|dx|
//! sigma_theta = stt·|dθ| + srt·sqrt(dx² + dy²)
//! ```
//!
//! and the particle composes its pose with the noisy step. The names follow GMapping's
//! *code*: `str` is rotation into translation, `srt` translation into rotation (its
//! documentation says the opposite).

use crate::geometry::{wrap_angle, Pose2};
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Noise parameters of the odometry model (unitless ratios).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionModelConfig {
    /// Translation noise per metre translated (GMapping `srr`).
    pub srr: f64,
    /// Rotation noise per metre translated (GMapping `srt`).
    pub srt: f64,
    /// Translation noise per radian rotated (GMapping `str`).
    #[serde(rename = "str")]
    pub str_: f64,
    /// Rotation noise per radian rotated (GMapping `stt`).
    pub stt: f64,
}

impl Default for MotionModelConfig {
    /// slam_gmapping's defaults.
    fn default() -> Self {
        MotionModelConfig {
            srr: 0.1,
            srt: 0.2,
            str_: 0.1,
            stt: 0.2,
        }
    }
}

impl MotionModelConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("srr", self.srr),
            ("srt", self.srt),
            ("str", self.str_),
            ("stt", self.stt),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(format!("motion.{name} is {v}, must lie in [0, 10]"));
            }
        }
        Ok(())
    }

    /// Standard deviations `(sigma_x, sigma_y, sigma_theta)` for the odometry step `d`.
    pub fn sigmas(&self, d: Pose2) -> (f64, f64, f64) {
        let (ax, ay, at) = (d.x.abs(), d.y.abs(), d.theta.abs());
        let sxy = 0.3 * self.srr;
        (
            self.srr * ax + self.str_ * at + sxy * ay,
            self.srr * ay + self.str_ * at + sxy * ax,
            self.stt * at + self.srt * d.translation_norm(),
        )
    }

    /// Whether `d`, how far a pose lies from where the odometry step `step` puts the
    /// robot (in that pose's frame), is within `k` standard deviations of the step in each
    /// of x, y and θ, the deviations floored as the density floors them.
    pub fn within_sigmas(&self, step: Pose2, d: Pose2, k: f64) -> bool {
        let (sx, sy, st) = self.sigmas(step);
        let [fx, fy, ft] = MOTION_SIGMA_FLOOR;
        d.x.abs() <= k * sx.max(fx)
            && d.y.abs() <= k * sy.max(fy)
            && d.theta.abs() <= k * st.max(ft)
    }

    /// A sample of the pose after the odometry step `d` from `pose`.
    pub fn sample<R: Rng + ?Sized>(&self, pose: Pose2, d: Pose2, rng: &mut R) -> Pose2 {
        let (sx, sy, st) = self.sigmas(d);
        let mut n = || -> f64 { StandardNormal.sample(rng) };
        let noisy = Pose2::new(d.x + sx * n(), d.y + sy * n(), d.theta + st * n());
        pose.compose(noisy)
    }
}

/// Smallest standard deviations of the motion model's density, so that a step with no
/// translation or no rotation still has a density (m, m, rad).
pub(crate) const MOTION_SIGMA_FLOOR: [f64; 3] = [0.01, 0.01, 0.005];

/// The motion model's density p(x | x_{t-1}, u) of the odometry step since the last
/// processed scan, with the standard deviations of that whole step (see the Gaussian proposal's module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPrior {
    /// The particle's pose at the last processed scan.
    pub prev: Pose2,
    /// The odometry step since, in the frame of `prev`.
    pub step: Pose2,
    /// Standard deviations of the step's x, y (m) and θ (rad).
    pub sigmas: [f64; 3],
}

impl MotionPrior {
    /// The prior of the odometry step `step` from `prev`.
    pub fn new(motion: &MotionModelConfig, prev: Pose2, step: Pose2) -> Self {
        let (sx, sy, st) = motion.sigmas(step);
        MotionPrior {
            prev,
            step,
            sigmas: [sx, sy, st],
        }
    }

    /// Standard deviations with their floors.
    fn sigmas(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.sigmas[i].max(MOTION_SIGMA_FLOOR[i]))
    }

    /// Log-density (up to a constant) of the robot being at `x`.
    pub fn log_density(&self, x: Pose2) -> f64 {
        let s = self.sigmas();
        let d = self.prev.between(x);
        let r = [
            d.x - self.step.x,
            d.y - self.step.y,
            wrap_angle(d.theta - self.step.theta),
        ];
        -0.5 * (0..3).map(|i| (r[i] / s[i]).powi(2)).sum::<f64>()
    }

    /// Its information matrix over world (x, y, θ) near the predicted pose.
    pub fn information(&self) -> Matrix3<f64> {
        let (sn, cs) = self.prev.theta.sin_cos();
        // r = R(−θ_prev) (x − x_prev) − step: the Jacobian's rotation block is R(−θ_prev).
        let j = Matrix3::new(cs, sn, 0.0, -sn, cs, 0.0, 0.0, 0.0, 1.0);
        let s = self.sigmas();
        let w = Matrix3::from_diagonal(&Vector3::new(
            1.0 / (s[0] * s[0]),
            1.0 / (s[1] * s[1]),
            1.0 / (s[2] * s[2]),
        ));
        j.transpose() * w * j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sample_mean_and_spread_match_the_formula() {
        let m = MotionModelConfig::default();
        let d = Pose2::new(0.5, 0.1, 0.2);
        let (sx, sy, st) = m.sigmas(d);
        assert!((sx - (0.1 * 0.5 + 0.1 * 0.2 + 0.03 * 0.1)).abs() < 1e-12);
        assert!((sy - (0.1 * 0.1 + 0.1 * 0.2 + 0.03 * 0.5)).abs() < 1e-12);
        assert!((st - (0.2 * 0.2 + 0.2 * d.translation_norm())).abs() < 1e-12);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let n = 20000;
        let (mut s, mut s2) = ([0.0; 3], [0.0; 3]);
        for _ in 0..n {
            // From the identity, the sample *is* the noisy step.
            let p = m.sample(Pose2::IDENTITY, d, &mut rng);
            for (k, v) in [p.x, p.y, p.theta].into_iter().enumerate() {
                s[k] += v;
                s2[k] += v * v;
            }
        }
        let expect_mean = [d.x, d.y, d.theta];
        let expect_sd = [sx, sy, st];
        for k in 0..3 {
            let mean = s[k] / n as f64;
            let sd = (s2[k] / n as f64 - mean * mean).sqrt();
            assert!((mean - expect_mean[k]).abs() < 4.0 * expect_sd[k] / (n as f64).sqrt());
            assert!(
                (sd / expect_sd[k] - 1.0).abs() < 0.03,
                "component {k}: sd {sd} vs {}",
                expect_sd[k]
            );
        }
    }

    #[test]
    fn no_motion_means_no_noise() {
        let m = MotionModelConfig::default();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        let p = Pose2::new(1.0, 2.0, 0.3);
        assert_eq!(m.sample(p, Pose2::IDENTITY, &mut rng), p);
    }
}
