//! Stretches of the trajectory whose scans do not fix one direction, and the consecutive
//! edges built there from the odometry instead of the filter.
//!
//! The matcher's score is a sum of likelihood-field values at the scan's endpoints; its
//! curvature at the match, direction by direction, is the information the scan carries
//! (the Hessian of the matching cost as its covariance: Censi, "An accurate closed-form
//! estimate of ICP's covariance", ICRA 2007; degenerate directions as the Hessian's small
//! eigenvalues: Zhang, Kaess, Singh, "On degeneracy of optimization-based state estimation
//! problems", ICRA 2016). An endpoint on a wall contributes along the wall's normal and
//! nothing along the wall. In a plain corridor whose end is out of reach, the score hardly
//! curves along the corridor: the filter's steps there are the matcher's slide towards
//! where the robot came from (the README's "featureless corridors"), a bias that adds up
//! over the stretch, and only the odometry measures the motion along it.
//!
//! One weak scan among sharp ones does no such harm (the next scans match the map the
//! sharp ones built and take the slip back), and taking the odometry there only adds its
//! noise; so the test is on the fixes summed over a stretch of path as long as a submap.

use super::pose_graph::{Edge, EdgeKind, PoseGraph};
use super::submaps::{render_submap_field, Submap};
use super::{motion_information, BackendConfig, SensorSettings};
use crate::filter::{MotionModelConfig, OdometryBias};
use crate::geometry::Pose2;
use crate::log::Scan;
use crate::matching::{scan_score, LikelihoodField, PreparedScan};
use crate::render::RenderError;
use nalgebra::{Matrix2, Matrix3, Rotation2, SymmetricEigen, Vector2};
use rayon::prelude::*;

/// The translational curvature of [`scan_score`] of `hits` (robot frame) at `pose` on
/// `field` (a Gaussian of sigma `sigma_m` about each wall cell), in the robot's frame, in
/// beams' worth: central differences one sigma wide, negated and scaled so that one
/// endpoint exactly on an isolated wall cell counts 1 along the wall's normal (the
/// Gaussian falls to `e^-1/2` one sigma out). Negative eigenvalues (the pose off the
/// score's peak in that direction) count as zero.
pub fn field_fix(
    field: &LikelihoodField,
    pose: Pose2,
    hits: &[[f32; 2]],
    sigma_m: f64,
) -> Matrix2<f64> {
    let h = sigma_m;
    let s = |dx: f64, dy: f64| scan_score(field, pose.compose(Pose2::new(dx, dy, 0.0)), hits);
    let f0 = s(0.0, 0.0);
    let fxx = s(h, 0.0) + s(-h, 0.0) - 2.0 * f0;
    let fyy = s(0.0, h) + s(0.0, -h) - 2.0 * f0;
    let fxy = 0.25 * (s(h, h) - s(h, -h) - s(-h, h) + s(-h, -h));
    let unit = 2.0 * (1.0 - (-0.5f64).exp());
    let eig = SymmetricEigen::new(-Matrix2::new(fxx, fxy, fxy, fyy) / unit);
    (0..2)
        .map(|k| {
            let v = eig.eigenvectors.column(k).into_owned();
            v * v.transpose() * eig.eigenvalues[k].max(0.0)
        })
        .sum()
}

/// Per node, [`field_fix`] of its scan (every return within the usable range) at its pose
/// on its own submap's field (`cfg.field_sigma_m`), rendered at the nodes' `poses`.
/// Submaps in parallel, one field at a time per worker.
pub fn scan_fixes(
    node_scans: &[&Scan],
    poses: &[(usize, Pose2)],
    submaps: &[Submap],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<Vec<Matrix2<f64>>, RenderError> {
    let per_submap: Vec<Vec<Matrix2<f64>>> = submaps
        .par_iter()
        .map(|sm| {
            let (_, field) = render_submap_field(sm, node_scans, poses, cfg, settings)?;
            Ok((sm.first..=sm.last)
                .map(|k| {
                    let hits =
                        PreparedScan::new(node_scans[k], settings.max_usable_range_m, 0).hits;
                    field_fix(&field, poses[k].1, &hits, cfg.field_sigma_m)
                })
                .collect())
        })
        .collect::<Result<_, RenderError>>()?;
    Ok(per_submap.into_iter().flatten().collect())
}

/// Per node, the sum of `fixes` over the nodes within half of `length_m` of path either
/// side (`path_m`, one per node, non-decreasing). Each fix is in its own node's frame;
/// along a corridor, where this matters, their headings differ little.
pub fn stretch_fixes(fixes: &[Matrix2<f64>], path_m: &[f64], length_m: f64) -> Vec<Matrix2<f64>> {
    let half = 0.5 * length_m;
    let (mut lo, mut hi) = (0, 0);
    (0..fixes.len())
        .map(|k| {
            while path_m[k] - path_m[lo] > half {
                lo += 1;
            }
            hi = hi.max(k);
            while hi + 1 < fixes.len() && path_m[hi + 1] - path_m[k] <= half {
                hi += 1;
            }
            fixes[lo..=hi].iter().sum()
        })
        .collect()
}

/// The weakest direction of `fix` and its eigenvalue's ratio to the strongest's; None for
/// a fix without any information.
fn weakest_axis(fix: &Matrix2<f64>) -> Option<(f64, Vector2<f64>)> {
    let eig = SymmetricEigen::new(*fix);
    let (weak, strong) = if eig.eigenvalues[0] <= eig.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let (lw, ls) = (eig.eigenvalues[weak], eig.eigenvalues[strong]);
    (ls > 0.0).then(|| (lw / ls, eig.eigenvectors.column(weak).into_owned()))
}

/// The direction `fix` does not fix, if any: its weakest eigenvector, where the
/// eigenvalue is below `ratio` times the strongest. None with `ratio` 0 or an empty fix.
pub fn weak_direction(fix: &Matrix2<f64>, ratio: f64) -> Option<Vector2<f64>> {
    weakest_axis(fix).and_then(|(r, v)| (ratio > 0.0 && r < ratio).then_some(v))
}

/// The smallest ratio of the weakest to the strongest eigenvalue over `fixes` (0 for an
/// empty fix, 1 for no fixes), for stats.json: how close the log came to a stretch that
/// fixes nothing.
pub fn weakest_ratio(fixes: &[Matrix2<f64>]) -> f64 {
    fixes
        .iter()
        .map(|f| weakest_axis(f).map_or(0.0, |(r, _)| r.max(0.0)))
        .fold(1.0, f64::min)
}

/// The consecutive edge into every node `k` with a weak direction `weak[k]` (a unit vector
/// in that node's frame) takes, along it, the odometry's step with the motion model's
/// standard deviation for the step (at least the usual one) instead of the filter's;
/// across it and in heading it keeps the filter's. The odometry's step is first corrected
/// by its drift, fitted as the filter fits it ([`OdometryBias`]) on the steps before it
/// where no direction was weak and the scan was not blind (`blind`; steps beyond the
/// motion model's 3 σ of the odometry, jumps, are left out by the fit itself). Returns
/// the nodes whose edge changed.
pub fn odometry_where_unconstrained(
    chain: &mut PoseGraph,
    odometry: &[Pose2],
    weak: &[Option<Vector2<f64>>],
    blind: &[bool],
    motion: &MotionModelConfig,
    cfg: &BackendConfig,
) -> Vec<bool> {
    let mut took = vec![false; weak.len()];
    let mut drift = OdometryBias::default();
    for edge in chain.edges.iter_mut() {
        if edge.kind != EdgeKind::Sequential {
            continue;
        }
        let (Some(from), Some(to), Some(&weak)) = (
            odometry.get(edge.from),
            odometry.get(edge.to),
            weak.get(edge.to),
        ) else {
            continue;
        };
        let u = from.between(*to);
        match weak {
            None if !blind.get(edge.to).copied().unwrap_or(false) => {
                drift.observe(motion, u, u.between(edge.measurement));
            }
            None => {}
            Some(v) => {
                let step = u.compose(drift.estimate().correction(u));
                take_odometry_along(edge, step, v, motion, cfg);
                took[edge.to] = true;
            }
        }
    }
    took
}

/// `edge`'s translation along `v` (a unit vector in the frame of the edge's end node)
/// replaced by the odometry step `step`'s, with the motion model's information along `v`
/// and the usual one across it.
fn take_odometry_along(
    edge: &mut Edge,
    step: Pose2,
    v: Vector2<f64>,
    motion: &MotionModelConfig,
    cfg: &BackendConfig,
) {
    // The measurement's translation is in the frame of its start node; the error (and so
    // the information) in the frame of its end, which differs by the step's turn.
    let turn = Rotation2::new(edge.measurement.theta);
    let filter_t = turn.inverse() * Vector2::new(edge.measurement.x, edge.measurement.y);
    let odometry_t = turn.inverse() * Vector2::new(step.x, step.y);
    let t = turn * (filter_t + v * v.dot(&(odometry_t - filter_t)));
    edge.measurement = Pose2::new(t.x, t.y, edge.measurement.theta);
    let odometry_info = motion_information(step, motion, cfg)
        .fixed_view::<2, 2>(0, 0)
        .into_owned();
    let v_start = turn * v;
    let along = v_start.dot(&(odometry_info * v_start));
    let across = Vector2::new(-v.y, v.x);
    let info =
        v * v.transpose() * along + across * across.transpose() * cfg.sequential_sigma_m.powi(-2);
    let theta_info = edge.information[(2, 2)];
    edge.information = Matrix3::zeros();
    edge.information
        .fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&info);
    edge.information[(2, 2)] = theta_info;
}

/// Node `k + 1` placed at node `k` composed with the consecutive edge into it, from the
/// first node on: where edges took the odometry's steps, the filter's poses no longer
/// agree with them, and the closures are searched for and the solver started from this.
pub fn compose_chain(chain: &mut PoseGraph) {
    let mut step_into: Vec<Option<Pose2>> = vec![None; chain.nodes.len()];
    for e in &chain.edges {
        if e.kind == EdgeKind::Sequential && e.to == e.from + 1 {
            step_into[e.to] = Some(e.measurement);
        }
    }
    for (k, step) in step_into.iter().enumerate().skip(1) {
        if let Some(step) = step {
            chain.nodes[k] = chain.nodes[k - 1].compose(*step);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::diagonal_information;

    #[test]
    fn a_weak_direction_is_one_far_weaker_than_the_strongest() {
        let corridor = Matrix2::new(1.0, 0.0, 0.0, 50.0);
        let v = weak_direction(&corridor, 0.15).unwrap();
        assert!((v.x.abs() - 1.0).abs() < 1e-9, "{v:?}");
        assert!(weak_direction(&Matrix2::new(10.0, 0.0, 0.0, 50.0), 0.15).is_none());
        assert!(weak_direction(&corridor, 0.0).is_none());
        assert!(weak_direction(&Matrix2::zeros(), 0.15).is_none());
        // Turned by 30°: the weak direction turns with it.
        let r = Rotation2::new(30f64.to_radians());
        let turned = r.matrix() * corridor * r.matrix().transpose();
        let w = weak_direction(&turned, 0.15).unwrap();
        assert!((w.dot(&(r * Vector2::x())).abs() - 1.0).abs() < 1e-9);
        assert!((weakest_ratio(&[corridor, turned]) - 0.02).abs() < 1e-9);
    }

    #[test]
    fn stretches_sum_the_fixes_within_half_their_length_either_side() {
        let fixes: Vec<Matrix2<f64>> = (0..10).map(|k| Matrix2::identity() * k as f64).collect();
        let path: Vec<f64> = (0..10).map(|k| k as f64).collect();
        let s = stretch_fixes(&fixes, &path, 4.0);
        // Node 5: nodes 3..=7.
        assert_eq!(s[5][(0, 0)], (3..=7).sum::<usize>() as f64);
        assert_eq!(s[0][(0, 0)], (0..=2).sum::<usize>() as f64);
        assert_eq!(s[9][(0, 0)], (7..=9).sum::<usize>() as f64);
    }

    #[test]
    fn an_edge_takes_the_odometry_along_its_weak_direction_only() {
        // Nodes about 1 m apart along x. The odometry says 1 m and 2 cm sideways per step;
        // it is 2 % long, and the filter's first 30 steps say 0.98 m (the drift fit needs
        // 20 m); its last 9 slide back (0.8 m) where the scans fix nothing along x.
        let step = |k: usize| if k <= 30 { 0.98 } else { 0.8 };
        let mut poses = vec![Pose2::IDENTITY];
        for k in 1..40 {
            poses.push(poses[k - 1].compose(Pose2::new(step(k), 0.0, 0.0)));
        }
        let odometry: Vec<Pose2> = (0..40)
            .map(|k| Pose2::new(k as f64, 0.02 * k as f64, 0.0))
            .collect();
        let cfg = BackendConfig::default();
        let mut chain = PoseGraph::chain(&poses, diagonal_information(0.05, 0.01));
        let mut weak = vec![None; 40];
        for w in &mut weak[31..] {
            *w = Some(Vector2::x());
        }
        let motion = MotionModelConfig::default();
        let took = odometry_where_unconstrained(&mut chain, &odometry, &weak, &[], &motion, &cfg);
        assert_eq!(took.iter().filter(|&&t| t).count(), 9);
        for e in &chain.edges {
            if e.to <= 30 {
                assert_eq!(e.measurement, poses[e.from].between(poses[e.to]));
            } else {
                // Along x the odometry's, corrected by the drift the first 30 steps showed;
                // across it the filter's.
                assert!((e.measurement.x - 0.98).abs() < 1e-6, "{:?}", e.measurement);
                assert!(e.measurement.y.abs() < 1e-9, "{:?}", e.measurement);
                // Along x the motion model's noise for that step (srr 0.1 of 0.98 m), not
                // the usual 5 cm.
                assert!(
                    (e.information[(0, 0)] - (0.1f64 * 0.98).powi(-2)).abs() < 1e-3,
                    "{}",
                    e.information
                );
                assert!(
                    (e.information[(1, 1)] - 400.0).abs() < 1e-6,
                    "{}",
                    e.information
                );
            }
        }
        compose_chain(&mut chain);
        assert!(
            (chain.nodes[29].x - 29.0 * 0.98).abs() < 1e-6,
            "{:?}",
            chain.nodes[29]
        );
    }
}
