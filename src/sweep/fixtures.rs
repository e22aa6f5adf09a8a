//! Fixed fake records for the tests of the summary, the exporters and the merge.

use super::run::RunRecord;
use super::summary::SweepInfo;

/// The sweep of [`fake_records`]: 3 particle counts × 2 seeds on `intel.clf`.
pub(crate) fn fake_info() -> SweepInfo {
    SweepInfo {
        log_name: "intel.clf".to_string(),
        particle_counts: vec![1, 5, 30],
        seeds: vec![0, 1],
        shard: None,
    }
}

/// Six runs in plan order, with relations errors: 1 particle (one run diverged), 5 and 30
/// particles close together; one run without CPU time or process peak, with a note.
pub(crate) fn fake_records() -> Vec<RunRecord> {
    // (particles, seed, wall_s, cpu_s, trans, trans_std, rot, rot_std, resamplings, map MB)
    type Row = (usize, u64, f64, Option<f64>, f64, f64, f64, f64, usize, u64);
    let rows: [Row; 6] = [
        (1, 0, 2.75, Some(2.9), 5.44, 7.97, 40.7, 57.7, 0, 12),
        (1, 1, 2.85, Some(3.0), 0.09, 0.12, 2.5, 2.1, 0, 12),
        (5, 0, 11.2, Some(21.5), 0.052, 0.06, 2.2, 2.35, 17, 40),
        (5, 1, 11.8, None, 0.053, 0.061, 2.25, 2.3, 19, 42),
        (30, 0, 64.0, Some(126.25), 0.048, 0.042, 1.96, 1.71, 95, 180),
        (30, 1, 66.5, Some(131.0), 0.05, 0.043, 1.97, 1.72, 101, 185),
    ];
    rows.iter()
        .enumerate()
        .map(
            |(index, &(particles, seed, wall_s, cpu_s, t, ts, r, rs, resamplings, mb))| {
                let measured = cpu_s.is_some();
                RunRecord {
                    index,
                    particles,
                    seed,
                    scans: 13631,
                    processed_scans: 1200 + index,
                    resamplings,
                    wall_s,
                    cpu_s,
                    scans_per_s: Some(13631.0 / wall_s),
                    process_peak_bytes: measured.then_some(200_000_000 + mb * 1_500_000),
                    map_peak_bytes: mb * 1_000_000,
                    trajectory_bytes: particles as u64 * 1200 * 56,
                    relations_used: Some(1400),
                    relations_translation_mean_m: Some(t),
                    relations_translation_std_m: Some(ts),
                    relations_rotation_mean_deg: Some(r),
                    relations_rotation_std_deg: Some(rs),
                    ate_rmse_m: None,
                    rpe_translation_rmse_m: None,
                    rpe_rotation_rmse_deg: None,
                    map_f1: None,
                    map_f1_aligned: None,
                    map_wall_distance_m: None,
                    filter_only_relations_translation_mean_m: None,
                    filter_only_ate_rmse_m: None,
                    diverged: Some(t > 0.2),
                    check_agreement: Some(0.97 - t / 10.0),
                    check_stretches: Some(usize::from(t > 0.2)),
                    notes: if measured {
                        Vec::new()
                    } else {
                        vec!["CPU time not measured: needs getrusage (Unix)".to_string()]
                    },
                }
            },
        )
        .collect()
}

/// Asserts that the CSV, JSON and Markdown exports of two record sets are the same bytes.
pub(crate) fn assert_same_exports(
    a: &[super::RunRecord],
    a_summary: &super::Summary,
    b: &[super::RunRecord],
    b_summary: &super::Summary,
) {
    use super::{CsvExporter, Exporter, JsonExporter, MarkdownExporter};
    for e in [
        &CsvExporter as &dyn Exporter,
        &JsonExporter,
        &MarkdownExporter,
    ] {
        assert_eq!(
            e.export(a, a_summary).unwrap(),
            e.export(b, b_summary).unwrap(),
            "{}",
            e.extension()
        );
    }
}
