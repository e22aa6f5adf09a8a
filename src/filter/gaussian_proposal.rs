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
//! **Poses evaluated** ([`fit`], `gaussian.sampling`): `grid` scores the
//! 3 × 3 × 3 grid around x̂ with the matcher's first steps (`lstep`, `lstep`, `astep`) as
//! spacing, 27 scans per particle; it spans ±5 cm, so along a plain corridor, where the
//! scan's likelihood barely changes, the product never sees the odometry's prediction and
//! the scan's weak slope decides (README, "Known limitation: featureless corridors").
//! `axes` scores the centre of the product's Gaussian approximation (scan information at
//! x̂ plus motion information) and 1, 2 and 3 standard deviations each way along its
//! three principal axes, 19 poses (38 scans with the Hessian's; the default, as good as
//! `grid` on Intel and better on ACES and FR079, README "Known limitation"): where the scan
//! constrains the pose they lie centimetres from x̂; where it does not, they reach the
//! motion model's ±3σ, so that the product decides there (eqs. 12–18).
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
//! per-scan variances would be exact for independent per-scan errors, the accumulated
//! step's sigmas are GMapping's approximation of the same). Real odometry errors are
//! correlated over consecutive scans: with the per-scan variances summed (σ_x 0.028 m
//! instead of 0.1 m over a 1 m step at 5 scans/s), `axes` sampling took Intel from
//! 0.022 m to 0.19 m (seed 0, 30 particles), so the accumulated form stays.

use crate::geometry::{wrap_angle, Pose2};
use crate::matching::{scan_log_likelihood, LikelihoodField};
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::motion_model::MotionPrior;

/// Which proposal the filter draws the particles' poses from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProposalKind {
    /// GMapping's code: the scan matcher's mode, weighted by the likelihood there.
    Gmapping,
    /// The paper's Gaussian around the mode, weighted by η.
    Gaussian,
}

/// Where the Gaussian proposal evaluates the product of scan likelihood and motion model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GaussianSampling {
    /// The 3 × 3 × 3 grid around the mode, spacing `lstep`, `lstep`, `astep` (±5 cm).
    Grid,
    /// The principal axes of the product's Gaussian approximation, out to ±3σ.
    Axes,
}

/// Settings of the Gaussian proposal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaussianConfig {
    /// The scan's log-likelihood is divided by this to fit μ and Σ.
    pub temperature: f64,
    /// Where the product is evaluated (see `fit`).
    pub sampling: GaussianSampling,
}

impl Default for GaussianConfig {
    fn default() -> Self {
        GaussianConfig {
            temperature: 3.0,
            sampling: GaussianSampling::Axes,
        }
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

/// How far the poses evaluated reach along each principal axis, in standard deviations
/// of the product of the scan's likelihood and the motion model (1, 2, 3 σ each way).
const REACH_SIGMAS: [f64; 3] = [1.0, 2.0, 3.0];

/// Number of poses evaluated for the moments: the centre and 6 along each of 3 axes.
const POSES: usize = 1 + 3 * 2 * REACH_SIGMAS.len();

/// `b − a` as a vector, the angle wrapped.
fn offset(a: Pose2, b: Pose2) -> Vector3<f64> {
    Vector3::new(b.x - a.x, b.y - a.y, wrap_angle(b.theta - a.theta))
}

fn shifted(a: Pose2, d: Vector3<f64>) -> Pose2 {
    Pose2::new(a.x + d[0], a.y + d[1], a.theta + d[2])
}

/// Fits the proposal around the scan matcher's `mode` for a particle with the motion
/// prior `prior`; `spacing` is the matcher's first steps (`lstep`, `lstep`, `astep`).
///
/// **Where the product is evaluated** (`cfg.sampling`):
/// - `grid`: the 27 poses of the 3 × 3 × 3 grid around the mode with `spacing`.
/// - `axes`: the scan's information at the mode (the negative Hessian of its tempered
///   log-likelihood, by central differences with `spacing`, its negative eigenvalues set
///   to zero) plus the motion model's information give the product's Gaussian
///   approximation: its centre (the information-weighted mean of the mode and the
///   odometry's prediction) and its principal axes. The product is evaluated at the
///   centre and at 1, 2 and 3 standard deviations each way along every axis. Where the
///   scan constrains a direction, that is a few centimetres around the mode; where it does
///   not (along a plain corridor), the poses reach the motion model's ±3σ around the
///   prediction, so that the odometry holds the pose there.
pub fn fit(
    field: &LikelihoodField,
    hits: &[[f32; 2]],
    unmatched_beam_log_likelihood: f64,
    mode: Pose2,
    prior: &MotionPrior,
    spacing: [f64; 3],
    cfg: &GaussianConfig,
) -> GaussianProposal {
    let ll = |x: Pose2| scan_log_likelihood(field, x, hits, unmatched_beam_log_likelihood);
    let (centre, poses) = match cfg.sampling {
        GaussianSampling::Grid => (mode, grid_poses(&ll, prior, mode, spacing)),
        GaussianSampling::Axes => axes_poses(&ll, prior, mode, spacing, cfg.temperature),
    };
    let (mean, covariance, log_eta) = moments(&poses, cfg.temperature);
    GaussianProposal {
        mean: shifted(centre, mean),
        covariance,
        log_eta,
    }
}

/// A pose evaluated: its offset from the centre, the scan's log-likelihood and the motion
/// model's log-density there.
type Evaluated = (Vector3<f64>, f64, f64);

/// The 3 × 3 × 3 grid around `mode`.
fn grid_poses(
    ll: &impl Fn(Pose2) -> f64,
    prior: &MotionPrior,
    mode: Pose2,
    spacing: [f64; 3],
) -> Vec<Evaluated> {
    let mut poses = Vec::with_capacity(27);
    for a in -1..=1 {
        for b in -1..=1 {
            for c in -1..=1 {
                let off = Vector3::new(
                    a as f64 * spacing[0],
                    b as f64 * spacing[1],
                    c as f64 * spacing[2],
                );
                let x = shifted(mode, off);
                poses.push((off, ll(x), prior.log_density(x)));
            }
        }
    }
    poses
}

/// The centre of the product's Gaussian approximation and the poses along its axes.
fn axes_poses(
    ll: &impl Fn(Pose2) -> f64,
    prior: &MotionPrior,
    mode: Pose2,
    spacing: [f64; 3],
    temperature: f64,
) -> (Pose2, Vec<Evaluated>) {
    // The scan's information at the mode, tempered (central differences).
    let h = Vector3::from(spacing);
    let unit = |i: usize, s: f64| {
        let mut v = Vector3::zeros();
        v[i] = s * h[i];
        v
    };
    let f = |d: Vector3<f64>| ll(shifted(mode, d)) / temperature;
    let f0 = f(Vector3::zeros());
    let mut hess = Matrix3::zeros();
    for i in 0..3 {
        hess[(i, i)] = (f(unit(i, 1.0)) + f(unit(i, -1.0)) - 2.0 * f0) / (h[i] * h[i]);
        for j in 0..i {
            let v = (f(unit(i, 1.0) + unit(j, 1.0))
                - f(unit(i, 1.0) + unit(j, -1.0))
                - f(unit(i, -1.0) + unit(j, 1.0))
                + f(unit(i, -1.0) + unit(j, -1.0)))
                / (4.0 * h[i] * h[j]);
            hess[(i, j)] = v;
            hess[(j, i)] = v;
        }
    }
    let scan_eig = (-hess).symmetric_eigen();
    let clamped = scan_eig.eigenvalues.map(|l| l.max(0.0));
    let scan_info = scan_eig.eigenvectors
        * Matrix3::from_diagonal(&clamped)
        * scan_eig.eigenvectors.transpose();
    let motion_info = prior.information();
    let info = scan_info + motion_info;
    let predicted = prior.prev.compose(prior.step);
    // The product's centre: (A_s + A_m)⁻¹ (A_s · mode + A_m · prediction).
    let centre_off = info
        .try_inverse()
        .map(|inv| inv * motion_info * offset(mode, predicted))
        .unwrap_or_else(Vector3::zeros);
    let centre = shifted(mode, centre_off);
    let axes = info.symmetric_eigen();
    let mut poses = Vec::with_capacity(POSES);
    poses.push((Vector3::zeros(), ll(centre), prior.log_density(centre)));
    for k in 0..3 {
        let sigma = 1.0 / axes.eigenvalues[k].max(1e-12).sqrt();
        let v: Vector3<f64> = axes.eigenvectors.column(k).into();
        for r in REACH_SIGMAS {
            for sign in [-1.0, 1.0] {
                let d = v * (sign * r * sigma);
                let x = shifted(centre, d);
                poses.push((d, ll(x), prior.log_density(x)));
            }
        }
    }
    (centre, poses)
}

/// μ (relative to the centre), Σ and log η of the evaluated poses (eqs. 15–17): the
/// tempered weights for μ and Σ, the likelihood as it is for η, averaged over the poses.
fn moments(poses: &[Evaluated], temperature: f64) -> (Vector3<f64>, Matrix3<f64>, f64) {
    let tempered: Vec<f64> = poses
        .iter()
        .map(|&(_, l, lm)| l / temperature + lm)
        .collect();
    let tmax = tempered.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let tau: Vec<f64> = tempered.iter().map(|t| (t - tmax).exp()).collect();
    let tau_sum: f64 = tau.iter().sum();
    let mut mean = Vector3::zeros();
    for (w, (off, _, _)) in tau.iter().zip(poses) {
        mean += off * *w;
    }
    mean /= tau_sum;
    let mut cov = Matrix3::zeros();
    for (w, (off, _, _)) in tau.iter().zip(poses) {
        let d = off - mean;
        cov += d * d.transpose() * *w;
    }
    cov /= tau_sum;
    let full: Vec<f64> = poses.iter().map(|&(_, l, lm)| l + lm).collect();
    let fmax = full.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let log_eta =
        fmax + full.iter().map(|f| (f - fmax).exp()).sum::<f64>().ln() - (poses.len() as f64).ln();
    (mean, cov, log_eta)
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
    use crate::filter::MotionModelConfig;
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
        let prior = MotionPrior::new(
            &MotionModelConfig::default(),
            Pose2::IDENTITY.compose(step.inverse()),
            step,
        );
        fit(
            field,
            hits,
            -6.0,
            mode,
            &prior,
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
        let prior = MotionPrior::new(
            &MotionModelConfig::default(),
            prev,
            Pose2::new(1.0, 0.0, 0.0),
        );
        let g = fit(
            &field,
            &hits,
            -6.0,
            Pose2::IDENTITY,
            &prior,
            [0.05, 0.05, 0.05],
            &GaussianConfig::default(),
        );
        assert!(g.mean.x > 0.005, "mean {:?}", g.mean);
        assert!(g.mean.y.abs() < 0.01, "mean {:?}", g.mean);
    }

    #[test]
    fn along_a_plain_corridor_the_odometry_holds_the_pose_beyond_the_matchers_steps() {
        let (field, mut hits) = corridor(false);
        // Endpoints well inside the mapped walls (which end at x = ±6 m), so that no shift
        // considered moves one off the map: the scan says nothing along x.
        hits.retain(|h| h[0].abs() < 3.5);
        // The mode at the origin, the odometry's prediction 0.2 m further (four of the
        // matcher's first steps); the motion model's sigma along x is 0.1 m.
        let prev = Pose2::new(-0.8, 0.0, 0.0);
        let prior = MotionPrior::new(
            &MotionModelConfig::default(),
            prev,
            Pose2::new(1.0, 0.0, 0.0),
        );
        let with = |sampling| {
            let cfg = GaussianConfig {
                sampling,
                ..Default::default()
            };
            fit(
                &field,
                &hits,
                -6.0,
                Pose2::IDENTITY,
                &prior,
                [0.05; 3],
                &cfg,
            )
        };
        // The grid reaches one step (0.05 m) from the mode at most.
        assert!(with(GaussianSampling::Grid).mean.x <= 0.05 + 1e-9);
        let g = with(GaussianSampling::Axes);
        assert!((g.mean.x - 0.2).abs() < 0.03, "mean {:?}", g.mean);
        let sx = g.sigmas()[0];
        assert!(
            (sx / 0.1 - 1.0).abs() < 0.25,
            "along the corridor sigma {sx} m"
        );
        // Across the corridor the walls decide, as before.
        assert!(g.mean.y.abs() < 0.01 && g.sigmas()[1] < 0.03, "{g:?}");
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
        // η approximates ∫ p(z | m, x) p(x | x', u) dx: it is large when the odometry's
        // prediction (here also the matched mode) lies where the scan fits, with either
        // set of poses.
        let (field, hits) = corridor(true);
        let step = Pose2::new(1.0, 0.0, 0.0);
        for sampling in [GaussianSampling::Grid, GaussianSampling::Axes] {
            let eta_at = |at: Pose2| {
                let prior = MotionPrior::new(
                    &MotionModelConfig::default(),
                    at.compose(step.inverse()),
                    step,
                );
                let cfg = GaussianConfig {
                    sampling,
                    ..Default::default()
                };
                fit(&field, &hits, -6.0, at, &prior, [0.05, 0.05, 0.05], &cfg).log_eta
            };
            let (good, bad) = (eta_at(Pose2::IDENTITY), eta_at(Pose2::new(0.0, 0.4, 0.2)));
            assert!(good > bad + 10.0, "{sampling:?}: {good} vs {bad}");
        }
    }
}
