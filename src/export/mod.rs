//! Map, preview and trajectory output, and map_server import.

pub mod atomic;
mod error;
mod map_image;
pub mod map_server;
pub mod preview;
pub mod trajectory;

pub use atomic::{write_atomically, write_bytes_atomically, write_seekable_atomically};
pub use error::ExportError;
pub use map_image::{CellState, OccupancyImage};
pub use map_server::{load_map, save_map, MapMode, MapYaml};
pub use preview::{
    save_preview, save_preview_overlaid, PreviewLink, CLOSURE_RGB, REJECTED_CLOSURE_RGB,
};
pub use trajectory::{format_tum, poses_for_scans, read_tum, write_tum, StampedPose};
