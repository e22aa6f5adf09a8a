//! A map that says when it is wrong: every scan checked against the final map.
//!
//! After a run, each scan is laid at its final pose onto the final map (rendered from all
//! scans, so it is the scans' consensus) and each beam is asked two questions
//! ([`agreement`]): does it end on or next to a wall the map holds, and does its ray pass
//! through none? Where the trajectory folds (a place visited twice and put in two places),
//! the later visit's beams end where the map holds free space and see through the walls of
//! the earlier one. Per scan, the shares are written aligned with the trajectory; runs of
//! consecutive scans whose agreement drops well below the run's own typical level, judged
//! with robust statistics over the run and no constant tuned to one log, are reported as
//! stretches that disagree ([`stretches`]).
//!
//! The check costs one ray cast per beam over the final map, in parallel over the scans:
//! about as much as rendering the map (`stats.json` times it as `check_s`).

pub mod agreement;
pub mod stretches;

use crate::geometry::Pose2;
use crate::grid::TiledGrid;
use crate::log::Scan;
use crate::matching::PreparedScan;
use agreement::{scan_agreement, BeamCounts, Tolerance};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
pub use stretches::{Baseline, Stretch};

/// How the check judges agreement. `Default` gives the documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckConfig {
    /// Whether to run the check at all.
    pub enabled: bool,
    /// A beam's endpoint agrees when an occupied cell lies within this distance
    /// (Chebyshev, rounded to cells, at least one cell), metres.
    pub endpoint_tolerance_m: f64,
    /// A beam's ray is checked for walls up to this distance before its endpoint, metres.
    pub see_through_margin_m: f64,
    /// A cell a ray passes counts as a wall when its occupancy probability is above this.
    pub wall_probability: f64,
    /// Scans in the running median that smooths each scan's agreement.
    pub window_scans: usize,
    /// A scan is low when its smoothed agreement is below `1 - relative_drop` times the
    /// run's median (0.5: fewer than half as many beams agree as typically do).
    pub relative_drop: f64,
    /// A stretch needs at least this many low scans.
    pub min_scans: usize,
    /// Low scans separated by at most this many other scans belong to one stretch.
    pub merge_gap_scans: usize,
}

impl Default for CheckConfig {
    fn default() -> Self {
        CheckConfig {
            enabled: true,
            endpoint_tolerance_m: 0.1,
            see_through_margin_m: 0.3,
            wall_probability: 0.95,
            window_scans: 9,
            relative_drop: 0.5,
            min_scans: 5,
            merge_gap_scans: 10,
        }
    }
}

impl CheckConfig {
    /// Checks every value; the error names the config key (under `check.`).
    pub fn validate(&self) -> Result<(), String> {
        for (key, t) in [
            ("endpoint_tolerance_m", self.endpoint_tolerance_m),
            ("see_through_margin_m", self.see_through_margin_m),
        ] {
            if !(t.is_finite() && (0.0..=10.0).contains(&t)) {
                return Err(format!("{key} is {t}, must lie in [0, 10] metres"));
            }
        }
        let p = self.wall_probability;
        if !(p.is_finite() && p > 0.5 && p < 1.0) {
            return Err(format!("wall_probability is {p}, must lie in (0.5, 1)"));
        }
        if self.window_scans == 0 || self.window_scans > 1001 {
            return Err(format!(
                "window_scans is {}, must lie in [1, 1001]",
                self.window_scans
            ));
        }
        let d = self.relative_drop;
        if !(d.is_finite() && d > 0.0 && d < 1.0) {
            return Err(format!("relative_drop is {d}, must lie in (0, 1)"));
        }
        if self.min_scans == 0 {
            return Err("min_scans is 0, must be at least 1".to_string());
        }
        Ok(())
    }
}

/// The check of one scan, aligned with the trajectory's rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanCheck {
    /// The scan's timestamp, seconds (as in the trajectory).
    pub timestamp_s: f64,
    /// Beams counted.
    pub beams: u64,
    /// Share of the hit beams whose endpoint lies on or next to an occupied cell.
    pub endpoint_agreement: f64,
    /// Share of the beams whose ray passes through an occupied cell.
    pub see_through: f64,
    /// Share of the beams that agree on both counts.
    pub agreement: f64,
}

/// What the check found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    /// Beams counted over all scans.
    pub beams: u64,
    /// Share of all beams that agree with the map.
    pub agreement: f64,
    /// Share of all hit beams whose endpoint lies on or next to an occupied cell.
    pub endpoint_agreement: f64,
    /// Share of all beams that see through an occupied cell.
    pub see_through: f64,
    /// The run's typical (smoothed) agreement and the threshold below it.
    pub baseline: Baseline,
    /// Timestamp of the first scan, seconds (stretch times are printed relative to it).
    pub log_start_s: f64,
    /// The stretches that disagree, in scan order.
    pub stretches: Vec<Stretch>,
    /// One entry per scan, in trajectory order.
    pub scans: Vec<ScanCheck>,
}

/// Errors of the check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    /// Different numbers of scans and poses.
    #[error("map check: {scans} scans but {poses} poses; give one pose per scan")]
    CountMismatch {
        /// Number of scans.
        scans: usize,
        /// Number of poses.
        poses: usize,
    },
    /// Nothing to check.
    #[error("map check: no scans to check")]
    NoScans,
}

/// Checks every scan at its pose against `map` (the final map of those poses).
/// `max_usable_range_m` is the range the map was rendered with.
pub fn check_map(
    scans: &[Scan],
    poses: &[Pose2],
    map: &TiledGrid,
    max_usable_range_m: f64,
    cfg: &CheckConfig,
) -> Result<CheckReport, CheckError> {
    if scans.len() != poses.len() {
        return Err(CheckError::CountMismatch {
            scans: scans.len(),
            poses: poses.len(),
        });
    }
    let mut checker = ScanChecker::new(map, max_usable_range_m, cfg);
    checker.add(scans, poses);
    let timestamps: Vec<f64> = scans.iter().map(|s| s.timestamp_s).collect();
    checker.finish(&timestamps, poses, cfg)
}

/// [`check_map`] for scans that are not all in memory at once: add them run by run, in
/// log order, then finish with every scan's timestamp and pose.
pub struct ScanChecker<'a> {
    map: &'a TiledGrid,
    max_usable_range_m: f64,
    tolerance: Tolerance,
    counts: Vec<BeamCounts>,
}

impl<'a> ScanChecker<'a> {
    /// A check against `map`, rendered with `max_usable_range_m`.
    pub fn new(map: &'a TiledGrid, max_usable_range_m: f64, cfg: &CheckConfig) -> Self {
        ScanChecker {
            map,
            max_usable_range_m,
            tolerance: Tolerance::new(cfg, map.geometry().resolution_m()),
            counts: Vec::new(),
        }
    }

    /// Checks the next `scans` at their `poses` (in parallel; as many of each).
    pub fn add(&mut self, scans: &[Scan], poses: &[Pose2]) {
        let (map, range, tolerance) = (self.map, self.max_usable_range_m, &self.tolerance);
        let counts: Vec<BeamCounts> = scans
            .par_iter()
            .zip(poses.par_iter())
            .map_init(Vec::new, |beams, (scan, &pose)| {
                let prepared = PreparedScan::new(scan, range, 0);
                scan_agreement(map, &prepared, pose, tolerance, beams)
            })
            .collect();
        self.counts.extend(counts);
    }

    /// The report over all scans added, given each one's timestamp and pose.
    pub fn finish(
        self,
        timestamps: &[f64],
        poses: &[Pose2],
        cfg: &CheckConfig,
    ) -> Result<CheckReport, CheckError> {
        let counts = self.counts;
        if counts.len() != poses.len() || timestamps.len() != poses.len() {
            return Err(CheckError::CountMismatch {
                scans: counts.len(),
                poses: poses.len(),
            });
        }
        if counts.is_empty() {
            return Err(CheckError::NoScans);
        }
        let (baseline, _, stretches) = stretches::find_stretches(&counts, timestamps, poses, cfg);
        let total = counts.iter().fold(BeamCounts::default(), |s, &c| s + c);
        Ok(CheckReport {
            beams: total.beams,
            agreement: total.agreement(),
            endpoint_agreement: total.endpoint_share(),
            see_through: total.through_share(),
            baseline,
            log_start_s: timestamps[0],
            stretches,
            scans: counts
                .iter()
                .zip(timestamps)
                .map(|(c, &timestamp_s)| ScanCheck {
                    timestamp_s,
                    beams: c.beams,
                    endpoint_agreement: c.endpoint_share(),
                    see_through: c.through_share(),
                    agreement: c.agreement(),
                })
                .collect(),
        })
    }
}

/// Stretches listed by name in the summary line; the rest are counted.
const LISTED_STRETCHES: usize = 4;

impl CheckReport {
    /// The scan index ranges of the stretches (inclusive ends made exclusive).
    pub fn stretch_ranges(&self) -> Vec<std::ops::Range<usize>> {
        self.stretches
            .iter()
            .map(|s| s.first_scan..s.last_scan + 1)
            .collect()
    }
}

impl std::fmt::Display for CheckReport {
    /// One line: `map check: 98.7 % of beams agree; 2 stretches disagree (t 2229–2259 s
    /// near (-17, 16) m; ...)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "map check: {:.1} % of beams agree; ",
            100.0 * self.agreement
        )?;
        match self.stretches.len() {
            0 => return write!(f, "no stretch disagrees"),
            1 => write!(f, "1 stretch disagrees (")?,
            n => write!(f, "{n} stretches disagree (")?,
        }
        for (i, s) in self.stretches.iter().take(LISTED_STRETCHES).enumerate() {
            if i > 0 {
                write!(f, "; ")?;
            }
            write!(
                f,
                "t {:.0}–{:.0} s near ({:.0}, {:.0}) m",
                s.start_s - self.log_start_s,
                s.end_s - self.log_start_s,
                s.worst_x_m,
                s.worst_y_m
            )?;
        }
        if self.stretches.len() > LISTED_STRETCHES {
            write!(f, "; {} more", self.stretches.len() - LISTED_STRETCHES)?;
        }
        write!(f, ")")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_check_values_are_rejected_by_their_key() {
        assert!(CheckConfig::default().validate().is_ok());
        let bad = [
            (
                CheckConfig {
                    relative_drop: 1.0,
                    ..Default::default()
                },
                "relative_drop",
            ),
            (
                CheckConfig {
                    wall_probability: 0.4,
                    ..Default::default()
                },
                "wall_probability",
            ),
            (
                CheckConfig {
                    see_through_margin_m: f64::NAN,
                    ..Default::default()
                },
                "see_through_margin_m",
            ),
            (
                CheckConfig {
                    window_scans: 0,
                    ..Default::default()
                },
                "window_scans",
            ),
        ];
        for (cfg, key) in bad {
            assert!(cfg.validate().unwrap_err().starts_with(key), "{key}");
        }
        let mapper = crate::filter::MapperConfig {
            check: CheckConfig {
                min_scans: 0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(mapper
            .validate()
            .unwrap_err()
            .0
            .starts_with("check.min_scans"));
    }

    #[test]
    fn the_summary_line_names_each_stretch_by_time_and_place() {
        let stretch = |first_scan, start_s: f64| Stretch {
            first_scan,
            last_scan: first_scan + 30,
            start_s,
            end_s: start_s + 30.0,
            agreement: 0.3,
            worst_x_m: -17.2,
            worst_y_m: 16.4,
        };
        let mut report = CheckReport {
            beams: 1000,
            agreement: 0.987,
            endpoint_agreement: 0.99,
            see_through: 0.01,
            baseline: Baseline {
                level: 0.98,
                spread: 0.01,
                threshold: 0.49,
            },
            log_start_s: 1000.0,
            stretches: vec![],
            scans: vec![],
        };
        assert_eq!(
            report.to_string(),
            "map check: 98.7 % of beams agree; no stretch disagrees"
        );
        report.stretches = vec![stretch(10, 3229.0), stretch(90, 3300.0)];
        assert_eq!(
            report.to_string(),
            "map check: 98.7 % of beams agree; 2 stretches disagree (t 2229–2259 s near \
             (-17, 16) m; t 2300–2330 s near (-17, 16) m)"
        );
        assert_eq!(report.stretch_ranges(), vec![10..41, 90..121]);
    }
}
