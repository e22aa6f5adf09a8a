//! Trajectory errors against ground truth: absolute trajectory error (ATE) and relative pose
//! error (RPE).
//!
//! Sources: J. Sturm, N. Engelhard, F. Endres, W. Burgard, D. Cremers, "A Benchmark for the
//! Evaluation of RGB-D SLAM Systems", IROS 2012 (definitions of ATE and RPE). The ATE
//! alignment is the least-squares rigid transform without scale of B. K. P. Horn, "Closed-form
//! solution of absolute orientation using unit quaternions", JOSA A 4(4), 1987, and
//! S. Umeyama, "Least-squares estimation of transformation parameters between two point
//! patterns", IEEE TPAMI 13(4), 1991; in the plane the optimal rotation has the closed form
//! `atan2(Σ e×t, Σ e·t)` over the centred point pairs (no SVD and no reflection case). The
//! RPE pairs poses by travelled distance (as the KITTI odometry benchmark, Geiger et al.
//! CVPR 2012, does) rather than by a fixed frame offset.
//!
//! Poses are associated by timestamp with the same rule as the relations metric
//! (nearest within a tolerance, see [`super::relations`]); trajectories need not be sorted.

use super::relations::{EvalError, TimeIndex};
use crate::geometry::{wrap_angle, Point2, Pose2};
use serde::Serialize;
use std::fmt;

/// Result of [`ate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AteReport {
    /// Estimated poses matched to a true pose.
    pub matched: usize,
    /// Estimated poses without a true pose within the tolerance.
    pub unmatched: usize,
    /// Root-mean-square translational error after alignment, metres.
    pub rmse_m: f64,
    /// Mean translational error after alignment, metres.
    pub mean_m: f64,
    /// Median translational error after alignment, metres (mean of the two middle values
    /// for an even count).
    pub median_m: f64,
    /// Largest translational error after alignment, metres.
    pub max_m: f64,
    /// Root-mean-square heading error after alignment, degrees.
    pub rotation_rmse_deg: f64,
    /// The rigid transform applied to the estimate: `aligned = alignment ⊕ estimate`.
    pub alignment: Pose2,
    /// Scale of the least-squares similarity transform from the estimate to the truth
    /// (Umeyama 1991, with scale): above 1, the estimate is uniformly too small (a map
    /// that came out short), below 1 too large. Exactly 1 only without scale error.
    pub scale: f64,
    /// Root-mean-square translational error after that similarity transform, metres: the
    /// part of the error a uniform scale does not explain.
    pub similarity_rmse_m: f64,
}

impl fmt::Display for AteReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ATE over {} poses ({} unmatched): rmse {:.4} m, mean {:.4} m, median {:.4} m, \
             max {:.4} m, heading rmse {:.3} deg",
            self.matched,
            self.unmatched,
            self.rmse_m,
            self.mean_m,
            self.median_m,
            self.max_m,
            self.rotation_rmse_deg
        )?;
        writeln!(
            f,
            "  with scale: the truth is {:.5} times the estimate; rmse after aligning with it \
             {:.4} m",
            self.scale, self.similarity_rmse_m
        )
    }
}

/// Result of [`rpe`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RpeReport {
    /// Separation of the pose pairs along the true path, metres.
    pub delta_m: f64,
    /// Number of pose pairs.
    pub pairs: usize,
    /// Root-mean-square translational error of the relative motions, metres.
    pub translation_rmse_m: f64,
    /// Mean translational error of the relative motions, metres.
    pub translation_mean_m: f64,
    /// Root-mean-square rotational error of the relative motions, degrees.
    pub rotation_rmse_deg: f64,
    /// Mean absolute rotational error of the relative motions, degrees.
    pub rotation_mean_deg: f64,
}

impl fmt::Display for RpeReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "RPE over {} pairs {} m apart: translation rmse {:.4} m (mean {:.4} m), \
             rotation rmse {:.3} deg (mean {:.3} deg)",
            self.pairs,
            self.delta_m,
            self.translation_rmse_m,
            self.translation_mean_m,
            self.rotation_rmse_deg,
            self.rotation_mean_deg
        )
    }
}

fn check_tolerance(tolerance_s: f64) -> Result<(), EvalError> {
    if tolerance_s.is_finite() && tolerance_s >= 0.0 {
        Ok(())
    } else {
        Err(EvalError::InvalidArgument {
            name: "tolerance_s",
            value: tolerance_s,
            expected: "a finite number of seconds >= 0",
        })
    }
}

/// Absolute trajectory error of `estimate` against `truth` (`(timestamp_s, pose)` pairs,
/// any order). Every estimated pose is matched to the true pose nearest in time within
/// `tolerance_s`; the matched estimate is aligned to the truth with the least-squares rigid
/// transform (rotation + translation, no scale); the report gives the statistics of the
/// remaining position errors.
pub fn ate(
    estimate: &[(f64, Pose2)],
    truth: &[(f64, Pose2)],
    tolerance_s: f64,
) -> Result<AteReport, EvalError> {
    check_tolerance(tolerance_s)?;
    let index = TimeIndex::new(truth.iter().map(|(t, _)| *t));
    let pairs: Vec<(Pose2, Pose2)> = estimate
        .iter()
        .filter_map(|(t, e)| index.find(*t, tolerance_s).map(|k| (*e, truth[k].1)))
        .collect();
    if pairs.is_empty() {
        return Err(EvalError::NoMatchedPoses {
            estimate: estimate.len(),
            truth: truth.len(),
            tolerance_s,
        });
    }
    let centres = centroids(&pairs);
    let alignment = fit_rigid(&pairs, centres);
    let (scale, similarity_rmse_m) = similarity_fit(&pairs, centres, alignment.theta);
    let mut errors: Vec<f64> = Vec::with_capacity(pairs.len());
    let mut heading_sq = 0.0;
    for (e, t) in &pairs {
        let aligned = alignment.compose(*e);
        errors.push((aligned.x - t.x).hypot(aligned.y - t.y));
        heading_sq += wrap_angle(aligned.theta - t.theta).to_degrees().powi(2);
    }
    let n = errors.len() as f64;
    let rmse_m = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let mean_m = errors.iter().sum::<f64>() / n;
    errors.sort_by(f64::total_cmp);
    let mid = errors.len() / 2;
    let median_m = if errors.len() % 2 == 1 {
        errors[mid]
    } else {
        0.5 * (errors[mid - 1] + errors[mid])
    };
    Ok(AteReport {
        matched: pairs.len(),
        unmatched: estimate.len() - pairs.len(),
        rmse_m,
        mean_m,
        median_m,
        max_m: errors.last().copied().unwrap_or(0.0),
        rotation_rmse_deg: (heading_sq / n).sqrt(),
        alignment,
        scale,
        similarity_rmse_m,
    })
}

/// The scale `s` of the similarity transform minimising `Σ |s·R(θ)(e_i − ē) + t̄ − t_i|²`
/// over the positions of the pairs, and the RMS error it leaves. The optimal rotation is
/// the rigid fit's `theta` (Umeyama 1991: scale does not change it); in the plane
/// `s = (Σ (R e_c)·t_c) / Σ |e_c|²` over the points centred on `(ce, ct)` (their
/// [`centroids`]). All estimated points coincident: no scale can be told, 1 is returned.
fn similarity_fit(pairs: &[(Pose2, Pose2)], (ce, ct): (Point2, Point2), theta: f64) -> (f64, f64) {
    let n = pairs.len() as f64;
    let (sin, cos) = theta.sin_cos();
    let rotated = |e: &Pose2| {
        let (x, y) = (e.x - ce.x, e.y - ce.y);
        (cos * x - sin * y, sin * x + cos * y)
    };
    let (mut num, mut den) = (0.0, 0.0);
    for (e, t) in pairs {
        let (rx, ry) = rotated(e);
        num += rx * (t.x - ct.x) + ry * (t.y - ct.y);
        den += rx * rx + ry * ry;
    }
    let scale = if den > 0.0 { num / den } else { 1.0 };
    let sq: f64 = pairs
        .iter()
        .map(|(e, t)| {
            let (rx, ry) = rotated(e);
            (scale * rx + ct.x - t.x).powi(2) + (scale * ry + ct.y - t.y).powi(2)
        })
        .sum();
    (scale, (sq / n).sqrt())
}

/// The centroids of the estimated and the true positions of the pairs (non-empty).
fn centroids(pairs: &[(Pose2, Pose2)]) -> (Point2, Point2) {
    let n = pairs.len() as f64;
    let (mut ce, mut ct) = (Point2::default(), Point2::default());
    for (e, t) in pairs {
        ce.x += e.x / n;
        ce.y += e.y / n;
        ct.x += t.x / n;
        ct.y += t.y / n;
    }
    (ce, ct)
}

/// The rigid transform `A` minimising `Σ |A(e_i) - t_i|²` over the positions of the
/// `(estimate, truth)` pairs (non-empty), whose [`centroids`] are `(ce, ct)`.
/// Horn/Umeyama without scale, planar closed form.
fn fit_rigid(pairs: &[(Pose2, Pose2)], (ce, ct): (Point2, Point2)) -> Pose2 {
    let (mut dot, mut cross) = (0.0, 0.0);
    for (e, t) in pairs {
        let (ex, ey) = (e.x - ce.x, e.y - ce.y);
        let (tx, ty) = (t.x - ct.x, t.y - ct.y);
        dot += ex * tx + ey * ty;
        cross += ex * ty - ey * tx;
    }
    // All estimated points coincident: any rotation is optimal; take none.
    let theta = if dot == 0.0 && cross == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    };
    let rotated = Pose2::new(0.0, 0.0, theta).transform_point(ce);
    Pose2::new(ct.x - rotated.x, ct.y - rotated.y, theta)
}

/// Relative pose error of `estimate` against `truth` over pose pairs `delta_m` apart along
/// the true path.
///
/// The true trajectory is walked **in the order given** (its path length is accumulated over
/// all its poses, matched or not); each true pose is matched to the estimated pose nearest in
/// time within `tolerance_s`. For every matched pose `i`, the partner is the first later
/// matched pose `j` with path length from `i` to `j` ≥ `delta_m`. The error of a pair is
/// `(t_i⁻¹ ⊕ t_j)⁻¹ ⊕ (e_i⁻¹ ⊕ e_j)`. The usual `delta_m` is 1.0.
pub fn rpe(
    estimate: &[(f64, Pose2)],
    truth: &[(f64, Pose2)],
    delta_m: f64,
    tolerance_s: f64,
) -> Result<RpeReport, EvalError> {
    check_tolerance(tolerance_s)?;
    if !(delta_m.is_finite() && delta_m > 0.0) {
        return Err(EvalError::InvalidArgument {
            name: "delta_m",
            value: delta_m,
            expected: "a finite distance in metres > 0 (usually 1.0)",
        });
    }
    let index = TimeIndex::new(estimate.iter().map(|(t, _)| *t));
    // (path length along the truth, true pose, estimated pose) of every matched true pose.
    let mut matched: Vec<(f64, Pose2, Pose2)> = Vec::new();
    let mut path_m = 0.0;
    let mut previous: Option<Pose2> = None;
    for (t, pose) in truth {
        if let Some(p) = previous {
            path_m += (pose.x - p.x).hypot(pose.y - p.y);
        }
        previous = Some(*pose);
        if let Some(k) = index.find(*t, tolerance_s) {
            matched.push((path_m, *pose, estimate[k].1));
        }
    }
    if matched.is_empty() {
        return Err(EvalError::NoMatchedPoses {
            estimate: estimate.len(),
            truth: truth.len(),
            tolerance_s,
        });
    }
    let (mut trans, mut rot) = (Vec::new(), Vec::new());
    let mut j = 0;
    for (i, &(s_i, t_i, e_i)) in matched.iter().enumerate() {
        j = j.max(i + 1);
        while j < matched.len() && matched[j].0 - s_i < delta_m {
            j += 1;
        }
        let Some(&(_, t_j, e_j)) = matched.get(j) else {
            break; // later poses have even less path ahead of them
        };
        let err = t_i.between(t_j).between(e_i.between(e_j));
        trans.push(err.translation_norm());
        rot.push(wrap_angle(err.theta).abs().to_degrees());
    }
    if trans.is_empty() {
        let first = matched.first().map_or(0.0, |m| m.0);
        let last = matched.last().map_or(0.0, |m| m.0);
        return Err(EvalError::NoRpePairs {
            delta_m,
            path_length_m: last - first,
        });
    }
    let n = trans.len() as f64;
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    Ok(RpeReport {
        delta_m,
        pairs: trans.len(),
        translation_rmse_m: rms(&trans),
        translation_mean_m: trans.iter().sum::<f64>() / n,
        rotation_rmse_deg: rms(&rot),
        rotation_mean_deg: rot.iter().sum::<f64>() / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::relations::DEFAULT_TIME_TOLERANCE_S as TOL;

    /// A curvy true trajectory, 0.1 s apart.
    fn curvy() -> Vec<(f64, Pose2)> {
        (0..200)
            .map(|i| {
                let a = i as f64 * 0.05;
                let p = Pose2::new(4.0 * a.cos() + 0.3 * a, 2.5 * (2.0 * a).sin(), 0.7 * a);
                (i as f64 * 0.1, p)
            })
            .collect()
    }

    /// A straight true line along x in 0.25 m steps (exact in binary), heading 0.
    fn line(steps: usize, step_m: f64) -> Vec<(f64, Pose2)> {
        (0..=steps)
            .map(|k| (k as f64, Pose2::new(k as f64 * step_m, 0.0, 0.0)))
            .collect()
    }

    #[test]
    fn identical_trajectories_have_zero_error() {
        let t = curvy();
        let a = ate(&t, &t, TOL).expect("matched");
        assert_eq!((a.matched, a.unmatched), (200, 0));
        assert!(a.rmse_m < 1e-12 && a.max_m < 1e-12 && a.rotation_rmse_deg < 1e-9);
        let r = rpe(&t, &t, 1.0, TOL).expect("pairs");
        assert!(r.pairs > 50);
        assert!(r.translation_rmse_m < 1e-12 && r.rotation_rmse_deg < 1e-9);
    }

    #[test]
    fn rigidly_moved_copy_has_zero_error_after_alignment() {
        let t = curvy();
        let g = Pose2::new(12.0, -7.5, 2.2);
        let moved: Vec<(f64, Pose2)> = t.iter().map(|(s, p)| (*s, g.compose(*p))).collect();
        let a = ate(&moved, &t, TOL).expect("matched");
        assert!(a.rmse_m < 1e-9 && a.max_m < 1e-9, "{a}");
        assert!(a.rotation_rmse_deg < 1e-7);
        let back = a.alignment.compose(g);
        assert!(back.translation_norm() < 1e-9 && back.theta.abs() < 1e-12);
        let r = rpe(&moved, &t, 1.0, TOL).expect("pairs");
        assert!(
            r.translation_rmse_m < 1e-9 && r.rotation_rmse_deg < 1e-9,
            "{r}"
        );
    }

    #[test]
    fn a_scaled_moved_copy_has_its_scale_found_and_no_error_left_with_it() {
        let t = curvy();
        let g = Pose2::new(-3.0, 8.0, -1.1);
        let shrunk: Vec<(f64, Pose2)> = t
            .iter()
            .map(|(s, p)| (*s, g.compose(Pose2::new(0.999 * p.x, 0.999 * p.y, p.theta))))
            .collect();
        let a = ate(&shrunk, &t, TOL).expect("matched");
        assert!((a.scale - 1.0 / 0.999).abs() < 1e-9, "{a}");
        assert!(a.similarity_rmse_m < 1e-9, "{a}");
        assert!(a.rmse_m > 1e-3, "the rigid fit cannot undo a scale: {a}");
        // Without scale error the scale is 1 and both errors agree; a second, unscaled
        // error (a bend) stays in the similarity error.
        let bent: Vec<(f64, Pose2)> = t
            .iter()
            .map(|(s, p)| (*s, Pose2::new(p.x, p.y + 0.05 * (p.x * 0.8).sin(), p.theta)))
            .collect();
        let b = ate(&bent, &t, TOL).expect("matched");
        assert!((b.scale - 1.0).abs() < 0.01, "{b}");
        assert!(
            b.similarity_rmse_m > 0.02 && b.similarity_rmse_m <= b.rmse_m + 1e-12,
            "{b}"
        );
        let text = a.to_string();
        assert!(
            text.contains("with scale: the truth is 1.00100 times the estimate"),
            "{text}"
        );
    }

    #[test]
    fn scale_drift_gives_known_errors() {
        let truth = line(40, 0.25);
        let est: Vec<(f64, Pose2)> = truth
            .iter()
            .map(|(t, p)| (*t, Pose2::new(1.1 * p.x, 0.0, 0.0)))
            .collect();
        // Aligned errors are 0.1 |x - mean x|; x = 0.25 k, k = 0..=40.
        let xs: Vec<f64> = truth.iter().map(|(_, p)| p.x).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let expected =
            0.1 * (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        let a = ate(&est, &truth, TOL).expect("matched");
        assert!((a.rmse_m - expected).abs() < 1e-9, "{a} vs {expected}");
        // The scale explains all of it.
        assert!((a.scale - 1.0 / 1.1).abs() < 1e-12, "{a}");
        assert!(a.similarity_rmse_m < 1e-12, "{a}");
        // Errors 0, then 0.025 m·m twice each for m = 1..=20: the 21st of 41 is 0.25 m.
        assert!(
            (a.max_m - 0.5).abs() < 1e-9 && (a.median_m - 0.25).abs() < 1e-9,
            "{a}"
        );
        // Pairs 4 steps = 1 m apart: every pair is 0.1 m too long.
        let r = rpe(&est, &truth, 1.0, TOL).expect("pairs");
        assert_eq!(r.pairs, 41 - 4);
        assert!((r.translation_rmse_m - 0.1).abs() < 1e-9, "{r}");
        assert!((r.translation_mean_m - 0.1).abs() < 1e-9 && r.rotation_rmse_deg < 1e-9);
    }

    #[test]
    fn heading_drift_per_step_gives_known_rotation_error() {
        let truth = line(40, 0.25);
        let step = Pose2::new(0.25, 0.0, 0.0);
        let drift = Pose2::new(0.0, 0.0, 0.5f64.to_radians());
        let mut est = vec![truth[0]];
        for k in 1..truth.len() {
            let next = est[k - 1].1.compose(step).compose(drift);
            est.push((truth[k].0, next));
        }
        let r = rpe(&est, &truth, 1.0, TOL).expect("pairs");
        assert!((r.rotation_rmse_deg - 2.0).abs() < 1e-9, "{r}");
        assert!((r.rotation_mean_deg - 2.0).abs() < 1e-9);
        assert!(r.translation_rmse_m > 0.0);
    }

    #[test]
    fn unsorted_and_partly_unmatched_estimate_is_associated_by_time() {
        let t = curvy();
        let mut est = t.clone();
        est.reverse();
        est.push((1e6, Pose2::new(100.0, 100.0, 0.0)));
        let a = ate(&est, &t, TOL).expect("matched");
        assert_eq!((a.matched, a.unmatched), (200, 1));
        assert!(a.rmse_m < 1e-12);
        let r = rpe(&est, &t, 1.0, TOL).expect("pairs");
        assert!(r.translation_rmse_m < 1e-12);
    }

    #[test]
    fn unusable_inputs_are_errors_not_panics() {
        let t = line(4, 0.25);
        let far: Vec<(f64, Pose2)> = t.iter().map(|(s, p)| (s + 0.5, *p)).collect();
        assert!(matches!(
            ate(&far, &t, TOL),
            Err(EvalError::NoMatchedPoses { .. })
        ));
        assert!(matches!(
            rpe(&t, &t, 5.0, TOL),
            Err(EvalError::NoRpePairs { .. })
        ));
        assert!(matches!(
            rpe(&t, &t, 0.0, TOL),
            Err(EvalError::InvalidArgument { .. })
        ));
        assert!(matches!(
            ate(&t, &t, f64::NAN),
            Err(EvalError::InvalidArgument { .. })
        ));
        assert!(ate(&[], &[], TOL).is_err());
        let msg = rpe(&t, &t, 5.0, TOL).unwrap_err().to_string();
        assert!(msg.contains("1.000 m"), "{msg}");
    }
}
