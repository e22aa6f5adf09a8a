//! The per-scan step of the Rao-Blackwellized particle filter (Grisetti, Stachniss,
//! Burgard, "Improved Techniques for Grid Mapping with Rao-Blackwellized Particle
//! Filters", IEEE T-RO 23(1), 2007 — cited below as G07).

use super::alignment::frame_turn;
use super::config::{ConfigError, MapperConfig};
use super::gaussian_proposal::{self, ProposalKind};
use super::motion_model::{MotionModelConfig, MotionPrior};
use super::odometry_bias::{OdometryBias, OdometryBiasEstimate};
use super::particle::Particle;
use super::resampling::{low_variance_resample, neff, normalized_weights};
use super::revealed::seen_from_last_position;
use super::trajectory::Trajectory;
use super::wide_search::{WideOutcome, WideSearch};
use crate::geometry::{wrap_angle, Point2, Pose2};
use crate::grid::{GridError, GridGeometry, InsertScratch, TiledGrid, WorldBeam};
use crate::log::Scan;
use crate::matching::{
    hill_climb, scan_log_likelihood, scan_score, LikelihoodField, MatchResult, MatcherConfig,
    PreparedScan,
};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashSet;
use std::sync::Arc;
use std::time::Instant;

/// Errors of the mapping step.
#[derive(Debug, thiserror::Error)]
pub enum MapperError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A scan could not be inserted into a map.
    #[error("scan {scan_index} (log line {line}): {source}")]
    Grid {
        /// Index of the scan in the log (0-based).
        scan_index: usize,
        /// Line of the scan in the log.
        line: u64,
        /// What the grid said.
        source: GridError,
    },
    /// The particles' maps grew past the memory limit.
    #[error(
        "scan {scan_index}: the particles' maps hold {used_mib:.0} MiB, beyond the limit of \
         {limit_mib:.0} MiB (limits.max_map_memory_mib, --max-map-memory); use fewer particles \
         or a coarser --resolution, or raise the limit"
    )]
    MemoryLimit {
        /// Index of the scan in the log (0-based).
        scan_index: usize,
        /// Memory the maps hold, MiB.
        used_mib: f64,
        /// The configured limit, MiB.
        limit_mib: f64,
    },
    /// A scan's odometry is not finite.
    #[error("scan {scan_index} (log line {line}): odometry pose is not finite")]
    BadOdometry {
        /// Index of the scan in the log (0-based).
        scan_index: usize,
        /// Line of the scan in the log.
        line: u64,
    },
}

/// What happened at one processed scan.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StepStats {
    /// Index of the scan in the log (0-based).
    pub scan_index: usize,
    /// Its ipc timestamp, s.
    pub timestamp_s: f64,
    /// Effective sample size after weighting.
    pub neff: f64,
    /// Whether the particles were resampled.
    pub resampled: bool,
    /// Normalised weight of the best particle.
    pub best_weight: f64,
    /// Mean match score over the particles.
    pub mean_score: f64,
    /// Share of particles whose match was accepted.
    pub accepted_share: f64,
    /// Mean number of score evaluations per match.
    pub mean_evaluations: f64,
    /// Particles whose climb from the motion sample ended below their noise-free
    /// prediction and that took the end of a second climb from it, the first being dead
    /// weight (`restart_stuck_climbs`).
    pub climb_restarts: usize,
    /// Particles whose match was blind ([`MatcherConfig::is_blind`](crate::matching::MatcherConfig::is_blind):
    /// the scan told them nothing) and that dead-reckoned: their odometry step corrected
    /// by the learnt drift, with the learnt scatter's noise.
    pub blind_particles: usize,
    /// Bytes held by all particles' maps and fields together, each shared tile counted
    /// once; measured every `MAP_BYTES_EVERY` processed scans (it walks every tile).
    pub map_bytes: Option<u64>,
    /// Wall time of the step, seconds.
    pub time_s: f64,
    /// What the wide search did.
    pub wide: WideOutcome,
    /// Mean over the particles of the Gaussian proposal's standard deviations in x, y (m)
    /// and θ (rad); `None` with the GMapping proposal.
    pub proposal_sigmas: Option<[f64; 3]>,
    /// Spread of the particle cloud: root-mean-square distance of the particles'
    /// positions from their mean, metres (before resampling).
    pub spread_m: f64,
    /// Number of distinct ancestors the particles have `LINEAGE_HORIZON` processed scans
    /// back: 1 means they all descend from one particle of that time (depletion).
    pub lineages: usize,
    /// Covariance of the particles' matched steps (each particle's pose seen from its own
    /// pose at the previous processed scan: x, y in metres and θ in radians, in that
    /// previous pose's frame), over the particles whose match was not blind; `None` with
    /// fewer than [`MIN_STEP_COVARIANCE_PARTICLES`] of them. Each particle drew its own
    /// motion sample and climbed to its own mode on its own map, so the scatter of where
    /// they ended is the filter's uncertainty about that step: a few millimetres where the
    /// scan pins the pose, the motion noise along a corridor the scan cannot fix.
    pub step_covariance: Option<[[f64; 3]; 3]>,
}

/// The fewest non-blind particles [`StepStats::step_covariance`] is computed from.
pub const MIN_STEP_COVARIANCE_PARTICLES: usize = 3;

/// How many processed scans back [`StepStats::lineages`] looks.
pub const LINEAGE_HORIZON: usize = 20;

/// What one particle's step produced.
struct StepResult {
    score: f64,
    accepted: bool,
    evaluations: u32,
    restarted: bool,
    blind: bool,
    /// The matched pose seen from the noise-free prediction, unless blind.
    delta: Option<Pose2>,
    sigmas: Option<[f64; 3]>,
    /// The particle's pose seen from its pose at the previous processed scan.
    matched_step: Pose2,
}

/// How often (in processed scans) [`StepStats::map_bytes`] is measured.
pub const MAP_BYTES_EVERY: usize = 10;

/// The particle filter. Feed it every scan of a log in order with [`Mapper::process`].
/// Cloning is cheap (the particles' maps, fields and trajectories are shared) and gives an
/// independent filter: processing a scan on the clone leaves the original unchanged.
#[derive(Clone)]
pub struct Mapper {
    cfg: MapperConfig,
    particles: Vec<Particle>,
    scratch: Vec<InsertScratch>,
    last_odometry: Option<Pose2>,
    moved_m: f64,
    turned_rad: f64,
    /// Odometry step since the last processed scan (robot frame of that scan).
    step_since: Pose2,
    scans_seen: usize,
    stats: Vec<StepStats>,
    odometry_glitches: usize,
    wide: WideSearch,
    /// The map frame is the odometry frame turned by this angle (`align_to_walls`).
    frame_rotation_rad: f64,
    /// The odometry's systematic error, from the corrections of sharp scans; blind
    /// particles dead-reckon with it.
    odometry_bias: OdometryBias,
}

/// The random stream of particle `slot` at scan `step`, derived from the seed alone, so
/// that the result does not depend on the order particles are processed in.
fn stream(seed: u64, step: usize, slot: usize) -> Pcg64Mcg {
    // SplitMix64 finaliser over the three inputs (Steele, Lea, Flood 2014).
    let mut z = seed
        ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (slot as u64)
            .wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            .rotate_left(31);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Pcg64Mcg::seed_from_u64(z ^ (z >> 31))
}

/// Sample covariance of `steps` (x, y, θ; θ about the mean heading, wrapped), `None` for
/// fewer than [`MIN_STEP_COVARIANCE_PARTICLES`]: see [`StepStats::step_covariance`].
fn step_covariance(steps: &[Pose2]) -> Option<[[f64; 3]; 3]> {
    if steps.len() < MIN_STEP_COVARIANCE_PARTICLES {
        return None;
    }
    let n = steps.len() as f64;
    let (sx, sy) = steps
        .iter()
        .fold((0.0, 0.0), |(x, y), s| (x + s.x, y + s.y));
    // Mean heading as a circular mean, so that steps either side of ±π average right.
    let (ss, sc) = steps.iter().fold((0.0, 0.0), |(a, b), s| {
        (a + s.theta.sin(), b + s.theta.cos())
    });
    let mean = Vector3::new(sx / n, sy / n, ss.atan2(sc));
    let mut c = Matrix3::zeros();
    for s in steps {
        let d = Vector3::new(s.x - mean.x, s.y - mean.y, wrap_angle(s.theta - mean.z));
        c += d * d.transpose();
    }
    c /= n - 1.0;
    Some([
        [c[(0, 0)], c[(0, 1)], c[(0, 2)]],
        [c[(1, 0)], c[(1, 1)], c[(1, 2)]],
        [c[(2, 0)], c[(2, 1)], c[(2, 2)]],
    ])
}

/// `restart_stuck_climbs`: a climb from the motion sample (`first`) that ends below the
/// noise-free prediction `predicted` may have stopped in a spurious optimum (a heading
/// drawn 20° off). Climb again from the prediction; take that end only when the first is
/// dead by the filter's own weighting (see [`DeadEnd::first_end_is_dead`]), which no resampling
/// would keep. Such a particle could otherwise survive, carry a rotated map that later
/// scans no longer contradict, and take over. Ends that differ by less (a corridor's ridge
/// of equal scores) are left alone, so the particles keep their spread. Returns the match
/// kept (its evaluations count both climbs) and whether it is the second.
fn restart_stuck_climb(
    field: &LikelihoodField,
    hits: &[[f32; 2]],
    first: MatchResult,
    prior: &MotionPrior,
    matcher: &MatcherConfig,
    weighting: DeadEnd,
) -> (MatchResult, bool) {
    let predicted = prior.prev.compose(prior.step);
    if scan_score(field, predicted, hits) <= first.score {
        return (first, false);
    }
    let again = hill_climb(field, predicted, hits, matcher);
    let evaluations = first.evaluations + again.evaluations + 1;
    let ll = |pose| scan_log_likelihood(field, pose, hits, matcher.unmatched_beam_log_likelihood);
    let taken = weighting.first_end_is_dead(
        ll(again.pose) - ll(first.pose),
        prior.log_density(again.pose) - prior.log_density(first.pose),
    );
    let kept = if taken { again } else { first };
    (
        MatchResult {
            evaluations,
            ..kept
        },
        taken,
    )
}

/// The filter's weighting of two ends of a particle's update, for [`restart_stuck_climb`].
#[derive(Debug, Clone, Copy)]
struct DeadEnd {
    /// GMapping's smoothing: log-likelihoods are divided by `ogain · N` before weighting.
    smoothing: f64,
    /// Number of particles.
    particles: usize,
}

impl DeadEnd {
    /// Whether the first end is dead against the second: the scan prefers the second
    /// (`ll_gain` = its log-likelihood minus the first's, > 0) and the second's smoothed
    /// weight, times the motion model's density there, is over N times the first's:
    /// `ll_gain / (ogain · N) + prior_gain > ln N`, with `prior_gain` the log-density of
    /// the motion model at the second end minus at the first. At N times less, the first
    /// end would carry below 1/N of the weight, which no resampling keeps. The motion
    /// model counts because the climb moved the particle away from where it was drawn: the
    /// improved proposal's target is the product of the scan's likelihood and the motion
    /// model (Grisetti et al. 2007, eq. 9), and GMapping's weight at the mode leaves the
    /// second factor out, as if it were flat between the ends. Between ends a few degrees
    /// or centimetres apart it nearly is, and the rule is the likelihood gap
    /// `ogain · N · ln N` alone (306 nats at 30 particles); a climb stuck 25° off, 2.2
    /// standard deviations of GMapping's heading noise per 1 m update, needs about 92.
    fn first_end_is_dead(&self, ll_gain: f64, prior_gain: f64) -> bool {
        ll_gain > 0.0 && ll_gain / self.smoothing + prior_gain > (self.particles as f64).ln()
    }
}

impl Mapper {
    /// A mapper with a validated configuration.
    pub fn new(cfg: MapperConfig) -> Result<Self, MapperError> {
        cfg.validate()?;
        Ok(Mapper {
            scratch: vec![InsertScratch::default(); cfg.particles],
            cfg,
            particles: Vec::new(),
            last_odometry: None,
            moved_m: 0.0,
            turned_rad: 0.0,
            step_since: Pose2::IDENTITY,
            scans_seen: 0,
            stats: Vec::new(),
            odometry_glitches: 0,
            wide: WideSearch::default(),
            frame_rotation_rad: 0.0,
            odometry_bias: OdometryBias::default(),
        })
    }

    /// The odometry's systematic error as learnt so far from the corrections of sharp
    /// scans (what blind particles dead-reckon with).
    pub fn odometry_bias(&self) -> OdometryBiasEstimate {
        self.odometry_bias.estimate()
    }

    /// The angle the map frame is turned by from the odometry frame (counter-clockwise,
    /// about the odometry's origin): a pose `p` of the map frame is `Pose2::new(0, 0,
    /// −angle) ∘ p` in the odometry's. Fixed at the first scan; 0 without
    /// `align_to_walls`.
    pub fn frame_rotation_rad(&self) -> f64 {
        self.frame_rotation_rad
    }

    /// The configuration.
    pub fn config(&self) -> &MapperConfig {
        &self.cfg
    }

    /// The particles.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// Statistics of the processed scans so far.
    pub fn stats(&self) -> &[StepStats] {
        &self.stats
    }

    /// Number of odometry steps replaced by no motion (longer than `max_odometry_step_m`).
    pub fn odometry_glitches(&self) -> usize {
        self.odometry_glitches
    }

    /// Number of scans given to [`Mapper::process`] so far.
    pub fn scans_seen(&self) -> usize {
        self.scans_seen
    }

    /// Index of the best particle: highest accumulated log-weight (first on ties).
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.particles.iter().enumerate() {
            if p.accumulated_log_weight > self.particles[best].accumulated_log_weight {
                best = i;
            }
        }
        best
    }

    /// The best particle, if any scan was processed.
    pub fn best(&self) -> Option<&Particle> {
        self.particles.get(self.best_index())
    }

    /// Takes the best particle out of the mapper.
    pub fn into_best(mut self) -> Option<Particle> {
        let i = self.best_index();
        (i < self.particles.len()).then(|| self.particles.swap_remove(i))
    }

    /// One scan: motion update always; match, weight, insert and maybe resample when the
    /// robot moved enough since the last processed scan. Returns the step's statistics for
    /// processed scans.
    pub fn process(&mut self, scan: &Scan) -> Result<Option<StepStats>, MapperError> {
        let k = self.scans_seen;
        self.scans_seen += 1;
        if !scan.odometry.is_finite() || !scan.laser_offset.is_finite() {
            return Err(MapperError::BadOdometry {
                scan_index: k,
                line: scan.line,
            });
        }
        let Some(last) = self.last_odometry else {
            self.last_odometry = Some(scan.odometry);
            return self.initialise(k, scan).map(Some);
        };
        self.last_odometry = Some(scan.odometry);
        let mut step = last.between(scan.odometry);
        if step.translation_norm() > self.cfg.max_odometry_step_m {
            self.odometry_glitches += 1;
            step = Pose2::IDENTITY;
        }
        // Predict: draw every particle's pose from the motion model (G07 eq. (5)).
        let motion: MotionModelConfig = self.cfg.motion;
        let seed = self.cfg.seed;
        for (i, p) in self.particles.iter_mut().enumerate() {
            p.pose = motion.sample(p.pose, step, &mut stream(seed, k, i));
        }
        self.step_since = self.step_since.compose(step);
        self.moved_m += step.translation_norm();
        self.turned_rad += step.theta.abs();
        if self.moved_m < self.cfg.linear_update_m && self.turned_rad < self.cfg.angular_update_rad
        {
            return Ok(None);
        }
        let (path_m, step_since) = (self.moved_m, self.step_since);
        self.moved_m = 0.0;
        self.turned_rad = 0.0;
        self.step_since = Pose2::IDENTITY;
        self.update(k, scan, path_m, step_since).map(Some)
    }

    /// The first scan: every particle starts at its odometry pose (in the map frame: the
    /// odometry frame turned by [`Mapper::frame_rotation_rad`], found here) with the scan
    /// inserted. One map is built and shared by all particles.
    fn initialise(&mut self, k: usize, scan: &Scan) -> Result<StepStats, MapperError> {
        let t0 = Instant::now();
        let geometry = GridGeometry::new(self.cfg.resolution_m)
            .ok_or_else(|| ConfigError(format!("resolution_m is {}", self.cfg.resolution_m)))?;
        let mut grid = TiledGrid::new(geometry, &self.cfg.sensor, self.cfg.limits);
        let mut field = LikelihoodField::new(geometry, &self.cfg.field);
        let prepared = PreparedScan::thinned(
            scan,
            self.cfg.max_usable_range_m,
            self.cfg.matcher.beam_skip,
            self.cfg.insert_spacing_m(),
        );
        let mut beams = Vec::new();
        if self.cfg.align_to_walls {
            prepared.world_beams(scan.odometry, &mut beams);
            let ends: Vec<Point2> = beams.iter().filter(|b| b.hit).map(|b| b.end).collect();
            self.frame_rotation_rad = frame_turn(&ends, self.cfg.resolution_m);
        }
        let pose = Pose2::new(0.0, 0.0, self.frame_rotation_rad).compose(scan.odometry);
        let origin = prepared.world_beams(pose, &mut beams);
        let scratch = &mut self.scratch[0];
        grid.insert_scan(origin, &beams, scratch)
            .map_err(|source| MapperError::Grid {
                scan_index: k,
                line: scan.line,
                source,
            })?;
        field.update(&grid, &scratch.flipped);
        let p = Particle {
            pose,
            log_weight: 0.0,
            accumulated_log_weight: 0.0,
            grid,
            field,
            trajectory: Trajectory::new().push(k, pose),
        };
        self.particles = vec![p; self.cfg.particles];
        let n = self.particles.len() as f64;
        let s = StepStats {
            scan_index: k,
            timestamp_s: scan.timestamp_s,
            neff: n,
            resampled: false,
            best_weight: 1.0 / n,
            mean_score: 0.0,
            accepted_share: 0.0,
            mean_evaluations: 0.0,
            climb_restarts: 0,
            blind_particles: 0,
            map_bytes: Some(self.map_bytes()),
            time_s: t0.elapsed().as_secs_f64(),
            wide: WideOutcome::default(),
            proposal_sigmas: None,
            spread_m: 0.0,
            lineages: 1,
            step_covariance: None,
        };
        self.stats.push(s.clone());
        Ok(s)
    }

    /// A processed scan: match, weight, insert (in parallel over particles), then resample
    /// if the weights degenerated.
    fn update(
        &mut self,
        k: usize,
        scan: &Scan,
        path_m: f64,
        step_since: Pose2,
    ) -> Result<StepStats, MapperError> {
        let t0 = Instant::now();
        let cfg = &self.cfg;
        let prepared = PreparedScan::thinned(
            scan,
            cfg.max_usable_range_m,
            cfg.matcher.beam_skip,
            cfg.insert_spacing_m(),
        );
        // Wide search: when the odometry put the best particle where its scan fits poorly,
        // search metres around the prediction and move a share of the particles there.
        // It tests the odometry, so it starts from the best particle's noise-free
        // prediction (its last pose and the odometry step), not from its motion sample:
        // the sample's noise is the proposal's (11° per metre at GMapping's srt), and a
        // sample drawn far off would trigger the search and hand its own error to every
        // other particle as a correction.
        let best_index = self.best_index();
        let best = &self.particles[best_index];
        let best_prev = best.last_processed_pose();
        let best_prediction = best_prev.compose(step_since);
        let mut wide = self.wide.run(
            &cfg.wide,
            &cfg.matcher,
            &cfg.motion,
            &best.field,
            &best.grid,
            best_prediction,
            step_since,
            &prepared.hits,
            prepared.matched_beams,
            path_m,
        );
        let n = self.particles.len();
        // The odometry step each particle was moved by: the wide search's correction for
        // the share that took it.
        let mut steps = vec![step_since; n];
        if let (true, Some(c)) = (wide.applied, wide.correction) {
            let (sx, sy, st) = cfg.motion.sigmas(step_since);
            wide.beyond_motion_3_sigma =
                c.x.abs() > 3.0 * sx || c.y.abs() > 3.0 * sy || c.theta.abs() > 3.0 * st;
            // The wide match is a hypothesis beside the odometry's, never the only one:
            // at least one particle keeps each (a single particle keeps the odometry's).
            let take = if n < 2 {
                0
            } else {
                ((cfg.wide.mixture_share * n as f64).round() as usize).clamp(1, n - 1)
            };
            // Every other particle first, so that both hypotheses keep a spread of
            // lineages.
            for i in (0..n).step_by(2).chain((1..n).step_by(2)).take(take) {
                let p = &mut self.particles[i];
                p.pose = p.pose.compose(c);
                steps[i] = step_since.compose(c);
                // A match taken at a later look was already where the robot was at the
                // scan before: that pose moves with it, by the same offset from the
                // best particle's; the step is then the one from there to the corrected
                // prediction.
                if let Some(q) = wide.refused_pose {
                    let old = p.last_processed_pose();
                    let prev = old.compose(best_prev.between(q));
                    p.trajectory = p.trajectory.with_last_pose(prev);
                    steps[i] = prev.between(old.compose(step_since).compose(c));
                }
            }
        }
        let seed = cfg.seed;
        let bias = self.odometry_bias.estimate();
        let weighting = DeadEnd {
            smoothing: cfg.ogain * n as f64,
            particles: n,
        };
        let leave_out_revealed = cfg.leave_out_revealed.applies_to(scan);
        let results: Vec<Result<StepResult, GridError>> = self
            .particles
            .par_iter_mut()
            .zip(self.scratch.par_iter_mut())
            .zip(steps.par_iter())
            .enumerate()
            .map_init(
                Vec::<WorldBeam>::new,
                |beams, (i, ((p, scratch), &step))| {
                    // Match: the mode of the observation likelihood near the predicted pose
                    // (G07 sec. IV, the scan-matching step of the improved proposal).
                    let prev = p.last_processed_pose();
                    let revealed_out = leave_out_revealed
                        .then(|| {
                            seen_from_last_position(
                                &prepared.hits,
                                scan,
                                prev,
                                p.pose,
                                0.5 * cfg.linear_update_m,
                            )
                        })
                        .flatten();
                    let climb_hits = revealed_out.as_deref().unwrap_or(&prepared.hits);
                    let mut m = hill_climb(&p.field, p.pose, climb_hits, &cfg.matcher);
                    let floor = cfg.matcher.unmatched_beam_log_likelihood;
                    let prior = MotionPrior::new(&cfg.motion, prev, step);
                    let mut restarted = false;
                    if cfg.restart_stuck_climbs {
                        (m, restarted) = restart_stuck_climb(
                            &p.field,
                            climb_hits,
                            m,
                            &prior,
                            &cfg.matcher,
                            weighting,
                        );
                    }
                    if revealed_out.is_some() {
                        // The score of the whole scan, as every other match reports it.
                        m.score = scan_score(&p.field, m.pose, &prepared.hits);
                    }
                    // A scan that fits nowhere near the sample says nothing about where
                    // the particle is; its motion noise (GMapping's, 11° per metre) would
                    // then only spread the cloud, and the lineage kept later would carry a
                    // random heading. Blind, it moves by its odometry step corrected by
                    // the learnt drift, with the noise the odometry showed where the scans
                    // were sharp (Thrun et al., Probabilistic Robotics, ch. 5: without a
                    // measurement the belief is the prediction).
                    let blind = cfg.matcher.is_blind(m.score, prepared.matched_beams);
                    let prediction = prev.compose(step);
                    let delta = (!blind).then(|| prediction.between(m.pose));
                    if blind {
                        let mut rng = stream(seed, k, 2 * n + 1 + i);
                        let mut n01 = || -> f64 { rng.sample(StandardNormal) };
                        let [sx, sy, st] = bias.noise;
                        let noise = Pose2::new(sx * n01(), sy * n01(), st * n01());
                        m.pose = prediction.compose(bias.correction(step)).compose(noise);
                    }
                    let (pose, l, sigmas) = match cfg.proposal {
                        // The paper: draw from the Gaussian around the mode, weight by η
                        // (G07 eqs. (15)-(19)).
                        ProposalKind::Gaussian if !blind => {
                            let g = gaussian_proposal::fit(
                                &p.field,
                                &prepared.hits,
                                floor,
                                m.pose,
                                &prior,
                                [
                                    cfg.matcher.linear_step_m,
                                    cfg.matcher.linear_step_m,
                                    cfg.matcher.angular_step_rad,
                                ],
                                &cfg.gaussian,
                            );
                            let pose = g.draw(&mut stream(seed, k, n + 1 + i));
                            (pose, g.log_eta, Some(g.sigmas()))
                        }
                        // GMapping (and a blind particle, at its dead-reckoned pose): the
                        // mode, weighted by the likelihood there:
                        // w_t = w_{t-1} · p(z_t | m, x_t) (G07 eq. (4), GMapping's form).
                        _ => {
                            let l = scan_log_likelihood(&p.field, m.pose, &prepared.hits, floor);
                            (m.pose, l, None)
                        }
                    };
                    let matched_step = prev.between(pose);
                    p.pose = pose;
                    p.log_weight += l;
                    p.accumulated_log_weight += l;
                    // Insert the scan into the particle's own map.
                    let origin = prepared.world_beams(p.pose, beams);
                    p.grid.insert_scan(origin, beams, scratch)?;
                    p.field.update(&p.grid, &scratch.flipped);
                    p.trajectory = p.trajectory.push(k, p.pose);
                    Ok(StepResult {
                        score: m.score,
                        accepted: m.accepted,
                        evaluations: m.evaluations,
                        restarted,
                        blind,
                        delta,
                        sigmas,
                        matched_step,
                    })
                },
            )
            .collect();
        let mut score_sum = 0.0;
        let mut accepted = 0usize;
        let mut evaluations = 0u64;
        let mut climb_restarts = 0usize;
        let mut blind_particles = 0usize;
        let mut deltas = Vec::with_capacity(n);
        let mut matched_steps = Vec::with_capacity(n);
        let mut sigma_sum = [0.0f64; 3];
        for r in results {
            let r = r.map_err(|source| MapperError::Grid {
                scan_index: k,
                line: scan.line,
                source,
            })?;
            score_sum += r.score;
            accepted += r.accepted as usize;
            evaluations += r.evaluations as u64;
            climb_restarts += r.restarted as usize;
            blind_particles += r.blind as usize;
            deltas.push(r.delta);
            if !r.blind {
                matched_steps.push(r.matched_step);
            }
            if let Some(s) = r.sigmas {
                for (a, b) in sigma_sum.iter_mut().zip(s) {
                    *a += b;
                }
            }
        }
        let proposal_sigmas =
            (cfg.proposal == ProposalKind::Gaussian).then(|| sigma_sum.map(|v| v / n as f64));
        let (spread_m, lineages) = self.cloud();
        // Normalise with GMapping's smoothing and decide on resampling (G07 eq. (20)).
        let logw: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        let w = normalized_weights(&logw, cfg.ogain);
        let neff_value = neff(&w);
        let best_weight = w.iter().cloned().fold(0.0, f64::max);
        // The best particle's correction measures the odometry's drift, unless the wide
        // search moved it (its step is then not the odometry's).
        if !wide.applied {
            let best = (0..n).max_by(|&a, &b| w[a].total_cmp(&w[b]));
            if let Some(d) = best.and_then(|i| deltas[i]) {
                self.odometry_bias.observe(&cfg.motion, step_since, d);
            }
        }
        let resampled = neff_value < cfg.resample_threshold * n as f64;
        if resampled {
            let u0: f64 = stream(cfg.seed, k, n).gen();
            let picks = low_variance_resample(&w, u0);
            let mut next: Vec<Particle> =
                picks.iter().map(|&i| self.particles[i].clone()).collect();
            for p in &mut next {
                p.log_weight = 0.0;
            }
            self.particles = next;
        }
        let map_bytes = self
            .stats
            .len()
            .is_multiple_of(MAP_BYTES_EVERY)
            .then(|| self.map_bytes());
        if let Some(b) = map_bytes {
            let used_mib = b as f64 / (1024.0 * 1024.0);
            if used_mib > self.cfg.limits.max_map_memory_mib {
                return Err(MapperError::MemoryLimit {
                    scan_index: k,
                    used_mib,
                    limit_mib: self.cfg.limits.max_map_memory_mib,
                });
            }
        }
        let s = StepStats {
            scan_index: k,
            timestamp_s: scan.timestamp_s,
            neff: neff_value,
            resampled,
            best_weight,
            mean_score: score_sum / n as f64,
            accepted_share: accepted as f64 / n as f64,
            mean_evaluations: evaluations as f64 / n as f64,
            climb_restarts,
            blind_particles,
            map_bytes,
            time_s: t0.elapsed().as_secs_f64(),
            wide,
            proposal_sigmas,
            spread_m,
            lineages,
            step_covariance: step_covariance(&matched_steps),
        };
        self.stats.push(s.clone());
        Ok(s)
    }

    /// Spread of the particles' positions (RMS distance from their mean, m) and the number
    /// of distinct lineages `LINEAGE_HORIZON` processed scans back.
    fn cloud(&self) -> (f64, usize) {
        let n = self.particles.len().max(1) as f64;
        let (mx, my) = self
            .particles
            .iter()
            .fold((0.0, 0.0), |(x, y), p| (x + p.pose.x, y + p.pose.y));
        let (mx, my) = (mx / n, my / n);
        let ms: f64 = self
            .particles
            .iter()
            .map(|p| (p.pose.x - mx).powi(2) + (p.pose.y - my).powi(2))
            .sum::<f64>()
            / n;
        let ancestors: HashSet<usize> = self
            .particles
            .iter()
            .filter_map(|p| p.trajectory.ancestor_id(LINEAGE_HORIZON))
            .collect();
        (ms.sqrt(), ancestors.len())
    }

    /// Bytes of all particles' maps and fields, each shared tile counted once.
    pub fn map_bytes(&self) -> u64 {
        let mut seen = HashSet::new();
        let mut bytes = 0u64;
        for p in &self.particles {
            for (_, t) in p.grid.tiles() {
                if seen.insert(Arc::as_ptr(t) as usize) {
                    bytes += crate::grid::Tile::BYTES as u64;
                }
            }
            bytes += p.field.unique_bytes(&mut seen);
            let (_, w, h) = p.grid.table_bounds();
            bytes += (w * h * 16) as u64;
        }
        bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LaserGeometry;

    /// The dead-end rule at 30 particles and GMapping's `ogain` 3, for two ends of one
    /// 1 m update under the default motion model: the second at the prediction, the
    /// first `heading_deg` off it.
    fn dead(ll_gain: f64, heading_deg: f64) -> bool {
        let weighting = DeadEnd {
            smoothing: 3.0 * 30.0,
            particles: 30,
        };
        let prior = MotionPrior::new(
            &MotionModelConfig::default(),
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(1.0, 0.0, 0.0),
        );
        let second = Pose2::new(1.0, 0.0, 0.0);
        let first = Pose2::new(1.0, 0.0, heading_deg.to_radians());
        weighting.first_end_is_dead(
            ll_gain,
            prior.log_density(second) - prior.log_density(first),
        )
    }

    #[test]
    fn step_covariance_is_the_sample_covariance_with_headings_wrapped_about_their_mean() {
        assert_eq!(step_covariance(&[Pose2::IDENTITY; 2]), None);
        // Headings straddling ±π: a naive mean would be 0 and the variance about π².
        let pi = std::f64::consts::PI;
        let steps = [
            Pose2::new(1.0, 0.0, pi - 0.01),
            Pose2::new(1.2, 0.1, -pi + 0.01),
            Pose2::new(0.8, -0.1, pi),
        ];
        let c = step_covariance(&steps).expect("three steps");
        // x: deviations 0, 0.2, -0.2 over n - 1 = 2.
        assert!((c[0][0] - 0.04).abs() < 1e-12, "{c:?}");
        assert!((c[1][1] - 0.01).abs() < 1e-12 && (c[0][1] - 0.02).abs() < 1e-12);
        // θ: deviations -0.01, 0.01, 0.
        assert!((c[2][2] - 1e-4).abs() < 1e-12, "{c:?}");
        assert!((c[0][2] - 0.001).abs() < 1e-12 && c[2][0] == c[0][2]);
    }

    #[test]
    fn a_stuck_end_is_dead_by_the_likelihood_gap_or_sooner_when_the_motion_model_says_so() {
        // Ends a degree apart: the motion model barely tells them apart, and the gap must
        // reach ogain · N · ln N = 306 nats.
        assert!(!dead(300.0, 1.0) && dead(310.0, 1.0));
        // The case of a perfect-odometry log that diverged: a climb stuck 25° off (2.2 σ
        // of the 11.5° heading noise) and 270 nats below the climb from the prediction.
        assert!(dead(270.0, 25.0));
        assert!(!dead(270.0, 2.0));
        // 8° off, 202 nats below (the reversed-drift loop's scan 743): still alive.
        assert!(!dead(202.0, 8.0));
        // The motion model alone never moves a particle the scan prefers where it is.
        assert!(!dead(0.0, 60.0) && !dead(-5.0, 60.0));
    }

    fn corridor_scan(i: usize, odometry: Pose2) -> Scan {
        // A robot in a 4 m wide corridor along x: walls at y = ±2.
        let geometry = LaserGeometry::for_old_format(180, 81.83);
        let ranges = (0..180)
            .map(|b| {
                let s = geometry.beam_angle(b).sin().abs();
                if s > 0.05 {
                    (2.0 / s).min(30.0)
                } else {
                    81.83
                }
            })
            .collect();
        Scan::test_flaser(ranges, odometry, i as f64)
    }

    #[test]
    fn a_scan_that_sees_nothing_moves_every_particle_by_its_odometry_step_not_its_sample() {
        // No return on any beam: open ground beyond the laser's reach.
        let nothing = |i: usize, x: f64| {
            Scan::test_flaser(vec![81.83; 180], Pose2::new(x, 0.0, 0.0), i as f64)
        };
        for blind_score in [10.0, 0.0] {
            let mut m = Mapper::new(MapperConfig {
                particles: 10,
                matcher: crate::matching::MatcherConfig {
                    blind_score,
                    ..Default::default()
                },
                ..Default::default()
            })
            .unwrap();
            for i in 0..4 {
                m.process(&corridor_scan(i, Pose2::new(i as f64, 0.0, 0.0)))
                    .unwrap();
            }
            let s = m.process(&nothing(4, 4.0)).unwrap().unwrap();
            // Each particle's step from its previous processed pose, against the
            // odometry's 1 m straight ahead (no drift and no scatter learnt yet: under
            // 20 m driven).
            let off: Vec<f64> = m
                .particles()
                .iter()
                .map(|p| {
                    let t = p.trajectory.to_vec();
                    let (prev, now) = (t[t.len() - 2].1, t[t.len() - 1].1);
                    let d = prev.compose(Pose2::new(1.0, 0.0, 0.0)).between(now);
                    d.translation_norm() + d.theta.abs()
                })
                .collect();
            if blind_score > 0.0 {
                assert_eq!(s.blind_particles, 10);
                assert!(off.iter().all(|&e| e < 1e-9), "{off:?}");
            } else {
                // GMapping's way: the motion samples stand, each off by its noise.
                assert_eq!(s.blind_particles, 0);
                assert!(off.iter().all(|&e| e > 1e-4), "{off:?}");
            }
        }
    }

    #[test]
    fn an_odometry_jump_is_taken_as_no_motion_and_counted() {
        let mut m = Mapper::new(MapperConfig {
            particles: 3,
            ..Default::default()
        })
        .unwrap();
        for i in 0..5 {
            m.process(&corridor_scan(i, Pose2::new(0.0, 0.0, 0.0)))
                .unwrap();
        }
        // The odometry jumps 50 m sideways (a glitch), the robot did not move.
        m.process(&corridor_scan(5, Pose2::new(0.0, 50.0, 0.0)))
            .unwrap();
        assert_eq!(m.odometry_glitches(), 1);
        for p in m.particles() {
            assert!(p.pose.translation_norm() < 1e-9, "{:?}", p.pose);
        }
        // Motion after the jump is relative to the new odometry frame and still applies.
        m.process(&corridor_scan(6, Pose2::new(0.1, 50.0, 0.0)))
            .unwrap();
        assert_eq!(m.odometry_glitches(), 1);
    }

    #[test]
    fn streams_differ_by_step_and_slot_and_repeat_for_the_same_inputs() {
        let a: u64 = stream(1, 2, 3).gen();
        assert_eq!(a, stream(1, 2, 3).gen::<u64>());
        assert_ne!(a, stream(1, 2, 4).gen::<u64>());
        assert_ne!(a, stream(1, 3, 3).gen::<u64>());
        assert_ne!(a, stream(2, 2, 3).gen::<u64>());
    }

    #[test]
    fn cloned_mapper_processes_on_its_own_and_repeats_the_original() {
        let route = crate::sim::Route::new(crate::sim::office_route()).unwrap();
        let sim = crate::sim::simulate(
            &crate::sim::office_world(),
            &route,
            &crate::sim::SimConfig::default(),
        )
        .unwrap();
        let cfg = MapperConfig {
            particles: 3,
            ..Default::default()
        };
        let mut a = Mapper::new(cfg).unwrap();
        for scan in &sim.scans[..60] {
            a.process(scan).unwrap();
        }
        let before = a.stats().len();
        let pose_before = a.particles()[0].pose;
        let mut b = a.clone();
        let mut processed = 0;
        for scan in &sim.scans[60..120] {
            processed += b.process(scan).unwrap().is_some() as usize;
        }
        assert!(processed > 0, "the clone processed at least one scan");
        assert_eq!(a.stats().len(), before, "original's history unchanged");
        assert_eq!(
            a.particles()[0].pose,
            pose_before,
            "original's particles unchanged"
        );
        for scan in &sim.scans[60..120] {
            a.process(scan).unwrap();
        }
        assert_eq!(a.particles()[0].pose, b.particles()[0].pose);
        assert_eq!(a.best_index(), b.best_index());
    }
}
