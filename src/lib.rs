//! # gridslam
//!
//! Offline 2D occupancy-grid SLAM from laser logs: a grid-based Rao-Blackwellized particle
//! filter in the style of GMapping (Grisetti, Stachniss, Burgard 2005/2007).
#![warn(missing_docs)]

pub mod eval;
pub mod export;
pub mod filter;
pub mod geometry;
pub mod grid;
pub mod log;
pub mod matching;
pub mod output;
pub mod render;
pub mod sim;
pub mod slam;
pub mod sweep;

pub use geometry::{wrap_angle, Point2, Pose2};
