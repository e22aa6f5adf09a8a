//! The odometry's systematic error, learnt from the steps the scans corrected, for the steps
//! they cannot: where a scan sees nothing (open ground, a hall beyond the laser's reach, a
//! laser that returns no echo), the filter dead-reckons, and a worn wheeled base drifts by
//! the same amount every metre (one wheel smaller than the other, a wheelbase off: the
//! systematic odometry errors of Borenstein and Feng, "Measurement and correction of
//! systematic odometry errors in mobile robots", IEEE Trans. Robotics and Automation 12(6),
//! 1996). Where the scans were sharp, the matcher measured that drift step by step: the
//! correction from the odometry's noise-free prediction to the matched pose.
//!
//! Per processed step with odometry step `u` (robot frame) and correction `δ` (frame of the
//! prediction, so that the matched pose is `prev ∘ u ∘ δ`), the model is linear in the step:
//!
//! ```text
//! δx = s · u.x          (translation scale)
//! δy = c · u.x          (sideways slip per metre)
//! δθ = a · u.θ + b · u.x (rotation scale, heading drift per metre)
//! ```
//!
//! fitted by least squares over the recent path, each step's weight decaying as
//! `exp(-path since / memory_m)`, so that a bias that changes (a load, another floor) is
//! followed. Steps whose correction lies beyond the motion model's 3σ (a reversed step, a
//! wide-search correction) are not odometry drift and are left out. The corrections'
//! scatter about the fit is the odometry's noise once its drift is taken out: blind
//! particles draw their step's noise from it, so that they keep a realistic spread.

use super::motion_model::MotionModelConfig;
use crate::geometry::Pose2;
use nalgebra::{Matrix2, Vector2};
use serde::Serialize;

/// How far back the fit looks: the weight of a step halves about every `0.7 · MEMORY_M`.
const MEMORY_M: f64 = 100.0;
/// Path (in the fit's weights) below which the fit is not used: too few steps to tell a
/// bias from the matcher's scatter.
const MIN_EVIDENCE_M: f64 = 20.0;
/// Steps (in the fit's weights) of residuals below which no scatter is reported.
const MIN_RESIDUAL_STEPS: f64 = 10.0;

/// The fitted systematic error, as reported in `stats.json`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct OdometryBiasEstimate {
    /// Translation scale error: the true step is `(1 + scale)` times the odometry's.
    pub scale: f64,
    /// Sideways slip per metre driven, m/m.
    pub lateral_per_m: f64,
    /// Rotation scale error: the true turn is `(1 + rotation_scale)` times the odometry's.
    pub rotation_scale: f64,
    /// Heading drift per metre driven, rad/m.
    pub heading_rad_per_m: f64,
    /// Path behind the fit (decayed), metres; the fit is used from `MIN_EVIDENCE_M` on.
    pub evidence_m: f64,
    /// The scatter of the corrections about the fit, per processed step: standard
    /// deviations in x, y (m) and θ (rad), each step's residual taken against the fit
    /// before it. What the odometry's noise is once its drift is taken out (plus the
    /// matcher's own scatter); zero until enough steps are behind it.
    pub noise: [f64; 3],
}

/// Running least-squares sums of the model above.
#[derive(Debug, Clone, Default)]
pub struct OdometryBias {
    /// Σ u.x δx, Σ u.x δy (Σ u.x² is `theta_normal[(1, 1)]`).
    x_dx: f64,
    x_dy: f64,
    /// Normal equations of (a, b) for δθ over (u.θ, u.x).
    theta_normal: Matrix2<f64>,
    theta_rhs: Vector2<f64>,
    /// Σ |u.x| (decayed).
    evidence_m: f64,
    /// Σ of the squared residuals in x, y, θ, and their count (decayed).
    residual_sq: [f64; 3],
    residual_steps: f64,
}

impl OdometryBias {
    /// Adds one step the scan corrected: odometry step `u`, correction `delta` (see the
    /// module doc). Ignored when the correction lies beyond the motion model's 3σ.
    pub fn observe(&mut self, motion: &MotionModelConfig, u: Pose2, delta: Pose2) {
        if !motion.within_sigmas(u, delta, 3.0) {
            return;
        }
        let keep = (-u.x.abs() / MEMORY_M).exp();
        let fit = self.estimate();
        if fit.evidence_m >= MIN_EVIDENCE_M {
            let c = fit.correction(u);
            let r = [delta.x - c.x, delta.y - c.y, delta.theta - c.theta];
            for (sq, r) in self.residual_sq.iter_mut().zip(r) {
                *sq = keep * *sq + r * r;
            }
            self.residual_steps = keep * self.residual_steps + 1.0;
        }
        self.x_dx = keep * self.x_dx + u.x * delta.x;
        self.x_dy = keep * self.x_dy + u.x * delta.y;
        let g = Vector2::new(u.theta, u.x);
        self.theta_normal = keep * self.theta_normal + g * g.transpose();
        self.theta_rhs = keep * self.theta_rhs + g * delta.theta;
        self.evidence_m = keep * self.evidence_m + u.x.abs();
    }

    /// The current fit (zero until `MIN_EVIDENCE_M` of path is behind it).
    pub fn estimate(&self) -> OdometryBiasEstimate {
        let mut e = OdometryBiasEstimate {
            evidence_m: self.evidence_m,
            ..Default::default()
        };
        let xx = self.theta_normal[(1, 1)];
        if self.evidence_m < MIN_EVIDENCE_M || xx <= 0.0 {
            return e;
        }
        if self.residual_steps >= MIN_RESIDUAL_STEPS {
            e.noise = self.residual_sq.map(|sq| (sq / self.residual_steps).sqrt());
        }
        e.scale = self.x_dx / xx;
        e.lateral_per_m = self.x_dy / xx;
        // Straight driving alone leaves the rotation scale undetermined: then fit the
        // heading drift only.
        match self.theta_normal.try_inverse() {
            Some(inv) if self.theta_normal[(0, 0)] > 1e-3 * self.theta_normal[(1, 1)] => {
                let ab = inv * self.theta_rhs;
                e.rotation_scale = ab[0];
                e.heading_rad_per_m = ab[1];
            }
            _ => e.heading_rad_per_m = self.theta_rhs[1] / xx,
        }
        e
    }
}

impl OdometryBiasEstimate {
    /// The correction this fit expects on odometry step `u` (the `δ` of the module doc).
    pub fn correction(&self, u: Pose2) -> Pose2 {
        Pose2::new(
            self.scale * u.x,
            self.lateral_per_m * u.x,
            self.rotation_scale * u.theta + self.heading_rad_per_m * u.x,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The correction a base with these errors needs on step `u`, plus a small scatter.
    fn worn(u: Pose2, k: usize) -> Pose2 {
        let wiggle = ((k * 7919) % 13) as f64 / 13.0 - 0.5;
        Pose2::new(
            0.02 * u.x + 0.004 * wiggle,
            0.003 * wiggle,
            -0.02 * u.theta - 0.0105 * u.x + 0.002 * wiggle,
        )
    }

    #[test]
    fn a_worn_bases_drift_is_learnt_from_the_corrections_and_outliers_are_left_out() {
        let motion = MotionModelConfig::default();
        let mut bias = OdometryBias::default();
        for k in 0..200 {
            // Straight metres with a turn every fifth step.
            let u = Pose2::new(1.0, 0.0, if k % 5 == 0 { 0.5 } else { 0.0 });
            bias.observe(&motion, u, worn(u, k));
            // A reversed step logged forward: 2 m off, beyond any 3σ.
            if k % 50 == 0 {
                bias.observe(&motion, u, Pose2::new(-2.0, 0.0, 0.0));
            }
        }
        let e = bias.estimate();
        assert!((e.scale - 0.02).abs() < 0.002, "{e:?}");
        assert!((e.heading_rad_per_m + 0.0105).abs() < 0.001, "{e:?}");
        assert!((e.rotation_scale + 0.02).abs() < 0.005, "{e:?}");
        assert!(e.lateral_per_m.abs() < 0.002, "{e:?}");
        let c = e.correction(Pose2::new(1.0, 0.0, 0.0));
        assert!(
            (c.theta + 0.0105).abs() < 0.001 && (c.x - 0.02).abs() < 0.002,
            "{c:?}"
        );
        // The wiggle's scatter: uniform over ±0.5 of 0.004 m, 0.003 m and 0.002 rad.
        let uniform = |w: f64| w / 12f64.sqrt();
        let want = [uniform(0.004), uniform(0.003), uniform(0.002)];
        for (got, want) in e.noise.iter().zip(want) {
            assert!(
                (got - want).abs() < 0.25 * want,
                "{:?} against {want}",
                e.noise
            );
        }
    }

    #[test]
    fn no_correction_before_enough_path_and_heading_drift_alone_on_straight_runs() {
        let motion = MotionModelConfig::default();
        let mut bias = OdometryBias::default();
        let u = Pose2::new(1.0, 0.0, 0.0);
        for k in 0..10 {
            bias.observe(&motion, u, worn(u, k));
        }
        assert_eq!(bias.estimate().correction(u), Pose2::new(0.0, 0.0, 0.0));
        assert_eq!(bias.estimate().noise, [0.0; 3]);
        for k in 10..100 {
            bias.observe(&motion, u, worn(u, k));
        }
        let e = bias.estimate();
        assert_eq!(e.rotation_scale, 0.0);
        assert!((e.heading_rad_per_m + 0.0105).abs() < 0.001, "{e:?}");
    }
}
