//! The pose graph: nodes are the processed poses, edges relative-pose constraints between
//! them with an information matrix (Grisetti, Kümmerle, Stachniss, Burgard, "A tutorial on
//! graph-based SLAM", 2010, sec. III). Building the problem lives here; solving it in
//! [`super::solver`].

use super::submaps::Submap;
use crate::geometry::{wrap_angle, Pose2};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// What an edge stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// Consecutive processed poses, as the filter related them (no robust loss).
    Sequential,
    /// A node and the anchor of a submap it was matched into, as the filter related them
    /// (no robust loss; Hess et al. 2016 sec. V-A).
    Submap,
    /// A loop closure found by matching a scan against an older submap (robust loss).
    Closure,
}

/// A constraint: node `to` seen from node `from` is `measurement`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Node the measurement is expressed in.
    pub from: usize,
    /// Node that was measured.
    pub to: usize,
    /// `from⁻¹ ⊕ to` as measured.
    pub measurement: Pose2,
    /// Information (inverse covariance) of the measurement, in (x, y, θ) of `from`'s frame.
    pub information: Matrix3<f64>,
    /// Sequential or closure.
    pub kind: EdgeKind,
}

/// Nodes (initial estimates) and edges.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    /// One pose per node, in the map frame.
    pub nodes: Vec<Pose2>,
    /// The constraints; each names two distinct nodes.
    pub edges: Vec<Edge>,
}

/// Diagonal information from standard deviations (metres for x and y, radians for θ).
pub fn diagonal_information(sigma_m: f64, sigma_rad: f64) -> Matrix3<f64> {
    let (a, b) = (1.0 / (sigma_m * sigma_m), 1.0 / (sigma_rad * sigma_rad));
    Matrix3::from_diagonal(&Vector3::new(a, a, b))
}

impl PoseGraph {
    /// A chain over `poses`: node `i` is `poses[i]`, and consecutive nodes are joined by
    /// their relative pose with `information`.
    pub fn chain(poses: &[Pose2], information: Matrix3<f64>) -> Self {
        let edges = poses
            .windows(2)
            .enumerate()
            .map(|(i, w)| Edge {
                from: i,
                to: i + 1,
                measurement: w[0].between(w[1]),
                information,
                kind: EdgeKind::Sequential,
            })
            .collect();
        PoseGraph {
            nodes: poses.to_vec(),
            edges,
        }
    }

    /// Ties every node of each submap to the submap's anchor and to the previous submap's
    /// (the map a node was matched against covers both: two submaps active at a time, as
    /// Hess et al. 2016 sec. V-A keep them), at the relative pose the nodes have now, with
    /// `information`. Where the chain alone lets the heading wander a little at every edge,
    /// these hold it over tens of nodes. `submaps` cover the nodes in order.
    /// No edge is added across a node of `jumps` (a node `k` with `jumps[k]`: the filter's
    /// step into it is not its motion), so that a jump stays where the chain can move it.
    pub fn add_submap_edges(
        &mut self,
        submaps: &[Submap],
        information: impl Fn(usize) -> Matrix3<f64>,
        jumps: &[bool],
    ) {
        // jumps_up_to[k]: jumps at nodes 0..=k.
        let jumps_up_to: Vec<usize> = jumps
            .iter()
            .scan(0, |n, &j| {
                *n += j as usize;
                Some(*n)
            })
            .collect();
        let spans_jump = |a: usize, b: usize| {
            let (lo, hi) = (a.min(b), a.max(b));
            jumps_up_to.get(hi).copied().unwrap_or(0) > jumps_up_to.get(lo).copied().unwrap_or(0)
        };
        for (s, sm) in submaps.iter().enumerate() {
            let previous = s.checked_sub(1).map(|p| submaps[p].anchor);
            for node in sm.first..=sm.last {
                for anchor in std::iter::once(sm.anchor).chain(previous) {
                    if anchor == node || spans_jump(anchor, node) {
                        continue;
                    }
                    self.edges.push(Edge {
                        from: anchor,
                        to: node,
                        measurement: self.nodes[anchor].between(self.nodes[node]),
                        information: information(node),
                        kind: EdgeKind::Submap,
                    });
                }
            }
        }
    }

    /// Adds a loop closure: node `to` seen from node `from` is `measurement`.
    pub fn add_closure(
        &mut self,
        from: usize,
        to: usize,
        measurement: Pose2,
        information: Matrix3<f64>,
    ) {
        self.edges.push(Edge {
            from,
            to,
            measurement,
            information,
            kind: EdgeKind::Closure,
        });
    }
}

/// Error of `edge` at the node poses `xi` (its `from`) and `xj` (its `to`):
/// `z⁻¹ ⊕ (xi⁻¹ ⊕ xj)` as (x, y, θ), θ wrapped.
pub fn edge_error(edge: &Edge, xi: Pose2, xj: Pose2) -> Vector3<f64> {
    let e = edge.measurement.between(xi.between(xj));
    Vector3::new(e.x, e.y, wrap_angle(e.theta))
}

/// The error and its Jacobians with respect to `xi` and `xj` (in the (x, y, θ) of the map
/// frame), as in Grisetti et al. 2010, sec. V-A (the translational error rotated into the
/// measurement's frame).
pub fn edge_linearisation(
    edge: &Edge,
    xi: Pose2,
    xj: Pose2,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let z = edge.measurement;
    let (si, ci) = xi.theta.sin_cos();
    let (sz, cz) = z.theta.sin_cos();
    let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
    // Ri^T (tj - ti)
    let lx = ci * dx + si * dy;
    let ly = -si * dx + ci * dy;
    // d(Ri^T)/dθi (tj - ti)
    let dlx = -si * dx + ci * dy;
    let dly = -ci * dx - si * dy;
    let (ex, ey) = (lx - z.x, ly - z.y);
    let e = Vector3::new(
        cz * ex + sz * ey,
        -sz * ex + cz * ey,
        wrap_angle(xj.theta - xi.theta - z.theta),
    );
    // Rz^T Ri^T, the derivative of the translational error by tj.
    let m00 = cz * ci - sz * si;
    let m01 = cz * si + sz * ci;
    let m10 = -sz * ci - cz * si;
    let m11 = -sz * si + cz * ci;
    let a = Matrix3::new(
        -m00,
        -m01,
        cz * dlx + sz * dly,
        -m10,
        -m11,
        -sz * dlx + cz * dly,
        0.0,
        0.0,
        -1.0,
    );
    let b = Matrix3::new(m00, m01, 0.0, m10, m11, 0.0, 0.0, 0.0, 1.0);
    (e, a, b)
}

/// `eᵀ Ω e` of `edge` at `nodes`.
pub fn edge_chi2(edge: &Edge, nodes: &[Pose2]) -> f64 {
    let e = edge_error(edge, nodes[edge.from], nodes[edge.to]);
    (e.transpose() * edge.information * e)[(0, 0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn closure(from: usize, to: usize, z: Pose2) -> Edge {
        Edge {
            from,
            to,
            measurement: z,
            information: Matrix3::identity(),
            kind: EdgeKind::Closure,
        }
    }

    #[test]
    fn chain_edges_have_zero_error_at_the_initial_poses() {
        let poses = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(1.0, 0.2, 0.5),
            Pose2::new(1.5, 1.2, 2.9),
            Pose2::new(0.5, 1.4, -2.9),
        ];
        let g = PoseGraph::chain(&poses, diagonal_information(0.1, 0.01));
        assert_eq!(g.edges.len(), 3);
        for e in &g.edges {
            assert!(edge_chi2(e, &g.nodes) < 1e-18);
        }
    }

    #[test]
    fn error_is_the_measurement_seen_from_the_estimate() {
        let xi = Pose2::new(1.0, 2.0, 0.3);
        let xj = Pose2::new(2.0, 2.5, 1.0);
        let z = Pose2::new(0.5, -0.1, 0.2);
        let e = edge_error(&closure(0, 1, z), xi, xj);
        let expect = z.between(xi.between(xj));
        assert!((e.x - expect.x).abs() < 1e-12 && (e.y - expect.y).abs() < 1e-12);
        assert!((e.z - expect.theta).abs() < 1e-12);
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let xi = Pose2::new(1.0, -2.0, 2.8);
        let xj = Pose2::new(-0.5, 0.7, -2.7);
        let edge = closure(0, 1, Pose2::new(0.4, 0.9, 1.3));
        let (e0, a, b) = edge_linearisation(&edge, xi, xj);
        assert!((e0 - edge_error(&edge, xi, xj)).norm() < 1e-12);
        let h = 1e-6;
        for k in 0..3 {
            let bump = |p: Pose2, d: f64| match k {
                0 => Pose2::new(p.x + d, p.y, p.theta),
                1 => Pose2::new(p.x, p.y + d, p.theta),
                _ => Pose2::new(p.x, p.y, p.theta + d),
            };
            let da = (edge_error(&edge, bump(xi, h), xj) - edge_error(&edge, bump(xi, -h), xj))
                / (2.0 * h);
            let db = (edge_error(&edge, xi, bump(xj, h)) - edge_error(&edge, xi, bump(xj, -h)))
                / (2.0 * h);
            assert!(
                (da - a.column(k)).norm() < 1e-6,
                "d/dxi[{k}]: {da} vs {}",
                a.column(k)
            );
            assert!(
                (db - b.column(k)).norm() < 1e-6,
                "d/dxj[{k}]: {db} vs {}",
                b.column(k)
            );
        }
    }
}
