//! The tiled, growable, copy-on-write log-odds grid.

use super::cell::{CellIndex, GridGeometry, TileIndex, TILE_CELLS, TILE_SIZE};
use super::log_odds::{is_occupied, LogOddsConfig, LogOddsUpdate};
use super::raycast::{for_each_cell_on_line_by_tile, TileLineVisitor};
use super::tile::Tile;
use super::tile_table::TileTable;
use crate::export::{CellState, OccupancyImage};
use crate::geometry::Point2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Bounds on how large a map may grow, so that a garbage pose cannot allocate gigabytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapLimits {
    /// Largest side of the mapped area, metres (in x and in y separately).
    pub max_extent_m: f64,
    /// Largest memory all particles' maps together may hold, MiB (checked by the mapper
    /// every few processed scans; shared tiles counted once).
    pub max_map_memory_mib: f64,
}

impl Default for MapLimits {
    fn default() -> Self {
        MapLimits {
            max_extent_m: 2000.0,
            max_map_memory_mib: 8192.0,
        }
    }
}

/// Errors of grid operations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The map would grow past [`MapLimits::max_extent_m`].
    #[error(
        "the map would grow to {needed_m:.0} m × {needed_y_m:.0} m to reach ({x_m:.1} m, {y_m:.1} m), \
         beyond the limit of {limit_m:.0} m (max_extent_m); the pose is probably garbage, or raise the limit"
    )]
    ExtentExceeded {
        /// Extent in x the map would need, metres.
        needed_m: f64,
        /// Extent in y the map would need, metres.
        needed_y_m: f64,
        /// World x of the point that did not fit.
        x_m: f64,
        /// World y of the point that did not fit.
        y_m: f64,
        /// The configured limit.
        limit_m: f64,
    },
    /// A non-finite coordinate was given.
    #[error("non-finite coordinate ({x}, {y}) given to the grid")]
    NotFinite {
        /// x given.
        x: f64,
        /// y given.
        y: f64,
    },
}

/// One beam for insertion: its endpoint in world coordinates, and whether it ended in a hit
/// (a return within the usable range) or only clears the cells up to the endpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldBeam {
    /// Endpoint, world metres.
    pub end: Point2,
    /// True when the endpoint cell is a hit.
    pub hit: bool,
}

/// Reusable scratch memory for [`TiledGrid::insert_scan`] (two bitmaps over the scan's
/// bounding box and the list of cells whose occupied state flipped).
#[derive(Debug, Default, Clone)]
pub struct InsertScratch {
    hit: Vec<u64>,
    seen: Vec<u64>,
    block_of_tile: Vec<u32>,
    touched: Vec<TileIndex>,
    ends: Vec<(CellIndex, bool)>,
    /// Bounding box of the planned scan's cells (inclusive).
    bounds: (CellIndex, CellIndex),
    /// Cells whose occupied state changed in the last insertion.
    pub flipped: Vec<CellIndex>,
}

/// [`TiledGrid::plan_scan`]'s view of an [`InsertScratch`] while it marks cells: the
/// blocks of the tiles touched so far, and the block of the tile the current beam is in.
struct PlanMarks<'a> {
    /// The scan's lowest tile and the width of its tile box.
    tlo: TileIndex,
    tiles_across: usize,
    /// First bit of the current tile's block.
    base: usize,
    hit: &'a mut Vec<u64>,
    seen: &'a mut Vec<u64>,
    block_of_tile: &'a mut [u32],
    touched: &'a mut Vec<TileIndex>,
}

impl TileLineVisitor for PlanMarks<'_> {
    /// Makes `t` the current tile, handing out its block on first touch.
    #[inline(never)]
    fn enter(&mut self, t: TileIndex) {
        const WORDS: usize = TILE_CELLS / 64;
        let lt = (t.y - self.tlo.y) as usize * self.tiles_across + (t.x - self.tlo.x) as usize;
        let mut block = self.block_of_tile[lt];
        if block == u32::MAX {
            block = self.touched.len() as u32;
            self.block_of_tile[lt] = block;
            self.touched.push(t);
            self.hit.resize(self.hit.len() + WORDS, 0);
            self.seen.resize(self.seen.len() + WORDS, 0);
        }
        self.base = block as usize * TILE_CELLS;
    }

    /// Marks a cell of the current tile as seen.
    #[inline(always)]
    fn cell(&mut self, offset: usize) -> bool {
        let i = self.base + offset;
        self.seen[i >> 6] |= 1 << (i & 63);
        true
    }
}

impl InsertScratch {
    /// Applies the planned updates of the tile at `block` (its index in `touched`) to
    /// `tile`: a hit or a miss for every cell the plan saw. Calls `flipped` with the offset
    /// of each cell whose occupied state changed.
    #[inline]
    fn apply_block(
        &self,
        block: usize,
        tile: &mut Tile,
        u: LogOddsUpdate,
        mut flipped: impl FnMut(usize),
    ) {
        const WORDS: usize = TILE_CELLS / 64;
        for w in 0..WORDS {
            let seen = self.seen[block * WORDS + w];
            if seen != 0 {
                tile.update_word(w, seen, self.hit[block * WORDS + w], &u, &mut flipped);
            }
        }
    }
}

/// The occupancy grid: a growable table of `Arc<Tile>` covering a rectangle of tiles.
/// Cells outside the table or in absent tiles are unknown with log-odds 0.
#[derive(Debug, Clone)]
pub struct TiledGrid {
    geometry: GridGeometry,
    update: LogOddsUpdate,
    limits: MapLimits,
    tiles: TileTable<Tile>,
}

impl TiledGrid {
    /// An empty grid.
    pub fn new(geometry: GridGeometry, sensor: &LogOddsConfig, limits: MapLimits) -> Self {
        TiledGrid {
            geometry,
            update: sensor.update(),
            limits,
            tiles: TileTable::default(),
        }
    }

    /// The world <-> cell conversion of this grid.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The tile-table rectangle: first tile, width and height in tiles.
    pub fn table_bounds(&self) -> (TileIndex, usize, usize) {
        self.tiles.bounds()
    }

    /// The tile at `t`, if it exists.
    #[inline]
    pub fn tile(&self, t: TileIndex) -> Option<&Arc<Tile>> {
        self.tiles.get(t)
    }

    /// Log-odds of a cell (0 for never-observed cells).
    #[inline]
    pub fn log_odds(&self, c: CellIndex) -> f32 {
        self.tile(c.tile())
            .map_or(0.0, |t| t.log_odds(c.offset_in_tile()))
    }

    /// Whether a cell was ever observed.
    #[inline]
    pub fn is_known(&self, c: CellIndex) -> bool {
        self.tile(c.tile())
            .is_some_and(|t| t.is_known(c.offset_in_tile()))
    }

    /// Whether a cell is occupied (probability above 0.5).
    #[inline]
    pub fn is_occupied(&self, c: CellIndex) -> bool {
        is_occupied(self.log_odds(c))
    }

    /// Grows the tile table so that it covers the cells from `lo` to `hi` (inclusive), or
    /// fails with [`GridError::ExtentExceeded`] when that would pass the map limits.
    pub fn ensure_covers(&mut self, lo: CellIndex, hi: CellIndex) -> Result<(), GridError> {
        let (tlo, thi) = (lo.tile(), hi.tile());
        if self.tiles.covers(tlo) && self.tiles.covers(thi) {
            return Ok(());
        }
        let (x0, y0, x1, y1) = self.tiles.union_bounds(tlo, thi);
        let tile_m = TILE_SIZE as f64 * self.geometry.resolution_m();
        let (w, h) = ((x1 - x0 + 1) as f64 * tile_m, (y1 - y0 + 1) as f64 * tile_m);
        // Tiles are coarse: allow the limit plus the tile rounding on both sides.
        let allowed = self.limits.max_extent_m + 2.0 * tile_m;
        if w > allowed || h > allowed {
            let far = if self.tiles.covers(tlo) { hi } else { lo };
            let p = self.geometry.cell_center(far);
            return Err(GridError::ExtentExceeded {
                needed_m: w,
                needed_y_m: h,
                x_m: p.x,
                y_m: p.y,
                limit_m: self.limits.max_extent_m,
            });
        }
        self.tiles.grow_to_cover(tlo, thi, 2);
        Ok(())
    }

    /// The tile at `t` for writing: created if absent, copied first if shared
    /// (`Arc::make_mut`). The table must already cover `t`.
    #[inline]
    fn tile_mut(&mut self, t: TileIndex) -> &mut Tile {
        self.tiles
            .get_mut(t)
            .expect("tile_mut: ensure_covers was called for this region")
    }

    /// Applies a hit or a miss to one cell; returns whether its occupied state flipped.
    /// The table must cover the cell.
    #[inline]
    fn apply(&mut self, c: CellIndex, hit: bool) -> bool {
        let u = self.update;
        let tile = self.tile_mut(c.tile());
        let o = c.offset_in_tile();
        let l = tile.raw(o);
        let nl = if hit { u.apply_hit(l) } else { u.apply_miss(l) };
        tile.set_raw(o, nl)
    }

    /// Updates one cell with a hit or miss (growing the map if needed).
    pub fn update_cell(&mut self, c: CellIndex, hit: bool) -> Result<bool, GridError> {
        self.ensure_covers(c, c)?;
        Ok(self.apply(c, hit))
    }

    /// Sets a cell's log-odds directly (tests and tools).
    pub fn set_log_odds(&mut self, c: CellIndex, l: f32) -> Result<(), GridError> {
        self.ensure_covers(c, c)?;
        self.tile_mut(c.tile()).set(c.offset_in_tile(), l);
        Ok(())
    }

    /// Inserts one scan: every cell a beam crosses gets a miss, the endpoint cell of a hit
    /// beam gets a hit. Each cell is updated at most once per scan (a cell crossed by
    /// several beams gets one miss) and a hit wins over a miss. The cells whose occupied
    /// state flipped are left in `scratch.flipped`.
    pub fn insert_scan(
        &mut self,
        origin: Point2,
        beams: &[WorldBeam],
        scratch: &mut InsertScratch,
    ) -> Result<(), GridError> {
        self.plan_scan(origin, beams, scratch)?;
        self.apply_plan(scratch)
    }

    /// The first half of [`insert_scan`](Self::insert_scan): which cells the scan updates
    /// and how, left in `scratch`, without touching the grid (so that many scans can be
    /// planned in parallel and applied in order, with the same result).
    pub fn plan_scan(
        &self,
        origin: Point2,
        beams: &[WorldBeam],
        scratch: &mut InsertScratch,
    ) -> Result<(), GridError> {
        scratch.flipped.clear();
        if !(origin.x.is_finite() && origin.y.is_finite()) {
            return Err(GridError::NotFinite {
                x: origin.x,
                y: origin.y,
            });
        }
        let o = self.geometry.cell_of(origin);
        let (mut lo, mut hi) = (o, o);
        scratch.ends.clear();
        for b in beams {
            if !(b.end.x.is_finite() && b.end.y.is_finite()) {
                return Err(GridError::NotFinite {
                    x: b.end.x,
                    y: b.end.y,
                });
            }
            let c = self.geometry.cell_of(b.end);
            lo = CellIndex::new(lo.x.min(c.x), lo.y.min(c.y));
            hi = CellIndex::new(hi.x.max(c.x), hi.y.max(c.y));
            scratch.ends.push((c, b.hit));
        }
        scratch.bounds = (lo, hi);
        // Phase 1: decide the update of every cell, at most one per cell, in two bitmaps
        // with one 64-word block per tile the scan touches (blocks are handed out on first
        // touch, so long beams through open space cost only the tiles they cross). Phase 2
        // then meets the cells grouped by tile.
        let (tlo, thi) = (lo.tile(), hi.tile());
        let InsertScratch {
            hit,
            seen,
            ends,
            block_of_tile,
            touched,
            ..
        } = scratch;
        block_of_tile.clear();
        block_of_tile.resize(
            (thi.x - tlo.x + 1) as usize * (thi.y - tlo.y + 1) as usize,
            u32::MAX,
        );
        touched.clear();
        hit.clear();
        seen.clear();
        let mut marks = PlanMarks {
            tlo,
            tiles_across: (thi.x - tlo.x + 1) as usize,
            base: 0,
            hit,
            seen,
            block_of_tile,
            touched,
        };
        for &(c, is_hit) in ends.iter() {
            if is_hit {
                marks.enter(c.tile());
                let i = marks.base + c.offset_in_tile();
                marks.hit[i >> 6] |= 1 << (i & 63);
                marks.seen[i >> 6] |= 1 << (i & 63);
            }
        }
        // The line walk says when a beam enters a tile, so the tile's block is looked up
        // only then.
        for &(end, _) in ends.iter() {
            for_each_cell_on_line_by_tile(o, end, &mut marks);
        }
        Ok(())
    }

    /// The second half of [`insert_scan`](Self::insert_scan): applies the update
    /// [`plan_scan`](Self::plan_scan) left in `scratch`, one tile at a time (one
    /// copy-on-write check per tile), and leaves the flipped cells in `scratch.flipped`.
    pub fn apply_plan(&mut self, scratch: &mut InsertScratch) -> Result<(), GridError> {
        let (lo, hi) = scratch.bounds;
        self.ensure_covers(lo, hi)?;
        let mut flipped = std::mem::take(&mut scratch.flipped);
        flipped.clear();
        let u = self.update;
        for (block, &ti) in scratch.touched.iter().enumerate() {
            let tile = self
                .tiles
                .get_mut(ti)
                .expect("insert_scan: ensure_covers covered the bounding box");
            scratch.apply_block(block, tile, u, |offset| {
                flipped.push(ti.cell(offset % TILE_SIZE, offset / TILE_SIZE));
            });
        }
        scratch.flipped = flipped;
        Ok(())
    }

    /// Applies the updates of `plans` in order, with the same cells as
    /// [`apply_plan`](Self::apply_plan) on each in turn gives, but with the tiles updated in
    /// parallel: each tile receives the plans' updates in the plans' order, and a cell's
    /// value depends only on that order. The flipped cells are not reported (the renderer
    /// needs none). On an error, the index of the first plan that did not fit the map
    /// limits; the grid is then partly updated.
    pub fn apply_plans(&mut self, plans: &[InsertScratch]) -> Result<(), (usize, GridError)> {
        for (i, p) in plans.iter().enumerate() {
            let (lo, hi) = p.bounds;
            self.ensure_covers(lo, hi).map_err(|e| (i, e))?;
        }
        // Every tile touched, in first-touch order, with the (plan, block) pairs that write it.
        let mut index_of: std::collections::HashMap<TileIndex, usize> = Default::default();
        let mut writers: Vec<(TileIndex, Vec<(usize, usize)>)> = Vec::new();
        for (i, p) in plans.iter().enumerate() {
            for (block, &ti) in p.touched.iter().enumerate() {
                let k = *index_of.entry(ti).or_insert_with(|| {
                    writers.push((ti, Vec::new()));
                    writers.len() - 1
                });
                writers[k].1.push((i, block));
            }
        }
        let mut tiles: Vec<Arc<Tile>> = writers
            .iter()
            .map(|(ti, _)| {
                self.tiles
                    .take_or_default(*ti)
                    .expect("apply_plans: ensure_covers covered every plan")
            })
            .collect();
        let u = self.update;
        tiles
            .par_iter_mut()
            .zip(writers.par_iter())
            .for_each(|(tile, (_, list))| {
                let tile = Arc::make_mut(tile);
                for &(i, block) in list {
                    plans[i].apply_block(block, tile, u, |_| {});
                }
            });
        for ((ti, _), tile) in writers.iter().zip(tiles) {
            self.tiles.put(*ti, tile);
        }
        Ok(())
    }

    /// Iterates over the tiles that exist: `(index, tile)`.
    pub fn tiles(&self) -> impl Iterator<Item = (TileIndex, &Arc<Tile>)> + '_ {
        self.tiles.iter()
    }

    /// Bounding box (inclusive) of the observed cells, or `None` for an empty map.
    pub fn known_bounds(&self) -> Option<(CellIndex, CellIndex)> {
        let mut b: Option<(CellIndex, CellIndex)> = None;
        for (ti, tile) in self.tiles() {
            if tile.known_count() == 0 {
                continue;
            }
            for o in 0..TILE_CELLS {
                if tile.is_known(o) {
                    let c = ti.cell(o % TILE_SIZE, o / TILE_SIZE);
                    b = Some(match b {
                        None => (c, c),
                        Some((lo, hi)) => (
                            CellIndex::new(lo.x.min(c.x), lo.y.min(c.y)),
                            CellIndex::new(hi.x.max(c.x), hi.y.max(c.y)),
                        ),
                    });
                }
            }
        }
        b
    }

    /// The map as a three-state image cropped to the observed area plus `margin_cells`:
    /// known and occupied (p > 0.5) → occupied, known otherwise → free, never observed →
    /// unknown.
    pub fn to_image(&self, margin_cells: i32) -> OccupancyImage {
        let res = self.geometry.resolution_m();
        let Some((lo, hi)) = self.known_bounds() else {
            return OccupancyImage::new(0, 0, res, 0.0, 0.0, CellState::Unknown);
        };
        let lo = CellIndex::new(lo.x - margin_cells, lo.y - margin_cells);
        let hi = CellIndex::new(hi.x + margin_cells, hi.y + margin_cells);
        let (w, h) = ((hi.x - lo.x + 1) as usize, (hi.y - lo.y + 1) as usize);
        let corner = self.geometry.cell_corner(lo);
        let mut img = OccupancyImage::new(w, h, res, corner.x, corner.y, CellState::Unknown);
        for row in 0..h {
            for col in 0..w {
                let c = CellIndex::new(lo.x + col as i32, lo.y + row as i32);
                if let Some(t) = self.tile(c.tile()) {
                    let o = c.offset_in_tile();
                    if t.is_known(o) {
                        img.cells[row * w + col] = if is_occupied(t.log_odds(o)) {
                            CellState::Occupied
                        } else {
                            CellState::Free
                        };
                    }
                }
            }
        }
        img
    }

    /// Number of tiles that exist.
    pub fn tile_count(&self) -> usize {
        self.tiles.present().count()
    }

    /// True when both grids hold the very same allocation for tile `t` (copy-on-write check).
    pub fn shares_tile_with(&self, other: &TiledGrid, t: TileIndex) -> bool {
        match (self.tile(t), other.tile(t)) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(res: f64) -> TiledGrid {
        TiledGrid::new(
            GridGeometry::new(res).unwrap(),
            &LogOddsConfig::default(),
            MapLimits::default(),
        )
    }

    fn beam(x: f64, y: f64, hit: bool) -> WorldBeam {
        WorldBeam {
            end: Point2::new(x, y),
            hit,
        }
    }

    #[test]
    fn ray_marks_free_cells_and_a_hit_at_the_end() {
        let mut g = grid(0.1);
        let mut s = InsertScratch::default();
        g.insert_scan(Point2::new(0.05, 0.05), &[beam(1.05, 0.05, true)], &mut s)
            .unwrap();
        for x in 0..10 {
            assert!(g.is_known(CellIndex::new(x, 0)));
            assert!(!g.is_occupied(CellIndex::new(x, 0)), "cell {x} free");
        }
        assert!(g.is_occupied(CellIndex::new(10, 0)));
        assert!(!g.is_known(CellIndex::new(11, 0)));
        assert_eq!(s.flipped, vec![CellIndex::new(10, 0)]);
    }

    #[test]
    fn a_beam_without_return_only_clears() {
        let mut g = grid(0.1);
        let mut s = InsertScratch::default();
        g.insert_scan(Point2::new(0.05, 0.05), &[beam(-1.0, 0.05, false)], &mut s)
            .unwrap();
        assert!(g.is_known(CellIndex::new(-10, 0)));
        assert!(!g.is_occupied(CellIndex::new(-10, 0)));
        assert!(g.log_odds(CellIndex::new(-10, 0)) < 0.0);
    }

    #[test]
    fn each_cell_is_updated_once_per_scan_and_hits_win() {
        let mut g = grid(0.1);
        let u = LogOddsConfig::default().update();
        let mut s = InsertScratch::default();
        // Three beams along the same line: the shared cells get one miss only; the first
        // beam's endpoint (1.0 m) is crossed by the longer beams but stays a hit.
        let beams = [
            beam(1.05, 0.05, true),
            beam(2.05, 0.05, true),
            beam(2.05, 0.06, true),
        ];
        g.insert_scan(Point2::new(0.05, 0.05), &beams, &mut s)
            .unwrap();
        assert_eq!(
            g.log_odds(CellIndex::new(5, 0)),
            crate::grid::raw_to_log_odds(u.miss)
        );
        assert_eq!(
            g.log_odds(CellIndex::new(10, 0)),
            crate::grid::raw_to_log_odds(u.hit)
        );
        assert_eq!(
            g.log_odds(CellIndex::new(20, 0)),
            crate::grid::raw_to_log_odds(u.hit)
        );
    }

    #[test]
    fn grid_grows_in_every_direction_and_keeps_cells() {
        let mut g = grid(0.05);
        g.update_cell(CellIndex::new(3, 3), true).unwrap();
        g.update_cell(CellIndex::new(-500, 700), true).unwrap();
        g.update_cell(CellIndex::new(900, -130), false).unwrap();
        assert!(g.is_occupied(CellIndex::new(3, 3)));
        assert!(g.is_occupied(CellIndex::new(-500, 700)));
        assert!(g.is_known(CellIndex::new(900, -130)));
        assert!(!g.is_known(CellIndex::new(0, 0)));
        assert_eq!(g.tile_count(), 3);
    }

    #[test]
    fn garbage_pose_is_a_clear_error_not_an_allocation() {
        let mut g = grid(0.05);
        let mut s = InsertScratch::default();
        let err = g
            .insert_scan(Point2::new(0.0, 0.0), &[beam(1.0e7, 0.0, true)], &mut s)
            .unwrap_err();
        assert!(matches!(err, GridError::ExtentExceeded { .. }));
        assert!(err.to_string().contains("max_extent_m"));
        assert!(g.tiles.slot_count() < 10);
        let err = g
            .insert_scan(Point2::new(f64::NAN, 0.0), &[], &mut s)
            .unwrap_err();
        assert!(matches!(err, GridError::NotFinite { .. }));
    }

    #[test]
    fn written_clone_leaves_its_sibling_unchanged_and_shares_untouched_tiles() {
        let mut a = grid(0.05);
        a.update_cell(CellIndex::new(1, 1), true).unwrap();
        a.update_cell(CellIndex::new(100, 1), true).unwrap();
        let mut b = a.clone();
        let (t0, t1) = (CellIndex::new(1, 1).tile(), CellIndex::new(100, 1).tile());
        assert!(a.shares_tile_with(&b, t0) && a.shares_tile_with(&b, t1));
        b.update_cell(CellIndex::new(2, 1), true).unwrap();
        assert!(b.is_occupied(CellIndex::new(2, 1)));
        assert!(!a.is_known(CellIndex::new(2, 1)), "sibling unchanged");
        assert!(!a.shares_tile_with(&b, t0), "written tile was copied");
        assert!(
            a.shares_tile_with(&b, t1),
            "untouched tile is the same allocation"
        );
    }

    #[test]
    fn image_export_crops_to_known_area_with_margin() {
        let mut g = grid(0.1);
        g.update_cell(CellIndex::new(-3, 2), true).unwrap();
        g.update_cell(CellIndex::new(4, 5), false).unwrap();
        let img = g.to_image(1);
        assert_eq!((img.width, img.height), (10, 6));
        assert!((img.origin_x_m - -0.4).abs() < 1e-12 && (img.origin_y_m - 0.1).abs() < 1e-12);
        assert_eq!(img.state_at(-0.25, 0.25), CellState::Occupied);
        assert_eq!(img.state_at(0.45, 0.55), CellState::Free);
        assert_eq!(img.state_at(0.05, 0.35), CellState::Unknown);
    }
}
