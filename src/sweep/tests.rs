//! End-to-end: a real (tiny) sweep on a simulated log, sharded and merged.

use super::*;
use crate::filter::MapperConfig;
use crate::log::Scan;
use crate::sim::{office_route, office_world, simulate, Route, SimConfig};

const SCANS: usize = 300;

fn simulated_plan() -> (Vec<Scan>, SweepPlan) {
    let world = office_world();
    let route = Route::new(office_route()).unwrap();
    let mut out = simulate(&world, &route, &SimConfig::default()).unwrap();
    out.scans.truncate(SCANS);
    out.truth.truncate(SCANS);
    let plan = SweepPlan::new(
        "office-sim",
        vec![1, 2],
        vec![3],
        MapperConfig::default(),
        Reference::GroundTruth {
            truth: out.truth,
            true_map: Some(world),
        },
    );
    (out.scans, plan)
}

/// The record without what depends on the machine and the moment: times, process memory and
/// notes about their measurement.
fn without_timing(mut r: RunRecord) -> RunRecord {
    r.wall_s = 0.0;
    r.cpu_s = None;
    r.scans_per_s = None;
    r.process_peak_bytes = None;
    r.notes.clear();
    r
}

#[test]
fn sharded_simulated_sweep_merges_to_the_unsharded_results() {
    let (scans, plan) = simulated_plan();
    let all = plan.runs();
    let mut seen = Vec::new();
    let mut observer = |done: usize, total: usize, r: &RunRecord| seen.push((done, total, r.index));
    let whole = run_sweep(&scans, &plan, &all, &mut observer).unwrap();
    assert_eq!(seen, vec![(1, 2, 0), (2, 2, 1)]);

    let mut files = Vec::new();
    for k in [2, 1] {
        let shard = Shard::new(k, 2).unwrap();
        let runs = run_sweep(
            &scans,
            &plan,
            &shard.select(&all),
            &mut |_, _, _: &RunRecord| {},
        )
        .unwrap();
        let summary = Summary::new(SweepInfo::of(&plan, Some(shard)), &runs);
        let json = JsonExporter.export(&runs, &summary).unwrap();
        files.push(read_shard_json(json.as_slice(), "shard.json").unwrap());
    }
    let (info, merged) = merge_shard_files(files, true).unwrap();
    assert_eq!(info, SweepInfo::of(&plan, None));

    let whole: Vec<RunRecord> = whole.into_iter().map(without_timing).collect();
    let merged: Vec<RunRecord> = merged.into_iter().map(without_timing).collect();
    assert_eq!(merged, whole);
    let s_whole = Summary::new(SweepInfo::of(&plan, None), &whole);
    let s_merged = Summary::new(info, &merged);
    super::fixtures::assert_same_exports(&merged, &s_merged, &whole, &s_whole);

    // The runs were really measured and scored.
    for r in &whole {
        assert_eq!(r.scans, SCANS);
        assert!(r.processed_scans > 10 && r.processed_scans < SCANS, "{r:?}");
        assert!(r.map_peak_bytes > 0 && r.trajectory_bytes > 0);
        let ate = r.ate_rmse_m.unwrap();
        assert!(ate.is_finite() && ate < 1.0, "ATE {ate} m");
        assert!(r.rpe_translation_rmse_m.is_some());
        let f1 = r.map_f1.unwrap();
        assert!(f1 > 0.5 && f1 <= 1.0, "F1 {f1}");
        // Aligned by the run's own ATE fit, the map scores within a few hundredths of
        // the frames as they are on a small world (not identical: the fit moves it).
        let aligned = r.map_f1_aligned.unwrap();
        assert!(
            aligned > 0.5 && aligned <= 1.0 && (aligned - f1).abs() < 0.1,
            "{aligned} against {f1}"
        );
        assert!(r.map_wall_distance_m.unwrap() < 0.5);
        assert_eq!(r.diverged, Some(false));
        assert!(r.relations_used.is_none());
        // The map check's figures are columns of the sweep.
        let agreement = r.check_agreement.unwrap();
        assert!(agreement > 0.5 && agreement <= 1.0, "agreement {agreement}");
        assert!(r.check_stretches.is_some());
    }
    assert_eq!(whole[0].resamplings, 0, "one particle never resamples");
    assert_eq!(s_whole.metric, Some(ErrorMetric::AteRmse));
    assert!(s_whole.recommendation.is_some());
}

#[test]
fn one_run_measures_time_and_process_memory() {
    let (scans, plan) = simulated_plan();
    let scans = &scans[..100];
    let plan = SweepPlan {
        reference: Reference::None,
        ..plan
    };
    let r = run_one(scans, &plan, &plan.runs()[0]).unwrap();
    assert!(r.wall_s > 0.0);
    assert!(r.scans_per_s.unwrap() > 0.0);
    assert_eq!(r.diverged, None);
    #[cfg(unix)]
    assert!(r.cpu_s.unwrap() > 0.0);
    #[cfg(target_os = "linux")]
    assert!(r.process_peak_bytes.unwrap() > 1 << 20, "{r:?}");
}

#[test]
fn invalid_plan_is_rejected_before_any_run() {
    let (scans, mut plan) = simulated_plan();
    plan.particle_counts = vec![2, 2];
    let runs = plan.runs();
    let err = run_sweep(&scans, &plan, &runs, &mut |_, _, _: &RunRecord| {}).unwrap_err();
    assert!(err.to_string().contains("2 is listed twice"), "{err}");
}
