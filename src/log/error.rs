//! Errors of log reading: every one names the file and, where there is one, the 1-based line.

use std::io;
use thiserror::Error;

/// Why reading a log failed.
#[derive(Debug, Error)]
pub enum LogError {
    /// The file could not be opened or its first bytes could not be read.
    #[error("cannot open log '{file}': {source}")]
    Open {
        /// The file, as given.
        file: String,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },

    /// Reading an uncompressed file failed.
    #[error("reading '{file}' failed after line {line}: {source}")]
    Io {
        /// The file, as given.
        file: String,
        /// The last line read completely (0 before the first).
        line: u64,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },

    /// The gzip or bzip2 stream ended early or holds bad data.
    #[error(
        "{format} stream of '{file}' is truncated or corrupt after line {line} ({source}); \
         the lines before it are fine: re-download or re-compress the file"
    )]
    CorruptStream {
        /// The file, as given.
        file: String,
        /// `"gzip"` or `"bzip2"`.
        format: &'static str,
        /// The last line read completely (0 before the first).
        line: u64,
        /// What the decoder said.
        #[source]
        source: io::Error,
    },

    /// One line of the log could not be read as the message it announces.
    #[error("'{file}' line {line}: {problem}")]
    BadLine {
        /// The file, as given.
        file: String,
        /// 1-based line number.
        line: u64,
        /// What is wrong with it.
        problem: LineProblem,
    },

    /// The last line has no newline and does not parse: the file was probably cut off.
    #[error(
        "'{file}' line {line} looks truncated (the file ends there without a newline and the \
         line does not parse): {problem}; remove the line or use skip_bad_lines"
    )]
    TruncatedLine {
        /// The file, as given.
        file: String,
        /// 1-based line number.
        line: u64,
        /// What is wrong with it.
        problem: LineProblem,
    },

    /// A ROS bag could not be read (boxed: it is large, and rare).
    #[error(transparent)]
    Ros(Box<super::ros::RosError>),

    /// The log holds no laser scan at all (from [`crate::log::read_all`]).
    #[error(
        "no laser scans found in '{file}', expected FLASER/ROBOTLASER1/RAWLASER lines \
         (is this a CARMEN log?)"
    )]
    NoScans {
        /// The file, as given.
        file: String,
    },

    /// A file read again for a later pass no longer holds the scans of the first read.
    #[error(
        "'{file}' {unit} {line}: the log changed while it was being mapped ({detail}); map a \
         copy that nothing writes to"
    )]
    ChangedBetweenPasses {
        /// The file, as given.
        file: String,
        /// What `line` counts: `"line"` (CARMEN) or `"message"` (a bag's laser topic).
        unit: &'static str,
        /// The line (or message index on the laser topic) of the re-read where it differs.
        line: u64,
        /// Index of the first scan that differs.
        index: usize,
        /// What differs.
        detail: String,
    },
}

impl From<super::ros::RosError> for LogError {
    fn from(e: super::ros::RosError) -> Self {
        LogError::Ros(Box::new(e))
    }
}

impl LogError {
    /// The 1-based line the error refers to, if it refers to one line.
    pub fn line(&self) -> Option<u64> {
        match self {
            LogError::BadLine { line, .. } | LogError::TruncatedLine { line, .. } => Some(*line),
            LogError::Io { line, .. } | LogError::CorruptStream { line, .. } => Some(*line),
            LogError::ChangedBetweenPasses { line, .. } => Some(*line),
            LogError::Open { .. } | LogError::NoScans { .. } | LogError::Ros(_) => None,
        }
    }
}

/// What is wrong with one line (wrapped in [`LogError::BadLine`] with file and line).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LineProblem {
    /// A field that must be a number is not one.
    #[error("{message} field {field} ({what}) is '{text}', expected a number")]
    NotANumber {
        /// Message type, e.g. `FLASER`.
        message: String,
        /// 1-based field number, the message name being field 1.
        field: usize,
        /// What the field means, e.g. `range 5`.
        what: String,
        /// The text found.
        text: String,
    },

    /// A pose or timestamp field is NaN or infinite (it would poison the map).
    #[error("{message} field {field} ({what}) is '{text}'; poses and timestamps must be finite")]
    NotFinite {
        /// Message type.
        message: String,
        /// 1-based field number.
        field: usize,
        /// What the field means.
        what: String,
        /// The text found.
        text: String,
    },

    /// A count field is not a non-negative integer.
    #[error("{message} field {field} ({what}) is '{text}', expected a non-negative integer")]
    BadCount {
        /// Message type.
        message: String,
        /// 1-based field number.
        field: usize,
        /// What the count counts.
        what: String,
        /// The text found.
        text: String,
    },

    /// A count is larger than `ReaderOptions::max_beams` (checked before anything is allocated).
    #[error(
        "{message} announces {announced} {what}, more than the limit of {limit} \
         (ReaderOptions::max_beams); the count field is probably corrupt"
    )]
    TooManyBeams {
        /// Message type.
        message: String,
        /// What is counted (`ranges`, `remissions`).
        what: String,
        /// The announced count.
        announced: usize,
        /// The limit.
        limit: usize,
    },

    /// The announced number of values does not match the numbers on the line.
    #[error("{message} has {announced} {what} but {found} numbers follow")]
    CountMismatch {
        /// Message type.
        message: String,
        /// What is counted (`ranges`, `ranges and remissions`).
        what: String,
        /// The announced count.
        announced: usize,
        /// How many values the line holds for them.
        found: usize,
    },

    /// A fixed-size message has the wrong number of fields.
    #[error("{message} has {found} fields, expected {expected} ({format})")]
    FieldCount {
        /// Message type.
        message: String,
        /// Fields found, the message name included.
        found: usize,
        /// Fields expected, the message name included.
        expected: usize,
        /// The message's format, for the reader of the error.
        format: &'static str,
    },

    /// A `PARAM` that the reader applies has a value it cannot use.
    #[error("PARAM {name} is '{value}', expected {expected}")]
    BadParam {
        /// Parameter name.
        name: String,
        /// The value found.
        value: String,
        /// What would be accepted.
        expected: &'static str,
    },

    /// A `RAWLASER` scan with no `ODOM` line anywhere before or after it.
    #[error(
        "{message} scan without odometry: no ODOM line before or after it \
         (RAWLASER scans take their pose from ODOM lines)"
    )]
    ScanWithoutOdometry {
        /// Message type, e.g. `RAWLASER1`.
        message: String,
    },

    /// The line holds bytes that are not UTF-8 text.
    #[error("not UTF-8 text (bad byte at column {column}); is this a text log?")]
    NotUtf8 {
        /// 1-based byte column of the first bad byte.
        column: usize,
    },

    /// The line is longer than `ReaderOptions::max_line_bytes`.
    #[error(
        "longer than {limit} bytes (ReaderOptions::max_line_bytes); is this a text log? \
         raise the limit if it really is"
    )]
    LineTooLong {
        /// The limit in bytes.
        limit: usize,
    },
}
