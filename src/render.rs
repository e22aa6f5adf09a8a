//! The map a trajectory implies: every scan re-inserted at its pose into a fresh grid, at
//! any resolution. The particle filter's final map and `gridslam render` both use this.

use crate::geometry::Pose2;
use crate::grid::{GridError, GridGeometry, InsertScratch, LogOddsConfig, MapLimits, TiledGrid};
use crate::log::Scan;
use crate::matching::PreparedScan;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderConfig {
    /// Cell size of the rendered map, metres.
    pub resolution_m: f64,
    /// Returns beyond this are cut to it and only clear, metres.
    pub max_usable_range_m: f64,
    /// Returns are inserted this many cells apart round the arc at least (see
    /// [`PreparedScan::thinned`]); 0 inserts every one.
    pub insert_beam_spacing_cells: f64,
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
            insert_beam_spacing_cells: cfg.insert_beam_spacing_cells,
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
    renderer.insert_all(scans)?;
    Ok(renderer.finish())
}

/// Scans ray-cast together in parallel before their updates are applied.
const BATCH: usize = 64;

/// A map rendered run by run, for scans that are not all in memory at once: inserting the
/// same scans in the same order gives the grid [`render_scans`] gives, however they are
/// split into runs.
pub struct MapRenderer {
    grid: TiledGrid,
    plans: Vec<InsertScratch>,
    max_usable_range_m: f64,
    /// [`RenderConfig::insert_beam_spacing_cells`] in metres.
    insert_spacing_m: f64,
}

impl MapRenderer {
    /// An empty map with `cfg`.
    pub fn new(cfg: &RenderConfig) -> Result<MapRenderer, RenderError> {
        let geometry =
            GridGeometry::new(cfg.resolution_m).ok_or(RenderError::Resolution(cfg.resolution_m))?;
        Ok(MapRenderer {
            grid: TiledGrid::new(geometry, &cfg.sensor, cfg.limits),
            plans: Vec::new(),
            max_usable_range_m: cfg.max_usable_range_m,
            insert_spacing_m: cfg.insert_beam_spacing_cells * cfg.resolution_m,
        })
    }

    /// Inserts each `(scan index, scan, pose)` in order. The scans are taken in batches:
    /// each batch's ray casting runs in parallel (it reads nothing of the grid), then the
    /// updates are applied in log order, so the map is the same on any number of threads.
    pub fn insert_all<'a>(
        &mut self,
        scans: impl Iterator<Item = (usize, &'a Scan, Pose2)>,
    ) -> Result<(), RenderError> {
        let (range_m, spacing_m) = (self.max_usable_range_m, self.insert_spacing_m);
        let mut batch: Vec<(usize, &Scan, Pose2)> = Vec::with_capacity(BATCH);
        let mut scans = scans.peekable();
        while scans.peek().is_some() {
            batch.clear();
            batch.extend(scans.by_ref().take(BATCH));
            let plans = &mut self.plans;
            plans.resize_with(batch.len().max(plans.len()), InsertScratch::default);
            let grid_ref = &self.grid;
            let planned: Vec<Result<(), GridError>> = batch
                .par_iter()
                .zip(plans.par_iter_mut())
                .map_init(Vec::new, |beams, (&(_, scan, pose), plan)| {
                    let prepared = PreparedScan::thinned(scan, range_m, 0, spacing_m);
                    let origin = prepared.world_beams(pose, beams);
                    grid_ref.plan_scan(origin, beams, plan)
                })
                .collect();
            let error = |k: usize, source: GridError| {
                let (index, scan, _) = batch[k];
                RenderError::Grid {
                    index,
                    line: scan.line,
                    source,
                }
            };
            for (k, result) in planned.into_iter().enumerate() {
                result.map_err(|source| error(k, source))?;
            }
            self.grid
                .apply_plans(&plans[..batch.len()])
                .map_err(|(k, source)| error(k, source))?;
        }
        Ok(())
    }

    /// The map.
    pub fn finish(self) -> TiledGrid {
        self.grid
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LaserGeometry;

    /// Scans of a robot driving along a 4 m wide corridor with a side room, enough of
    /// them to fill several batches.
    fn drive() -> (Vec<Scan>, Vec<Pose2>) {
        let geometry = LaserGeometry::for_old_format(180, 81.83);
        let (mut scans, mut poses) = (Vec::new(), Vec::new());
        for i in 0..150 {
            let pose = Pose2::new(0.2 * i as f64, 0.01 * (i % 7) as f64, 0.02 * (i % 5) as f64);
            let ranges = (0..180)
                .map(|b| {
                    let a = geometry.beam_angle(b) + pose.theta;
                    let s = a.sin().abs();
                    let r = if s > 0.05 { 2.0 / s } else { 81.83 };
                    // Every 9th beam returns nothing within the usable range.
                    if b % 9 == 0 {
                        81.83
                    } else {
                        r.min(25.0 + (b % 4) as f64)
                    }
                })
                .collect();
            scans.push(Scan::test_flaser(ranges, pose, i as f64));
            poses.push(pose);
        }
        (scans, poses)
    }

    #[test]
    fn batched_parallel_render_equals_inserting_the_scans_one_by_one() {
        let (scans, poses) = drive();
        let cfg = RenderConfig {
            resolution_m: 0.05,
            max_usable_range_m: 20.0,
            insert_beam_spacing_cells: 0.0,
            sensor: LogOddsConfig::default(),
            limits: MapLimits::default(),
        };
        let rendered = render_map(&scans, &poses, &cfg).unwrap();
        let mut one_by_one =
            TiledGrid::new(GridGeometry::new(0.05).unwrap(), &cfg.sensor, cfg.limits);
        let (mut scratch, mut beams) = (InsertScratch::default(), Vec::new());
        for (scan, &pose) in scans.iter().zip(&poses) {
            let prepared = PreparedScan::new(scan, cfg.max_usable_range_m, 0);
            let origin = prepared.world_beams(pose, &mut beams);
            one_by_one
                .insert_scan(origin, &beams, &mut scratch)
                .unwrap();
        }
        let cells = |g: &TiledGrid| -> Vec<(crate::grid::TileIndex, Vec<f32>)> {
            let mut v: Vec<_> = g
                .tiles()
                .map(|(ti, t)| {
                    (
                        ti,
                        (0..crate::grid::TILE_CELLS)
                            .map(|o| t.log_odds(o))
                            .collect(),
                    )
                })
                .collect();
            v.sort_by_key(|(ti, _)| *ti);
            v
        };
        let (a, b) = (cells(&rendered), cells(&one_by_one));
        assert!(a.len() > 4, "the drive covers several tiles");
        assert_eq!(a, b);
    }

    #[test]
    fn a_scan_beyond_the_map_limits_is_an_error_naming_the_scan() {
        let (scans, poses) = drive();
        let cfg = RenderConfig {
            resolution_m: 0.05,
            max_usable_range_m: 20.0,
            insert_beam_spacing_cells: 0.0,
            sensor: LogOddsConfig::default(),
            limits: MapLimits {
                max_extent_m: 35.0,
                ..MapLimits::default()
            },
        };
        match render_map(&scans, &poses, &cfg) {
            Err(RenderError::Grid { index, .. }) => assert!(index > 0 && index < scans.len()),
            other => panic!("expected a grid error, got {other:?}"),
        }
    }
}
