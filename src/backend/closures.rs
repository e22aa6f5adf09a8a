//! Loop-closure search: which (scan, submap) pairs to try, and the match of each pair by
//! branch and bound over the submap's precomputed grids, refined by the hill climb
//! (Hess 2016, sec. V). Like Cartographer's constraint builder, it decides which pairs to
//! try and counts what it tried and found; it knows nothing of the graph or the solver.

use super::config::BackendConfig;
use super::submaps::{render_submap, Submap};
use crate::geometry::Pose2;
use crate::grid::{LogOddsConfig, MapLimits};
use crate::log::Scan;
use crate::matching::{branch_and_bound, hill_climb, MatcherConfig, PreparedScan, SearchWindow};
use crate::render::RenderError;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// A pair to try: the scan of node `node` against submap `submap` within `window`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Node index (into the processed poses).
    pub node: usize,
    /// Submap index.
    pub submap: usize,
    /// Search window around the node's current pose.
    pub window: SearchWindow,
}

/// Picks the candidate pairs: for every `node_stride`-th node, the submaps that end at
/// least `min_loop_path_m` of trajectory earlier and have a pose within `max_distance_m`
/// plus the search window of the node (the window grows with the path driven since the
/// submap, as odometry uncertainty does); at most `max_candidates_per_node`, nearest first.
/// `path_m[k]` is the path length from node 0 to node `k`.
pub fn find_candidates(
    nodes: &[(usize, Pose2)],
    path_m: &[f64],
    submaps: &[Submap],
    cfg: &BackendConfig,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    let mut near = Vec::new();
    for j in (0..nodes.len()).step_by(cfg.node_stride) {
        let pj = nodes[j].1;
        near.clear();
        for (s, sm) in submaps.iter().enumerate() {
            if path_m[j] - path_m[sm.last] < cfg.min_loop_path_m || sm.last >= j {
                continue;
            }
            let (linear_m, angular_rad) = cfg.window_at(path_m[j] - path_m[sm.anchor]);
            let d = nodes[sm.first..=sm.last]
                .iter()
                .map(|(_, p)| (p.x - pj.x).hypot(p.y - pj.y))
                .fold(f64::INFINITY, f64::min);
            if d <= cfg.max_distance_m + linear_m {
                near.push((
                    d,
                    Candidate {
                        node: j,
                        submap: s,
                        window: SearchWindow {
                            linear_m,
                            angular_rad,
                        },
                    },
                ));
            }
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.submap.cmp(&b.1.submap)));
        out.extend(
            near.iter()
                .take(cfg.max_candidates_per_node)
                .map(|&(_, c)| c),
        );
    }
    out
}

/// A closure found for a candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosureMatch {
    /// The candidate it answers.
    pub candidate: Candidate,
    /// Branch-and-bound score, in [0, 1].
    pub score: f64,
    /// The scan's pose in the map frame of the submap after the hill climb.
    pub pose: Pose2,
    /// Search nodes the branch and bound visited.
    pub nodes_visited: u64,
}

/// What the matcher needs to know of the filter's settings.
#[derive(Debug, Clone, Copy)]
pub struct SensorSettings {
    /// Returns beyond this are cut and only clear, metres.
    pub max_usable_range_m: f64,
    /// Returns inserted into the submaps this many cells apart round the arc at least.
    pub insert_beam_spacing_cells: f64,
    /// Occupancy update of the submaps.
    pub sensor: LogOddsConfig,
    /// Map size limits of the submaps.
    pub limits: MapLimits,
    /// The hill climb that refines a closure.
    pub matcher: MatcherConfig,
    /// The filter's odometry noise: a consecutive step beyond 3 σ of it is a jump the
    /// filter made (see `backend::jumps`).
    pub motion: crate::filter::MotionModelConfig,
}

impl SensorSettings {
    /// The mapper's own settings of these.
    pub fn of_mapper(cfg: &crate::filter::MapperConfig) -> Self {
        SensorSettings {
            max_usable_range_m: cfg.max_usable_range_m,
            insert_beam_spacing_cells: cfg.insert_beam_spacing_cells,
            sensor: cfg.sensor,
            limits: cfg.limits,
            matcher: cfg.matcher,
            motion: cfg.motion,
        }
    }
}

/// Matches every candidate; `None` where nothing in the window reached `cfg.min_score`.
/// Submaps are rendered one at a time per worker, only when some candidate needs them,
/// and dropped after their candidates are matched. The result is in candidate order and
/// does not depend on the thread count. `node_scans[k]` is the scan of `nodes[k]`.
pub fn match_candidates(
    node_scans: &[&Scan],
    nodes: &[(usize, Pose2)],
    submaps: &[Submap],
    candidates: &[Candidate],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<Vec<Option<ClosureMatch>>, RenderError> {
    let mut by_submap: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (k, c) in candidates.iter().enumerate() {
        by_submap.entry(c.submap).or_default().push(k);
    }
    let groups: Vec<(usize, Vec<usize>)> = by_submap.into_iter().collect();
    let matched: Vec<Vec<(usize, Option<ClosureMatch>)>> = groups
        .par_iter()
        .map(|(s, members)| {
            let grids = render_submap(&submaps[*s], node_scans, nodes, cfg, settings)?;
            // A submap's candidates in parallel too: the groups are uneven (on Intel
            // 1 to 60 candidates), so the last large group would otherwise run alone.
            Ok(members
                .par_iter()
                .map(|&k| {
                    let c = candidates[k];
                    let (_, pose) = nodes[c.node];
                    let hits = PreparedScan::new(
                        node_scans[c.node],
                        settings.max_usable_range_m,
                        cfg.beam_skip,
                    )
                    .hits;
                    let found =
                        branch_and_bound(&grids.grids, &hits, pose, &c.window, cfg.min_score).map(
                            |m| ClosureMatch {
                                candidate: c,
                                score: m.score,
                                pose: hill_climb(&grids.field, m.pose, &hits, &settings.matcher)
                                    .pose,
                                nodes_visited: m.nodes_visited,
                            },
                        );
                    (k, found)
                })
                .collect())
        })
        .collect::<Result<_, RenderError>>()?;
    let mut out = vec![None; candidates.len()];
    for (k, m) in matched.into_iter().flatten() {
        out[k] = m;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nodes 1 m apart along x out and back (a corridor driven both ways): node k at
    /// x = k for k <= 50, then x = 100 - k.
    fn out_and_back() -> (Vec<(usize, Pose2)>, Vec<f64>) {
        let nodes: Vec<(usize, Pose2)> = (0..=100)
            .map(|k| {
                let x = if k <= 50 { k as f64 } else { 100.0 - k as f64 };
                (k, Pose2::new(x, 0.0, 0.0))
            })
            .collect();
        let path = (0..=100).map(|k| k as f64).collect();
        (nodes, path)
    }

    #[test]
    fn candidates_are_far_back_in_the_path_but_near_in_space() {
        let (nodes, path) = out_and_back();
        let cfg = BackendConfig {
            submap_length_m: 10.0,
            node_stride: 1,
            max_candidates_per_node: 100,
            max_distance_m: 1.0,
            window_linear_m: 0.5,
            window_linear_per_m: 0.0,
            ..Default::default()
        };
        let submaps = super::super::submaps::split_into_submaps(&path, &cfg);
        let cands = find_candidates(&nodes, &path, &submaps, &cfg);
        assert!(!cands.is_empty());
        for c in &cands {
            let sm = submaps[c.submap];
            assert!(path[c.node] - path[sm.last] >= cfg.min_loop_path_m);
            let near = nodes[sm.first..=sm.last]
                .iter()
                .any(|(_, p)| (p.x - nodes[c.node].1.x).abs() <= 1.5);
            assert!(near, "{c:?} is not near its submap");
        }
        // Nodes on the way out have nothing far enough back.
        assert!(cands.iter().all(|c| c.node > 50));
        // The way back passes the first submaps: the last node (x = 0) finds submap 0.
        assert!(cands.iter().any(|c| c.node == 100 && c.submap == 0));
    }

    #[test]
    fn at_most_the_nearest_candidates_per_node_are_kept() {
        let (nodes, path) = out_and_back();
        let cfg = BackendConfig {
            submap_length_m: 3.0,
            node_stride: 1,
            max_candidates_per_node: 2,
            max_distance_m: 10.0,
            ..Default::default()
        };
        let submaps = super::super::submaps::split_into_submaps(&path, &cfg);
        let cands = find_candidates(&nodes, &path, &submaps, &cfg);
        for j in 0..nodes.len() {
            assert!(cands.iter().filter(|c| c.node == j).count() <= 2);
        }
    }

    #[test]
    fn window_widens_with_the_path_since_the_submap() {
        let (nodes, path) = out_and_back();
        let cfg = BackendConfig {
            submap_length_m: 10.0,
            node_stride: 1,
            max_candidates_per_node: 100,
            ..Default::default()
        };
        let submaps = super::super::submaps::split_into_submaps(&path, &cfg);
        let cands = find_candidates(&nodes, &path, &submaps, &cfg);
        let a = cands.iter().find(|c| c.node == 70).unwrap();
        let b = cands
            .iter()
            .find(|c| c.node == 100 && c.submap == 0)
            .unwrap();
        assert!(b.window.linear_m > a.window.linear_m || a.submap != b.submap);
    }
}
