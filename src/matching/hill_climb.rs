//! The scan matcher: hill climbing over the likelihood field, as GMapping's
//! `ScanMatcher::optimize` does (Grisetti, Stachniss, Burgard 2007, sec. IV: the scan
//! matcher computes the mode of the observation likelihood that the proposal is built on).

use super::likelihood_field::LikelihoodField;
use crate::geometry::Pose2;
use serde::{Deserialize, Serialize};

/// Settings of the hill-climbing matcher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatcherConfig {
    /// First translational step, metres (GMapping `lstep`).
    pub linear_step_m: f64,
    /// First rotational step, radians (GMapping `astep`).
    pub angular_step_rad: f64,
    /// Number of step halvings before the climb stops (GMapping `iterations`).
    pub iterations: u32,
    /// A match scoring below this keeps the motion-model pose (GMapping `minimumScore`);
    /// the score is the sum over matched beams of the field value, at most the beam count.
    pub minimum_score: f64,
    /// A match scoring below this is blind: the scan fits nowhere near the start, so it
    /// says nothing about the pose (fewer beams' worth of fit than this, the score being
    /// at most 1 per beam; for a scan of fewer than ten times this many beams, a tenth of
    /// its beams: [`MatcherConfig::is_blind`]). A blind particle moves by its noise-free
    /// odometry step instead of its motion sample, and the wide search takes no blind
    /// match. 0 turns it off.
    pub blind_score: f64,
    /// Log-likelihood of a beam whose endpoint lies where the field is zero (GMapping's
    /// null likelihood over its likelihood sigma); also the floor for every beam.
    pub unmatched_beam_log_likelihood: f64,
    /// Use every (skip+1)-th beam for matching (GMapping `lskip`).
    pub beam_skip: usize,
    /// The climb's first steps (all but the last `fine_levels` step sizes) score every
    /// n-th beam only; 1 scores every beam at every step.
    pub coarse_beam_stride: usize,
    /// Number of the smallest step sizes that score every beam.
    pub fine_levels: u32,
    /// Those smallest step sizes climb on the field raised to this power (1, 2 or 4): the
    /// field of a Gaussian √`fine_power` times narrower than the field's `sigma_m`, from the
    /// same stored values. The wide field's larger steps find the basin; the narrow one
    /// places the scan, because the wide field's flat top over a wall's occupied cells
    /// pulls endpoints into the wall, by more the wider it is (README, "Why maps came out
    /// long under range noise"). The reported score stays the field's own.
    pub fine_power: u32,
}

impl Default for MatcherConfig {
    fn default() -> Self {
        MatcherConfig {
            linear_step_m: 0.05,
            angular_step_rad: 0.05,
            iterations: 5,
            minimum_score: 0.0,
            blind_score: 10.0,
            unmatched_beam_log_likelihood: -6.0,
            beam_skip: 0,
            coarse_beam_stride: 1,
            fine_levels: 2,
            fine_power: 4,
        }
    }
}

impl MatcherConfig {
    /// Whether a match scoring `score` with a scan of `beams` beams (returns or not, over
    /// `beam_skip + 1`) is blind: below `blind_score`, or below a tenth of the beams where
    /// the scan has fewer than ten times `blind_score` (a laser with few beams, or
    /// `beam_skip`), or a scan without a beam. Never with `blind_score` 0.
    pub fn is_blind(&self, score: f64, beams: usize) -> bool {
        self.blind_score > 0.0 && (beams == 0 || score < self.blind_score.min(0.1 * beams as f64))
    }

    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.linear_step_m.is_finite()
            && self.linear_step_m > 0.0
            && self.linear_step_m <= 5.0)
        {
            return Err(format!(
                "linear_step_m is {}, must lie in (0, 5]",
                self.linear_step_m
            ));
        }
        if !(self.angular_step_rad.is_finite()
            && self.angular_step_rad > 0.0
            && self.angular_step_rad <= 1.0)
        {
            return Err(format!(
                "angular_step_rad is {}, must lie in (0, 1]",
                self.angular_step_rad
            ));
        }
        if self.iterations > 30 {
            return Err(format!(
                "iterations is {}, must lie in [0, 30]",
                self.iterations
            ));
        }
        if !self.minimum_score.is_finite() || self.minimum_score < 0.0 {
            return Err(format!(
                "minimum_score is {}, must be >= 0",
                self.minimum_score
            ));
        }
        if !(self.blind_score.is_finite() && (0.0..=1.0e6).contains(&self.blind_score)) {
            return Err(format!(
                "blind_score is {}, must lie in [0, 1000000]",
                self.blind_score
            ));
        }
        if !(self.unmatched_beam_log_likelihood.is_finite()
            && self.unmatched_beam_log_likelihood < 0.0)
        {
            return Err(format!(
                "unmatched_beam_log_likelihood is {}, must be < 0",
                self.unmatched_beam_log_likelihood
            ));
        }
        if self.beam_skip > 100 {
            return Err(format!(
                "beam_skip is {}, must lie in [0, 100]",
                self.beam_skip
            ));
        }
        if !(1..=16).contains(&self.coarse_beam_stride) {
            return Err(format!(
                "coarse_beam_stride is {}, must lie in [1, 16]",
                self.coarse_beam_stride
            ));
        }
        if self.fine_levels > 30 {
            return Err(format!(
                "fine_levels is {}, must lie in [0, 30]",
                self.fine_levels
            ));
        }
        if ![1, 2, 4].contains(&self.fine_power) {
            return Err(format!(
                "fine_power is {}, must be 1, 2 or 4",
                self.fine_power
            ));
        }
        Ok(())
    }
}

/// What one match found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchResult {
    /// The matched pose (the start pose when the match was refused).
    pub pose: Pose2,
    /// Score at `pose`.
    pub score: f64,
    /// Whether the score reached `minimum_score` (otherwise `pose` is the start pose).
    pub accepted: bool,
    /// Number of score evaluations the climb made.
    pub evaluations: u32,
}

/// Transform of a robot pose into cell units, for the inner loop.
#[derive(Clone, Copy)]
struct CellTransform {
    c: f32,
    s: f32,
    tx: f32,
    ty: f32,
}

impl CellTransform {
    #[inline]
    fn new(field: &LikelihoodField, pose: Pose2) -> Self {
        let k = field.geometry().cells_per_m();
        let (s, c) = pose.theta.sin_cos();
        CellTransform {
            c: (c * k) as f32,
            s: (s * k) as f32,
            tx: (pose.x * k) as f32,
            ty: (pose.y * k) as f32,
        }
    }

    #[inline]
    fn apply(&self, p: [f32; 2]) -> (f32, f32) {
        (
            self.tx + self.c * p[0] - self.s * p[1],
            self.ty + self.s * p[0] + self.c * p[1],
        )
    }
}

/// Sum over the endpoints `hits` (robot frame) of the field value at `pose`.
#[inline]
pub fn scan_score(field: &LikelihoodField, pose: Pose2, hits: &[[f32; 2]]) -> f64 {
    let t = CellTransform::new(field, pose);
    field.sum_samples(hits.iter().map(|&p| t.apply(p))) as f64
}

/// What one level of the climb maximises: the field value of every `stride`-th endpoint,
/// raised to `power`.
#[derive(Clone, Copy, PartialEq, Eq)]
struct Objective {
    stride: usize,
    power: u32,
}

impl Objective {
    /// [`scan_score`] itself.
    const PLAIN: Objective = Objective {
        stride: 1,
        power: 1,
    };

    #[inline(always)]
    fn score(self, field: &LikelihoodField, pose: Pose2, hits: &[[f32; 2]]) -> f64 {
        let t = CellTransform::new(field, pose);
        let points = hits.iter().map(|&p| t.apply(p));
        if self.stride == 1 {
            self.sum(field, points)
        } else {
            self.sum(field, points.step_by(self.stride))
        }
    }

    #[inline(always)]
    fn sum(self, field: &LikelihoodField, points: impl Iterator<Item = (f32, f32)>) -> f64 {
        (match self.power {
            1 => field.sum_samples(points),
            2 => field.sum_mapped_samples(points, |v| v * v),
            _ => field.sum_mapped_samples(points, |v| {
                let q = v * v;
                q * q
            }),
        }) as f64
    }
}

/// Log-likelihood of the endpoints `hits` at `pose`: the sum over beams of the log of the
/// field value, each beam floored at `unmatched_beam_log_likelihood`.
pub fn scan_log_likelihood(
    field: &LikelihoodField,
    pose: Pose2,
    hits: &[[f32; 2]],
    unmatched_beam_log_likelihood: f64,
) -> f64 {
    let t = CellTransform::new(field, pose);
    let floor = unmatched_beam_log_likelihood as f32;
    let floor_value = floor.exp();
    let mut sum = 0.0f64;
    for &p in hits {
        let (x, y) = t.apply(p);
        let v = field.sample(x, y);
        sum += if v > floor_value { v.ln() } else { floor } as f64;
    }
    sum
}

/// Hill climbing from `start`: try the six moves ±x, ±y (world frame) and ±θ, take the best
/// improving one, halve both steps when none improves, stop after `iterations` halvings.
pub fn hill_climb(
    field: &LikelihoodField,
    start: Pose2,
    hits: &[[f32; 2]],
    cfg: &MatcherConfig,
) -> MatchResult {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor has the features `climb_avx2` is compiled for.
        return unsafe { climb_avx2(field, start, hits, cfg) };
    }
    climb(field, start, hits, cfg)
}

/// [`climb`] compiled for processors with AVX2 (x86-64 since 2013): the same operations
/// on wider registers, so the same result to the bit (Rust never fuses a multiply and an
/// add unless told to, FMA or not).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn climb_avx2(
    field: &LikelihoodField,
    start: Pose2,
    hits: &[[f32; 2]],
    cfg: &MatcherConfig,
) -> MatchResult {
    climb(field, start, hits, cfg)
}

/// The climb [`hill_climb`] describes, inlined into each build of it.
#[inline(always)]
fn climb(
    field: &LikelihoodField,
    start: Pose2,
    hits: &[[f32; 2]],
    cfg: &MatcherConfig,
) -> MatchResult {
    const MAX_EVALUATIONS: u32 = 2000;
    // The large steps only find the basin; a subset of the beams tells it as well as all
    // of them, and the wide field's reach helps. The last `fine_levels` step sizes score
    // every beam on the narrowed field (`fine_power`).
    let coarse_levels = cfg.iterations.saturating_sub(cfg.fine_levels);
    let objective_at = |halvings: u32| {
        if halvings < coarse_levels {
            Objective {
                stride: cfg.coarse_beam_stride.max(1),
                power: 1,
            }
        } else {
            Objective {
                stride: 1,
                power: cfg.fine_power,
            }
        }
    };
    let mut best = start;
    let mut objective = objective_at(0);
    let mut best_score = objective.score(field, start, hits);
    let mut evaluations = 1;
    let (mut ls, mut as_) = (cfg.linear_step_m, cfg.angular_step_rad);
    let mut halvings = 0;
    // The move just taken; its opposite leads back to a pose known to score lower, so it
    // is not tried again until the steps are halved.
    let mut last_move: Option<usize> = None;
    while halvings <= cfg.iterations && evaluations < MAX_EVALUATIONS {
        let moves = [
            Pose2::new(best.x + ls, best.y, best.theta),
            Pose2::new(best.x - ls, best.y, best.theta),
            Pose2::new(best.x, best.y + ls, best.theta),
            Pose2::new(best.x, best.y - ls, best.theta),
            Pose2::new(best.x, best.y, best.theta + as_),
            Pose2::new(best.x, best.y, best.theta - as_),
        ];
        let mut round_best = None;
        let mut round_score = best_score;
        for (i, m) in moves.into_iter().enumerate() {
            if last_move == Some(i ^ 1) {
                continue;
            }
            let sc = objective.score(field, m, hits);
            evaluations += 1;
            if sc > round_score {
                round_score = sc;
                round_best = Some(i);
            }
        }
        if let Some(i) = round_best {
            best = moves[i];
            best_score = round_score;
            last_move = Some(i);
        } else {
            last_move = None;
            ls *= 0.5;
            as_ *= 0.5;
            halvings += 1;
            let next = objective_at(halvings);
            if next != objective {
                objective = next;
                best_score = objective.score(field, best, hits);
                evaluations += 1;
            }
        }
    }
    if objective != Objective::PLAIN {
        // Report the field's own score (the climb ended on a strided or narrowed one).
        best_score = scan_score(field, best, hits);
        evaluations += 1;
    }
    let accepted = best_score >= cfg.minimum_score && !hits.is_empty();
    MatchResult {
        pose: if accepted { best } else { start },
        score: best_score,
        accepted,
        evaluations,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::likelihood_field::FieldConfig;
    use super::*;
    use crate::geometry::Point2;
    use crate::grid::{GridGeometry, LogOddsConfig, MapLimits, TiledGrid};
    use rand::{Rng, SeedableRng};

    /// A room with a few features: walls of a 6 m × 4 m box, a pillar and a niche.
    pub(crate) fn room() -> (TiledGrid, Vec<[f32; 2]>) {
        let geo = GridGeometry::new(0.05).unwrap();
        let mut g = TiledGrid::new(geo, &LogOddsConfig::default(), MapLimits::default());
        let mut pts = Vec::new();
        let mut wall = |a: Point2, b: Point2| {
            let n = ((b.x - a.x).hypot(b.y - a.y) / 0.025) as usize;
            for i in 0..=n {
                let t = i as f64 / n as f64;
                // Walls through cell centres (+half a cell), so that the true pose is the
                // field's peak and not half a cell off it.
                let p = Point2::new(a.x + (b.x - a.x) * t + 0.025, a.y + (b.y - a.y) * t + 0.025);
                pts.push(p);
            }
        };
        wall(Point2::new(-3.0, -2.0), Point2::new(3.0, -2.0));
        wall(Point2::new(3.0, -2.0), Point2::new(3.0, 2.0));
        wall(Point2::new(3.0, 2.0), Point2::new(-3.0, 2.0));
        wall(Point2::new(-3.0, 2.0), Point2::new(-3.0, -2.0));
        wall(Point2::new(1.0, 0.5), Point2::new(1.3, 0.5));
        wall(Point2::new(1.3, 0.5), Point2::new(1.3, 0.8));
        wall(Point2::new(-1.0, 2.0), Point2::new(-1.0, 1.5));
        wall(Point2::new(-1.0, 1.5), Point2::new(-0.5, 1.5));
        for p in &pts {
            let c = geo.cell_of(*p);
            while !g.is_occupied(c) {
                g.update_cell(c, true).unwrap();
            }
        }
        // The "scan": the same wall points seen from the origin, every 4th point.
        let hits = pts
            .iter()
            .step_by(4)
            .map(|p| [p.x as f32, p.y as f32])
            .collect();
        (g, hits)
    }

    /// A start within 10 cm and 3° of the true pose (the origin).
    fn random_start(rng: &mut impl Rng) -> Pose2 {
        Pose2::new(
            rng.gen_range(-0.1..0.1),
            rng.gen_range(-0.1..0.1),
            rng.gen_range(-3.0f64..3.0).to_radians(),
        )
    }

    #[test]
    fn a_match_is_blind_below_ten_beams_worth_or_a_tenth_of_a_small_scans_beams() {
        let cfg = MatcherConfig::default();
        assert!(cfg.is_blind(9.9, 180) && !cfg.is_blind(10.0, 180));
        // 16 beams (a small laser, or `beam_skip` 10): a tenth of them.
        assert!(!cfg.is_blind(5.0, 16) && cfg.is_blind(1.5, 16));
        assert!(cfg.is_blind(0.0, 0));
        let off = MatcherConfig {
            blind_score: 0.0,
            ..cfg
        };
        assert!(!off.is_blind(0.0, 180) && !off.is_blind(0.0, 0));
    }
    #[test]
    fn matcher_recovers_random_offsets_of_a_few_cells_and_degrees() {
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let cfg = MatcherConfig::default();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(42);
        for _ in 0..50 {
            let start = random_start(&mut rng);
            let m = hill_climb(&field, start, &hits, &cfg);
            assert!(m.accepted);
            assert!(
                m.pose.translation_norm() < 0.02 && m.pose.theta.abs() < 0.5f64.to_radians(),
                "from {start:?} the matcher ended at {:?}",
                m.pose
            );
        }
    }

    #[test]
    fn the_climb_for_wider_registers_ends_where_the_plain_one_does_to_the_bit() {
        // `hill_climb` takes the AVX2 build where the processor has it; the plain build
        // is what every other processor runs. Both must give the same match, score and
        // evaluation count, on the plain, strided and narrowed objectives alike.
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for (stride, power) in [(1, 4), (4, 4), (1, 1), (2, 2)] {
            let cfg = MatcherConfig {
                coarse_beam_stride: stride,
                fine_power: power,
                ..MatcherConfig::default()
            };
            for _ in 0..20 {
                let start = random_start(&mut rng);
                let dispatched = hill_climb(&field, start, &hits, &cfg);
                let plain = climb(&field, start, &hits, &cfg);
                assert_eq!(
                    dispatched, plain,
                    "from {start:?}, stride {stride}, power {power}"
                );
                assert_eq!(dispatched.score.to_bits(), plain.score.to_bits());
            }
        }
    }

    #[test]
    fn coarse_steps_on_a_quarter_of_the_beams_still_find_the_pose_and_report_the_full_score() {
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let full = MatcherConfig::default();
        let coarse = MatcherConfig {
            coarse_beam_stride: 4,
            ..full
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for _ in 0..50 {
            let start = random_start(&mut rng);
            let m = hill_climb(&field, start, &hits, &coarse);
            assert!(m.accepted);
            assert!(
                m.pose.translation_norm() < 0.02 && m.pose.theta.abs() < 0.5f64.to_radians(),
                "from {start:?} the coarse climb ended at {:?}",
                m.pose
            );
            assert_eq!(m.score, scan_score(&field, m.pose, &hits));
        }
        assert!(MatcherConfig {
            coarse_beam_stride: 0,
            ..full
        }
        .validate()
        .is_err());
    }

    #[test]
    fn the_finest_steps_climb_the_narrowed_field() {
        // Endpoints jittered by a few centimetres, as range noise leaves them: the plain
        // and the narrowed objectives then peak at different poses, and each climb ends
        // where no finest step improves its own objective.
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let noisy: Vec<[f32; 2]> = hits
            .iter()
            .map(|&[x, y]| {
                let r = (x * x + y * y).sqrt();
                let e = 1.0 + rng.gen_range(-0.03f32..0.03) / r.max(0.1);
                [x * e, y * e]
            })
            .collect();
        let narrowed = |pose: Pose2| {
            Objective {
                stride: 1,
                power: 4,
            }
            .score(&field, pose, &noisy)
        };
        let plain = |pose: Pose2| scan_score(&field, pose, &noisy);
        let local_max = |f: &dyn Fn(Pose2) -> f64, p: Pose2, cfg: &MatcherConfig| {
            let halving = 0.5f64.powi(cfg.iterations as i32);
            let (l, a) = (cfg.linear_step_m * halving, cfg.angular_step_rad * halving);
            [
                (l, 0.0, 0.0),
                (-l, 0.0, 0.0),
                (0.0, l, 0.0),
                (0.0, -l, 0.0),
                (0.0, 0.0, a),
                (0.0, 0.0, -a),
            ]
            .iter()
            .all(|&(dx, dy, dt)| f(Pose2::new(p.x + dx, p.y + dy, p.theta + dt)) <= f(p))
        };
        let four = MatcherConfig::default();
        assert_eq!(four.fine_power, 4);
        let one = MatcherConfig {
            fine_power: 1,
            ..four
        };
        let mut differ = 0;
        let mut m4 = None;
        for _ in 0..20 {
            let start = random_start(&mut rng);
            let four_end = hill_climb(&field, start, &noisy, &four);
            let one_end = hill_climb(&field, start, &noisy, &one);
            assert!(
                local_max(&narrowed, four_end.pose, &four),
                "{:?}",
                four_end.pose
            );
            assert!(local_max(&plain, one_end.pose, &one), "{:?}", one_end.pose);
            if four_end.pose.between(one_end.pose).translation_norm() > 1e-3 {
                differ += 1;
            }
            m4 = Some(four_end);
        }
        assert!(
            differ > 0,
            "the two objectives ended alike from every start"
        );
        let m4 = m4.unwrap();
        // Both report the field's own score.
        assert_eq!(m4.score, plain(m4.pose));
        assert!(MatcherConfig {
            fine_power: 3,
            ..four
        }
        .validate()
        .is_err());
    }

    #[test]
    fn score_is_highest_at_the_true_pose() {
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let at_truth = scan_score(&field, Pose2::IDENTITY, &hits);
        let off = scan_score(&field, Pose2::new(0.04, 0.0, 0.0), &hits);
        assert!(at_truth > off);
        let ll_truth = scan_log_likelihood(&field, Pose2::IDENTITY, &hits, -6.0);
        let ll_off = scan_log_likelihood(&field, Pose2::new(0.0, 0.0, 0.1), &hits, -6.0);
        assert!(ll_truth > ll_off);
        assert!(ll_off >= -6.0 * hits.len() as f64);
    }

    #[test]
    fn match_below_minimum_score_keeps_the_start_pose() {
        let (g, hits) = room();
        let field = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let cfg = MatcherConfig {
            minimum_score: 1.0e6,
            ..Default::default()
        };
        let start = Pose2::new(0.05, 0.0, 0.0);
        let m = hill_climb(&field, start, &hits, &cfg);
        assert!(!m.accepted);
        assert_eq!(m.pose, start);
    }
}
