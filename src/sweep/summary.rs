//! The sweep per particle count: median and min–max of error, time and memory over the seeds,
//! and the recommendation line (the smallest particle count whose median error is within
//! 10 % of the best median).

use super::plan::{Shard, SweepPlan};
use super::run::RunRecord;
use serde::{Deserialize, Serialize};

/// How far above the best median error a particle count may be and still be recommended.
pub const WITHIN_BEST: f64 = 0.10;

/// What a sweep is: enough of the plan to label its exports and to check that shards being
/// merged belong together.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepInfo {
    /// Name of the log.
    pub log_name: String,
    /// Particle counts in plan order.
    pub particle_counts: Vec<usize>,
    /// Seeds in plan order.
    pub seeds: Vec<u64>,
    /// Which shard these runs are (`None` for a whole or merged sweep).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl SweepInfo {
    /// The info of `plan`, for the runs of `shard` (`None` or `1/1` = the whole sweep).
    pub fn of(plan: &SweepPlan, shard: Option<Shard>) -> SweepInfo {
        SweepInfo {
            log_name: plan.log_name.clone(),
            particle_counts: plan.particle_counts.clone(),
            seeds: plan.seeds.clone(),
            shard: shard.filter(|s| *s != Shard::ALL),
        }
    }

    /// Number of runs of the whole sweep.
    pub fn total_runs(&self) -> usize {
        self.particle_counts.len() * self.seeds.len()
    }

    /// `(particles, seed)` of the run at plan index `index` (the order of
    /// [`SweepPlan::runs`]), `None` past the end.
    pub fn run_at(&self, index: usize) -> Option<(usize, u64)> {
        let per = self.seeds.len();
        if per == 0 {
            return None;
        }
        let p = *self.particle_counts.get(index / per)?;
        Some((p, *self.seeds.get(index % per)?))
    }
}

/// The error a sweep compares particle counts by: the relations translation error on real
/// logs, the ATE on simulated ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorMetric {
    /// Mean relations translation error, metres.
    RelationsTranslation,
    /// ATE RMSE, metres.
    AteRmse,
}

impl ErrorMetric {
    /// The metric's value in `record`.
    pub fn of(self, record: &RunRecord) -> Option<f64> {
        match self {
            ErrorMetric::RelationsTranslation => record.relations_translation_mean_m,
            ErrorMetric::AteRmse => record.ate_rmse_m,
        }
    }

    /// The metric's value for the filter alone in `record` (see
    /// [`RunRecord::filter_only_ate_rmse_m`]).
    pub fn of_filter_only(self, record: &RunRecord) -> Option<f64> {
        match self {
            ErrorMetric::RelationsTranslation => record.filter_only_relations_translation_mean_m,
            ErrorMetric::AteRmse => record.filter_only_ate_rmse_m,
        }
    }

    /// A label with its unit, for axes and table headers.
    pub fn label(self) -> &'static str {
        match self {
            ErrorMetric::RelationsTranslation => "relations translation error (m)",
            ErrorMetric::AteRmse => "ATE RMSE (m)",
        }
    }

    /// The metric of the records: relations when any record has them, else ATE when any has
    /// it, else none.
    pub fn choose(records: &[RunRecord]) -> Option<ErrorMetric> {
        [ErrorMetric::RelationsTranslation, ErrorMetric::AteRmse]
            .into_iter()
            .find(|m| records.iter().any(|r| m.of(r).is_some()))
    }
}

/// Median and range of a value over the runs of one particle count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Number of runs that had the value.
    pub n: usize,
}

impl Spread {
    /// The spread of the values present; `None` when there are none.
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Option<Spread> {
        let mut v: Vec<f64> = values.into_iter().flatten().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let mid = v.len() / 2;
        let median = if v.len() % 2 == 1 {
            v[mid]
        } else {
            0.5 * (v[mid - 1] + v[mid])
        };
        Some(Spread {
            median,
            min: v[0],
            max: v[v.len() - 1],
            n: v.len(),
        })
    }
}

/// One particle count over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleSummary {
    /// Number of particles.
    pub particles: usize,
    /// Runs with this particle count.
    pub runs: usize,
    /// Runs that diverged (`None` when no run had a reference to judge by).
    pub diverged: Option<usize>,
    /// The primary error ([`Summary::metric`]).
    pub error: Option<Spread>,
    /// The same error of the filter alone (before the back end and the refinement).
    #[serde(default)]
    pub filter_only_error: Option<Spread>,
    /// Relations rotation error, mean per run, degrees.
    pub rotation_deg: Option<Spread>,
    /// Map F1.
    pub map_f1: Option<Spread>,
    /// Map F1 after the ATE's alignment.
    #[serde(default)]
    pub map_f1_aligned: Option<Spread>,
    /// Wall time, seconds.
    pub wall_s: Option<Spread>,
    /// CPU time, seconds.
    pub cpu_s: Option<Spread>,
    /// Scans per second.
    pub scans_per_s: Option<Spread>,
    /// The run's own data peak (maps, fields, trajectories), bytes.
    pub data_peak_bytes: Option<Spread>,
    /// Process peak resident set size, bytes.
    pub process_peak_bytes: Option<Spread>,
    /// Resampling steps.
    pub resamplings: Option<Spread>,
    /// Map check: share of the beams that agree with the final map.
    #[serde(default)]
    pub check_agreement: Option<Spread>,
    /// Map check: stretches that disagree.
    #[serde(default)]
    pub check_stretches: Option<Spread>,
}

/// The recommended particle count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Recommendation {
    /// The smallest particle count whose median error is within [`WITHIN_BEST`] of the best.
    pub particles: usize,
    /// Its median error, metres.
    pub median_error_m: f64,
    /// Its median wall time, seconds (`None` if unknown).
    pub median_wall_s: Option<f64>,
    /// The particle count with the best median error.
    pub best_particles: usize,
    /// The best median error, metres.
    pub best_median_error_m: f64,
}

/// The sweep summarised per particle count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// What the sweep is.
    pub sweep: SweepInfo,
    /// The error particle counts are compared by (`None` without a reference).
    pub metric: Option<ErrorMetric>,
    /// One row per particle count, ascending.
    pub rows: Vec<ParticleSummary>,
    /// The recommended particle count (`None` without an error metric).
    pub recommendation: Option<Recommendation>,
}

impl Summary {
    /// Summarises `records` (any order) of the sweep `sweep`.
    pub fn new(sweep: SweepInfo, records: &[RunRecord]) -> Summary {
        let metric = ErrorMetric::choose(records);
        let mut counts: Vec<usize> = records.iter().map(|r| r.particles).collect();
        counts.sort_unstable();
        counts.dedup();
        let rows: Vec<ParticleSummary> = counts
            .into_iter()
            .map(|p| {
                let runs: Vec<&RunRecord> = records.iter().filter(|r| r.particles == p).collect();
                let spread =
                    |f: &dyn Fn(&RunRecord) -> Option<f64>| Spread::of(runs.iter().map(|r| f(r)));
                ParticleSummary {
                    particles: p,
                    runs: runs.len(),
                    diverged: runs
                        .iter()
                        .any(|r| r.diverged.is_some())
                        .then(|| runs.iter().filter(|r| r.diverged == Some(true)).count()),
                    error: metric.and_then(|m| spread(&|r| m.of(r))),
                    filter_only_error: metric.and_then(|m| spread(&|r| m.of_filter_only(r))),
                    rotation_deg: spread(&|r| r.relations_rotation_mean_deg),
                    map_f1: spread(&|r| r.map_f1),
                    map_f1_aligned: spread(&|r| r.map_f1_aligned),
                    wall_s: spread(&|r| Some(r.wall_s)),
                    cpu_s: spread(&|r| r.cpu_s),
                    scans_per_s: spread(&|r| r.scans_per_s),
                    data_peak_bytes: spread(&|r| Some(r.data_peak_bytes() as f64)),
                    process_peak_bytes: spread(&|r| r.process_peak_bytes.map(|b| b as f64)),
                    resamplings: spread(&|r| Some(r.resamplings as f64)),
                    check_agreement: spread(&|r| r.check_agreement),
                    check_stretches: spread(&|r| r.check_stretches.map(|n| n as f64)),
                }
            })
            .collect();
        let recommendation = recommend(&rows);
        Summary {
            sweep,
            metric,
            rows,
            recommendation,
        }
    }

    /// The one-line verdict of the sweep.
    pub fn line(&self) -> String {
        match self.recommendation {
            Some(r) => {
                let time = r
                    .median_wall_s
                    .map_or("unknown time".to_string(), |t| format!("{t:.2} s"));
                format!(
                    "smallest particle count whose median error is within {:.0} % of the best \
                     median: {}, median {:.4} m in {time} (best: {:.4} m with {})",
                    WITHIN_BEST * 100.0,
                    particles(r.particles),
                    r.median_error_m,
                    r.best_median_error_m,
                    particles(r.best_particles)
                )
            }
            None => "no error metric (the sweep had no relations or ground truth): \
                     no particle count to recommend"
                .to_string(),
        }
    }
}

fn particles(n: usize) -> String {
    if n == 1 {
        "1 particle".to_string()
    } else {
        format!("{n} particles")
    }
}

fn recommend(rows: &[ParticleSummary]) -> Option<Recommendation> {
    let best = rows
        .iter()
        .filter_map(|r| r.error.map(|e| (r.particles, e.median)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let limit = best.1 * (1.0 + WITHIN_BEST);
    // Rows are in ascending particle count: the first within the limit is the smallest.
    let chosen = rows
        .iter()
        .find(|r| r.error.is_some_and(|e| e.median <= limit))?;
    Some(Recommendation {
        particles: chosen.particles,
        median_error_m: chosen.error?.median,
        median_wall_s: chosen.wall_s.map(|w| w.median),
        best_particles: best.0,
        best_median_error_m: best.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::{fake_info, fake_records};

    #[test]
    fn spread_takes_median_of_middle_pair_and_skips_missing() {
        let s = Spread::of([Some(3.0), None, Some(1.0), Some(2.0), Some(10.0)]).unwrap();
        assert_eq!((s.median, s.min, s.max, s.n), (2.5, 1.0, 10.0, 4));
        assert_eq!(Spread::of([Some(4.0)]).unwrap().median, 4.0);
        assert!(Spread::of([None]).is_none());
    }

    #[test]
    fn relations_are_the_primary_metric_when_present_else_ate() {
        let mut records = fake_records();
        assert_eq!(
            ErrorMetric::choose(&records),
            Some(ErrorMetric::RelationsTranslation)
        );
        for r in &mut records {
            r.relations_translation_mean_m = None;
        }
        assert_eq!(ErrorMetric::choose(&records), None);
        records[2].ate_rmse_m = Some(0.3);
        assert_eq!(ErrorMetric::choose(&records), Some(ErrorMetric::AteRmse));
    }

    #[test]
    fn smallest_count_within_ten_percent_of_best_is_recommended() {
        let summary = Summary::new(fake_info(), &fake_records());
        let r = summary.recommendation.unwrap();
        // Medians: 1 particle 2.765 m, 5 particles 0.0525 m, 30 particles 0.049 m.
        assert_eq!((r.particles, r.best_particles), (5, 30));
        assert!((r.median_error_m - 0.0525).abs() < 1e-12);
        assert_eq!(
            summary.line(),
            "smallest particle count whose median error is within 10 % of the best median: \
             5 particles, median 0.0525 m in 11.50 s (best: 0.0490 m with 30 particles)"
        );
        let diverged: Vec<Option<usize>> = summary.rows.iter().map(|r| r.diverged).collect();
        assert_eq!(diverged, [Some(1), Some(0), Some(0)]);
    }

    #[test]
    fn best_count_is_recommended_when_no_smaller_one_is_close() {
        let mut records = fake_records();
        for r in records.iter_mut().filter(|r| r.particles == 5) {
            r.relations_translation_mean_m = Some(0.06);
        }
        let r = Summary::new(fake_info(), &records).recommendation.unwrap();
        assert_eq!(r.particles, 30);
    }

    #[test]
    fn one_particle_is_singular_in_the_line() {
        let mut records = fake_records();
        records[0].relations_translation_mean_m = Some(0.05);
        records[1].relations_translation_mean_m = Some(0.05);
        let line = Summary::new(fake_info(), &records).line();
        assert!(line.contains(": 1 particle, median 0.0500 m"), "{line}");
    }

    #[test]
    fn summary_without_reference_says_so() {
        let mut records = fake_records();
        for r in &mut records {
            r.relations_translation_mean_m = None;
        }
        for r in &mut records {
            r.diverged = None;
        }
        let s = Summary::new(fake_info(), &records);
        assert!(s.recommendation.is_none());
        assert!(s.rows.iter().all(|r| r.diverged.is_none()));
        assert!(s.line().contains("no error metric"), "{}", s.line());
    }

    #[test]
    fn run_at_follows_the_plan_order() {
        let info = fake_info();
        assert_eq!(info.total_runs(), 6);
        assert_eq!(info.run_at(0), Some((1, 0)));
        assert_eq!(info.run_at(3), Some((5, 1)));
        assert_eq!(info.run_at(6), None);
    }
}
