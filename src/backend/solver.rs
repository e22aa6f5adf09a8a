//! Levenberg–Marquardt on the pose graph with a sparse Cholesky factorisation of the normal
//! equations (`nalgebra-sparse`), and a robust loss on the loop closures only (as
//! Cartographer puts a Huber loss on its loop-closure constraints and none on the
//! consecutive ones). The robust loss is applied by iteratively reweighted least squares:
//! each closure's information is scaled by `ρ'(χ²)` at the current estimate (Triggs et al.,
//! "Bundle adjustment — a modern synthesis", 1999, sec. 3.3). Node 0 is held fixed (gauge).

use super::pose_graph::{edge_chi2, edge_linearisation, EdgeKind, PoseGraph};
use crate::geometry::Pose2;
use nalgebra::{DMatrix, Matrix3};
use nalgebra_sparse::factorization::CscCholesky;
use nalgebra_sparse::{CooMatrix, CscMatrix};
use serde::{Deserialize, Serialize};

/// The robust loss on loop closures, as a function of `s = χ² = eᵀ Ω e`, with scale `k`
/// (in units of `√χ²`, i.e. standard deviations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustLoss {
    /// `s` up to `k²`, then `2k√s − k²`: linear growth, so a wrong closure pulls with a
    /// bounded force.
    Huber,
    /// `k² ln(1 + s/k²)`: the pull of a wrong closure fades as its error grows.
    Cauchy,
}

impl RobustLoss {
    /// `ρ(s)`.
    pub fn cost(self, s: f64, k: f64) -> f64 {
        let k2 = k * k;
        match self {
            RobustLoss::Huber if s <= k2 => s,
            RobustLoss::Huber => 2.0 * k * s.sqrt() - k2,
            RobustLoss::Cauchy => k2 * (s / k2).ln_1p(),
        }
    }

    /// `ρ'(s)`: the weight of the edge's information in the reweighted problem.
    pub fn weight(self, s: f64, k: f64) -> f64 {
        let k2 = k * k;
        match self {
            RobustLoss::Huber if s <= k2 => 1.0,
            RobustLoss::Huber => k / s.sqrt(),
            RobustLoss::Cauchy => 1.0 / (1.0 + s / k2),
        }
    }
}

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// Largest number of Levenberg–Marquardt iterations.
    pub max_iterations: u32,
    /// Robust loss on closures.
    pub loss: RobustLoss,
    /// Scale of the loss, in standard deviations.
    pub loss_scale: f64,
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolveReport {
    /// Iterations run (accepted and rejected steps).
    pub iterations: u32,
    /// Robust cost `Σ ρ(χ²)` at the initial poses.
    pub initial_cost: f64,
    /// Robust cost at the solution.
    pub final_cost: f64,
}

/// Errors of the solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// An edge names a node that does not exist or both its ends are the same node.
    #[error("edge {index} joins nodes {from} and {to}, but the graph has {nodes} nodes")]
    BadEdge {
        /// Index of the edge.
        index: usize,
        /// Its `from`.
        from: usize,
        /// Its `to`.
        to: usize,
        /// Number of nodes.
        nodes: usize,
    },
}

/// Robust cost of the graph at `nodes`.
pub fn total_cost(graph: &PoseGraph, nodes: &[Pose2], cfg: &SolverConfig) -> f64 {
    graph
        .edges
        .iter()
        .map(|e| {
            let s = edge_chi2(e, nodes);
            match e.kind {
                EdgeKind::Sequential | EdgeKind::Submap => s,
                EdgeKind::Closure => cfg.loss.cost(s, cfg.loss_scale),
            }
        })
        .sum()
}

/// A fill-reducing order of the free nodes (1..): `position[k - 1]` is where node `k`'s
/// three variables go in the normal equations. Approximate minimum degree (Amestoy, Davis,
/// Duff 1996, the `amd` crate) on the node graph; without it a graph whose closures tie
/// distant parts of the trajectory together fills the Cholesky factor almost densely
/// (nalgebra-sparse does no ordering of its own). Falls back to the natural order.
fn fill_reducing_order(graph: &PoseGraph) -> Vec<usize> {
    let n = graph.nodes.len() - 1;
    let natural = || (0..n).collect();
    let mut columns: Vec<Vec<usize>> = (0..n).map(|k| vec![k]).collect();
    for e in &graph.edges {
        if e.from > 0 && e.to > 0 {
            columns[e.from - 1].push(e.to - 1);
            columns[e.to - 1].push(e.from - 1);
        }
    }
    let mut a_p = Vec::with_capacity(n + 1);
    let mut a_i = Vec::new();
    a_p.push(0usize);
    for col in &mut columns {
        col.sort_unstable();
        col.dedup();
        a_i.extend_from_slice(col);
        a_p.push(a_i.len());
    }
    match amd::order(n, &a_p, &a_i, &amd::Control::default()) {
        Ok((_, p_inv, _)) if p_inv.len() == n => p_inv,
        _ => natural(),
    }
}

/// Normal equations `H Δ = -g` at `nodes`, over the nodes 1.. (node 0 fixed) in the order
/// `position`, with `λ` added to the diagonal as `λ · (1 + diag H)`.
fn normal_equations(
    graph: &PoseGraph,
    nodes: &[Pose2],
    cfg: &SolverConfig,
    lambda: f64,
    position: &[usize],
) -> (CscMatrix<f64>, DMatrix<f64>) {
    let n = 3 * (nodes.len() - 1);
    let mut coo = CooMatrix::new(n, n);
    let mut g = DMatrix::zeros(n, 1);
    let mut diag = vec![0.0; n];
    // Variable offset of a node, None for the fixed node 0.
    let var = |k: usize| (k > 0).then(|| 3 * position[k - 1]);
    for edge in &graph.edges {
        let (e, a, b) = edge_linearisation(edge, nodes[edge.from], nodes[edge.to]);
        let mut omega = edge.information;
        if edge.kind == EdgeKind::Closure {
            let s = (e.transpose() * omega * e)[(0, 0)];
            omega *= cfg.loss.weight(s, cfg.loss_scale);
        }
        let blocks: [(Option<usize>, Matrix3<f64>); 2] = [(var(edge.from), a), (var(edge.to), b)];
        for &(ri, ji) in &blocks {
            let Some(r) = ri else { continue };
            let gi = ji.transpose() * omega * e;
            for k in 0..3 {
                g[(r + k, 0)] += gi[k];
            }
            for &(ci, jj) in &blocks {
                let Some(c) = ci else { continue };
                let h = ji.transpose() * omega * jj;
                coo.push_matrix(r, c, &h);
                if r == c {
                    for k in 0..3 {
                        diag[r + k] += h[(k, k)];
                    }
                }
            }
        }
    }
    for (k, d) in diag.iter().enumerate() {
        coo.push(k, k, lambda * (1.0 + d));
    }
    (CscMatrix::from(&coo), g)
}

/// Optimises the node poses of `graph` (node 0 stays where it is). Returns the poses and
/// what the solve did. A graph with one node, or no edges, is returned unchanged.
pub fn optimize(
    graph: &PoseGraph,
    cfg: &SolverConfig,
) -> Result<(Vec<Pose2>, SolveReport), SolverError> {
    let count = graph.nodes.len();
    for (index, e) in graph.edges.iter().enumerate() {
        if e.from >= count || e.to >= count || e.from == e.to {
            return Err(SolverError::BadEdge {
                index,
                from: e.from,
                to: e.to,
                nodes: count,
            });
        }
    }
    let mut nodes = graph.nodes.clone();
    let initial_cost = total_cost(graph, &nodes, cfg);
    let mut report = SolveReport {
        iterations: 0,
        initial_cost,
        final_cost: initial_cost,
    };
    if count < 2 || graph.edges.is_empty() {
        return Ok((nodes, report));
    }
    let mut cost = initial_cost;
    let mut lambda = 1e-4;
    let position = fill_reducing_order(graph);
    while report.iterations < cfg.max_iterations {
        report.iterations += 1;
        let (h, g) = normal_equations(graph, &nodes, cfg, lambda, &position);
        let step = match CscCholesky::factor(&h) {
            Ok(chol) => chol.solve(&(-g)),
            Err(_) => {
                // Not positive definite at this damping: damp more and retry.
                lambda *= 10.0;
                continue;
            }
        };
        let candidate: Vec<Pose2> = nodes
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                if k == 0 {
                    return p;
                }
                let o = 3 * position[k - 1];
                Pose2::new(
                    p.x + step[(o, 0)],
                    p.y + step[(o + 1, 0)],
                    p.theta + step[(o + 2, 0)],
                )
            })
            .collect();
        let new_cost = total_cost(graph, &candidate, cfg);
        if new_cost.is_finite() && new_cost < cost {
            let improvement = (cost - new_cost) / cost.max(1e-300);
            nodes = candidate;
            cost = new_cost;
            lambda = (lambda / 3.0).max(1e-9);
            if improvement < 1e-9 || step.amax() < 1e-9 {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    report.final_cost = cost;
    Ok((nodes, report))
}

/// The result of [`solve_rejecting_outliers`].
#[derive(Debug, Clone)]
pub struct RobustSolution {
    /// Optimised poses (the initial ones when no closure was kept).
    pub nodes: Vec<Pose2>,
    /// Per closure, whether it stayed in the graph.
    pub kept: Vec<bool>,
    /// The graph of the final solve: the chain and the kept closures.
    pub graph: PoseGraph,
    /// Report of the final solve (`None` when no closure was kept).
    pub report: Option<SolveReport>,
    /// Iterations over all solves.
    pub iterations: u32,
    /// Groups of closures the first solve rejected and that were then accepted together
    /// (see [`solve_rejecting_outliers`]).
    pub groups_accepted: usize,
    /// Of those, the groups accepted only once the chain's edges over their loop took the
    /// fallback chain's information (see [`solve_with_fallback`]).
    pub groups_softened: usize,
    /// Lone closures left out of the first solve (see [`solve_with_fallback`]).
    pub lone_held: usize,
}

/// Solves `chain` plus `closures`; then rejects every closure whose error at the solution
/// is still above `outlier_sigmas` standard deviations (`√χ²`) — the robust loss having
/// kept it from bending the trajectory, the solution disagrees with it — and solves again
/// without them.
///
/// A robust loss cannot tell one wrong closure from a correct correction larger than the
/// loss's scale: started from the filter's poses, it down-weights both. So before the
/// second solve, the rejected closures into each submap anchor that agree with each other
/// on the correction they ask for (`consistent_group`) are tried together: solved by
/// plain least squares with the kept closures, the group is accepted when then every one
/// of its closures and every kept closure lies within `outlier_sigmas`. A correction
/// several independent matches agree on, and that the rest of the graph can take, is the
/// loop the filter failed to close; one look-alike match stays rejected. When a group is
/// accepted, that least-squares solution is the result (no second robust solve).
/// `min_group` closures (from distinct nodes) make a group.
pub fn solve_rejecting_outliers(
    chain: &PoseGraph,
    closures: &[super::pose_graph::Edge],
    cfg: &SolverConfig,
    outlier_sigmas: f64,
    min_group: usize,
) -> Result<RobustSolution, SolverError> {
    solve_with_fallback(chain, None, closures, cfg, outlier_sigmas, min_group, None)
}

/// [`solve_rejecting_outliers`], with a second opinion on the chain: `fallback` has the
/// same nodes and edges as `chain` (in the same order) with other information. A group
/// of closures that the graph cannot take is tried once more with the chain's edges over
/// its loop (both ends between the group's anchor and its last node) at the fallback's
/// information, and kept, with that chain from then on, when the graph then takes it.
/// Several matches agreeing on a correction the chain's information rules out say that
/// information was too confident there.
///
/// With `lone_within_m`, a *lone* closure (see [`is_lone`]) is left out of the first
/// solve: one match asking for a correction the chain does not have, which no other
/// closure of a scan within `lone_within_m` of path agrees with, is what a look-alike
/// place gives, and a chain soft enough to take it (loosened jumps, a long loop) folds.
/// It joins when the solution without it agrees with it; otherwise it is rejected like
/// any closure, and a group needs `min_group` scans.
pub fn solve_with_fallback(
    chain: &PoseGraph,
    fallback: Option<&PoseGraph>,
    closures: &[super::pose_graph::Edge],
    cfg: &SolverConfig,
    outlier_sigmas: f64,
    min_group: usize,
    lone_within_m: Option<f64>,
) -> Result<RobustSolution, SolverError> {
    let fallback = fallback.filter(|f| f.edges.len() == chain.edges.len());
    let mut chain = chain.clone();
    let with = |chain: &PoseGraph, keep: &[bool], start: &[Pose2]| {
        let mut g = chain.clone();
        g.nodes = start.to_vec();
        g.edges.extend(
            closures
                .iter()
                .zip(keep)
                .filter(|(_, &k)| k)
                .map(|(e, _)| *e),
        );
        g
    };
    let mut keep = vec![true; closures.len()];
    let mut out = RobustSolution {
        nodes: chain.nodes.clone(),
        kept: keep.clone(),
        graph: chain.clone(),
        report: None,
        iterations: 0,
        groups_accepted: 0,
        groups_softened: 0,
        lone_held: 0,
    };
    if closures.is_empty() {
        return Ok(out);
    }
    let first: Vec<bool> = match lone_within_m {
        Some(m) => {
            let path_m = path_lengths(&chain.nodes);
            (0..closures.len())
                .map(|k| !is_lone(&chain, &path_m, closures, k, outlier_sigmas, m))
                .collect()
        }
        None => vec![true; closures.len()],
    };
    out.lone_held = first.iter().filter(|&&f| !f).count();
    let g = with(&chain, &first, &chain.nodes);
    let (nodes, report) = optimize(&g, cfg)?;
    out.iterations += report.iterations;
    let fits = |e: &super::pose_graph::Edge, at: &[Pose2]| {
        edge_chi2(e, at).max(0.0).sqrt() <= outlier_sigmas
    };
    for (k, e) in closures.iter().enumerate() {
        keep[k] = fits(e, &nodes);
    }
    if keep.iter().all(|&k| k) && keep == first {
        out.kept = keep;
        (out.graph, out.nodes, out.report) = (g, nodes, Some(report));
        return Ok(out);
    }
    // Rejected groups, tried one at a time by plain least squares (Huber of infinite
    // scale) from the filter's poses.
    let least_squares = SolverConfig {
        loss: RobustLoss::Huber,
        loss_scale: f64::INFINITY,
        ..*cfg
    };
    // The least-squares solution with the closures `keep` names, from the filter's
    // poses, when every one of them then fits.
    let mut fitting =
        |chain: &PoseGraph, keep: &[bool]| -> Result<Option<Vec<Pose2>>, SolverError> {
            let (trial, r) = optimize(&with(chain, keep, &chain.nodes), &least_squares)?;
            out.iterations += r.iterations;
            let all_fit = closures
                .iter()
                .zip(keep)
                .all(|(e, &k)| !k || fits(e, &trial));
            Ok(all_fit.then_some(trial))
        };
    let mut groups_accepted = 0;
    let mut groups_softened = 0;
    let mut start = nodes;
    let mut anchors: Vec<usize> = closures
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| !k)
        .map(|(e, _)| e.from)
        .collect();
    anchors.sort_unstable();
    anchors.dedup();
    for anchor in anchors {
        let group = consistent_group(&chain, closures, &keep, anchor, outlier_sigmas);
        let mut nodes_in: Vec<usize> = group.iter().map(|&k| closures[k].to).collect();
        nodes_in.sort_unstable();
        nodes_in.dedup();
        if nodes_in.len() < min_group {
            continue;
        }
        let mut trial_keep = keep.clone();
        for &k in &group {
            trial_keep[k] = true;
        }
        if let Some(trial) = fitting(&chain, &trial_keep)? {
            keep = trial_keep;
            start = trial;
            groups_accepted += 1;
        } else if let Some(soft) = fallback {
            let last = nodes_in.last().copied().unwrap_or(anchor);
            let softened = soften_span(&chain, soft, anchor, last);
            if let Some(trial) = fitting(&softened, &trial_keep)? {
                (chain, keep, start) = (softened, trial_keep, trial);
                groups_accepted += 1;
                groups_softened += 1;
            }
        }
    }
    if groups_accepted > 0 {
        // The solution that took the groups is final: every closure in it lies within
        // `outlier_sigmas`, and a robust solve from there would down-weight the groups'
        // closures again (Cauchy at scale 1 halves a closure's weight at one standard
        // deviation) and hand the chain back the fold. Rejected closures the new
        // solution agrees with join it when the graph still takes every closure then.
        let mut more = keep.clone();
        for (k, e) in closures.iter().enumerate() {
            more[k] = more[k] || fits(e, &start);
        }
        if more != keep {
            if let Some(trial) = fitting(&chain, &more)? {
                (keep, start) = (more, trial);
            }
        }
        out.groups_accepted = groups_accepted;
        out.groups_softened = groups_softened;
        let g = with(&chain, &keep, &chain.nodes);
        out.report = Some(SolveReport {
            iterations: 0,
            initial_cost: total_cost(&g, &chain.nodes, cfg),
            final_cost: total_cost(&g, &start, cfg),
        });
        out.kept = keep;
        (out.graph, out.nodes) = (g, start);
        return Ok(out);
    }
    out.kept = keep.clone();
    if keep.iter().any(|&k| k) {
        let g = with(&chain, &keep, &chain.nodes);
        let (nodes, report) = optimize(&g, cfg)?;
        out.iterations += report.iterations;
        (out.graph, out.nodes, out.report) = (g, nodes, Some(report));
    }
    Ok(out)
}

/// `chain` with the information of every edge whose two nodes lie in `first..=last` taken
/// from the same edge of `fallback`.
fn soften_span(chain: &PoseGraph, fallback: &PoseGraph, first: usize, last: usize) -> PoseGraph {
    let mut out = chain.clone();
    let inside = |n: usize| (first..=last).contains(&n);
    for (e, f) in out.edges.iter_mut().zip(&fallback.edges) {
        if inside(e.from) && inside(e.to) {
            e.information = f.information;
        }
    }
    out
}

/// The largest set of the closures into `anchor` that `keep` rejects and that ask for the
/// same correction as one of them. A closure's correction is the change of its node's
/// pose in the anchor's frame it asks for, `measurement ⊕ (anchor⁻¹ ⊕ node)⁻¹` at the
/// filter's poses: where the filter came back displaced as a whole, every closure of the
/// return asks for the same one. Two agree when their corrections differ by at most
/// `sigmas` times the difference's standard deviation (√2 times a closure's, from its
/// information). Indices into `closures`, in order.
pub fn consistent_group(
    chain: &PoseGraph,
    closures: &[super::pose_graph::Edge],
    keep: &[bool],
    anchor: usize,
    sigmas: f64,
) -> Vec<usize> {
    let members: Vec<(usize, Correction)> = closures
        .iter()
        .enumerate()
        .filter(|&(k, e)| !keep[k] && e.from == anchor)
        .map(|(k, e)| (k, Correction::of(chain, e)))
        .collect();
    let mut best: Vec<usize> = Vec::new();
    for seed in &members {
        let set: Vec<usize> = members
            .iter()
            .filter(|m| seed.1.agrees(&m.1, sigmas))
            .map(|m| m.0)
            .collect();
        if set.len() > best.len() {
            best = set;
        }
    }
    best
}

/// The correction a closure asks of its node's pose in its anchor's frame,
/// `measurement ⊕ (anchor⁻¹ ⊕ node)⁻¹` at `chain`'s poses, with the standard deviations
/// of the difference of two such (√2 times the closure's, from its information).
struct Correction {
    pose: Pose2,
    /// [`difference_sd`] of the closure.
    sd: (f64, f64),
}

/// The standard deviations (m, rad) of the difference of two closures like `e`: √2 times
/// its own, from its information.
fn difference_sd(e: &super::pose_graph::Edge) -> (f64, f64) {
    (
        (2.0 / e.information[(0, 0)]).sqrt(),
        (2.0 / e.information[(2, 2)]).sqrt(),
    )
}

/// Whether the pose difference `d` lies within `sigmas` times the larger of the two
/// closures' difference standard deviations `a`, `b`, in translation and in heading.
fn within(d: Pose2, a: (f64, f64), b: (f64, f64), sigmas: f64) -> bool {
    d.translation_norm() <= sigmas * a.0.max(b.0) && d.theta.abs() <= sigmas * a.1.max(b.1)
}

impl Correction {
    fn of(chain: &PoseGraph, e: &super::pose_graph::Edge) -> Self {
        let now = chain.nodes[e.from].between(chain.nodes[e.to]);
        Correction {
            pose: e.measurement.compose(now.inverse()),
            sd: difference_sd(e),
        }
    }

    /// Whether the two corrections differ by at most `sigmas` standard deviations, in
    /// translation and in heading.
    fn agrees(&self, other: &Correction, sigmas: f64) -> bool {
        within(self.pose.between(other.pose), self.sd, other.sd, sigmas)
    }
}

/// Path length from node 0 to each node along `nodes`.
pub fn path_lengths(nodes: &[Pose2]) -> Vec<f64> {
    let mut driven = 0.0;
    let mut out = Vec::with_capacity(nodes.len());
    for (k, p) in nodes.iter().enumerate() {
        if k > 0 {
            driven += nodes[k - 1].between(*p).translation_norm();
        }
        out.push(driven);
    }
    out
}

/// Whether closure `k` is lone: off by more than `sigmas` standard deviations at
/// `chain`'s poses (it asks for a correction the chain does not have), and no closure of
/// another node within `within_m` of path (`path_m`, one per node) agrees with it. Two
/// agree when the motion that puts `k`'s node where its closure says, applied to the
/// other node, puts that one within `sigmas` of where its own closure says (√2 times
/// the larger closure's standard deviations): where the filter came back displaced as
/// a whole, every closure of the return asks for the same motion, whatever submap it
/// matched.
pub fn is_lone(
    chain: &PoseGraph,
    path_m: &[f64],
    closures: &[super::pose_graph::Edge],
    k: usize,
    sigmas: f64,
    within_m: f64,
) -> bool {
    let n = chain.nodes.len().min(path_m.len());
    let in_graph = |c: &super::pose_graph::Edge| c.from < n && c.to < n;
    // An edge to a missing node is the solver's error to report, not a lone closure.
    let Some(e) = closures.get(k).filter(|e| in_graph(e)) else {
        return false;
    };
    if edge_chi2(e, &chain.nodes).max(0.0).sqrt() <= sigmas {
        return false;
    }
    let target = |c: &super::pose_graph::Edge| chain.nodes[c.from].compose(c.measurement);
    // The world-frame motion taking k's node onto its closure's target.
    let motion = target(e).compose(chain.nodes[e.to].inverse());
    let sd = difference_sd(e);
    !closures.iter().any(|o| {
        if !in_graph(o) || o.to == e.to || (path_m[o.to] - path_m[e.to]).abs() > within_m {
            return false;
        }
        let d = motion.compose(chain.nodes[o.to]).between(target(o));
        within(d, sd, difference_sd(o), sigmas)
    })
}

#[cfg(test)]
#[path = "solver_tests.rs"]
pub(super) mod tests;
