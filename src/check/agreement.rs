//! Scan-to-map agreement of one scan: does each beam end on a wall the map holds, and does
//! it pass through none?
//!
//! A beam *agrees* with the map when
//! - its endpoint (a return within the usable range) lies on or next to an occupied cell:
//!   an occupied cell within `endpoint_tolerance_m` (Chebyshev, in cells) of the endpoint
//!   cell, and
//! - its ray, up to `see_through_margin_m` before the endpoint, crosses no wall: no cell
//!   the map holds as occupied with probability above `wall_probability`. A beam that sees
//!   through a wall the map holds is the signature of a fold: two passes through the same
//!   place that the map puts in different places. The margin and the firm-wall level keep
//!   innocent beams out: a beam grazing a wall runs next to it for a while before it ends,
//!   and a person who stood still for a moment leaves weakly occupied cells that later
//!   beams cross.
//!
//! Beams cut at the usable range only have the second test; beams with no return are not
//! counted (the same beams the renderer inserts, [`PreparedScan`]).

use crate::geometry::Pose2;
use crate::grid::{
    for_each_cell_on_line_by_tile, CellIndex, Tile, TileIndex, TileLineVisitor, TiledGrid,
    WorldBeam,
};
use crate::matching::PreparedScan;
use serde::{Deserialize, Serialize};

/// Agreement counts of one scan against a map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BeamCounts {
    /// Beams counted (returns, including those cut at the usable range).
    pub beams: u64,
    /// Beams that ended in a hit within the usable range.
    pub hits: u64,
    /// Hit beams whose endpoint lies on or next to an occupied cell.
    pub endpoints_on_wall: u64,
    /// Beams whose ray crosses an occupied cell before (the tolerance before) its end.
    pub through_wall: u64,
    /// Beams that agree on both counts.
    pub agreeing: u64,
}

impl BeamCounts {
    /// Share of the hit beams whose endpoint lies on or next to an occupied cell (1 for a
    /// scan without hits).
    pub fn endpoint_share(&self) -> f64 {
        share(self.endpoints_on_wall, self.hits, 1.0)
    }

    /// Share of the beams whose ray passes through an occupied cell (0 for no beams).
    pub fn through_share(&self) -> f64 {
        share(self.through_wall, self.beams, 0.0)
    }

    /// Share of the beams that agree on both counts (1 for no beams).
    pub fn agreement(&self) -> f64 {
        share(self.agreeing, self.beams, 1.0)
    }
}

impl std::ops::Add for BeamCounts {
    type Output = BeamCounts;

    fn add(self, o: BeamCounts) -> BeamCounts {
        BeamCounts {
            beams: self.beams + o.beams,
            hits: self.hits + o.hits,
            endpoints_on_wall: self.endpoints_on_wall + o.endpoints_on_wall,
            through_wall: self.through_wall + o.through_wall,
            agreeing: self.agreeing + o.agreeing,
        }
    }
}

fn share(n: u64, of: u64, empty: f64) -> f64 {
    if of == 0 {
        empty
    } else {
        n as f64 / of as f64
    }
}

/// Counts the beams of `scan` (prepared) at `pose` that agree with `grid`, within
/// `tolerance`. `beams` is scratch memory.
pub fn scan_agreement(
    grid: &TiledGrid,
    scan: &PreparedScan,
    pose: Pose2,
    tolerance: &Tolerance,
    beams: &mut Vec<WorldBeam>,
) -> BeamCounts {
    let mut counts = BeamCounts::default();
    if !pose.is_finite() {
        return counts;
    }
    let geometry = grid.geometry();
    let origin = geometry.cell_of(scan.world_beams(pose, beams));
    for b in beams.iter() {
        let end = geometry.cell_of(b.end);
        counts.beams += 1;
        let on_wall = b.hit && occupied_near(grid, end, tolerance.endpoint_cells);
        let through = ray_crosses_wall(grid, origin, end, tolerance);
        counts.hits += u64::from(b.hit);
        counts.endpoints_on_wall += u64::from(on_wall);
        counts.through_wall += u64::from(through);
        counts.agreeing += u64::from((on_wall || !b.hit) && !through);
    }
    counts
}

/// Whether an occupied cell lies within `r` cells (Chebyshev) of `c`.
fn occupied_near(grid: &TiledGrid, c: CellIndex, r: i32) -> bool {
    if grid.is_occupied(c) {
        return true;
    }
    (-r..=r).any(|dy| (-r..=r).any(|dx| grid.is_occupied(CellIndex::new(c.x + dx, c.y + dy))))
}

/// Whether the line from `from` to `to` crosses a wall cell (log-odds above
/// `tolerance.wall_log_odds`) farther than `tolerance.margin_cells` (Chebyshev) from `to`.
///
/// On a digital line the major coordinate moves on every step and the minor one never
/// gets ahead of it, so the `k`-th cell of an `n`-step line lies `n − k` cells (Chebyshev)
/// from `to`: the cells to check are the first `n − margin`.
fn ray_crosses_wall(
    grid: &TiledGrid,
    from: CellIndex,
    to: CellIndex,
    tolerance: &Tolerance,
) -> bool {
    struct WallSearch<'a> {
        grid: &'a TiledGrid,
        tile: Option<&'a Tile>,
        /// Cells still to check.
        left: i64,
        wall_log_odds: f32,
        crossed: bool,
    }
    impl TileLineVisitor for WallSearch<'_> {
        fn enter(&mut self, t: TileIndex) {
            self.tile = self.grid.tile(t).map(|t| &**t);
        }
        #[inline(always)]
        fn cell(&mut self, offset: usize) -> bool {
            if self.left <= 0 {
                return false;
            }
            self.left -= 1;
            self.crossed = self
                .tile
                .is_some_and(|t| t.log_odds(offset) > self.wall_log_odds);
            !self.crossed
        }
    }
    let steps = (to.x as i64 - from.x as i64)
        .abs()
        .max((to.y as i64 - from.y as i64).abs());
    let mut search = WallSearch {
        grid,
        tile: None,
        left: steps - tolerance.margin_cells as i64,
        wall_log_odds: tolerance.wall_log_odds,
        crossed: false,
    };
    for_each_cell_on_line_by_tile(from, to, &mut search);
    search.crossed
}

/// The check's tolerances in cells of the map it checks against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// An endpoint agrees when an occupied cell lies within this many cells (Chebyshev).
    pub endpoint_cells: i32,
    /// A ray is checked for walls up to this many cells before its endpoint.
    pub margin_cells: i32,
    /// A cell the ray passes is a wall above this log-odds.
    pub wall_log_odds: f32,
}

impl Tolerance {
    /// The tolerances of `cfg` on a map with cells of `resolution_m`: distances rounded to
    /// cells, at least one.
    pub fn new(cfg: &super::CheckConfig, resolution_m: f64) -> Self {
        let cells = |m: f64| ((m / resolution_m).round() as i32).max(1);
        Tolerance {
            endpoint_cells: cells(cfg.endpoint_tolerance_m),
            margin_cells: cells(cfg.see_through_margin_m),
            wall_log_odds: crate::grid::log_odds_from_probability(cfg.wall_probability) as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridGeometry, InsertScratch, LogOddsConfig, MapLimits};
    use crate::log::Scan;

    /// A grid with a wall along x = `wall_x` m from y = -5 to 5 m, built by inserting
    /// scans from the origin (so free space lies in front of the wall).
    fn walled_grid(wall_x: f64) -> TiledGrid {
        let geometry = GridGeometry::new(0.05).unwrap();
        let mut grid = TiledGrid::new(geometry, &LogOddsConfig::default(), MapLimits::default());
        let mut scratch = InsertScratch::default();
        let beams: Vec<WorldBeam> = (0..=200)
            .map(|i| WorldBeam {
                end: crate::geometry::Point2::new(wall_x, -5.0 + i as f64 * 0.05),
                hit: true,
            })
            .collect();
        for _ in 0..6 {
            grid.insert_scan(crate::geometry::Point2::new(0.0, 0.0), &beams, &mut scratch)
                .unwrap();
        }
        grid
    }

    fn tol() -> Tolerance {
        Tolerance::new(&super::super::CheckConfig::default(), 0.05)
    }

    /// A scan looking along +x whose every beam reads `range_m`.
    fn scan_of(range_m: f64) -> PreparedScan {
        let scan = Scan::test_flaser(vec![range_m; 181], Pose2::IDENTITY, 0.0);
        PreparedScan::new(&scan, 80.0, 0)
    }

    #[test]
    fn beams_ending_on_the_wall_agree() {
        let grid = walled_grid(3.0);
        let mut scratch = Vec::new();
        // Look straight at the wall: only the beam facing it (±5°) is checked.
        let scan = Scan::test_flaser(
            (0..181)
                .map(|i| {
                    let a = (i as f64 - 90.0).to_radians();
                    if a.abs() < 0.5 {
                        3.0 / a.cos()
                    } else {
                        81.83
                    }
                })
                .collect(),
            Pose2::IDENTITY,
            0.0,
        );
        let prepared = PreparedScan::new(&scan, 80.0, 0);
        let c = scan_agreement(&grid, &prepared, Pose2::IDENTITY, &tol(), &mut scratch);
        assert!(c.hits > 40, "{c:?}");
        assert_eq!(c.endpoints_on_wall, c.hits, "{c:?}");
        assert_eq!(c.through_wall, 0, "{c:?}");
        assert_eq!(c.agreement(), 1.0);
    }

    #[test]
    fn beams_seeing_through_the_wall_disagree() {
        let grid = walled_grid(3.0);
        let mut scratch = Vec::new();
        // The robot sees a wall 6 m ahead where the map has one at 3 m: a fold.
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let scan = Scan::test_flaser(vec![6.0; 181], Pose2::IDENTITY, 0.0);
        let prepared = PreparedScan::new(&scan, 80.0, 0);
        let c = scan_agreement(&grid, &prepared, pose, &tol(), &mut scratch);
        // Beams within ±59° of the x axis cross the wall (|y| <= 5 at x = 3).
        assert!(c.through_wall >= 110, "{c:?}");
        assert!(c.agreement() < 0.4, "{c:?}");
        // Only beams ending next to the wall's ends (at ±59°) find it.
        assert!(c.endpoints_on_wall <= 4, "{c:?}");
    }

    #[test]
    fn endpoints_in_free_space_disagree_even_without_crossing_a_wall() {
        let grid = walled_grid(3.0);
        let mut scratch = Vec::new();
        let c = scan_agreement(&grid, &scan_of(1.5), Pose2::IDENTITY, &tol(), &mut scratch);
        assert_eq!(c.through_wall, 0);
        assert_eq!(c.endpoints_on_wall, 0);
        assert_eq!(c.agreement(), 0.0);
    }

    #[test]
    fn a_non_finite_pose_counts_no_beams() {
        let grid = walled_grid(3.0);
        let c = scan_agreement(
            &grid,
            &scan_of(1.5),
            Pose2::new(f64::NAN, 0.0, 0.0),
            &tol(),
            &mut Vec::new(),
        );
        assert_eq!(c, BeamCounts::default());
        assert_eq!(c.agreement(), 1.0);
    }
}
