//! Noise models: what the laser and the wheel encoders get wrong.
//!
//! **Ranges.** Every real return gets Gaussian noise (`sigma_m`) and is rounded to the
//! logger's resolution (0.01 m in the Intel log). People walking by show up as short returns:
//! single beams with probability `spurious_probability` return at a uniform fraction of the
//! true range, and with probability `person_probability` per scan a person-sized blob (about
//! 0.4 m wide) stands somewhere in front of the laser and cuts a few consecutive beams short.
//!
//! **Odometry.** For the true motion `d = (dx, dy, dθ)` between two scans (robot frame) and
//! its length `s = |(dx, dy)|`, the encoders report
//!
//! ```text
//! dx' = k_t·dx + N(0, (σ_t·s)²)       dy' = k_t·dy + N(0, (σ_l·s)²)
//! dθ' = k_r·dθ + b·s + N(0, (σ_r·|dθ| + σ_rs·s)²)
//! ```
//!
//! with a wheel-radius scale error `k_t`, a rotation scale error `k_r` (bias per radian
//! turned), a heading drift `b` per metre driven (unequal wheels), and zero-mean noise
//! proportional to the motion. The systematic part is what makes odometry drift by metres
//! over a loop; the random part is small per step.

use crate::geometry::Pose2;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::{require_non_negative, require_positive, SimError};

/// Range noise of the simulated laser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RangeNoiseConfig {
    /// Standard deviation of the Gaussian noise on every real return, metres.
    pub sigma_m: f64,
    /// Probability per beam of a spurious short return at a uniform fraction of the true
    /// range.
    pub spurious_probability: f64,
    /// Probability per scan that a person stands in front of the laser.
    pub person_probability: f64,
    /// Width of a person seen by the laser, metres.
    pub person_width_m: f64,
    /// Nearest and farthest distance of a person from the laser, metres.
    pub person_distance_m: [f64; 2],
    /// Ranges are rounded to multiples of this, metres (0 = no rounding).
    pub rounding_m: f64,
}

impl Default for RangeNoiseConfig {
    fn default() -> Self {
        RangeNoiseConfig {
            sigma_m: 0.015,
            spurious_probability: 0.005,
            person_probability: 0.03,
            person_width_m: 0.4,
            person_distance_m: [0.6, 5.0],
            rounding_m: 0.01,
        }
    }
}

impl RangeNoiseConfig {
    /// Checks every field (probabilities in [0, 1], non-negative sizes, ordered distances).
    pub fn validate(&self) -> Result<(), SimError> {
        require_non_negative("range_noise.sigma_m", self.sigma_m)?;
        require_probability(
            "range_noise.spurious_probability",
            self.spurious_probability,
        )?;
        require_probability("range_noise.person_probability", self.person_probability)?;
        require_positive("range_noise.person_width_m", self.person_width_m)?;
        let [near, far] = self.person_distance_m;
        require_positive("range_noise.person_distance_m[0]", near)?;
        require_positive("range_noise.person_distance_m[1]", far)?;
        if near > far {
            return Err(SimError::InvalidConfig {
                field: "range_noise.person_distance_m[0]",
                value: near,
                reason: "the nearest distance must not exceed the farthest",
            });
        }
        require_non_negative("range_noise.rounding_m", self.rounding_m)
    }

    /// Turns true ranges into measured ones. `ranges` holds the true ranges, with
    /// `max_range_m` for "no return"; beam `i` points at `beam_angle_rad(i)` (only the
    /// spacing matters, for the person's angular width). Measured ranges at or beyond
    /// `sensor_range_m` become `max_range_m` (no return).
    pub(crate) fn apply<R: Rng>(
        &self,
        rng: &mut R,
        ranges: &mut [f64],
        angle_increment_rad: f64,
        sensor_range_m: f64,
        max_range_m: f64,
    ) {
        // A person: a blob at distance d covering the beams within its angular half-width.
        // Draws happen whether or not a person appears, so the random stream stays aligned.
        let person_here = rng.gen_bool(self.person_probability);
        let [near, far] = self.person_distance_m;
        let person_d = rng.gen_range(near..=far);
        let centre = rng.gen_range(0.0..1.0) * ranges.len() as f64;
        if person_here && angle_increment_rad > 0.0 {
            let half = (0.5 * self.person_width_m / person_d).atan() / angle_increment_rad;
            let lo = (centre - half).floor().max(0.0) as usize;
            let hi = ((centre + half).ceil() as usize).min(ranges.len());
            for r in ranges.iter_mut().take(hi).skip(lo) {
                if person_d < *r {
                    *r = person_d;
                }
            }
        }
        for r in ranges.iter_mut() {
            let spurious = rng.gen_bool(self.spurious_probability);
            let fraction: f64 = rng.gen_range(0.05..1.0);
            let gauss: f64 = rng.sample(StandardNormal);
            let true_r = if *r >= max_range_m {
                if !spurious {
                    continue;
                }
                sensor_range_m
            } else {
                *r
            };
            let mut m = if spurious { fraction * true_r } else { true_r };
            m += self.sigma_m * gauss;
            if self.rounding_m > 0.0 {
                m = (m / self.rounding_m).round() * self.rounding_m;
            }
            let floor = if self.rounding_m > 0.0 {
                self.rounding_m
            } else {
                1e-3
            };
            *r = if m >= sensor_range_m {
                max_range_m
            } else {
                m.max(floor)
            };
        }
    }
}

/// Odometry error model (see the module docs for the formula).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryNoiseConfig {
    /// σ_t: standard deviation of the forward error per metre moved (0.02 = 2 %).
    pub translation_sigma_frac: f64,
    /// σ_l: standard deviation of the sideways error per metre moved.
    pub lateral_sigma_frac: f64,
    /// σ_r: standard deviation of the rotation error per radian turned.
    pub rotation_sigma_frac: f64,
    /// σ_rs: standard deviation of the rotation error per metre moved, rad/m.
    pub rotation_sigma_radpm: f64,
    /// k_t: systematic translation scale (wheel radius error), 1 = none.
    pub translation_scale: f64,
    /// k_r: systematic rotation scale, 1 = none (1.02 = 0.02 rad bias per rad turned).
    pub rotation_scale: f64,
    /// b: systematic heading drift per metre driven, rad/m (positive = to the left).
    pub heading_drift_radpm: f64,
}

impl Default for OdometryNoiseConfig {
    fn default() -> Self {
        OdometryNoiseConfig {
            translation_sigma_frac: 0.02,
            lateral_sigma_frac: 0.01,
            rotation_sigma_frac: 0.02,
            rotation_sigma_radpm: 0.005,
            translation_scale: 1.02,
            rotation_scale: 1.02,
            heading_drift_radpm: 0.001,
        }
    }
}

impl OdometryNoiseConfig {
    /// Checks every field (non-negative sigmas, positive scales, finite drift).
    pub fn validate(&self) -> Result<(), SimError> {
        require_non_negative(
            "odometry_noise.translation_sigma_frac",
            self.translation_sigma_frac,
        )?;
        require_non_negative("odometry_noise.lateral_sigma_frac", self.lateral_sigma_frac)?;
        require_non_negative(
            "odometry_noise.rotation_sigma_frac",
            self.rotation_sigma_frac,
        )?;
        require_non_negative(
            "odometry_noise.rotation_sigma_radpm",
            self.rotation_sigma_radpm,
        )?;
        require_positive("odometry_noise.translation_scale", self.translation_scale)?;
        require_positive("odometry_noise.rotation_scale", self.rotation_scale)?;
        if !self.heading_drift_radpm.is_finite() {
            return Err(SimError::InvalidConfig {
                field: "odometry_noise.heading_drift_radpm",
                value: self.heading_drift_radpm,
                reason: "must be a finite number",
            });
        }
        Ok(())
    }

    /// The motion the encoders report for the true motion `d` (robot frame).
    pub(crate) fn corrupt<R: Rng>(&self, rng: &mut R, d: Pose2) -> Pose2 {
        let s = d.x.hypot(d.y);
        let n: [f64; 3] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        let dx = self.translation_scale * d.x + self.translation_sigma_frac * s * n[0];
        let dy = self.translation_scale * d.y + self.lateral_sigma_frac * s * n[1];
        let dtheta = self.rotation_scale * d.theta
            + self.heading_drift_radpm * s
            + (self.rotation_sigma_frac * d.theta.abs() + self.rotation_sigma_radpm * s) * n[2];
        Pose2::new(dx, dy, dtheta)
    }
}

fn require_probability(field: &'static str, p: f64) -> Result<(), SimError> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(SimError::InvalidConfig {
            field,
            value: p,
            reason: "must be a probability between 0 and 1",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn range_noise_has_configured_sigma_and_rounding() {
        let cfg = RangeNoiseConfig {
            spurious_probability: 0.0,
            person_probability: 0.0,
            ..RangeNoiseConfig::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let mut errors = Vec::new();
        for _ in 0..200 {
            let mut r = vec![3.217; 180];
            cfg.apply(&mut rng, &mut r, 1f64.to_radians(), 30.0, 81.83);
            for &m in &r {
                let cents = m * 100.0;
                assert!((cents - cents.round()).abs() < 1e-6, "{m} not rounded");
                errors.push(m - 3.217);
            }
        }
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let sd = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.002, "mean {mean}");
        // Rounding to 0.01 adds variance 0.01²/12.
        let expected = (0.015f64.powi(2) + 0.01f64.powi(2) / 12.0).sqrt();
        assert!((sd - expected).abs() < 0.001, "sd {sd} vs {expected}");
    }

    #[test]
    fn no_return_stays_no_return_without_spurious_hits() {
        let cfg = RangeNoiseConfig {
            spurious_probability: 0.0,
            person_probability: 0.0,
            ..RangeNoiseConfig::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut r = vec![81.83; 180];
        cfg.apply(&mut rng, &mut r, 1f64.to_radians(), 30.0, 81.83);
        assert!(r.iter().all(|&m| m == 81.83));
    }

    #[test]
    fn spurious_returns_are_short_and_about_as_frequent_as_configured() {
        let cfg = RangeNoiseConfig {
            sigma_m: 0.0,
            person_probability: 0.0,
            ..RangeNoiseConfig::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let (mut short, mut total) = (0usize, 0usize);
        for _ in 0..1000 {
            let mut r = vec![10.0; 180];
            cfg.apply(&mut rng, &mut r, 1f64.to_radians(), 30.0, 81.83);
            for &m in &r {
                assert!(m <= 10.0 + 1e-9);
                short += (m < 9.99) as usize;
                total += 1;
            }
        }
        let rate = short as f64 / total as f64;
        assert!((rate - 0.005).abs() < 0.0015, "rate {rate}");
    }

    #[test]
    fn a_person_cuts_a_few_consecutive_beams() {
        let cfg = RangeNoiseConfig {
            sigma_m: 0.0,
            spurious_probability: 0.0,
            person_probability: 1.0,
            ..RangeNoiseConfig::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        for _ in 0..50 {
            let mut r = vec![20.0; 180];
            cfg.apply(&mut rng, &mut r, 1f64.to_radians(), 30.0, 81.83);
            let cut: Vec<usize> = (0..180).filter(|&i| r[i] < 20.0).collect();
            assert!(!cut.is_empty() && cut.len() <= 42, "{} beams", cut.len());
            assert_eq!(
                cut.last().unwrap() - cut[0] + 1,
                cut.len(),
                "not consecutive"
            );
        }
    }

    #[test]
    fn odometry_without_noise_terms_is_exact() {
        let cfg = OdometryNoiseConfig {
            translation_sigma_frac: 0.0,
            lateral_sigma_frac: 0.0,
            rotation_sigma_frac: 0.0,
            rotation_sigma_radpm: 0.0,
            translation_scale: 1.0,
            rotation_scale: 1.0,
            heading_drift_radpm: 0.0,
        };
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let d = Pose2::new(0.08, 0.001, 0.02);
        assert_eq!(cfg.corrupt(&mut rng, d), d);
    }

    #[test]
    fn odometry_bias_is_systematic() {
        let cfg = OdometryNoiseConfig::default();
        let mut rng = Pcg64Mcg::seed_from_u64(6);
        let d = Pose2::new(0.08, 0.0, 0.0);
        let n = 4000;
        let (mut sx, mut st) = (0.0, 0.0);
        for _ in 0..n {
            let m = cfg.corrupt(&mut rng, d);
            sx += m.x;
            st += m.theta;
        }
        let (mx, mt) = (sx / n as f64, st / n as f64);
        assert!((mx - 0.08 * 1.02).abs() < 1e-4, "{mx}");
        assert!((mt - 0.001 * 0.08).abs() < 2e-5, "{mt}");
    }

    #[test]
    fn invalid_probability_is_rejected_with_field_name() {
        let cfg = RangeNoiseConfig {
            spurious_probability: 1.5,
            ..RangeNoiseConfig::default()
        };
        let err = cfg.validate().unwrap_err();
        assert!(err.to_string().contains("range_noise.spurious_probability"));
    }
}
