//! The relations metric of the Freiburg SLAM benchmark.
//!
//! Source: R. Kümmerle, B. Steder, C. Dornhege, M. Ruhnke, G. Grisetti, C. Stachniss,
//! A. Kleiner, "On measuring the accuracy of SLAM algorithms", Autonomous Robots 27(4),
//! 2009. A relations file lists, per line, `t1 t2 x y z roll pitch yaw`: the true relative
//! motion between the robot poses at times `t1` and `t2` (only `x`, `y`, `yaw` are used in
//! 2-D). The error of one relation is `e = r⁻¹ ⊕ (p(t1)⁻¹ ⊕ p(t2))`; the metric reports the
//! mean and standard deviation of `|e_xy|` (m) and `|e_theta|` (deg), and of their squares,
//! over all relations, as the benchmark's evaluation tool does.
//!
//! Standard deviations here are **population** deviations (divide by `n`), see [`MeanStd`].

use crate::geometry::{wrap_angle, Pose2};
use serde::Serialize;
use std::fmt;
use std::io::BufRead;
use thiserror::Error;

/// Default tolerance when matching a timestamp to a trajectory pose, seconds.
pub const DEFAULT_TIME_TOLERANCE_S: f64 = 1e-4;

/// Errors of the evaluation module.
#[derive(Debug, Error)]
pub enum EvalError {
    /// The relations file could not be read.
    #[error("reading relations file '{name}': {source}")]
    Io {
        /// File name as given by the caller.
        name: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A relations line is malformed.
    #[error(
        "relations file '{name}', line {line}: {problem} \
         (expected 't1 t2 x y z roll pitch yaw', 8 finite numbers)"
    )]
    BadRelation {
        /// File name as given by the caller.
        name: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// No estimated pose could be matched to a true pose by timestamp.
    #[error(
        "no estimated pose matches a true pose within {tolerance_s} s \
         ({estimate} estimated, {truth} true poses); check that both trajectories use the \
         same clock, or raise the tolerance"
    )]
    NoMatchedPoses {
        /// Number of estimated poses.
        estimate: usize,
        /// Number of true poses.
        truth: usize,
        /// Tolerance used, seconds.
        tolerance_s: f64,
    },
    /// The true path is too short for a single relative-pose pair.
    #[error(
        "no pose pair is {delta_m} m apart along the true path (matched path length \
         {path_length_m:.3} m); use a smaller delta"
    )]
    NoRpePairs {
        /// Requested separation, metres.
        delta_m: f64,
        /// Path length along the matched true poses, metres.
        path_length_m: f64,
    },
    /// An argument is out of range.
    #[error("invalid argument {name} = {value}: {expected}")]
    InvalidArgument {
        /// Argument name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// A map cannot be evaluated.
    #[error("{which} map: {problem}")]
    BadMap {
        /// `"estimated"` or `"true"`.
        which: &'static str,
        /// What is wrong and how to fix it.
        problem: String,
    },
}

/// One line of a relations file: the true motion from the robot pose at `t1_s` to the one at
/// `t2_s`, expressed in the frame of the first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Relation {
    /// Timestamp of the first pose, seconds.
    pub t1_s: f64,
    /// Timestamp of the second pose, seconds.
    pub t2_s: f64,
    /// True relative motion `p(t1)⁻¹ ⊕ p(t2)` (x, y in metres, yaw in radians).
    pub motion: Pose2,
}

/// Reads a relations file. Blank lines and lines starting with `#` are skipped; every other
/// line must hold exactly 8 finite numbers. `name` is used in error messages only.
pub fn read_relations(reader: impl BufRead, name: &str) -> Result<Vec<Relation>, EvalError> {
    let mut out = Vec::new();
    for (index, line) in reader.lines().enumerate() {
        let line = line.map_err(|source| EvalError::Io {
            name: name.to_string(),
            source,
        })?;
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let bad = |problem: String| EvalError::BadRelation {
            name: name.to_string(),
            line: index + 1,
            problem,
        };
        const FIELDS: [&str; 8] = ["t1", "t2", "x", "y", "z", "roll", "pitch", "yaw"];
        let mut values = [0.0; 8];
        let mut tokens = text.split_whitespace();
        for (slot, field) in values.iter_mut().zip(FIELDS) {
            let token = tokens
                .next()
                .ok_or_else(|| bad(format!("missing field '{field}'")))?;
            let value: f64 = token
                .parse()
                .map_err(|_| bad(format!("field '{field}' = '{token}' is not a number")))?;
            if !value.is_finite() {
                return Err(bad(format!("field '{field}' = '{token}' is not finite")));
            }
            *slot = value;
        }
        if let Some(extra) = tokens.next() {
            return Err(bad(format!("unexpected 9th field '{extra}'")));
        }
        out.push(Relation {
            t1_s: values[0],
            t2_s: values[1],
            motion: Pose2::new(values[2], values[3], values[7]),
        });
    }
    Ok(out)
}

/// Mean and standard deviation of a sample. The deviation is the **population** one,
/// `sqrt(sum (x - mean)² / n)`: the relations are the whole set being scored, not a sample
/// of a larger one (for the benchmark's thousands of relations the two forms agree to
/// 4 digits).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Mean and population deviation of `values`; `None` when empty.
    pub fn of(values: &[f64]) -> Option<MeanStd> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        Some(MeanStd {
            mean,
            std: var.sqrt(),
        })
    }
}

/// Result of [`evaluate_relations`]. The statistics are `None` when no relation was used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelationsReport {
    /// Number of relations given.
    pub relations: usize,
    /// Relations whose two timestamps both matched a trajectory pose.
    pub used: usize,
    /// Relations with at least one unmatched timestamp (`relations - used`).
    pub unmatched: usize,
    /// `|e_xy|`, metres.
    pub translation_m: Option<MeanStd>,
    /// `|e_theta|`, degrees.
    pub rotation_deg: Option<MeanStd>,
    /// `|e_xy|²`, square metres.
    pub translation_sq_m2: Option<MeanStd>,
    /// `|e_theta|²`, square degrees.
    pub rotation_sq_deg2: Option<MeanStd>,
}

impl fmt::Display for RelationsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "relations: {} ({} used, {} unmatched)",
            self.relations, self.used, self.unmatched
        )?;
        let rows = [
            ("translation", self.translation_m, "m", 4),
            ("rotation", self.rotation_deg, "deg", 3),
            ("translation²", self.translation_sq_m2, "m²", 5),
            ("rotation²", self.rotation_sq_deg2, "deg²", 3),
        ];
        for (label, stats, unit, digits) in rows {
            match stats {
                Some(s) => writeln!(
                    f,
                    "{label:<13} {:.digits$} ± {:.digits$} {unit}",
                    s.mean, s.std
                )?,
                None => writeln!(f, "{label:<13} n/a")?,
            }
        }
        Ok(())
    }
}

/// Scores a trajectory against relations. Each timestamp is matched to the pose with the
/// nearest timestamp within `tolerance_s`; when several poses share that timestamp the first
/// in trajectory order is taken, and of two equally near timestamps the earlier. A relation
/// with an unmatched timestamp is counted in `unmatched` and left out of the statistics. The
/// trajectory need not be sorted by time.
pub fn evaluate_relations(
    trajectory: &[(f64, Pose2)],
    relations: &[Relation],
    tolerance_s: f64,
) -> RelationsReport {
    let index = TimeIndex::new(trajectory.iter().map(|(t, _)| *t));
    let mut trans = Vec::with_capacity(relations.len());
    let mut rot = Vec::with_capacity(relations.len());
    for rel in relations {
        let (Some(i1), Some(i2)) = (
            index.find(rel.t1_s, tolerance_s),
            index.find(rel.t2_s, tolerance_s),
        ) else {
            continue;
        };
        let estimated = trajectory[i1].1.between(trajectory[i2].1);
        let e = rel.motion.between(estimated);
        trans.push(e.translation_norm());
        rot.push(wrap_angle(e.theta).abs().to_degrees());
    }
    let sq = |v: &[f64]| v.iter().map(|x| x * x).collect::<Vec<f64>>();
    RelationsReport {
        relations: relations.len(),
        used: trans.len(),
        unmatched: relations.len() - trans.len(),
        translation_m: MeanStd::of(&trans),
        rotation_deg: MeanStd::of(&rot),
        translation_sq_m2: MeanStd::of(&sq(&trans)),
        rotation_sq_deg2: MeanStd::of(&sq(&rot)),
    }
}

/// Lookup of poses by timestamp over an unsorted sequence of timestamps.
///
/// Holds the indices of the finite timestamps sorted by time (stable, so equal timestamps
/// keep trajectory order). [`TimeIndex::find`] returns the index of the timestamp nearest to
/// the query if it is within the tolerance; when several poses share that timestamp, the
/// **first in trajectory order** wins; when two different timestamps are equally near, the
/// earlier one wins. Non-finite timestamps are never matched.
pub(crate) struct TimeIndex {
    /// `(timestamp, index)` sorted by timestamp, then index.
    sorted: Vec<(f64, usize)>,
}

impl TimeIndex {
    pub(crate) fn new(timestamps: impl Iterator<Item = f64>) -> Self {
        let mut sorted: Vec<(f64, usize)> = timestamps
            .enumerate()
            .filter(|(_, t)| t.is_finite())
            .map(|(i, t)| (t, i))
            .collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        TimeIndex { sorted }
    }

    /// Index (in the original order) of the pose nearest to `t_s` within `tolerance_s`.
    pub(crate) fn find(&self, t_s: f64, tolerance_s: f64) -> Option<usize> {
        if !t_s.is_finite() {
            return None;
        }
        let s = &self.sorted;
        let above = s.partition_point(|&(t, _)| t < t_s);
        // First entry of the run of equal timestamps just below the query.
        let below = above.checked_sub(1).map(|last| {
            let t_below = s[last].0;
            s.partition_point(|&(t, _)| t < t_below)
        });
        let candidates = [below, (above < s.len()).then_some(above)];
        let mut best: Option<(f64, usize)> = None;
        for k in candidates.into_iter().flatten() {
            let (t, i) = s[k];
            let diff = (t - t_s).abs();
            if diff <= tolerance_s && best.is_none_or(|(d, _)| diff < d) {
                best = Some((diff, i));
            }
        }
        best.map(|(_, i)| i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn parse(text: &str) -> Result<Vec<Relation>, EvalError> {
        read_relations(Cursor::new(text), "test.relations")
    }

    /// A wiggly true trajectory at times 0, 1, 2, ... and relations between consecutive and
    /// some distant poses.
    fn truth() -> (Vec<(f64, Pose2)>, Vec<Relation>) {
        let poses: Vec<(f64, Pose2)> = (0..20)
            .map(|i| {
                let a = i as f64 * 0.4;
                (i as f64, Pose2::new(3.0 * a.cos(), 2.0 * a.sin(), a + 0.3))
            })
            .collect();
        let mut rels = Vec::new();
        for i in 0..19 {
            rels.push(Relation {
                t1_s: poses[i].0,
                t2_s: poses[i + 1].0,
                motion: poses[i].1.between(poses[i + 1].1),
            });
        }
        (poses, rels)
    }

    #[test]
    fn relations_file_is_parsed_with_comments_and_blank_lines() {
        let rels = parse("# header\n\n1.5 2.5 0.1 -0.2 0 0 0 0.3\n  \n3 4 1 2 0 0 0 -3.0\n")
            .expect("valid file");
        assert_eq!(rels.len(), 2);
        assert_eq!(rels[0].t1_s, 1.5);
        assert_eq!(rels[0].motion, Pose2::new(0.1, -0.2, 0.3));
        assert_eq!(rels[1].t2_s, 4.0);
    }

    #[test]
    fn malformed_relation_is_rejected_with_file_line_and_field() {
        let err = parse("1 2 0 0 0 0 0 0\n1 2 0 x 0 0 0 0\n").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("test.relations") && msg.contains("line 2"),
            "{msg}"
        );
        assert!(msg.contains("'y'") && msg.contains("'x'"), "{msg}");
        let msg = parse("\n1 2 0 0 0 0 0\n").unwrap_err().to_string();
        assert!(msg.contains("line 2") && msg.contains("'yaw'"), "{msg}");
        let msg = parse("1 2 0 0 0 0 0 0 9\n").unwrap_err().to_string();
        assert!(msg.contains("9th"), "{msg}");
        let msg = parse("1 nan 0 0 0 0 0 0\n").unwrap_err().to_string();
        assert!(msg.contains("not finite"), "{msg}");
    }

    #[test]
    fn trajectory_identical_to_truth_scores_zero() {
        let (poses, rels) = truth();
        let r = evaluate_relations(&poses, &rels, DEFAULT_TIME_TOLERANCE_S);
        assert_eq!((r.relations, r.used, r.unmatched), (19, 19, 0));
        let t = r.translation_m.expect("used");
        let a = r.rotation_deg.expect("used");
        assert!(t.mean < 1e-12 && t.std < 1e-12 && a.mean < 1e-9 && a.std < 1e-9);
    }

    #[test]
    fn constant_extra_motion_per_relation_is_reported_exactly() {
        let (poses, rels) = truth();
        let extra = Pose2::new(0.1, 0.0, 2f64.to_radians());
        // Rebuild the trajectory so that every consecutive step is the true one plus `extra`.
        let mut est = vec![poses[0]];
        for (i, rel) in rels.iter().enumerate() {
            let next = est[i].1.compose(rel.motion).compose(extra);
            est.push((poses[i + 1].0, next));
        }
        let r = evaluate_relations(&est, &rels, DEFAULT_TIME_TOLERANCE_S);
        let t = r.translation_m.expect("used");
        let a = r.rotation_deg.expect("used");
        assert!((t.mean - 0.1).abs() < 1e-9 && t.std < 1e-9, "{t:?}");
        assert!((a.mean - 2.0).abs() < 1e-9 && a.std < 1e-9, "{a:?}");
        let a2 = r.rotation_sq_deg2.expect("used");
        assert!((a2.mean - 4.0).abs() < 1e-8 && a2.std < 1e-8);
        let t2 = r.translation_sq_m2.expect("used");
        assert!((t2.mean - 0.01).abs() < 1e-10);
    }

    #[test]
    fn unmatched_timestamps_are_counted_and_left_out() {
        let (poses, mut rels) = truth();
        rels.push(Relation {
            t1_s: 3.0,
            t2_s: 100.0,
            motion: Pose2::new(5.0, 5.0, 1.0),
        });
        rels.push(Relation {
            t1_s: 3.0 + 2e-4,
            t2_s: 4.0,
            motion: Pose2::new(5.0, 5.0, 1.0),
        });
        let r = evaluate_relations(&poses, &rels, DEFAULT_TIME_TOLERANCE_S);
        assert_eq!((r.relations, r.used, r.unmatched), (21, 19, 2));
        assert!(r.translation_m.expect("used").mean < 1e-12);
        let none = evaluate_relations(&[], &rels, DEFAULT_TIME_TOLERANCE_S);
        assert_eq!(none.unmatched, 21);
        assert!(none.translation_m.is_none());
        assert!(none.to_string().contains("n/a"));
    }

    #[test]
    fn unsorted_trajectory_timestamps_are_matched() {
        let (poses, rels) = truth();
        let mut shuffled = poses.clone();
        shuffled.reverse();
        shuffled.swap(3, 11);
        // Timestamps within tolerance but not exact.
        for (t, _) in shuffled.iter_mut() {
            *t += 5e-5;
        }
        let r = evaluate_relations(&shuffled, &rels, DEFAULT_TIME_TOLERANCE_S);
        assert_eq!(r.used, 19);
        assert!(r.translation_m.expect("used").mean < 1e-12);
    }

    #[test]
    fn shared_timestamp_takes_first_pose_in_trajectory_order() {
        let ts = [5.0, 1.0, 3.0, 1.0, 3.0, 2.0];
        let index = TimeIndex::new(ts.into_iter());
        assert_eq!(index.find(1.0, 1e-4), Some(1));
        assert_eq!(index.find(3.0 + 5e-5, 1e-4), Some(2));
        assert_eq!(index.find(3.0 - 5e-5, 1e-4), Some(2));
        assert_eq!(index.find(2.5, 0.6), Some(5)); // 2.0 and 3.0 equally near: earlier wins
        assert_eq!(index.find(4.0, 0.5), None);
        assert_eq!(index.find(f64::NAN, 1.0), None);
        assert_eq!(index.find(0.0, 1.0), Some(1));
    }
}
