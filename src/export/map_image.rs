//! A three-state raster map in the ROS map_server frame: the common currency of export,
//! import, the simulator's worlds and map evaluation.

use serde::{Deserialize, Serialize};

/// State of one cell of an [`OccupancyImage`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CellState {
    /// Observed free.
    Free,
    /// Observed occupied.
    Occupied,
    /// Never observed, or observed but undecided.
    Unknown,
}

/// A raster map with map_server geometry.
///
/// Cell `(col, row)` with `row = 0` the **bottom** row (smallest y) covers
/// `[origin_x + col*res, origin_x + (col+1)*res) × [origin_y + row*res, origin_y + (row+1)*res)`.
/// (The PGM file stores the top row first; the conversion happens in the map_server module.)
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyImage {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// Cell size, metres.
    pub resolution_m: f64,
    /// World x of the lower-left corner of the lower-left cell, metres.
    pub origin_x_m: f64,
    /// World y of the lower-left corner of the lower-left cell, metres.
    pub origin_y_m: f64,
    /// Yaw of the map in the world (map_server's third origin value), radians. gridslam
    /// writes 0; maps with another yaw are loaded but evaluated only where it is 0.
    pub origin_yaw_rad: f64,
    /// `width * height` cells, row-major, bottom row first.
    pub cells: Vec<CellState>,
}

impl OccupancyImage {
    /// A map of `width × height` cells, all `fill`.
    pub fn new(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_x_m: f64,
        origin_y_m: f64,
        fill: CellState,
    ) -> Self {
        OccupancyImage {
            width,
            height,
            resolution_m,
            origin_x_m,
            origin_y_m,
            origin_yaw_rad: 0.0,
            cells: vec![fill; width * height],
        }
    }

    /// State of cell `(col, row)` (row 0 = bottom), `None` outside the map.
    #[inline]
    pub fn get(&self, col: i64, row: i64) -> Option<CellState> {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return None;
        }
        Some(self.cells[row as usize * self.width + col as usize])
    }

    /// Sets cell `(col, row)`; ignored outside the map.
    #[inline]
    pub fn set(&mut self, col: i64, row: i64, state: CellState) {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return;
        }
        let w = self.width;
        self.cells[row as usize * w + col as usize] = state;
    }

    /// The cell containing world point `(x, y)`, as `(col, row)` (may be outside the map).
    #[inline]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        (
            ((x_m - self.origin_x_m) / self.resolution_m).floor() as i64,
            ((y_m - self.origin_y_m) / self.resolution_m).floor() as i64,
        )
    }

    /// World coordinates of the centre of cell `(col, row)`.
    #[inline]
    pub fn cell_center(&self, col: i64, row: i64) -> (f64, f64) {
        (
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }

    /// State at world point `(x, y)`; `Unknown` outside the map.
    pub fn state_at(&self, x_m: f64, y_m: f64) -> CellState {
        let (c, r) = self.cell_of(x_m, y_m);
        self.get(c, r).unwrap_or(CellState::Unknown)
    }

    /// Number of cells in state `s`.
    pub fn count(&self, s: CellState) -> usize {
        self.cells.iter().filter(|&&c| c == s).count()
    }
}
