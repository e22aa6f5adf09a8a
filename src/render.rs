//! The map a trajectory implies: every scan re-inserted at its pose into a fresh grid, at
//! any resolution. The particle filter's final map and `gridslam render` both use this.

use crate::geometry::Pose2;
use crate::grid::{
    GridError, GridGeometry, InsertScratch, LogOddsConfig, MapLimits, TiledGrid, WorldBeam,
};
use crate::log::Scan;
use crate::matching::PreparedScan;
use serde::{Deserialize, Serialize};

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderConfig {
    /// Cell size of the rendered map, metres.
    pub resolution_m: f64,
    /// Returns beyond this are cut to it and only clear, metres.
    pub max_usable_range_m: f64,
    /// Occupancy update.
    pub sensor: LogOddsConfig,
    /// Map size limits.
    pub limits: MapLimits,
}

impl RenderConfig {
    /// The rendering the mapper with `cfg` uses, at `resolution_m`.
    pub fn of_mapper(cfg: &crate::filter::MapperConfig, resolution_m: f64) -> Self {
        RenderConfig {
            resolution_m,
            max_usable_range_m: cfg.max_usable_range_m,
            sensor: cfg.sensor,
            limits: cfg.limits,
        }
    }
}

/// Errors of rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Different numbers of scans and poses.
    #[error("{scans} scans but {poses} poses: give one pose per scan")]
    CountMismatch {
        /// Number of scans.
        scans: usize,
        /// Number of poses.
        poses: usize,
    },
    /// Bad resolution.
    #[error("map resolution {0} m is not a positive number")]
    Resolution(f64),
    /// A scan did not fit the map.
    #[error("scan {index} (log line {line}): {source}")]
    Grid {
        /// Scan index.
        index: usize,
        /// Its log line.
        line: u64,
        /// What the grid said.
        source: GridError,
    },
}

/// Inserts `scans[i]` at `poses[i]` for every `i` into a fresh grid.
pub fn render_map(
    scans: &[Scan],
    poses: &[Pose2],
    cfg: &RenderConfig,
) -> Result<TiledGrid, RenderError> {
    if scans.len() != poses.len() {
        return Err(RenderError::CountMismatch {
            scans: scans.len(),
            poses: poses.len(),
        });
    }
    render_scans(
        scans
            .iter()
            .zip(poses)
            .enumerate()
            .map(|(i, (s, &p))| (i, s, p)),
        cfg,
    )
}

/// Inserts each `(scan index, scan, pose)` into a fresh grid (the index names the scan in
/// errors): [`render_map`] for any subset of a log's scans.
pub fn render_scans<'a>(
    scans: impl Iterator<Item = (usize, &'a Scan, Pose2)>,
    cfg: &RenderConfig,
) -> Result<TiledGrid, RenderError> {
    let mut renderer = MapRenderer::new(cfg)?;
    for (index, scan, pose) in scans {
        renderer.insert(index, scan, pose)?;
    }
    Ok(renderer.finish())
}

/// A map rendered one scan at a time, for scans that are not all in memory at once:
/// inserting the same scans in the same order gives the grid [`render_scans`] gives.
pub struct MapRenderer {
    grid: TiledGrid,
    scratch: InsertScratch,
    beams: Vec<WorldBeam>,
    max_usable_range_m: f64,
}

impl MapRenderer {
    /// An empty map with `cfg`.
    pub fn new(cfg: &RenderConfig) -> Result<MapRenderer, RenderError> {
        let geometry =
            GridGeometry::new(cfg.resolution_m).ok_or(RenderError::Resolution(cfg.resolution_m))?;
        Ok(MapRenderer {
            grid: TiledGrid::new(geometry, &cfg.sensor, cfg.limits),
            scratch: InsertScratch::default(),
            beams: Vec::new(),
            max_usable_range_m: cfg.max_usable_range_m,
        })
    }

    /// Inserts `scan` (scan `index` of the log, named in errors) at `pose`.
    pub fn insert(&mut self, index: usize, scan: &Scan, pose: Pose2) -> Result<(), RenderError> {
        let prepared = PreparedScan::new(scan, self.max_usable_range_m, 0);
        let origin = prepared.world_beams(pose, &mut self.beams);
        self.grid
            .insert_scan(origin, &self.beams, &mut self.scratch)
            .map_err(|source| RenderError::Grid {
                index,
                line: scan.line,
                source,
            })
    }

    /// The map.
    pub fn finish(self) -> TiledGrid {
        self.grid
    }
}
