//! Steps where the filter relocalised rather than moved.
//!
//! When the particles come back to mapped space after drifting, the matcher pulls them onto
//! the old map: the best particle's step there is the robot's motion plus the drift it
//! corrected at once. As a consecutive edge that step holds the correction rigidly, the loop
//! behind it keeps its drift, and the closures after it agree with it, so the back end has
//! nothing to move (README, "Steps where the filter relocalised").
//!
//! Such a step shows in the scan itself: matched against a map of only the scans just
//! before it (at their filter poses), the scan fits far better somewhere else than at the
//! filter's pose, because the recent scans do not contain the old map that pulled it. An
//! odometry fault does not: there the filter's step is the motion, and the recent scans
//! agree with it (the reason the odometry cannot decide). So the test compares the scan's
//! fit on that local map at the filter's pose with its fit at the local match, climbed from
//! the filter's pose and from the odometry's; where the filter's pose loses at least
//! `relocalisation_lost_fit` of the match's fit and both climbs end in one basin, the
//! consecutive edge takes the local match's step, and the closures around decide where
//! the correction goes.

use super::submaps::{render_submap_field, Submap};
use super::{BackendConfig, SensorSettings};
use crate::geometry::Pose2;
use crate::log::Scan;
use crate::matching::{hill_climb, scan_score, PreparedScan};
use crate::render::RenderError;
use rayon::prelude::*;

/// What the test found at one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalMatch {
    /// The node's step from the previous node by the local match, in the previous node's
    /// frame.
    pub step: Pose2,
    /// The share of the local match's fit that the filter's pose loses, `1 - score at the
    /// filter's pose / score at the local match`.
    pub lost_fit: f64,
}

/// Per node, the step the scan takes on the map of the `cfg.relocalisation_nodes` nodes
/// before it, where that step says the filter relocalised there (see the module docs);
/// None elsewhere. A node is tested only where the filter's step lies beyond one standard
/// deviation of the motion noise from the odometry's (a relocalisation is a step the
/// odometry did not make) and is not in `skip` (a stretch that takes the odometry anyway,
/// or a blind scan). `poses` are the filter's, `odometry` one pose per node. Nodes in
/// parallel; the result does not depend on the thread count.
pub fn relocalisations(
    node_scans: &[&Scan],
    poses: &[(usize, Pose2)],
    odometry: &[Pose2],
    skip: &[bool],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<Vec<Option<LocalMatch>>, RenderError> {
    let window = cfg.relocalisation_nodes;
    // Whether node k is tested, given the odometry's step into it.
    let tested = |k: usize, odo: Pose2| {
        if window == 0 || k < window || skip.get(k).copied().unwrap_or(false) {
            return false;
        }
        let d = odo.between(poses[k - 1].1.between(poses[k].1));
        !settings.motion.within_sigmas(odo, d, 1.0)
    };
    // Nodes past the shorter of the inputs are not tested.
    let known = poses.len().min(odometry.len()).min(node_scans.len());
    (0..poses.len())
        .into_par_iter()
        .map(|k| {
            if k >= known || k == 0 {
                return Ok(None);
            }
            let odo = odometry[k - 1].between(odometry[k]);
            if !tested(k, odo) {
                return Ok(None);
            }
            let recent = Submap {
                first: k - window,
                last: k - 1,
                anchor: k - 1,
            };
            let (_, field) = render_submap_field(&recent, node_scans, poses, cfg, settings)?;
            let hits = PreparedScan::new(node_scans[k], settings.max_usable_range_m, 0).hits;
            let (previous, filter) = (poses[k - 1].1, poses[k].1);
            let from_filter = hill_climb(&field, filter, &hits, &settings.matcher);
            let from_odometry = hill_climb(&field, previous.compose(odo), &hits, &settings.matcher);
            let best = if from_odometry.score > from_filter.score {
                from_odometry
            } else {
                from_filter
            };
            // Two basins (the recent scans leave the pose open, or the climb from one
            // start did not reach the other's): no one step to take.
            let one_basin = from_filter
                .pose
                .between(from_odometry.pose)
                .translation_norm()
                <= settings.matcher.linear_step_m;
            if !one_basin || best.score <= 0.0 {
                return Ok(None);
            }
            let lost_fit = 1.0 - scan_score(&field, filter, &hits) / best.score;
            Ok(
                (lost_fit >= cfg.relocalisation_lost_fit).then(|| LocalMatch {
                    step: previous.between(best.pose),
                    lost_fit,
                }),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::MapperConfig;
    use crate::log::LaserGeometry;
    use crate::sim::laser::cast_scan;
    use crate::sim::route::{follow_route, MotionConfig, Route};
    use crate::sim::world::{office_route, office_world};

    /// Nodes every half metre along the office route's first 20 m (down the west corridor,
    /// then east along the south one), with their scans cast from the truth.
    fn office_walk() -> (Vec<Pose2>, Vec<Scan>) {
        let world = office_world();
        let route = Route::new(office_route()).unwrap();
        let dense = follow_route(&route, &MotionConfig::default());
        let mut truth = vec![dense[0]];
        let mut driven = 0.0;
        for w in dense.windows(2) {
            driven += w[0].between(w[1]).translation_norm();
            if driven >= 0.5 {
                truth.push(w[1]);
                driven = 0.0;
            }
            if truth.len() == 40 {
                break;
            }
        }
        let geometry = LaserGeometry::for_old_format(180, 81.83);
        let scans = truth
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                Scan::test_flaser(cast_scan(&world, p, &geometry, 180, 20.0), p, k as f64)
            })
            .collect();
        (truth, scans)
    }

    fn settings() -> SensorSettings {
        SensorSettings::of_mapper(&MapperConfig::default())
    }

    fn run(poses: &[Pose2], scans: &[Scan], odometry: &[Pose2]) -> Vec<Option<LocalMatch>> {
        let indexed: Vec<(usize, Pose2)> = poses.iter().copied().enumerate().collect();
        let refs: Vec<&Scan> = scans.iter().collect();
        let skip = vec![false; poses.len()];
        relocalisations(
            &refs,
            &indexed,
            odometry,
            &skip,
            &BackendConfig {
                relocalisation_nodes: 10,
                ..BackendConfig::default()
            },
            &settings(),
        )
        .unwrap()
    }

    #[test]
    fn a_step_that_corrects_drift_at_once_is_found_and_its_motion_measured() {
        let (truth, scans) = office_walk();
        assert_eq!(truth.len(), 40);
        // The filter's whole history up to node 24 drifted 0.25 m across the south
        // corridor (its map with it), and at node 24 it snapped back onto an older map.
        let snap = 24;
        let poses: Vec<Pose2> = truth
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let off = if k < snap { 0.25 } else { 0.0 };
                Pose2::new(p.x, p.y + off, p.theta)
            })
            .collect();
        // The odometry is right: the snap is no motion.
        let found = run(&poses, &scans, &truth);
        let flagged: Vec<usize> = (0..found.len()).filter(|&k| found[k].is_some()).collect();
        assert_eq!(flagged, vec![snap], "{found:?}");
        let m = found[snap].unwrap();
        let true_step = truth[snap - 1].between(truth[snap]);
        // Within a cell (5 cm) of the true step: measured 3.5 cm, against the filter's
        // 0.25 m.
        let err = true_step.between(m.step);
        assert!(
            err.translation_norm() < 0.05 && err.theta.abs() < 0.01,
            "local step {:?} against the true {true_step:?}",
            m.step
        );
        assert!(m.lost_fit >= 0.4, "{m:?}");
    }

    #[test]
    fn an_odometry_fault_the_filter_got_right_is_not_a_relocalisation() {
        let (truth, scans) = office_walk();
        // The filter is right throughout; the odometry reports 0.4 m more than the robot
        // drove on the step into node 24 (a slipping wheel), and stays off after it.
        let fault = 24;
        let odometry: Vec<Pose2> = truth
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let off = if k >= fault { 0.4 } else { 0.0 };
                Pose2::new(p.x + off, p.y, p.theta)
            })
            .collect();
        let found = run(&truth, &scans, &odometry);
        assert!(found.iter().all(Option::is_none), "{found:?}");
        // The fault's step was tested: it lies far outside the motion noise.
        let odo = odometry[fault - 1].between(odometry[fault]);
        let d = odo.between(truth[fault - 1].between(truth[fault]));
        assert!(!settings().motion.within_sigmas(odo, d, 1.0));
    }
}
