//! One run of a sweep (the mapper with one particle count and seed, measured and scored),
//! and the whole sweep run after run.
//!
//! **Scheduling.** Runs go one after another; each run is parallel inside (rayon spreads the
//! particles of every step, and the pose refinement, over all cores). Running several runs
//! at once would make them compete for the same cores (2 on the reference machines), so a
//! run's wall time would depend on what else happened to run beside it, and the process peak
//! memory would mix runs. One run at a time keeps wall time, CPU time and peak memory each a
//! property of one run. To use more machines, shard the sweep (see [`super::Shard`]).

use super::measure::{peak_rss_bytes, process_cpu_time_s, reset_peak_rss};
use super::plan::{Reference, RunSpec, SweepPlan};
use super::SweepError;
use crate::eval::{ate, evaluate_map, evaluate_relations, rpe, MapQualityOptions};
use crate::geometry::Pose2;
use crate::log::Scan;
use crate::slam::{map_scans, refinement_starts};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Bytes of one node of a particle's shared trajectory: the `Arc` counts (16) plus pose,
/// scan index and parent pointer.
const TRAJECTORY_NODE_BYTES: u64 =
    16 + (std::mem::size_of::<Pose2>() + 2 * std::mem::size_of::<usize>()) as u64;

/// What one run measured and scored. Every optional field is `None` when it could not be
/// measured here or has no reference to be scored against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Position of the run in the plan's order ([`SweepPlan::runs`]).
    pub index: usize,
    /// Number of particles.
    pub particles: usize,
    /// Seed of the mapper.
    pub seed: u64,
    /// Scans in the log.
    pub scans: usize,
    /// Scans the filter processed (moved far enough, or the first).
    pub processed_scans: usize,
    /// Processed scans after which the particles were resampled.
    pub resamplings: usize,
    /// Wall time of the mapping run (filter, refinement, final map), seconds.
    pub wall_s: f64,
    /// CPU time of the process during the run, all threads, seconds.
    pub cpu_s: Option<f64>,
    /// Scans of the log per second of wall time.
    pub scans_per_s: Option<f64>,
    /// Peak resident set size of the process during the run, bytes (Linux).
    pub process_peak_bytes: Option<u64>,
    /// Peak over the processed scans of the bytes held by all particles' maps and likelihood
    /// fields, each shared tile counted once.
    pub map_peak_bytes: u64,
    /// Upper bound of the bytes of the trajectories: every particle's path nodes as if none
    /// were shared, plus the output poses.
    pub trajectory_bytes: u64,
    /// Relations used (both timestamps matched).
    pub relations_used: Option<usize>,
    /// Relations translation error, mean, metres.
    pub relations_translation_mean_m: Option<f64>,
    /// Relations translation error, standard deviation, metres.
    pub relations_translation_std_m: Option<f64>,
    /// Relations rotation error, mean, degrees.
    pub relations_rotation_mean_deg: Option<f64>,
    /// Relations rotation error, standard deviation, degrees.
    pub relations_rotation_std_deg: Option<f64>,
    /// Absolute trajectory error after rigid alignment, RMSE, metres.
    pub ate_rmse_m: Option<f64>,
    /// Relative pose error over pairs [`SweepPlan::rpe_delta_m`] apart, translation RMSE,
    /// metres.
    pub rpe_translation_rmse_m: Option<f64>,
    /// Relative pose error, rotation RMSE, degrees.
    pub rpe_rotation_rmse_deg: Option<f64>,
    /// F1 of the final map's walls against the true map (observed walls).
    pub map_f1: Option<f64>,
    /// The same after the rigid transform that aligns the run's trajectory to the truth
    /// (the ATE's alignment; see `eval map --align`).
    #[serde(default)]
    pub map_f1_aligned: Option<f64>,
    /// Mean distance from the final map's walls to the nearest true wall, metres.
    pub map_wall_distance_m: Option<f64>,
    /// The filter alone: relations translation error (mean, metres) of the best particle's
    /// trajectory before the back end and the refinement (skipped scans by odometry);
    /// `None` when the back end was off (then the run itself is the filter alone).
    #[serde(default)]
    pub filter_only_relations_translation_mean_m: Option<f64>,
    /// The filter alone: ATE RMSE of that trajectory, metres.
    #[serde(default)]
    pub filter_only_ate_rmse_m: Option<f64>,
    /// Whether the run diverged (see [`super::DivergenceThresholds`]); `None` without a
    /// reference.
    pub diverged: Option<bool>,
    /// Map check: share of all beams that agree with the final map (`None` when the
    /// check is off).
    #[serde(default)]
    pub check_agreement: Option<f64>,
    /// Map check: number of stretches that disagree.
    #[serde(default)]
    pub check_stretches: Option<usize>,
    /// What could not be measured, and why.
    #[serde(default)]
    pub notes: Vec<String>,
}

impl RunRecord {
    /// The run's own data peak: maps and fields at their peak plus the trajectories, bytes.
    pub fn data_peak_bytes(&self) -> u64 {
        self.map_peak_bytes.saturating_add(self.trajectory_bytes)
    }

    /// The run this record is of.
    pub fn spec(&self) -> RunSpec {
        RunSpec {
            index: self.index,
            particles: self.particles,
            seed: self.seed,
        }
    }
}

/// Told what a sweep is doing. Only [`SweepObserver::run_finished`] is required; a closure
/// `FnMut(done_runs, total_runs, &RunRecord)` is an observer.
pub trait SweepObserver {
    /// Run `run` starts; `done_runs` of `total_runs` are finished.
    fn run_started(&mut self, run: &RunSpec, done_runs: usize, total_runs: usize) {
        let _ = (run, done_runs, total_runs);
    }
    /// `scans_done` of the log's `scans_total` scans of `run` are through the filter.
    fn scans_done(&mut self, run: &RunSpec, scans_done: usize, scans_total: usize) {
        let _ = (run, scans_done, scans_total);
    }
    /// A run finished: `done_runs` of `total_runs` are finished, the last gave `record`.
    fn run_finished(&mut self, done_runs: usize, total_runs: usize, record: &RunRecord);
}

impl<F: FnMut(usize, usize, &RunRecord)> SweepObserver for F {
    fn run_finished(&mut self, done_runs: usize, total_runs: usize, record: &RunRecord) {
        self(done_runs, total_runs, record)
    }
}

/// Runs `runs` (all of [`SweepPlan::runs`], or one shard of them) one after another and
/// returns their records in the same order. The plan is validated first.
pub fn run_sweep(
    scans: &[Scan],
    plan: &SweepPlan,
    runs: &[RunSpec],
    observer: &mut dyn SweepObserver,
) -> Result<Vec<RunRecord>, SweepError> {
    plan.validate()?;
    let mut out = Vec::with_capacity(runs.len());
    for (done, run) in runs.iter().enumerate() {
        observer.run_started(run, done, runs.len());
        let record = run_one_observed(scans, plan, run, &mut |k| {
            observer.scans_done(run, k, scans.len())
        })?;
        observer.run_finished(done + 1, runs.len(), &record);
        out.push(record);
    }
    Ok(out)
}

/// Runs the mapper once with `run`'s particle count and seed, measures it and scores it
/// against the plan's reference. Only the mapping is timed; scoring comes after.
pub fn run_one(scans: &[Scan], plan: &SweepPlan, run: &RunSpec) -> Result<RunRecord, SweepError> {
    run_one_observed(scans, plan, run, &mut |_| {})
}

fn run_one_observed(
    scans: &[Scan],
    plan: &SweepPlan,
    run: &RunSpec,
    progress: &mut dyn FnMut(usize),
) -> Result<RunRecord, SweepError> {
    let cfg = plan.config_for(run);
    let mut notes = Vec::new();
    let reset = reset_peak_rss();
    let cpu0 = process_cpu_time_s();
    let t0 = Instant::now();
    let out = map_scans(scans, &cfg, plan.map_resolution_m, progress).map_err(|source| {
        SweepError::Slam {
            particles: run.particles,
            seed: run.seed,
            source,
        }
    })?;
    let wall_s = t0.elapsed().as_secs_f64();
    let cpu_s = match (cpu0, process_cpu_time_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => {
            notes.push("CPU time not measured: needs getrusage (Unix)".to_string());
            None
        }
    };
    let process_peak_bytes = match reset.and_then(|()| peak_rss_bytes()) {
        Ok(b) => Some(b),
        Err(why) => {
            notes.push(why);
            None
        }
    };

    let trajectory: Vec<(f64, Pose2)> = scans
        .iter()
        .zip(&out.poses)
        .map(|(s, p)| (s.timestamp_s, *p))
        .collect();
    let processed = out.processed.len() as u64;
    let trajectory_bytes = (run.particles as u64)
        .saturating_mul(processed)
        .saturating_mul(TRAJECTORY_NODE_BYTES)
        + (out.poses.len() * std::mem::size_of::<Pose2>()) as u64
        + processed * std::mem::size_of::<(usize, Pose2)>() as u64;

    let mut record = RunRecord {
        index: run.index,
        particles: run.particles,
        seed: run.seed,
        scans: scans.len(),
        processed_scans: out.stats.len(),
        resamplings: out.stats.iter().filter(|s| s.resampled).count(),
        wall_s,
        cpu_s,
        scans_per_s: finite(scans.len() as f64 / wall_s),
        process_peak_bytes,
        map_peak_bytes: out.peak_map_bytes(),
        trajectory_bytes,
        relations_used: None,
        relations_translation_mean_m: None,
        relations_translation_std_m: None,
        relations_rotation_mean_deg: None,
        relations_rotation_std_deg: None,
        ate_rmse_m: None,
        rpe_translation_rmse_m: None,
        rpe_rotation_rmse_deg: None,
        map_f1: None,
        map_f1_aligned: None,
        map_wall_distance_m: None,
        filter_only_relations_translation_mean_m: None,
        filter_only_ate_rmse_m: None,
        diverged: None,
        check_agreement: out.check.as_ref().map(|c| c.agreement),
        check_stretches: out.check.as_ref().map(|c| c.stretches.len()),
        notes,
    };
    // The filter alone, side by side with the whole pipeline.
    let odometry = |s: &[Scan]| s.iter().map(|s| s.odometry).collect::<Vec<_>>();
    let filter_only: Option<Vec<(f64, Pose2)>> = out.backend.as_ref().map(|_| {
        scans
            .iter()
            .zip(refinement_starts(&odometry(scans), &out.processed, &cfg.motion).by_scans)
            .map(|(s, p)| (s.timestamp_s, p))
            .collect()
    });
    let eval_err = |source| SweepError::Evaluation {
        particles: run.particles,
        seed: run.seed,
        source,
    };
    match &plan.reference {
        Reference::None => {}
        Reference::Relations(relations) => {
            let rep = evaluate_relations(&trajectory, relations, plan.time_tolerance_s);
            record.relations_used = Some(rep.used);
            if rep.used == 0 {
                record.notes.push(format!(
                    "none of the {} relations matched two scan timestamps within {} s: \
                     is the relations file for this log?",
                    rep.relations, plan.time_tolerance_s
                ));
            }
            record.relations_translation_mean_m = rep.translation_m.map(|m| m.mean);
            record.relations_translation_std_m = rep.translation_m.map(|m| m.std);
            record.relations_rotation_mean_deg = rep.rotation_deg.map(|m| m.mean);
            record.relations_rotation_std_deg = rep.rotation_deg.map(|m| m.std);
            if let Some(f) = &filter_only {
                let rep = evaluate_relations(f, relations, plan.time_tolerance_s);
                record.filter_only_relations_translation_mean_m = rep.translation_m.map(|m| m.mean);
            }
        }
        Reference::GroundTruth { truth, true_map } => {
            let a = ate(&trajectory, truth, plan.time_tolerance_s).map_err(eval_err)?;
            record.ate_rmse_m = finite(a.rmse_m);
            if let Some(f) = &filter_only {
                let a = ate(f, truth, plan.time_tolerance_s).map_err(eval_err)?;
                record.filter_only_ate_rmse_m = finite(a.rmse_m);
            }
            let r = rpe(&trajectory, truth, plan.rpe_delta_m, plan.time_tolerance_s)
                .map_err(eval_err)?;
            if r.pairs > 0 {
                record.rpe_translation_rmse_m = finite(r.translation_rmse_m);
                record.rpe_rotation_rmse_deg = finite(r.rotation_rmse_deg);
            }
            if let Some(true_map) = true_map {
                let estimate = out.map.to_image(0);
                if estimate.width == 0 || estimate.height == 0 {
                    record
                        .notes
                        .push("the final map is empty: map quality not scored".to_string());
                } else {
                    let q = evaluate_map(&estimate, true_map, MapQualityOptions::default())
                        .map_err(eval_err)?;
                    record.map_f1 = finite(q.f1);
                    record.map_wall_distance_m = q.estimate_to_truth_mean_m.and_then(finite);
                    let aligned = MapQualityOptions {
                        alignment: Some(a.alignment),
                        ..MapQualityOptions::default()
                    };
                    let q = evaluate_map(&estimate, true_map, aligned).map_err(eval_err)?;
                    record.map_f1_aligned = finite(q.f1);
                }
            }
        }
    }
    record.diverged = diverged(&record, plan);
    Ok(record)
}

/// Whether `record` exceeds a divergence threshold; `None` when no metric is available.
fn diverged(record: &RunRecord, plan: &SweepPlan) -> Option<bool> {
    let t = plan.divergence;
    let checks = [
        record
            .relations_translation_mean_m
            .map(|e| e > t.relations_translation_m),
        record.ate_rmse_m.map(|e| e > t.ate_rmse_m),
    ];
    checks.into_iter().flatten().reduce(|a, b| a || b)
}

/// `Some(v)` when `v` is finite (JSON has no NaN or infinity).
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::fake_records;

    #[test]
    fn divergence_uses_every_available_metric() {
        let plan = SweepPlan::new("x", vec![1], vec![0], Default::default(), Reference::None);
        let mut r = fake_records()[0].clone();
        r.relations_translation_mean_m = None;
        r.ate_rmse_m = None;
        assert_eq!(diverged(&r, &plan), None);
        r.ate_rmse_m = Some(0.5);
        assert_eq!(diverged(&r, &plan), Some(false));
        r.relations_translation_mean_m = Some(0.25);
        assert_eq!(diverged(&r, &plan), Some(true));
        r.relations_translation_mean_m = Some(0.1);
        r.ate_rmse_m = Some(1.5);
        assert_eq!(diverged(&r, &plan), Some(true));
    }

    #[test]
    fn data_peak_adds_maps_and_trajectories() {
        let mut r = fake_records()[0].clone();
        r.map_peak_bytes = 1000;
        r.trajectory_bytes = 24;
        assert_eq!(r.data_peak_bytes(), 1024);
        assert_eq!(TRAJECTORY_NODE_BYTES, 56);
    }
}
