//! Sweep exports behind one small trait: CSV (one row per run), JSON (the sweep, the summary
//! and one object per run; readable back for merging shards), a Markdown table (median and
//! min–max per particle count) and a PNG plot ([`super::PlotPng`]).
//!
//! Every exporter writes the runs in plan order (sorted by index), so the bytes depend only
//! on the set of runs: a merged sharded sweep exports exactly what the unsharded one does.

use super::run::RunRecord;
use super::summary::{ErrorMetric, Spread, Summary, SweepInfo};
use super::SweepError;
use crate::export::write_bytes_atomically;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Turns a sweep's records and summary into the bytes of one file.
pub trait Exporter {
    /// The file contents.
    fn export(&self, records: &[RunRecord], summary: &Summary) -> Result<Vec<u8>, SweepError>;
    /// File name extension, without the dot (`csv`, `json`, `md`, `png`).
    fn extension(&self) -> &str;
}

/// All exporters: CSV, JSON, Markdown and the PNG plot.
pub fn all_exporters() -> Vec<Box<dyn Exporter>> {
    vec![
        Box::new(CsvExporter),
        Box::new(JsonExporter),
        Box::new(MarkdownExporter),
        Box::new(super::PlotPng::default()),
    ]
}

/// Writes every export of [`all_exporters`] next to `prefix`: `<prefix>.csv`,
/// `<prefix>.json`, `<prefix>.md`, `<prefix>.png`, each atomically (a temporary file renamed
/// into place). All exports are produced before the first file is written, so a failing
/// exporter leaves no partial set. Returns the paths written.
pub fn write_exports(
    prefix: &Path,
    records: &[RunRecord],
    summary: &Summary,
) -> Result<Vec<PathBuf>, SweepError> {
    let mut files = Vec::new();
    for e in all_exporters() {
        let mut name = prefix.as_os_str().to_owned();
        name.push(".");
        name.push(e.extension());
        files.push((PathBuf::from(name), e.export(records, summary)?));
    }
    for (path, bytes) in &files {
        write_bytes_atomically(path, bytes)?;
    }
    Ok(files.into_iter().map(|(p, _)| p).collect())
}

pub(crate) fn sorted(records: &[RunRecord]) -> Vec<&RunRecord> {
    let mut v: Vec<&RunRecord> = records.iter().collect();
    v.sort_by_key(|r| r.index);
    v
}

/// One row per run; empty cells for values not measured. Floats are written in Rust's
/// shortest round-trip form, so the CSV reads back to the same numbers.
#[derive(Debug, Clone, Copy, Default)]
pub struct CsvExporter;

/// Header of the CSV export.
pub const CSV_HEADER: &str = "index,particles,seed,scans,processed_scans,resamplings,wall_s,\
cpu_s,scans_per_s,process_peak_bytes,map_peak_bytes,trajectory_bytes,data_peak_bytes,\
relations_used,relations_translation_mean_m,relations_translation_std_m,\
relations_rotation_mean_deg,relations_rotation_std_deg,ate_rmse_m,rpe_translation_rmse_m,\
rpe_rotation_rmse_deg,map_f1,map_wall_distance_m,diverged,check_agreement,check_stretches,\
filter_only_relations_translation_mean_m,filter_only_ate_rmse_m,map_f1_aligned";

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

impl Exporter for CsvExporter {
    fn export(&self, records: &[RunRecord], _summary: &Summary) -> Result<Vec<u8>, SweepError> {
        let mut out = String::from(CSV_HEADER);
        out.push('\n');
        for r in sorted(records) {
            let cells = [
                r.index.to_string(),
                r.particles.to_string(),
                r.seed.to_string(),
                r.scans.to_string(),
                r.processed_scans.to_string(),
                r.resamplings.to_string(),
                r.wall_s.to_string(),
                opt(r.cpu_s),
                opt(r.scans_per_s),
                opt(r.process_peak_bytes),
                r.map_peak_bytes.to_string(),
                r.trajectory_bytes.to_string(),
                r.data_peak_bytes().to_string(),
                opt(r.relations_used),
                opt(r.relations_translation_mean_m),
                opt(r.relations_translation_std_m),
                opt(r.relations_rotation_mean_deg),
                opt(r.relations_rotation_std_deg),
                opt(r.ate_rmse_m),
                opt(r.rpe_translation_rmse_m),
                opt(r.rpe_rotation_rmse_deg),
                opt(r.map_f1),
                opt(r.map_wall_distance_m),
                opt(r.diverged),
                opt(r.check_agreement),
                opt(r.check_stretches),
                opt(r.filter_only_relations_translation_mean_m),
                opt(r.filter_only_ate_rmse_m),
                opt(r.map_f1_aligned),
            ];
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        Ok(out.into_bytes())
    }

    fn extension(&self) -> &str {
        "csv"
    }
}

/// `{"sweep": {...}, "summary": {...}, "runs": [{...}, ...]}`, pretty-printed. Read back with
/// [`super::read_shard_json`].
#[derive(Debug, Clone, Copy, Default)]
pub struct JsonExporter;

#[derive(Serialize)]
struct JsonDoc<'a> {
    sweep: &'a SweepInfo,
    summary: JsonSummary<'a>,
    runs: Vec<&'a RunRecord>,
}

#[derive(Serialize)]
struct JsonSummary<'a> {
    metric: Option<ErrorMetric>,
    line: String,
    recommendation: &'a Option<super::Recommendation>,
    per_particle_count: &'a [super::ParticleSummary],
}

impl Exporter for JsonExporter {
    fn export(&self, records: &[RunRecord], summary: &Summary) -> Result<Vec<u8>, SweepError> {
        let doc = JsonDoc {
            sweep: &summary.sweep,
            summary: JsonSummary {
                metric: summary.metric,
                line: summary.line(),
                recommendation: &summary.recommendation,
                per_particle_count: &summary.rows,
            },
            runs: sorted(records),
        };
        let mut bytes = serde_json::to_vec_pretty(&doc).map_err(|e| SweepError::Export {
            format: "JSON",
            message: e.to_string(),
        })?;
        bytes.push(b'\n');
        Ok(bytes)
    }

    fn extension(&self) -> &str {
        "json"
    }
}

/// A table with one line per particle count: median and min–max over the seeds of the
/// error, time and memory, then the summary line. Columns without any value are left out.
#[derive(Debug, Clone, Copy, Default)]
pub struct MarkdownExporter;

const MIB: f64 = 1024.0 * 1024.0;

fn cell(s: Option<Spread>, scale: f64, digits: usize) -> String {
    match s {
        None => "n/a".to_string(),
        Some(s) if s.n == 1 || s.min == s.max => format!("{:.digits$}", s.median / scale),
        Some(s) => format!(
            "{:.digits$} ({:.digits$}–{:.digits$})",
            s.median / scale,
            s.min / scale,
            s.max / scale
        ),
    }
}

impl Exporter for MarkdownExporter {
    fn export(&self, _records: &[RunRecord], summary: &Summary) -> Result<Vec<u8>, SweepError> {
        type Column = (
            String,
            fn(&super::ParticleSummary) -> Option<Spread>,
            f64,
            usize,
        );
        let metric = summary
            .metric
            .map_or("error".to_string(), |m| m.label().to_string());
        let candidates: Vec<Column> = vec![
            (metric.clone(), |r| r.error, 1.0, 4),
            (
                format!("filter alone: {metric}"),
                |r| r.filter_only_error,
                1.0,
                4,
            ),
            ("rotation error (deg)".into(), |r| r.rotation_deg, 1.0, 2),
            ("map F1".into(), |r| r.map_f1, 1.0, 3),
            ("map F1 aligned".into(), |r| r.map_f1_aligned, 1.0, 3),
            ("wall time (s)".into(), |r| r.wall_s, 1.0, 2),
            ("CPU time (s)".into(), |r| r.cpu_s, 1.0, 2),
            ("scans/s".into(), |r| r.scans_per_s, 1.0, 0),
            ("data peak (MiB)".into(), |r| r.data_peak_bytes, MIB, 1),
            (
                "process peak (MiB)".into(),
                |r| r.process_peak_bytes,
                MIB,
                1,
            ),
            ("resamplings".into(), |r| r.resamplings, 1.0, 0),
            ("beams agreeing (%)".into(), |r| r.check_agreement, 0.01, 1),
            (
                "stretches disagreeing".into(),
                |r| r.check_stretches,
                1.0,
                0,
            ),
        ];
        let columns: Vec<&Column> = candidates
            .iter()
            .enumerate()
            .filter(|(i, c)| *i == 0 || summary.rows.iter().any(|r| (c.1)(r).is_some()))
            .map(|(_, c)| c)
            .collect();
        let mut out = String::new();
        let runs: usize = summary.rows.iter().map(|r| r.runs).sum();
        let _ = writeln!(
            out,
            "## Particle sweep: {} ({} runs, seeds per count: {})\n",
            summary.sweep.log_name,
            runs,
            summary.sweep.seeds.len()
        );
        out.push_str("| particles | runs | diverged |");
        for c in &columns {
            let _ = write!(out, " {} |", c.0);
        }
        out.push_str("\n|---:|---:|---:|");
        out.push_str(&"---:|".repeat(columns.len()));
        out.push('\n');
        for row in &summary.rows {
            let diverged = row.diverged.map_or("n/a".to_string(), |d| d.to_string());
            let _ = write!(out, "| {} | {} | {diverged} |", row.particles, row.runs);
            for c in &columns {
                let _ = write!(out, " {} |", cell((c.1)(row), c.2, c.3));
            }
            out.push('\n');
        }
        let _ = writeln!(
            out,
            "\nMedian over the seeds, min–max in parentheses.\n\n{}",
            summary.line()
        );
        Ok(out.into_bytes())
    }

    fn extension(&self) -> &str {
        "md"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::{fake_info, fake_records};

    fn export(e: &dyn Exporter) -> String {
        let records = fake_records();
        let summary = Summary::new(fake_info(), &records);
        String::from_utf8(e.export(&records, &summary).unwrap()).unwrap()
    }

    #[test]
    fn csv_of_fixed_rows_matches_snapshot() {
        assert_eq!(export(&CsvExporter), include_str!("snapshots/fake.csv"));
    }

    #[test]
    fn markdown_of_fixed_rows_matches_snapshot() {
        assert_eq!(export(&MarkdownExporter), include_str!("snapshots/fake.md"));
    }

    #[test]
    fn json_of_fixed_rows_matches_snapshot() {
        assert_eq!(export(&JsonExporter), include_str!("snapshots/fake.json"));
    }

    #[test]
    fn exports_do_not_depend_on_record_order() {
        let mut records = fake_records();
        records.reverse();
        let summary = Summary::new(fake_info(), &records);
        for e in [
            &CsvExporter as &dyn Exporter,
            &JsonExporter,
            &MarkdownExporter,
        ] {
            assert_eq!(
                String::from_utf8(e.export(&records, &summary).unwrap()).unwrap(),
                export(e),
                "{}",
                e.extension()
            );
        }
    }

    #[test]
    fn csv_has_one_line_per_run_and_header_columns_in_every_line() {
        let text = export(&CsvExporter);
        let columns = CSV_HEADER.split(',').count();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 7);
        for l in lines {
            assert_eq!(l.split(',').count(), columns, "{l}");
        }
    }

    #[test]
    fn write_exports_writes_all_four_files_next_to_the_prefix() {
        let dir = tempfile::tempdir().unwrap();
        let records = fake_records();
        let summary = Summary::new(fake_info(), &records);
        let paths = write_exports(&dir.path().join("sweep"), &records, &summary).unwrap();
        let names: Vec<String> = paths
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["sweep.csv", "sweep.json", "sweep.md", "sweep.png"]);
        let csv = std::fs::read_to_string(dir.path().join("sweep.csv")).unwrap();
        assert_eq!(csv, export(&CsvExporter));
        let err = write_exports(&dir.path().join("missing/sweep"), &records, &summary)
            .unwrap_err()
            .to_string();
        assert!(err.contains("does not exist"), "{err}");
    }

    #[test]
    fn extensions_name_the_formats() {
        let ext: Vec<String> = all_exporters()
            .iter()
            .map(|e| e.extension().to_string())
            .collect();
        assert_eq!(ext, ["csv", "json", "md", "png"]);
    }
}
