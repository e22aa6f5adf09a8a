//! Map, preview and trajectory output, and map_server import.

mod map_image;

pub use map_image::{CellState, OccupancyImage};
