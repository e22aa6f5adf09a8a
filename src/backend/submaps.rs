//! Submaps: consecutive stretches of the best particle's processed scans, each rendered
//! into its own grid, and the precomputed grids a closure search runs on (Hess 2016,
//! sec. III-B and V-B).

use super::closures::SensorSettings;
use super::config::BackendConfig;
use crate::geometry::Pose2;
use crate::grid::{CellIndex, TiledGrid};
use crate::log::Scan;
use crate::matching::{FieldConfig, LikelihoodField, PrecomputedGrids};
use crate::render::{render_scans, RenderConfig, RenderError};

/// A stretch of nodes `first..=last` (indices into the processed poses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Submap {
    /// First node.
    pub first: usize,
    /// Last node.
    pub last: usize,
    /// The node the closures found on this submap are attached to (its middle).
    pub anchor: usize,
}

/// Cuts the trajectory into submaps of about `cfg.submap_length_m` of path each;
/// `path_m[k]` is the path length from node 0 to node `k`.
pub fn split_into_submaps(path_m: &[f64], cfg: &BackendConfig) -> Vec<Submap> {
    let mut out = Vec::new();
    let mut first = 0;
    for k in 0..path_m.len() {
        let last_node = k + 1 == path_m.len();
        if path_m[k] - path_m[first] >= cfg.submap_length_m || last_node {
            out.push(Submap {
                first,
                last: k,
                anchor: (first + k) / 2,
            });
            first = k + 1;
        }
    }
    out
}

/// The grids one submap is searched on: its likelihood field (for the hill climb that
/// refines a closure) and the max-pooled stack of the field (for branch and bound).
#[derive(Debug, Clone)]
pub struct SubmapGrids {
    /// Likelihood field of the submap's grid.
    pub field: LikelihoodField,
    /// Precomputed grids of that field.
    pub grids: PrecomputedGrids,
}

/// Renders the scans of `submap` at their node poses (in the map frame of the filter's
/// trajectory) and precomputes its search grids.
pub fn render_submap(
    submap: &Submap,
    node_scans: &[&Scan],
    nodes: &[(usize, Pose2)],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<SubmapGrids, RenderError> {
    let (grid, field) = render_submap_field(submap, node_scans, nodes, cfg, settings)?;
    let patch = match grid.known_bounds() {
        Some((lo, hi)) => {
            let m = field.radius_cells();
            field.score_patch(
                CellIndex::new(lo.x - m, lo.y - m),
                CellIndex::new(hi.x + m, hi.y + m),
            )
        }
        None => field.score_patch(CellIndex::new(0, 0), CellIndex::new(-1, -1)),
    };
    let grids = PrecomputedGrids::new(&patch, cfg.bnb_depth);
    Ok(SubmapGrids { field, grids })
}

/// The grid of `submap`'s scans at their node poses and its likelihood field (sigma
/// `cfg.field_sigma_m`), without the search grids.
pub fn render_submap_field(
    submap: &Submap,
    node_scans: &[&Scan],
    nodes: &[(usize, Pose2)],
    cfg: &BackendConfig,
    settings: &SensorSettings,
) -> Result<(TiledGrid, LikelihoodField), RenderError> {
    let render_cfg = RenderConfig {
        resolution_m: cfg.resolution_m,
        max_usable_range_m: settings.max_usable_range_m,
        insert_beam_spacing_cells: settings.insert_beam_spacing_cells,
        sensor: settings.sensor,
        limits: settings.limits,
    };
    let grid = render_scans(
        nodes[submap.first..=submap.last]
            .iter()
            .zip(&node_scans[submap.first..=submap.last])
            .map(|(&(i, pose), &scan)| (i, scan, pose)),
        &render_cfg,
    )?;
    let field = LikelihoodField::from_grid(
        &grid,
        &FieldConfig {
            sigma_m: cfg.field_sigma_m,
            cutoff_sigmas: 3.0,
        },
    );
    Ok((grid, field))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn submaps_cover_every_node_once_in_order() {
        let path: Vec<f64> = (0..95).map(|k| k as f64 * 0.5).collect();
        let cfg = BackendConfig {
            submap_length_m: 10.0,
            ..Default::default()
        };
        let s = split_into_submaps(&path, &cfg);
        assert_eq!(s[0].first, 0);
        assert_eq!(s.last().unwrap().last, 94);
        for w in s.windows(2) {
            assert_eq!(w[1].first, w[0].last + 1);
        }
        for m in &s {
            assert!(m.first <= m.anchor && m.anchor <= m.last);
            assert!(path[m.last] - path[m.first] <= 10.0 + 1e-9);
        }
        assert_eq!(s.len(), 5);
    }
}
