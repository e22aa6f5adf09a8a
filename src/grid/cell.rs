//! Cell and tile indices, and the one place where world coordinates become cells.

use crate::geometry::Point2;
use serde::{Deserialize, Serialize};

/// log2 of the tile side in cells.
pub const TILE_SHIFT: u32 = 6;
/// Tile side in cells (64).
pub const TILE_SIZE: usize = 1 << TILE_SHIFT;
/// Cells per tile.
pub const TILE_CELLS: usize = TILE_SIZE * TILE_SIZE;
const TILE_MASK: i32 = (TILE_SIZE as i32) - 1;

/// Integer index of a grid cell. Cell `(x, y)` covers
/// `[x·res, (x+1)·res) × [y·res, (y+1)·res)` in world metres; negative indices are fine.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord, Serialize, Deserialize,
)]
pub struct CellIndex {
    /// Column.
    pub x: i32,
    /// Row (grows with world y).
    pub y: i32,
}

impl CellIndex {
    /// A cell index.
    #[inline]
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }

    /// The tile holding this cell.
    #[inline]
    pub fn tile(self) -> TileIndex {
        TileIndex {
            x: self.x >> TILE_SHIFT,
            y: self.y >> TILE_SHIFT,
        }
    }

    /// Offset of this cell inside its tile (row-major, `0..TILE_CELLS`).
    #[inline]
    pub fn offset_in_tile(self) -> usize {
        (((self.y & TILE_MASK) as usize) << TILE_SHIFT) | (self.x & TILE_MASK) as usize
    }
}

/// Integer index of a tile: tile `(x, y)` holds cells `x·64 .. x·64+63` (and the same in y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TileIndex {
    /// Tile column.
    pub x: i32,
    /// Tile row.
    pub y: i32,
}

impl TileIndex {
    /// The cell at offset `(dx, dy)` inside this tile.
    #[inline]
    pub fn cell(self, dx: usize, dy: usize) -> CellIndex {
        debug_assert!(dx < TILE_SIZE && dy < TILE_SIZE);
        CellIndex::new(
            (self.x << TILE_SHIFT) + dx as i32,
            (self.y << TILE_SHIFT) + dy as i32,
        )
    }
}

/// Resolution of a grid and the world <-> cell conversion. The world origin is the corner of
/// cell (0, 0). Nothing else in gridslam converts between metres and cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    resolution_m: f64,
    inv_resolution: f64,
}

impl GridGeometry {
    /// A geometry with square cells of `resolution_m` metres. Returns `None` unless
    /// `resolution_m` is finite and positive.
    pub fn new(resolution_m: f64) -> Option<Self> {
        (resolution_m.is_finite() && resolution_m > 0.0).then(|| GridGeometry {
            resolution_m,
            inv_resolution: 1.0 / resolution_m,
        })
    }

    /// Cell side, metres.
    #[inline]
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// `1 / resolution`, cells per metre.
    #[inline]
    pub fn cells_per_m(&self) -> f64 {
        self.inv_resolution
    }

    /// The cell containing a world point. Coordinates far outside `i32` saturate (the grid's
    /// extent limit rejects them).
    #[inline]
    pub fn cell_of(&self, p: Point2) -> CellIndex {
        CellIndex::new(
            (p.x * self.inv_resolution).floor() as i32,
            (p.y * self.inv_resolution).floor() as i32,
        )
    }

    /// A world point in continuous cell units (cell (i, j) spans [i, i+1) × [j, j+1)).
    #[inline]
    pub fn to_cell_units(&self, p: Point2) -> (f64, f64) {
        (p.x * self.inv_resolution, p.y * self.inv_resolution)
    }

    /// World coordinates of a cell's centre.
    #[inline]
    pub fn cell_center(&self, c: CellIndex) -> Point2 {
        Point2::new(
            (c.x as f64 + 0.5) * self.resolution_m,
            (c.y as f64 + 0.5) * self.resolution_m,
        )
    }

    /// World coordinates of a cell's lower-left corner.
    #[inline]
    pub fn cell_corner(&self, c: CellIndex) -> Point2 {
        Point2::new(
            c.x as f64 * self.resolution_m,
            c.y as f64 * self.resolution_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_coordinates_map_to_negative_cells() {
        let g = GridGeometry::new(0.05).unwrap();
        assert_eq!(
            g.cell_of(Point2::new(-0.01, -0.051)),
            CellIndex::new(-1, -2)
        );
        assert_eq!(g.cell_of(Point2::new(0.0, 0.049)), CellIndex::new(0, 0));
        assert_eq!(g.cell_of(Point2::new(0.1, -0.0)), CellIndex::new(2, 0));
    }

    #[test]
    fn cell_center_round_trips_through_cell_of() {
        let g = GridGeometry::new(0.1).unwrap();
        for x in -70..70 {
            for y in [-65, -64, -63, -1, 0, 1, 63, 64, 65] {
                let c = CellIndex::new(x, y);
                assert_eq!(g.cell_of(g.cell_center(c)), c);
            }
        }
    }

    #[test]
    fn tile_borders_split_at_multiples_of_the_tile_size() {
        assert_eq!(CellIndex::new(63, 0).tile(), TileIndex { x: 0, y: 0 });
        assert_eq!(CellIndex::new(64, 0).tile(), TileIndex { x: 1, y: 0 });
        assert_eq!(CellIndex::new(-1, -64).tile(), TileIndex { x: -1, y: -1 });
        assert_eq!(CellIndex::new(-65, 0).tile(), TileIndex { x: -2, y: 0 });
        assert_eq!(CellIndex::new(-1, -1).offset_in_tile(), TILE_CELLS - 1);
        assert_eq!(CellIndex::new(-64, -64).offset_in_tile(), 0);
        let t = TileIndex { x: -2, y: 3 };
        for (dx, dy) in [(0, 0), (63, 0), (5, 63)] {
            let c = t.cell(dx, dy);
            assert_eq!(c.tile(), t);
            assert_eq!(c.offset_in_tile(), dy * TILE_SIZE + dx);
        }
    }

    #[test]
    fn invalid_resolutions_are_refused() {
        assert!(GridGeometry::new(0.0).is_none());
        assert!(GridGeometry::new(-0.05).is_none());
        assert!(GridGeometry::new(f64::NAN).is_none());
        assert!(GridGeometry::new(f64::INFINITY).is_none());
    }
}
