//! Map, preview and trajectory output, and map_server import.

pub mod atomic;
mod error;
mod map_image;

pub use atomic::{write_atomically, write_bytes_atomically};
pub use error::ExportError;
pub use map_image::{CellState, OccupancyImage};
