//! A laser and odometry simulator with ground truth.
//!
//! The simulator drives a robot along a [`Route`] of waypoints through a world given as an
//! [`OccupancyImage`](crate::export::OccupancyImage), casts a planar laser scan against the
//! world's occupied cells at every scan time, and corrupts both the ranges and the odometry
//! the way a real Pioneer-class robot does (see [`noise`]). The result is an in-memory
//! CARMEN-like log ([`Scan`](crate::log::Scan)s with `FLASER` semantics) together with the
//! true pose of every scan, for testing the mapper against ground truth.
//!
//! - [`world`]: two deterministic procedural buildings ([`office_world`], [`loop_world`])
//!   with their default routes.
//! - [`hall`]: a 90 m × 64 m warehouse hall with pillars and shelving rows
//!   ([`hall_world`]), the large open space of the speed measurements.
//! - [`corridor`]: a plain 60 m corridor between two furnished rooms ([`corridor_world`]),
//!   where only the odometry knows how far the robot went.
//! - [`route`]: waypoints and the path follower that yields true poses at the scan rate.
//! - [`laser`]: exact cell-by-cell ray casting (Amanatides & Woo 1987).
//! - [`noise`]: range and odometry noise models.
//! - [`faults`]: odometry faults (backing up logged as forward, jumps, kicks, slip, stalls).
//! - [`simulate`](simulate()): everything put together.
//!
//! ```
//! use gridslam::sim::{office_route, office_world, simulate, Route, SimConfig};
//! let world = office_world();
//! let route = Route::new(office_route()).unwrap();
//! let mut cfg = SimConfig::default();
//! cfg.motion.speed_mps = 2.0; // a quick run for the example
//! let out = simulate(&world, &route, &cfg).unwrap();
//! assert_eq!(out.scans.len(), out.truth.len());
//! ```

pub mod corridor;
pub mod faults;
pub mod hall;
pub mod laser;
pub mod noise;
pub mod route;
pub mod simulate;
pub mod world;

pub use corridor::{corridor_route, corridor_world};
pub use faults::{FaultEvent, FaultRate, FaultsConfig};
pub use hall::{hall_route, hall_world};
pub use laser::{cast_ray, cast_scan, LaserConfig};
pub use noise::{OdometryNoiseConfig, RangeNoiseConfig};
pub use route::{follow_route, parse_waypoints, MotionConfig, Route};
pub use simulate::{simulate, DriftStats, SimConfig, SimOutput};
pub use world::{
    long_loop_route, long_loop_world, loop_route, loop_world, office_route, office_world,
    open_ground_world, plain_corridor_loop_world, twin_rooms_route, twin_rooms_world,
};

use crate::export::CellState;

/// Errors of the simulator: bad waypoint files, routes that do not fit the world, and
/// invalid configuration values.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A line of a waypoints file could not be read.
    #[error("waypoints '{name}' line {line}: {message}")]
    WaypointSyntax {
        /// Name of the waypoints file (or other source).
        name: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A route needs a start and at least one more waypoint.
    #[error(
        "waypoints '{name}': a route needs at least 2 waypoints, found {count}; \
         write one 'x y' pair (metres) per line"
    )]
    TooFewWaypoints {
        /// Name of the waypoints file (or other source).
        name: String,
        /// How many waypoints were found.
        count: usize,
    },
    /// A waypoint coordinate is NaN or infinite.
    #[error("waypoint {index} ({x}, {y}) is not finite")]
    NonFiniteWaypoint {
        /// 0-based index of the waypoint.
        index: usize,
        /// Its x, metres.
        x: f64,
        /// Its y, metres.
        y: f64,
    },
    /// A waypoint is not in a free cell of the world.
    #[error(
        "waypoint {index} ({x:.3}, {y:.3}) lies in a cell that is {state:?}, not Free; \
         move it into a corridor or room"
    )]
    WaypointNotFree {
        /// 0-based index of the waypoint.
        index: usize,
        /// Its x, metres.
        x: f64,
        /// Its y, metres.
        y: f64,
        /// State of the cell it lies in (`Unknown` outside the map).
        state: CellState,
    },
    /// The straight path between two consecutive waypoints leaves free space.
    #[error(
        "the path from waypoint {from_index} to waypoint {to_index} leaves free space at \
         ({x:.3}, {y:.3}) (a wall or unknown cell is in the way); add a waypoint to go around it"
    )]
    PathBlocked {
        /// 0-based index of the waypoint the leg starts at.
        from_index: usize,
        /// 0-based index of the waypoint the leg ends at.
        to_index: usize,
        /// Where the path first enters a non-free cell, x in metres.
        x: f64,
        /// Where the path first enters a non-free cell, y in metres.
        y: f64,
    },
    /// A configuration value is out of its valid range.
    #[error("simulator config: {field} = {value} is invalid: {reason}")]
    InvalidConfig {
        /// Name of the field, as in the config file (`motion.speed_mps`).
        field: &'static str,
        /// The value given.
        value: f64,
        /// What values are allowed.
        reason: &'static str,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn require_positive(field: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidConfig {
            field,
            value,
            reason: "must be a finite number greater than 0",
        })
    }
}

/// Checks that `value` is finite and not negative.
pub(crate) fn require_non_negative(field: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidConfig {
            field,
            value,
            reason: "must be a finite number >= 0",
        })
    }
}
