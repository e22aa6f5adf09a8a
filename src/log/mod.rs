//! Reading and writing robot logs. The mapper consumes [`Scan`]s and never sees a file format.

mod bzip2_blocks;
mod carmen;
mod carmen_parse;
mod carmen_writer;
mod error;
mod input;
mod max_range;
mod odometry;
mod passes;
mod ranges;
mod record;
pub mod ros;
mod stats;

pub use carmen::{read_all, CarmenReader, ReaderOptions, DEFAULT_OLD_FORMAT_MAX_RANGE_M};
pub use carmen_writer::CarmenWriter;
pub use error::{LineProblem, LogError};
pub use input::{decompressing_reader, open_log, read_log, Compression};
pub use max_range::{detect_no_return_range, set_max_range, NoReturnCounter, NoReturnMarker};
pub use passes::{
    load_scans, ChunkVisitor, LoadedScans, LogFile, ScanLog, ScanStamp, Scans, PASS_CHUNK_SCANS,
};
pub use ranges::{Iter as RangesIter, Ranges};
pub use record::{
    beam_stride, decimate_scans, decimated_scans, LaserGeometry, Param, Record, Scan, ScanSource,
};
pub use stats::{LogStats, MessageCounts, NoReturnCounts, MAX_KEPT_WARNINGS};
