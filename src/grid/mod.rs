//! The tiled copy-on-write log-odds occupancy grid.
//!
//! A [`TiledGrid`] is a growable table of square tiles behind `Arc`: cloning a grid (a
//! particle's map after resampling) copies only the pointers, and a write copies the one
//! tile it touches if that tile is shared (`Arc::make_mut`).

mod cell;
mod log_odds;
mod raycast;
mod tile;
mod tile_table;
mod tiled_grid;

pub use cell::{CellIndex, GridGeometry, TileIndex, TILE_CELLS, TILE_SIZE};
pub use log_odds::{
    is_occupied, is_occupied_raw, log_odds_from_probability, log_odds_to_raw,
    probability_from_log_odds, raw_to_log_odds, LogOddsConfig, LogOddsUpdate, LOG_ODDS_UNITS,
    OCCUPIED_LOG_ODDS,
};
pub use raycast::{for_each_cell_on_line, for_each_cell_on_line_by_tile, TileLineVisitor};
pub use tile::Tile;
pub use tile_table::TileTable;
pub use tiled_grid::{GridError, InsertScratch, MapLimits, TiledGrid, WorldBeam};
