//! What a sweep runs: the plan (particle counts × seeds on one log), the reference the runs
//! are scored against, the fixed order of the runs, and shards of that order.

use super::SweepError;
use crate::eval::{Relation, DEFAULT_TIME_TOLERANCE_S};
use crate::export::OccupancyImage;
use crate::filter::MapperConfig;
use crate::geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// What the runs are scored against.
#[derive(Debug, Clone, Default)]
pub enum Reference {
    /// Nothing: the sweep records time and memory only.
    #[default]
    None,
    /// Relations of the Freiburg benchmark (real logs), see [`crate::eval::read_relations`].
    Relations(Vec<Relation>),
    /// Ground truth of a simulated log: the true pose of every scan `(timestamp_s, pose)`,
    /// and optionally the true map for map F1 and wall distance.
    GroundTruth {
        /// `(timestamp_s, true robot pose)`.
        truth: Vec<(f64, Pose2)>,
        /// The true occupancy map, in the same world frame as the log.
        true_map: Option<OccupancyImage>,
    },
}

/// When a run counts as diverged. A run diverges when any available metric exceeds its
/// threshold; without a reference no run is judged (`diverged` is `None`).
///
/// The defaults: 0.2 m mean relations translation error is four times GMapping's converged
/// Intel error (0.048 m) and well below what a run that lost its way scores (GMapping with 1
/// particle on Intel: 5.44 m); 1 m ATE RMSE on a building-sized simulated log means that
/// corridors have been duplicated or bent, which no converged run does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DivergenceThresholds {
    /// Mean relations translation error above which a run has diverged, metres.
    pub relations_translation_m: f64,
    /// ATE RMSE above which a run has diverged, metres.
    pub ate_rmse_m: f64,
}

impl Default for DivergenceThresholds {
    fn default() -> Self {
        DivergenceThresholds {
            relations_translation_m: 0.2,
            ate_rmse_m: 1.0,
        }
    }
}

/// A particle-count sweep over one log.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    /// Name of the log (file name), used in titles and to check that shards belong together.
    pub log_name: String,
    /// Particle counts to try, in the order given (no duplicates).
    pub particle_counts: Vec<usize>,
    /// Seeds to run each particle count with (no duplicates).
    pub seeds: Vec<u64>,
    /// Mapper configuration of every run; `particles` and `seed` are replaced per run.
    pub base: MapperConfig,
    /// Resolution of the final map of each run (scored against the true map), metres.
    pub map_resolution_m: f64,
    /// What the runs are scored against.
    pub reference: Reference,
    /// Tolerance when matching timestamps to poses, seconds.
    pub time_tolerance_s: f64,
    /// Separation of the RPE pose pairs along the true path, metres.
    pub rpe_delta_m: f64,
    /// When a run counts as diverged.
    pub divergence: DivergenceThresholds,
}

/// One run of a sweep: its position in the plan's fixed order, particle count and seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Position in [`SweepPlan::runs`], 0-based.
    pub index: usize,
    /// Number of particles.
    pub particles: usize,
    /// Seed of the mapper.
    pub seed: u64,
}

impl SweepPlan {
    /// A plan with the default tolerances and thresholds and the mapper's resolution as the
    /// map resolution.
    pub fn new(
        log_name: impl Into<String>,
        particle_counts: Vec<usize>,
        seeds: Vec<u64>,
        base: MapperConfig,
        reference: Reference,
    ) -> Self {
        SweepPlan {
            log_name: log_name.into(),
            particle_counts,
            seeds,
            map_resolution_m: base.resolution_m,
            base,
            reference,
            time_tolerance_s: DEFAULT_TIME_TOLERANCE_S,
            rpe_delta_m: 1.0,
            divergence: DivergenceThresholds::default(),
        }
    }

    /// `count` consecutive seeds starting at `first` (`--seeds 5` with base seed 0 gives
    /// 0, 1, 2, 3, 4).
    pub fn consecutive_seeds(first: u64, count: usize) -> Vec<u64> {
        (0..count as u64).map(|i| first.wrapping_add(i)).collect()
    }

    /// Checks the plan: particle counts and seeds non-empty without duplicates, the mapper
    /// config valid for every particle count, and the numbers finite and positive.
    pub fn validate(&self) -> Result<(), SweepError> {
        let bad = |what: &str, message: String| {
            Err(SweepError::InvalidPlan {
                what: what.to_string(),
                message,
            })
        };
        if self.particle_counts.is_empty() {
            return bad(
                "particle counts",
                "the list is empty; give e.g. 1,5,10,30".into(),
            );
        }
        if let Some(d) = first_duplicate(&self.particle_counts) {
            return bad("particle counts", format!("{d} is listed twice"));
        }
        if self.seeds.is_empty() {
            return bad("seeds", "no seeds; give at least one".into());
        }
        if let Some(d) = first_duplicate(&self.seeds) {
            return bad("seeds", format!("seed {d} is listed twice"));
        }
        for &p in &self.particle_counts {
            let mut cfg = self.base.clone();
            cfg.particles = p;
            cfg.validate().map_err(|e| SweepError::InvalidPlan {
                what: format!("mapper config with {p} particles"),
                message: e.to_string(),
            })?;
        }
        let positive = [
            ("map resolution (m)", self.map_resolution_m),
            ("RPE delta (m)", self.rpe_delta_m),
            (
                "divergence threshold, relations translation (m)",
                self.divergence.relations_translation_m,
            ),
            (
                "divergence threshold, ATE RMSE (m)",
                self.divergence.ate_rmse_m,
            ),
        ];
        for (what, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(what, format!("is {v}, must be a finite number > 0"));
            }
        }
        if !(self.time_tolerance_s.is_finite() && self.time_tolerance_s >= 0.0) {
            return bad(
                "time tolerance (s)",
                format!("is {}, must be finite and >= 0", self.time_tolerance_s),
            );
        }
        Ok(())
    }

    /// Every run of the sweep in its fixed order: particle counts in the order given, and
    /// for each all seeds in the order given. `index` is the position in this list.
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::with_capacity(self.particle_counts.len() * self.seeds.len());
        for &particles in &self.particle_counts {
            for &seed in &self.seeds {
                out.push(RunSpec {
                    index: out.len(),
                    particles,
                    seed,
                });
            }
        }
        out
    }

    /// The mapper configuration of `run`.
    pub fn config_for(&self, run: &RunSpec) -> MapperConfig {
        let mut cfg = self.base.clone();
        cfg.particles = run.particles;
        cfg.seed = run.seed;
        cfg
    }
}

fn first_duplicate<T: PartialEq + Copy>(v: &[T]) -> Option<T> {
    v.iter()
        .enumerate()
        .find(|(i, x)| v[..*i].contains(x))
        .map(|(_, x)| *x)
}

/// Shard `k` of `n` (1-based `k`): the runs whose index `i` has `i % n == k - 1`. Written and
/// parsed as `K/N`.
///
/// With the plan's order (particle counts outer, seeds inner) and as many shards as seeds,
/// every shard runs each particle count once, so shards take about the same time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 1..=n.
    pub k: usize,
    /// Number of shards, >= 1.
    pub n: usize,
}

impl Shard {
    /// The whole sweep as one shard (`1/1`).
    pub const ALL: Shard = Shard { k: 1, n: 1 };

    /// Shard `k` of `n`; fails unless `1 <= k <= n`.
    pub fn new(k: usize, n: usize) -> Result<Shard, SweepError> {
        let bad = |message: String| {
            Err(SweepError::BadShard {
                text: format!("{k}/{n}"),
                message,
            })
        };
        if n == 0 {
            return bad("the number of shards N must be at least 1".into());
        }
        if k == 0 || k > n {
            return bad(format!("K must lie in 1..={n} (K is 1-based)"));
        }
        Ok(Shard { k, n })
    }

    /// Whether the run with plan index `index` belongs to this shard.
    pub fn contains(&self, index: usize) -> bool {
        index % self.n == self.k - 1
    }

    /// The runs of `runs` that belong to this shard, in order.
    pub fn select(&self, runs: &[RunSpec]) -> Vec<RunSpec> {
        runs.iter()
            .filter(|r| self.contains(r.index))
            .copied()
            .collect()
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl FromStr for Shard {
    type Err = SweepError;

    fn from_str(s: &str) -> Result<Shard, SweepError> {
        let bad = |message: &str| SweepError::BadShard {
            text: s.to_string(),
            message: message.to_string(),
        };
        let (k, n) = s
            .trim()
            .split_once('/')
            .ok_or_else(|| bad("expected K/N, e.g. 2/8 for the second of 8 shards"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| bad("K is not a whole number; expected K/N, e.g. 2/8"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| bad("N is not a whole number; expected K/N, e.g. 2/8"))?;
        Shard::new(k, n).map_err(|e| match e {
            SweepError::BadShard { message, .. } => bad(&message),
            other => other,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(counts: Vec<usize>, seeds: Vec<u64>) -> SweepPlan {
        SweepPlan::new(
            "test.clf",
            counts,
            seeds,
            MapperConfig::default(),
            Reference::None,
        )
    }

    #[test]
    fn runs_go_over_seeds_within_each_particle_count_in_given_order() {
        let runs = plan(vec![5, 1], vec![7, 3]).runs();
        let got: Vec<(usize, usize, u64)> = runs
            .iter()
            .map(|r| (r.index, r.particles, r.seed))
            .collect();
        assert_eq!(got, vec![(0, 5, 7), (1, 5, 3), (2, 1, 7), (3, 1, 3)]);
    }

    #[test]
    fn config_for_a_run_takes_its_particles_and_seed() {
        let p = plan(vec![5], vec![9]);
        let cfg = p.config_for(&p.runs()[0]);
        assert_eq!((cfg.particles, cfg.seed), (5, 9));
        assert_eq!(cfg.resolution_m, p.base.resolution_m);
    }

    #[test]
    fn consecutive_seeds_start_at_the_base_seed() {
        assert_eq!(SweepPlan::consecutive_seeds(10, 3), vec![10, 11, 12]);
        assert!(SweepPlan::consecutive_seeds(0, 0).is_empty());
    }

    #[test]
    fn duplicate_particle_count_is_rejected_by_name() {
        let err = plan(vec![1, 5, 1], vec![0]).validate().unwrap_err();
        assert!(err.to_string().contains("1 is listed twice"), "{err}");
        let err = plan(vec![1], vec![]).validate().unwrap_err();
        assert!(err.to_string().contains("seeds"), "{err}");
        let err = plan(vec![0], vec![1]).validate().unwrap_err();
        assert!(err.to_string().contains("0 particles"), "{err}");
        assert!(plan(vec![1, 2], vec![0, 1]).validate().is_ok());
    }

    #[test]
    fn shard_parses_k_of_n_and_rejects_bad_text_with_reason() {
        assert_eq!("2/8".parse::<Shard>().unwrap(), Shard { k: 2, n: 8 });
        assert_eq!(" 1 / 1 ".parse::<Shard>().unwrap(), Shard::ALL);
        for (text, reason) in [
            ("0/3", "1-based"),
            ("4/3", "1..=3"),
            ("1/0", "at least 1"),
            ("a/3", "K is not a whole number"),
            ("1/b", "N is not a whole number"),
            ("3", "expected K/N"),
            ("-1/3", "K is not"),
        ] {
            let err = text.parse::<Shard>().unwrap_err().to_string();
            assert!(err.contains(reason) && err.contains(text), "{text}: {err}");
        }
        assert_eq!(Shard { k: 3, n: 4 }.to_string(), "3/4");
    }

    #[test]
    fn shards_partition_the_runs() {
        let runs = plan(vec![1, 2, 5, 10], vec![0, 1, 2]).runs();
        for n in 1..=5 {
            let mut seen: Vec<usize> = (1..=n)
                .flat_map(|k| Shard::new(k, n).unwrap().select(&runs))
                .map(|r| r.index)
                .collect();
            seen.sort();
            assert_eq!(seen, (0..runs.len()).collect::<Vec<_>>(), "n = {n}");
        }
        let second: Vec<usize> = Shard::new(2, 3)
            .unwrap()
            .select(&runs)
            .iter()
            .map(|r| r.index)
            .collect();
        assert_eq!(second, vec![1, 4, 7, 10]);
    }
}
