//! The improved proposal of Grisetti, Stachniss, Burgard, "Improved Techniques for Grid
//! Mapping with Rao-Blackwellized Particle Filters", IEEE T-RO 23(1), 2007, sec. IV
//! (eqs. (9)–(19)): around the scan matcher's mode x̂, the product of the observation
//! likelihood and the motion model is evaluated at a set of poses x_j, a Gaussian is
//! fitted to it,
//!
//! ```text
//! μ = (1/η) Σ_j x_j · p(z | m, x_j) · p(x_j | x_{t-1}, u)                      (eq. 15)
//! Σ = (1/η) Σ_j p(z | m, x_j) · p(x_j | x_{t-1}, u) · (x_j − μ)(x_j − μ)ᵀ     (eq. 16)
//! η = Σ_j p(z | m, x_j) · p(x_j | x_{t-1}, u)                                 (eq. 17)
//! ```
//!
//! the particle's pose is drawn from N(μ, Σ), and its weight is multiplied by η (eq. 19).
//! GMapping's code instead takes the mode itself and weights by the likelihood there.
//!
//! **Poses evaluated:** the 3 × 3 × 3 grid around x̂ with the matcher's first steps
//! (`lstep`, `lstep`, `astep`) as spacing, 27 scans scored per particle.
//!
//! **Likelihood:** the beams of a scan are not independent (neighbouring beams see the same
//! wall), so the product of per-beam likelihoods is far too sharp to give a useful spread;
//! for μ and Σ the log-likelihood is divided by `temperature` (default 3, GMapping's
//! `ogain`, which smooths the weights for the same reason). η uses the likelihood as it is,
//! divided by the number of poses, so that its scale matches GMapping's weight.
//!
//! **Motion model:** p(x_j | x_{t-1}, u) is the Gaussian of [`MotionModelConfig`] for the
//! odometry step u accumulated since the last processed scan, with the standard
//! deviations of that whole step (the model is applied at every scan; adding the
//! per-scan variances would be exact, the accumulated step's sigmas are GMapping's
//! approximation of the same).

use crate::geometry::{wrap_angle, Pose2};
use crate::matching::{scan_log_likelihood, LikelihoodField};
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::motion_model::MotionModelConfig;

/// Which proposal the filter draws the particles' poses from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProposalKind {
    /// GMapping's code: the scan matcher's mode, weighted by the likelihood there.
    Gmapping,
    /// The paper's Gaussian around the mode, weighted by η.
    Gaussian,
}

/// Settings of the Gaussian proposal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaussianConfig {
    /// The scan's log-likelihood is divided by this to fit μ and Σ.
    pub temperature: f64,
}

impl Default for GaussianConfig {
    fn default() -> Self {
        GaussianConfig { temperature: 3.0 }
    }
}

impl GaussianConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.temperature.is_finite() && self.temperature >= 0.1 && self.temperature <= 1e4) {
            return Err(format!(
                "temperature is {}, must lie in [0.1, 10000]",
                self.temperature
            ));
        }
        Ok(())
    }
}

/// The fitted proposal of one particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianProposal {
    /// Its mean.
    pub mean: Pose2,
    /// Its covariance over (x, y, θ), m² and rad².
    pub covariance: Matrix3<f64>,
    /// log η (eq. 17), over the poses evaluated.
    pub log_eta: f64,
}

/// Smallest standard deviations of the motion model's density, so that a step with no
/// translation or no rotation still has a density (m, m, rad).
const MOTION_SIGMA_FLOOR: [f64; 3] = [0.01, 0.01, 0.005];

/// Log-density (up to a constant) of the robot being at `x` after the odometry step
/// `step` from `prev`.
fn motion_log_density(motion: &MotionModelConfig, prev: Pose2, step: Pose2, x: Pose2) -> f64 {
    let (sx, sy, st) = motion.sigmas(step);
    let d = prev.between(x);
    let r = [d.x - step.x, d.y - step.y, wrap_angle(d.theta - step.theta)];
    let s = [
        sx.max(MOTION_SIGMA_FLOOR[0]),
        sy.max(MOTION_SIGMA_FLOOR[1]),
        st.max(MOTION_SIGMA_FLOOR[2]),
    ];
    -0.5 * (0..3).map(|i| (r[i] / s[i]).powi(2)).sum::<f64>()
}

/// Fits the proposal around `mode` for the particle that was at `prev` at the last
/// processed scan and has moved by the odometry step `step` since.
#[allow(clippy::too_many_arguments)]
pub fn fit(
    field: &LikelihoodField,
    hits: &[[f32; 2]],
    unmatched_beam_log_likelihood: f64,
    mode: Pose2,
    prev: Pose2,
    step: Pose2,
    motion: &MotionModelConfig,
    spacing: [f64; 3],
    cfg: &GaussianConfig,
) -> GaussianProposal {
    let mut poses = [(Vector3::zeros(), 0.0f64, 0.0f64); 27];
    let mut i = 0;
    for a in -1..=1 {
        for b in -1..=1 {
            for c in -1..=1 {
                let off = Vector3::new(
                    a as f64 * spacing[0],
                    b as f64 * spacing[1],
                    c as f64 * spacing[2],
                );
                let x = Pose2::new(mode.x + off[0], mode.y + off[1], mode.theta + off[2]);
                let ll = scan_log_likelihood(field, x, hits, unmatched_beam_log_likelihood);
                let lm = motion_log_density(motion, prev, step, x);
                poses[i] = (off, ll, lm);
                i += 1;
            }
        }
    }
    // Tempered weights for μ and Σ, exponentiated relative to their maximum.
    let tempered: Vec<f64> = poses
        .iter()
        .map(|&(_, ll, lm)| ll / cfg.temperature + lm)
        .collect();
    let tmax = tempered.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let tau: Vec<f64> = tempered.iter().map(|t| (t - tmax).exp()).collect();
    let tau_sum: f64 = tau.iter().sum();
    let mut mean = Vector3::zeros();
    for (w, (off, _, _)) in tau.iter().zip(&poses) {
        mean += off * *w;
    }
    mean /= tau_sum;
    let mut cov = Matrix3::zeros();
    for (w, (off, _, _)) in tau.iter().zip(&poses) {
        let d = off - mean;
        cov += d * d.transpose() * *w;
    }
    cov /= tau_sum;
    // η with the likelihood as it is (log-sum-exp), averaged over the poses.
    let full: Vec<f64> = poses.iter().map(|&(_, ll, lm)| ll + lm).collect();
    let fmax = full.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let log_eta =
        fmax + full.iter().map(|f| (f - fmax).exp()).sum::<f64>().ln() - (poses.len() as f64).ln();
    GaussianProposal {
        mean: Pose2::new(mode.x + mean[0], mode.y + mean[1], mode.theta + mean[2]),
        covariance: cov,
        log_eta,
    }
}

impl GaussianProposal {
    /// A pose drawn from N(μ, Σ) (Σ's Cholesky factor times a standard normal vector; a
    /// covariance too flat to factor gives the mean).
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose2 {
        // A tiny ridge keeps the factorisation defined when a direction has no spread.
        let ridge = Matrix3::from_diagonal(&Vector3::new(1e-10, 1e-10, 1e-12));
        let Some(chol) = (self.covariance + ridge).cholesky() else {
            return self.mean;
        };
        let n = Vector3::new(
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        let d = chol.l() * n;
        Pose2::new(
            self.mean.x + d[0],
            self.mean.y + d[1],
            self.mean.theta + d[2],
        )
    }

    /// Standard deviations of x, y (m) and θ (rad).
    pub fn sigmas(&self) -> [f64; 3] {
        [
            self.covariance[(0, 0)].max(0.0).sqrt(),
            self.covariance[(1, 1)].max(0.0).sqrt(),
            self.covariance[(2, 2)].max(0.0).sqrt(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridGeometry, LogOddsConfig, MapLimits, TiledGrid};
    use crate::matching::FieldConfig;
    use rand::SeedableRng;

    /// A corridor along x (walls at y = ±1.5 m) and, optionally, an end wall at x = 4 m;
    /// the scan is the walls seen from the origin.
    fn corridor(end_wall: bool) -> (LikelihoodField, Vec<[f32; 2]>) {
        let geo = GridGeometry::new(0.05).unwrap();
        let mut g = TiledGrid::new(geo, &LogOddsConfig::default(), MapLimits::default());
        let mut pts = Vec::new();
        for i in -120..=120 {
            let x = i as f64 * 0.05 + 0.025;
            pts.push(crate::geometry::Point2::new(x, 1.525));
            pts.push(crate::geometry::Point2::new(x, -1.475));
        }
        if end_wall {
            for i in -30..=30 {
                pts.push(crate::geometry::Point2::new(4.025, i as f64 * 0.05 + 0.025));
            }
        }
        for p in &pts {
            let c = geo.cell_of(*p);
            while !g.is_occupied(c) {
                g.update_cell(c, true).unwrap();
            }
        }
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let hits = pts
            .iter()
            .filter(|p| p.x.abs() < 3.5 || p.x > 4.0)
            .step_by(3)
            .map(|p| [p.x as f32, p.y as f32])
            .collect();
        (field, hits)
    }

    fn fit_at(
        field: &LikelihoodField,
        hits: &[[f32; 2]],
        mode: Pose2,
        step: Pose2,
    ) -> GaussianProposal {
        fit(
            field,
            hits,
            -6.0,
            mode,
            Pose2::IDENTITY.compose(step.inverse()),
            step,
            &MotionModelConfig::default(),
            [0.05, 0.05, 0.05],
            &GaussianConfig::default(),
        )
    }

    #[test]
    fn the_proposal_is_wide_along_a_corridor_and_narrow_across_it() {
        let (field, hits) = corridor(false);
        let g = fit_at(&field, &hits, Pose2::IDENTITY, Pose2::new(1.0, 0.0, 0.0));
        let [sx, sy, _] = g.sigmas();
        assert!(sx > 2.0 * sy, "along {sx} m, across {sy} m");
        let (field, hits) = corridor(true);
        let g2 = fit_at(&field, &hits, Pose2::IDENTITY, Pose2::new(1.0, 0.0, 0.0));
        assert!(
            g2.sigmas()[0] < sx,
            "an end wall pins x: {} vs {sx}",
            g2.sigmas()[0]
        );
    }

    #[test]
    fn along_a_corridor_the_mean_moves_toward_the_odometry() {
        let (field, hits) = corridor(false);
        // The matcher's mode at the origin; the odometry says the robot is 0.1 m further.
        let prev = Pose2::new(-0.9, 0.0, 0.0);
        let g = fit(
            &field,
            &hits,
            -6.0,
            Pose2::IDENTITY,
            prev,
            Pose2::new(1.0, 0.0, 0.0),
            &MotionModelConfig::default(),
            [0.05, 0.05, 0.05],
            &GaussianConfig::default(),
        );
        assert!(g.mean.x > 0.005, "mean {:?}", g.mean);
        assert!(g.mean.y.abs() < 0.01, "mean {:?}", g.mean);
    }

    #[test]
    fn draws_follow_the_covariance_and_the_same_stream_gives_the_same_pose() {
        let (field, hits) = corridor(false);
        let g = fit_at(
            &field,
            &hits,
            Pose2::new(0.3, 0.0, 0.0),
            Pose2::new(1.0, 0.0, 0.0),
        );
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let n = 4000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let p = g.draw(&mut rng);
            s += p.x;
            s2 += p.x * p.x;
        }
        let mean = s / n as f64;
        let sd = (s2 / n as f64 - mean * mean).sqrt();
        let [sx, _, _] = g.sigmas();
        assert!((mean - g.mean.x).abs() < 4.0 * sx / (n as f64).sqrt());
        assert!((sd / sx - 1.0).abs() < 0.1, "sd {sd} vs {sx}");
        let a = g.draw(&mut rand_pcg::Pcg64Mcg::seed_from_u64(1));
        let b = g.draw(&mut rand_pcg::Pcg64Mcg::seed_from_u64(1));
        assert_eq!(a, b);
    }

    #[test]
    fn eta_is_larger_where_the_scan_fits() {
        let (field, hits) = corridor(true);
        let step = Pose2::new(1.0, 0.0, 0.0);
        let good = fit_at(&field, &hits, Pose2::IDENTITY, step);
        let bad = fit_at(&field, &hits, Pose2::new(0.0, 0.4, 0.2), step);
        assert!(good.log_eta > bad.log_eta + 10.0);
    }
}
