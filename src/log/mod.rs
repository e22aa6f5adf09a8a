//! Reading and writing robot logs. The mapper consumes [`Scan`]s and never sees a file format.

mod record;

pub use record::{LaserGeometry, Param, Record, Scan, ScanSource};
