//! # gridslam
//!
//! Offline 2D occupancy-grid SLAM from laser logs: a grid-based Rao-Blackwellized particle
//! filter in the style of GMapping (Grisetti, Stachniss, Burgard, "Improved Techniques for
//! Grid Mapping with Rao-Blackwellized Particle Filters", IEEE T-RO 2007).
//!
//! Every particle carries its own log-odds occupancy grid in shared, tiled, copy-on-write
//! storage ([`grid`]) and its likelihood field ([`matching`]); a hill-climbing scan matcher
//! corrects the odometry before weighting; resampling happens only when Neff drops below
//! half the particles ([`filter`]). The best particle's trajectory then gives every scan a
//! pose, each refined against the final map, and the final map is rendered from them
//! ([`slam`], [`render`]). Last, [`check`] lays every scan onto the final map and says
//! where they disagree: the stretches of the run where the map is probably folded.
//!
//! Data flow: [`log`] (CARMEN reader) → [`slam::map_scans`] → [`export`] (map_server PGM +
//! YAML, PNG preview, TUM trajectory). [`sim`] makes logs with ground truth, [`eval`]
//! scores results (relations metric, ATE/RPE, map quality) and [`sweep`] benchmarks
//! particle count against quality and time.
//!
//! ```
//! use gridslam::filter::MapperConfig;
//! use gridslam::sim::{office_route, office_world, simulate, Route, SimConfig};
//! use gridslam::slam::map_scans;
//!
//! // A short simulated drive through the office world...
//! let world = office_world();
//! let route = Route::new(office_route()[..3].to_vec()).unwrap();
//! let sim = simulate(&world, &route, &SimConfig::default()).unwrap();
//! // ...mapped with 5 particles.
//! let cfg = MapperConfig { particles: 5, ..Default::default() };
//! let out = map_scans(&sim.scans, &cfg, 0.05, &mut |_| {}).unwrap();
//! assert_eq!(out.poses.len(), sim.scans.len());
//! let (true_end, mapped_end) = (sim.truth.last().unwrap().1, *out.poses.last().unwrap());
//! assert!(true_end.between(mapped_end).translation_norm() < 0.2);
//! ```
#![warn(missing_docs)]

pub mod check;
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
