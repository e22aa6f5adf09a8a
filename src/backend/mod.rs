//! The back end behind the particle filter: submaps along the best particle's trajectory,
//! loop closures found by branch and bound against older submaps, and a sparse pose-graph
//! optimisation with a robust loss on the closures (Hess, Kohler, Rapp, Andor, "Real-time
//! loop closure in 2D LIDAR SLAM", ICRA 2016). The filter gives each processed scan a good
//! pose and keeps the right hypothesis locally; the back end fixes what drifted over long
//! loops.
//!
//! [`close_loops`] reads like the method: cut submaps, take the odometry's steps along
//! what stretches of scans do not fix, pick candidate pairs, match them, build the graph,
//! solve, reject closures the solution disagrees with, solve again.

mod closures;
mod config;
mod degeneracy;
mod pose_graph;
mod relocalisation;
mod solver;
mod submaps;

pub use closures::{find_candidates, match_candidates, Candidate, ClosureMatch, SensorSettings};
pub use config::BackendConfig;
pub use degeneracy::{
    compose_chain, field_fix, odometry_where_unconstrained, scan_fixes, stretch_fixes,
    weak_direction, weakest_ratio,
};
pub use pose_graph::{diagonal_information, edge_chi2, edge_error, Edge, EdgeKind, PoseGraph};
pub use relocalisation::{relocalisations, LocalMatch};
pub use solver::{
    is_lone, optimize, path_lengths, solve_rejecting_outliers, solve_with_fallback, total_cost,
    RobustLoss, RobustSolution, SolveReport, SolverConfig, SolverError,
};
pub use submaps::{render_submap, render_submap_field, split_into_submaps, Submap, SubmapGrids};

use crate::geometry::Pose2;
use crate::log::Scan;
use crate::render::RenderError;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use std::time::Instant;

/// Errors of the back end.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// Rendering a submap failed.
    #[error("rendering a submap: {0}")]
    Render(#[from] RenderError),
    /// The solver refused the graph.
    #[error("optimising the pose graph: {0}")]
    Solver(#[from] SolverError),
}

/// One closure the search found (score at least `min_score`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClosureRecord {
    /// Scan index of the matched scan.
    pub scan: usize,
    /// Scan index of the submap's anchor node (the other end of the edge).
    pub anchor_scan: usize,
    /// Branch-and-bound score, in [0, 1].
    pub score: f64,
    /// Error of the closure at the filter's poses, standard deviations (`√χ²`).
    pub sigmas_before: f64,
    /// Error at the optimised poses of the graph it ended in, standard deviations.
    pub sigmas_after: f64,
    /// Whether it stayed in the graph (false: rejected after optimising, its error stayed
    /// above `outlier_sigmas`).
    pub kept: bool,
    /// Matched pose of the scan (map frame of the filter's trajectory), for drawing.
    #[serde(skip)]
    pub matched_pose: Pose2,
}

/// What the back end did, for stats.json.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BackendStats {
    /// Processed poses in the graph.
    pub nodes: usize,
    /// Submaps cut from the trajectory.
    pub submaps: usize,
    /// (scan, submap) pairs tried.
    pub closures_considered: usize,
    /// Pairs whose search reached the score threshold.
    pub closures_found: usize,
    /// Pairs whose search found nothing reaching the threshold.
    pub rejected_by_score: usize,
    /// Closures rejected after optimising (error above `outlier_sigmas`), the robust
    /// loss having kept them from bending the trajectory.
    pub rejected_by_kernel: usize,
    /// Closures kept in the final graph.
    pub closures_accepted: usize,
    /// Consecutive steps where the filter's relative pose and the odometry's differ by
    /// more than 3 σ of the motion noise; their edges are loosened and no submap edge
    /// crosses them.
    pub jumps: usize,
    /// Nodes where the filter relocalised rather than moved: on a map of the scans just
    /// before it, the scan fits far better elsewhere than at the filter's pose (see
    /// [`relocalisations`]); their consecutive edges take that local match's step, and no
    /// submap edge crosses them.
    pub relocalised_nodes: usize,
    /// Nodes whose scan saw nothing (the filter dead-reckoned): their consecutive edges
    /// carry the odometry's noise and no submap edge spans them.
    pub blind_nodes: usize,
    /// Nodes in a stretch of path (a submap's length) whose scans do not fix one direction
    /// (its information below `degenerate_ratio` of the strongest direction's, see
    /// [`weak_direction`]): along it their consecutive edges take the odometry's step, and
    /// no submap edge spans them.
    pub unconstrained_nodes: usize,
    /// The smallest ratio of the weakest direction's information to the strongest over
    /// the stretches (none with `degenerate_ratio` 0).
    pub weakest_stretch_ratio: Option<f64>,
    /// Groups of closures the first solve rejected and then kept together: each asked
    /// for the same correction into one submap, and the graph could take them.
    pub groups_accepted: usize,
    /// Of those, the groups kept only with the chain over their loop at the fixed sigmas
    /// (`sequential_from_spread`: the particles' scatter was too confident there).
    pub groups_softened: usize,
    /// Lone closures (a correction the chain does not have, that no other scan's closure
    /// into the submap agrees with) left out of the first solve; `closures[].kept` says
    /// which joined later.
    pub lone_closures: usize,
    /// Every closure found.
    pub closures: Vec<ClosureRecord>,
    /// Robust cost of the final graph at the filter's poses.
    pub cost_before: f64,
    /// ... and at the optimised poses.
    pub cost_after: f64,
    /// Levenberg–Marquardt iterations over all solves.
    pub solver_iterations: u32,
    /// Wall time of the candidate search and matching (submaps included), seconds.
    pub search_s: f64,
    /// Wall time of the optimisation, seconds.
    pub solve_s: f64,
    /// Wall time of the whole back end, seconds.
    pub total_s: f64,
}

/// The back end's result.
#[derive(Debug, Clone)]
pub struct BackendOutput {
    /// The processed poses after optimisation, `(scan index, pose)` as given.
    pub processed: Vec<(usize, Pose2)>,
    /// Whether any pose changed (some closure was kept, or some edge took the odometry).
    pub changed: bool,
    /// What happened.
    pub stats: BackendStats,
}

/// Per node, whether the filter's step into it from the previous node differs from the
/// odometry's (`odometry`, one pose per node) by more than 3 standard deviations of the
/// motion noise for that step, in x, y or θ: where a wide search moved the particle
/// rather than its motion.
pub fn jumps(
    odometry: &[Pose2],
    poses: &[Pose2],
    motion: &crate::filter::MotionModelConfig,
) -> Vec<bool> {
    let mut out = vec![false; poses.len()];
    for k in 1..poses.len().min(odometry.len()) {
        let step = odometry[k - 1].between(odometry[k]);
        let d = step.between(poses[k - 1].between(poses[k]));
        // With the motion model's own floors, so that a step without motion has some.
        out[k] = !motion.within_sigmas(step, d, 3.0);
    }
    out
}

/// The consecutive edge into every node of `jumps` gets the size of the disagreement
/// between the filter's step and the odometry's as its standard deviation (at least the
/// usual one). A wide search moved the particle there: an odometry fault, or drift the
/// filter corrected at once when it came back to mapped space. The edge holds that jump
/// rigidly no better than the odometry's step, so the closures on either side decide
/// where it goes: drift corrected at once is spread back over the loop it built up in.
pub fn loosen_jumps(
    chain: &mut PoseGraph,
    odometry: &[Pose2],
    jumps: &[bool],
    cfg: &BackendConfig,
) {
    for edge in sequential_edges_into(chain, jumps) {
        let d = odometry[edge.from]
            .between(odometry[edge.to])
            .between(edge.measurement);
        let sigma_m = d.translation_norm().max(cfg.sequential_sigma_m);
        let sigma_rad = d.theta.abs().max(cfg.sequential_sigma_rad);
        edge.information = diagonal_information(sigma_m, sigma_rad);
    }
}

/// The consecutive edge into every node of `blind` (its scan saw nothing: most particles'
/// matches were blind, see `MatcherConfig::is_blind`) gets the odometry's information for
/// that step, the motion model's standard deviations (at least the usual sequential
/// ones): the filter dead-reckoned there, so the step is as good as the odometry and no
/// better, and a closure's correction goes into such steps before it bends the rest.
pub fn loosen_blind(
    chain: &mut PoseGraph,
    odometry: &[Pose2],
    blind: &[bool],
    motion: &crate::filter::MotionModelConfig,
    cfg: &BackendConfig,
) {
    for edge in sequential_edges_into(chain, blind) {
        edge.information =
            motion_information(odometry[edge.from].between(odometry[edge.to]), motion, cfg);
    }
}

/// The motion model's information for odometry step `step` (in the step's frame), each
/// standard deviation at least the usual sequential one: what a consecutive edge holds
/// where the odometry is its only measurement.
fn motion_information(
    step: Pose2,
    motion: &crate::filter::MotionModelConfig,
    cfg: &BackendConfig,
) -> Matrix3<f64> {
    let (sx, sy, st) = motion.sigmas(step);
    let s = |v: f64, floor: f64| v.max(floor).powi(-2);
    Matrix3::from_diagonal(&Vector3::new(
        s(sx, cfg.sequential_sigma_m),
        s(sy, cfg.sequential_sigma_m),
        s(st, cfg.sequential_sigma_rad),
    ))
}

/// Every consecutive edge into a node with a step covariance (`step_covariance[k]`, the
/// scatter of the particles' matched steps into node `k`, x and y in the previous node's
/// frame) takes its information from it: the covariance with its standard deviations
/// scaled by `spread_scale`, turned into the frame the edge's error is expressed in (the
/// measured step's end), plus the floors in quadrature. A node without one, or flagged in
/// `keep` (a jump, a flagged stretch, a blind scan: its edge says what the odometry
/// says), keeps what the edge has.
pub fn information_from_spread(
    chain: &mut PoseGraph,
    step_covariance: &[Option<Matrix3<f64>>],
    keep: &[bool],
    cfg: &BackendConfig,
) {
    let floor = Matrix3::from_diagonal(&Vector3::new(
        cfg.spread_floor_m.powi(2),
        cfg.spread_floor_m.powi(2),
        cfg.spread_floor_rad.powi(2),
    ));
    for edge in chain.edges.iter_mut() {
        if edge.kind != EdgeKind::Sequential || keep.get(edge.to).copied().unwrap_or(false) {
            continue;
        }
        let Some(Some(c)) = step_covariance.get(edge.to) else {
            continue;
        };
        // The edge's error is the measurement's inverse composed with the estimate's
        // step: a step perturbed by (dt, dθ) in the previous node's frame errs by
        // (R(-θ) dt, dθ), θ the measured step's heading.
        let (s, co) = edge.measurement.theta.sin_cos();
        let j = Matrix3::new(co, s, 0.0, -s, co, 0.0, 0.0, 0.0, 1.0);
        let cov = j * c * j.transpose() * cfg.spread_scale.powi(2) + floor;
        if let Some(info) = cov.try_inverse() {
            edge.information = (info + info.transpose()) * 0.5;
        }
    }
}

/// The consecutive edge into every node with a local match in `local` (a relocalisation,
/// see [`relocalisations`]) takes that match's step as its measurement, with the usual
/// sequential `information`. Returns the nodes whose edge changed.
pub fn take_local_steps(
    chain: &mut PoseGraph,
    local: &[Option<LocalMatch>],
    information: Matrix3<f64>,
) -> Vec<bool> {
    let mut changed = vec![false; chain.nodes.len()];
    for edge in chain.edges.iter_mut() {
        if edge.kind != EdgeKind::Sequential || edge.to != edge.from + 1 {
            continue;
        }
        if let Some(Some(m)) = local.get(edge.to) {
            edge.measurement = m.step;
            edge.information = information;
            changed[edge.to] = true;
        }
    }
    changed
}

/// The consecutive edges of `chain` into the nodes flagged in `nodes` (a node past its
/// end is not flagged).
fn sequential_edges_into<'a>(
    chain: &'a mut PoseGraph,
    nodes: &'a [bool],
) -> impl Iterator<Item = &'a mut Edge> + 'a {
    chain.edges.iter_mut().filter(move |e| {
        e.kind == EdgeKind::Sequential && nodes.get(e.to).copied().unwrap_or(false)
    })
}

fn sigmas(edge: &Edge, nodes: &[Pose2]) -> f64 {
    edge_chi2(edge, nodes).max(0.0).sqrt()
}

/// Runs the back end on the filter's processed poses `processed` (`(scan index, pose)`,
/// in scan order); `node_scans[k]` is the scan of `processed[k]`, `blind[k]` whether the
/// filter dead-reckoned there (see [`loosen_blind`]; an empty slice for none), and
/// `step_covariance[k]` the scatter of the particles' steps into it (see
/// [`information_from_spread`]; an empty slice for none).
pub fn close_loops(
    node_scans: &[&Scan],
    processed: &[(usize, Pose2)],
    blind: &[bool],
    step_covariance: &[Option<Matrix3<f64>>],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<BackendOutput, BackendError> {
    let t0 = Instant::now();
    let mut stats = BackendStats {
        nodes: processed.len(),
        ..Default::default()
    };
    let poses: Vec<Pose2> = processed.iter().map(|&(_, p)| p).collect();
    let path_m = path_lengths(&poses);

    // 1. Submaps; the filter's chain, with the odometry's steps along what stretches of
    // scans do not fix, and composed anew where that changed a step.
    let submaps = split_into_submaps(&path_m, cfg);
    stats.submaps = submaps.len();
    let sequential_info = diagonal_information(cfg.sequential_sigma_m, cfg.sequential_sigma_rad);
    let mut chain = PoseGraph::chain(&poses, sequential_info);
    let odometry: Vec<Pose2> = node_scans.iter().map(|s| s.odometry).collect();
    let jumps = jumps(&odometry, &poses, &settings.motion);
    loosen_jumps(&mut chain, &odometry, &jumps, cfg);
    let unconstrained = if cfg.degenerate_ratio > 0.0 {
        let fixes = scan_fixes(node_scans, processed, &submaps, cfg, settings)?;
        let stretches = stretch_fixes(&fixes, &path_m, cfg.submap_length_m);
        stats.weakest_stretch_ratio = Some(weakest_ratio(&stretches));
        let weak: Vec<_> = stretches
            .iter()
            .map(|f| weak_direction(f, cfg.degenerate_ratio))
            .collect();
        odometry_where_unconstrained(&mut chain, &odometry, &weak, blind, &settings.motion, cfg)
    } else {
        vec![false; poses.len()]
    };
    stats.unconstrained_nodes = unconstrained.iter().filter(|&&u| u).count();
    // Where the filter relocalised, the step of the scan's match on the scans just before it.
    let on_odometry: Vec<bool> = (0..poses.len())
        .map(|k| unconstrained[k] || blind.get(k).copied().unwrap_or(false))
        .collect();
    let relocalised = take_local_steps(
        &mut chain,
        &relocalisations(
            node_scans,
            processed,
            &odometry,
            &on_odometry,
            cfg,
            settings,
        )?,
        sequential_info,
    );
    stats.relocalised_nodes = relocalised.iter().filter(|&&r| r).count();
    if stats.unconstrained_nodes > 0 || stats.relocalised_nodes > 0 {
        compose_chain(&mut chain);
    }
    let start: Vec<(usize, Pose2)> = processed
        .iter()
        .zip(&chain.nodes)
        .map(|(&(i, _), &p)| (i, p))
        .collect();

    // 2. The pairs to try, around those poses; match them.
    let candidates = find_candidates(&start, &path_m, &submaps, cfg);
    stats.closures_considered = candidates.len();
    let found: Vec<ClosureMatch> =
        match_candidates(node_scans, &start, &submaps, &candidates, cfg, settings)?
            .into_iter()
            .flatten()
            .collect();
    stats.closures_found = found.len();
    stats.rejected_by_score = candidates.len() - found.len();
    stats.search_s = t0.elapsed().as_secs_f64();

    // 3. The graph: that chain plus every closure found.
    let t1 = Instant::now();
    loosen_blind(&mut chain, &odometry, blind, &settings.motion, cfg);
    stats.jumps = jumps.iter().filter(|&&j| j).count();
    stats.blind_nodes = blind.iter().filter(|&&b| b).count();
    // Submap edges would hold a jump or a dead-reckoned stretch as rigid as the rest; the
    // scatter's information is not used there either.
    let breaks: Vec<bool> = (0..jumps.len())
        .map(|k| jumps[k] || relocalised[k] || on_odometry[k])
        .collect();
    // With the scatter's information, the chain at the fixed sigmas stays beside it as
    // the fallback the closure groups can ask for (`solve_with_fallback`).
    let mut spread_chain = cfg.sequential_from_spread.then(|| {
        let mut c = chain.clone();
        information_from_spread(&mut c, step_covariance, &breaks, cfg);
        c
    });
    if cfg.submap_edges {
        chain.add_submap_edges(&submaps, |_| sequential_info, &breaks);
        if let Some(c) = &mut spread_chain {
            // Each node is held in its submaps as firmly as the filter placed its scan:
            // the information of the consecutive edge into it.
            let mut node_information = vec![sequential_info; c.nodes.len()];
            if cfg.submap_edges_from_spread {
                for e in c.edges.iter().filter(|e| e.kind == EdgeKind::Sequential) {
                    if let Some(info) = node_information.get_mut(e.to) {
                        *info = e.information;
                    }
                }
            }
            c.add_submap_edges(&submaps, |k| node_information[k], &breaks);
        }
    }
    let closure_info = diagonal_information(cfg.closure_sigma_m, cfg.closure_sigma_rad);
    let closure_edges: Vec<Edge> = found
        .iter()
        .map(|m| {
            let anchor = submaps[m.candidate.submap].anchor;
            Edge {
                from: anchor,
                to: m.candidate.node,
                measurement: chain.nodes[anchor].between(m.pose),
                information: closure_info,
                kind: EdgeKind::Closure,
            }
        })
        .collect();
    let solver_cfg = SolverConfig {
        max_iterations: cfg.max_iterations,
        loss: cfg.loss,
        loss_scale: cfg.loss_scale,
    };
    // 4. Solve; reject the closures the solution still disagrees with; solve again.
    let (primary, fallback) = match &spread_chain {
        Some(c) => (c, Some(&chain)),
        None => (&chain, None),
    };
    let solution = solve_with_fallback(
        primary,
        fallback,
        &closure_edges,
        &solver_cfg,
        cfg.outlier_sigmas,
        cfg.min_group_closures,
        cfg.hold_lone_closures.then_some(cfg.submap_length_m),
    )?;
    stats.solver_iterations = solution.iterations;
    stats.groups_accepted = solution.groups_accepted;
    stats.groups_softened = solution.groups_softened;
    stats.lone_closures = solution.lone_held;
    let RobustSolution {
        nodes: optimised,
        kept: keep,
        graph,
        report,
        ..
    } = solution;
    stats.cost_before = total_cost(&graph, &poses, &solver_cfg);
    stats.cost_after = report.map_or(stats.cost_before, |r| r.final_cost);
    stats.closures = found
        .iter()
        .zip(&closure_edges)
        .zip(&keep)
        .map(|((m, e), &kept)| ClosureRecord {
            scan: processed[m.candidate.node].0,
            anchor_scan: processed[e.from].0,
            score: m.score,
            sigmas_before: sigmas(e, &poses),
            sigmas_after: sigmas(e, &optimised),
            kept,
            matched_pose: m.pose,
        })
        .collect();
    stats.closures_accepted = keep.iter().filter(|&&k| k).count();
    stats.rejected_by_kernel = keep.len() - stats.closures_accepted;
    stats.solve_s = t1.elapsed().as_secs_f64();
    stats.total_s = t0.elapsed().as_secs_f64();
    Ok(BackendOutput {
        processed: processed
            .iter()
            .zip(&optimised)
            .map(|(&(i, _), &p)| (i, p))
            .collect(),
        changed: stats.closures_accepted > 0
            || stats.unconstrained_nodes > 0
            || stats.relocalised_nodes > 0,
        stats,
    })
}

#[cfg(test)]
#[path = "jump_tests.rs"]
mod jump_tests;
