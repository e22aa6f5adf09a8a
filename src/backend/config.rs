//! Settings of the back end, the `[backend]` table of the configuration.

use super::solver::RobustLoss;
use serde::{Deserialize, Serialize};

/// Submaps, loop-closure search and pose-graph optimisation behind the filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackendConfig {
    /// Whether to run the back end at all (`--no-loop-closure` turns it off).
    pub enabled: bool,
    /// Path length of the processed scans that make one submap, metres.
    pub submap_length_m: f64,
    /// Cell size of the submaps' grids the closures are searched on, metres.
    pub resolution_m: f64,
    /// Sigma of the submaps' likelihood fields the closures are scored on, metres.
    pub field_sigma_m: f64,
    /// Levels of precomputed max-pooled grids (Hess 2016 sec. V-B); the coarsest level
    /// pools `2^(depth-1)` cells.
    pub bnb_depth: usize,
    /// A submap is a candidate for a scan only when the trajectory between the submap's
    /// end and the scan is at least this long, metres.
    pub min_loop_path_m: f64,
    /// Search closures for every N-th processed scan (1 = every one).
    pub node_stride: usize,
    /// At most this many submaps are tried per scan, the nearest first.
    pub max_candidates_per_node: usize,
    /// A submap is tried when one of its poses lies within this distance of the scan's
    /// pose plus the search window, metres.
    pub max_distance_m: f64,
    /// Half-width of the search window in x and y at zero path since the submap, metres.
    pub window_linear_m: f64,
    /// Growth of the linear window per metre driven since the submap (odometry
    /// uncertainty), metres per metre.
    pub window_linear_per_m: f64,
    /// Largest linear half-width, metres.
    pub window_linear_max_m: f64,
    /// Half-width of the heading window at zero path, radians.
    pub window_angular_rad: f64,
    /// Growth of the heading window per metre driven since the submap, radians per metre.
    pub window_angular_per_m: f64,
    /// Largest heading half-width, radians.
    pub window_angular_max_rad: f64,
    /// A closure is accepted only when its branch-and-bound score (mean field value at the
    /// scan's endpoints, in [0, 1]) reaches this.
    pub min_score: f64,
    /// Use every (N+1)-th hit beam of a scan for the closure search.
    pub beam_skip: usize,
    /// Whether every node is also tied to the anchors of its own submap and the previous
    /// one (with the consecutive edges' information), not only to its neighbours.
    pub submap_edges: bool,
    /// Standard deviation of a consecutive edge (the filter's relative pose), metres.
    pub sequential_sigma_m: f64,
    /// ... and in heading, radians.
    pub sequential_sigma_rad: f64,
    /// Whether each consecutive edge takes its information from the filter's own
    /// uncertainty about that step, the scatter of the particles' matched steps
    /// (`StepStats::step_covariance`), instead of `sequential_sigma_m` and
    /// `sequential_sigma_rad`: stiff where the scans pinned the pose, soft where they did
    /// not. Steps without a scatter (fewer than three particles matched) keep the fixed
    /// sigmas.
    pub sequential_from_spread: bool,
    /// The scatter's standard deviations are multiplied by this before use.
    pub spread_scale: f64,
    /// Whether the submap edges into a node take that node's consecutive edge's
    /// information (from the scatter) rather than the fixed sigmas.
    pub submap_edges_from_spread: bool,
    /// Added in quadrature to the scatter's standard deviation in x and y, metres: what the
    /// particles share and so cannot show (their maps are built from the same scans).
    pub spread_floor_m: f64,
    /// ... and in heading, radians.
    pub spread_floor_rad: f64,
    /// Standard deviation of a loop closure, metres.
    pub closure_sigma_m: f64,
    /// ... and in heading, radians.
    pub closure_sigma_rad: f64,
    /// Robust loss on the closures: `huber` or `cauchy`.
    pub loss: RobustLoss,
    /// Scale of the robust loss, in standard deviations of the closure.
    pub loss_scale: f64,
    /// After optimising, a closure whose error is still above this many standard
    /// deviations (`√χ²`) is rejected and the graph solved again without it.
    pub outlier_sigmas: f64,
    /// Closures the first solve rejected that ask for the same correction, into one
    /// submap from at least this many nodes, are tried together and kept when the graph
    /// can take them (the loop the filter failed to close; see "Closure groups" in the
    /// README).
    pub min_group_closures: usize,
    /// A closure that asks for a correction the chain does not have (more than
    /// `outlier_sigmas` off at the filter's poses) and that no other scan's closure into
    /// the same submap agrees with is left out of the first solve, and joins only if the
    /// solution without it agrees with it (see "Lone closures" in the README).
    pub hold_lone_closures: bool,
    /// A stretch of path as long as a submap whose scans' information in one direction is
    /// below this share of the strongest direction's (the curvature of the matching score,
    /// summed over the stretch) does not fix that direction: there the consecutive edges
    /// take the odometry's step along it (see "A plain corridor on the 1 km loop" in the
    /// README). 0 turns it off.
    pub degenerate_ratio: f64,
    /// Nodes before a node whose scans make the map its relocalisation test matches it on
    /// (see "Steps where the filter relocalised" in the README). 0, the default, turns the
    /// test off: where the drift a relocalisation corrects built up only just before it,
    /// the chain spreads the correction over the whole loop (10 is the measured setting).
    pub relocalisation_nodes: usize,
    /// Where the filter's pose loses at least this share of the scan's fit on that map
    /// (against the scan's best match there), the filter relocalised: the consecutive
    /// edge takes the local match's step.
    pub relocalisation_lost_fit: f64,
    /// Largest number of Levenberg–Marquardt iterations per solve.
    pub max_iterations: u32,
}

impl Default for BackendConfig {
    fn default() -> Self {
        BackendConfig {
            enabled: true,
            submap_length_m: 15.0,
            resolution_m: 0.05,
            field_sigma_m: 0.05,
            bnb_depth: 7,
            min_loop_path_m: 30.0,
            node_stride: 3,
            max_candidates_per_node: 2,
            max_distance_m: 3.0,
            window_linear_m: 0.5,
            window_linear_per_m: 0.01,
            window_linear_max_m: 4.0,
            window_angular_rad: 0.1,
            window_angular_per_m: 0.001,
            window_angular_max_rad: 0.3,
            min_score: 0.55,
            beam_skip: 1,
            submap_edges: true,
            sequential_sigma_m: 0.05,
            sequential_sigma_rad: 0.01,
            sequential_from_spread: false,
            spread_scale: 1.0,
            submap_edges_from_spread: true,
            spread_floor_m: 0.01,
            spread_floor_rad: 0.002,
            closure_sigma_m: 0.05,
            closure_sigma_rad: 0.02,
            loss: RobustLoss::Cauchy,
            loss_scale: 1.0,
            outlier_sigmas: 3.0,
            min_group_closures: 3,
            hold_lone_closures: true,
            degenerate_ratio: 0.15,
            relocalisation_nodes: 0,
            relocalisation_lost_fit: 0.4,
            max_iterations: 30,
        }
    }
}

impl BackendConfig {
    /// Checks the ranges; the error names the key (as `backend.<key>`).
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64, hi: f64| -> Result<(), String> {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(format!("backend.{name} is {v}, must lie in (0, {hi}]"))
            }
        };
        let non_neg = |name: &str, v: f64, hi: f64| -> Result<(), String> {
            if v.is_finite() && (0.0..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("backend.{name} is {v}, must lie in [0, {hi}]"))
            }
        };
        pos("submap_length_m", self.submap_length_m, 10_000.0)?;
        pos("resolution_m", self.resolution_m, 1.0)?;
        pos("field_sigma_m", self.field_sigma_m, 1.0)?;
        if !(1..=12).contains(&self.bnb_depth) {
            return Err(format!(
                "backend.bnb_depth is {}, must lie in [1, 12]",
                self.bnb_depth
            ));
        }
        non_neg("min_loop_path_m", self.min_loop_path_m, 1e6)?;
        if !(1..=1000).contains(&self.node_stride) {
            return Err(format!(
                "backend.node_stride is {}, must lie in [1, 1000]",
                self.node_stride
            ));
        }
        if !(1..=100).contains(&self.max_candidates_per_node) {
            return Err(format!(
                "backend.max_candidates_per_node is {}, must lie in [1, 100]",
                self.max_candidates_per_node
            ));
        }
        non_neg("max_distance_m", self.max_distance_m, 1000.0)?;
        non_neg("window_linear_m", self.window_linear_m, 100.0)?;
        non_neg("window_linear_per_m", self.window_linear_per_m, 1.0)?;
        non_neg("window_linear_max_m", self.window_linear_max_m, 100.0)?;
        non_neg("window_angular_rad", self.window_angular_rad, 3.2)?;
        non_neg("window_angular_per_m", self.window_angular_per_m, 1.0)?;
        non_neg("window_angular_max_rad", self.window_angular_max_rad, 3.2)?;
        non_neg("min_score", self.min_score, 1.0)?;
        if self.beam_skip > 100 {
            return Err(format!(
                "backend.beam_skip is {}, must lie in [0, 100]",
                self.beam_skip
            ));
        }
        pos("sequential_sigma_m", self.sequential_sigma_m, 100.0)?;
        pos("sequential_sigma_rad", self.sequential_sigma_rad, 10.0)?;
        pos("spread_scale", self.spread_scale, 1000.0)?;
        pos("spread_floor_m", self.spread_floor_m, 100.0)?;
        pos("spread_floor_rad", self.spread_floor_rad, 10.0)?;
        pos("closure_sigma_m", self.closure_sigma_m, 100.0)?;
        pos("closure_sigma_rad", self.closure_sigma_rad, 10.0)?;
        pos("loss_scale", self.loss_scale, 1e6)?;
        pos("outlier_sigmas", self.outlier_sigmas, 1e6)?;
        if !(2..=1_000_000).contains(&self.min_group_closures) {
            return Err(format!(
                "backend.min_group_closures is {}, must lie in [2, 1000000]",
                self.min_group_closures
            ));
        }
        non_neg("degenerate_ratio", self.degenerate_ratio, 1.0)?;
        if self.relocalisation_nodes > 1000 {
            return Err(format!(
                "backend.relocalisation_nodes is {}, must lie in [0, 1000]",
                self.relocalisation_nodes
            ));
        }
        pos("relocalisation_lost_fit", self.relocalisation_lost_fit, 1.0)?;
        if self.max_iterations == 0 || self.max_iterations > 1000 {
            return Err(format!(
                "backend.max_iterations is {}, must lie in [1, 1000]",
                self.max_iterations
            ));
        }
        Ok(())
    }

    /// The search window's half-widths (linear metres, angular radians) for a scan
    /// `path_since_m` metres of trajectory after the submap.
    pub fn window_at(&self, path_since_m: f64) -> (f64, f64) {
        (
            (self.window_linear_m + self.window_linear_per_m * path_since_m)
                .min(self.window_linear_max_m),
            (self.window_angular_rad + self.window_angular_per_m * path_since_m)
                .min(self.window_angular_max_rad),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_the_key() {
        assert!(BackendConfig::default().validate().is_ok());
        let bad = BackendConfig {
            min_score: 1.5,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .starts_with("backend.min_score "));
    }

    #[test]
    fn window_grows_with_the_path_and_stops_at_its_maximum() {
        let c = BackendConfig::default();
        let (l0, a0) = c.window_at(0.0);
        let (l1, a1) = c.window_at(100.0);
        assert!(l1 > l0 && a1 > a0);
        let (lmax, amax) = c.window_at(1e6);
        assert_eq!(
            (lmax, amax),
            (c.window_linear_max_m, c.window_angular_max_rad)
        );
    }
}
