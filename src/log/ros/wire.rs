//! Reading the two wire formats of ROS messages, field by field, with every length checked
//! against the bytes left before anything is allocated.
//!
//! - ROS 1 serialization: little endian, no alignment, strings and arrays prefixed by a `u32`
//!   count, strings without a terminating NUL, `time` as two `u32`.
//! - ROS 2 CDR: a 4-byte encapsulation header whose second byte says the endianness (0 big,
//!   1 little), then fields aligned to their size counted from after the header; strings
//!   count and carry a terminating NUL; `builtin_interfaces/Time` is `i32 sec, u32 nanosec`.
//!
//! Hand-written because the `cdr` crate allocates a string's announced length before checking
//! it against the input (a 4 GiB allocation from four bytes), and no kept crate reads ROS 1.

use thiserror::Error;

/// Which wire format a message is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 serialization (`.bag` files).
    Ros1,
    /// ROS 2 CDR (MCAP `cdr` channels, SQLite bags).
    Cdr,
}

/// Why a message's bytes do not decode as its type.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WireError {
    /// The message ends before a field does.
    #[error("the message ends at byte {len} but its {field} needs bytes up to {need}")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Bytes the field needs, from the start of the message.
        need: usize,
        /// Length of the message.
        len: usize,
    },
    /// A count is larger than the bytes left could hold, or than the limit.
    #[error("{field} announces {count} elements, more than {limit} (the bytes left or the limit)")]
    TooLong {
        /// The field.
        field: &'static str,
        /// The count announced.
        count: u64,
        /// The largest count accepted here.
        limit: u64,
    },
    /// The CDR encapsulation header is not plain CDR.
    #[error("CDR encapsulation {0:#04x} {1:#04x} is not plain CDR (00 00 or 00 01)")]
    Encapsulation(u8, u8),
    /// A string is not UTF-8.
    #[error("{field} is not UTF-8 text")]
    NotUtf8 {
        /// The field.
        field: &'static str,
    },
}

/// A `std_msgs/Header` without ROS 1's `seq`.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Whole seconds of the stamp.
    pub sec: i64,
    /// Nanoseconds of the stamp.
    pub nanosec: u32,
    /// The frame the data is in.
    pub frame_id: String,
}

impl Header {
    /// The stamp in seconds.
    pub fn stamp_s(&self) -> f64 {
        self.sec as f64 + f64::from(self.nanosec) * 1e-9
    }
}

/// A cursor over one message's bytes.
pub(crate) struct Wire<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where alignment is counted from (after the CDR header).
    origin: usize,
    little_endian: bool,
    encoding: Encoding,
}

impl<'a> Wire<'a> {
    /// A cursor at the first field of `data` (after the CDR header, which is checked).
    pub fn new(data: &'a [u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut w = Wire {
            data,
            pos: 0,
            origin: 0,
            little_endian: true,
            encoding,
        };
        if encoding == Encoding::Cdr {
            let head = w.take(4, "CDR header")?;
            match (head[0], head[1]) {
                (0, 0) => w.little_endian = false,
                (0, 1) => w.little_endian = true,
                (a, b) => return Err(WireError::Encapsulation(a, b)),
            }
            w.origin = 4;
        }
        Ok(w)
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], WireError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(WireError::Truncated {
                field,
                need: self.pos.saturating_add(n),
                len: self.data.len(),
            });
        };
        let bytes = self.data.get(self.pos..end).unwrap_or(&[]);
        self.pos = end;
        Ok(bytes)
    }

    fn align(&mut self, n: usize, field: &'static str) -> Result<(), WireError> {
        if self.encoding == Encoding::Cdr {
            let off = (self.pos - self.origin) % n;
            if off != 0 {
                self.take(n - off, field)?;
            }
        }
        Ok(())
    }

    fn bytes<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], WireError> {
        self.align(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, field)?);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, WireError> {
        self.bytes::<4>(field).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, WireError> {
        self.bytes::<4>(field).map(i32::from_le_bytes)
    }

    /// A `float32`.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, WireError> {
        self.bytes::<4>(field).map(f32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, WireError> {
        self.bytes::<8>(field).map(f64::from_le_bytes)
    }

    /// An array count, checked against the bytes left (`elem` bytes each) and `limit`.
    pub fn count(
        &mut self,
        elem: usize,
        limit: u64,
        field: &'static str,
    ) -> Result<usize, WireError> {
        let n = u64::from(self.u32(field)?);
        let left = (self.data.len() - self.pos) as u64 / elem.max(1) as u64;
        let max = left.min(limit);
        if n > max {
            return Err(WireError::TooLong {
                field,
                count: n,
                limit: max,
            });
        }
        Ok(n as usize)
    }

    /// A `string`.
    pub fn string(&mut self, field: &'static str) -> Result<String, WireError> {
        let n = self.count(1, u64::MAX, field)?;
        let mut bytes = self.take(n, field)?;
        if self.encoding == Encoding::Cdr {
            if let Some((&0, rest)) = bytes.split_last() {
                bytes = rest;
            }
        }
        std::str::from_utf8(bytes)
            .map(str::to_string)
            .map_err(|_| WireError::NotUtf8 { field })
    }

    /// A `float32[]` of at most `limit` elements.
    pub fn f32_array(&mut self, limit: u64, field: &'static str) -> Result<Vec<f32>, WireError> {
        let n = self.count(4, limit, field)?;
        if n > 0 {
            self.align(4, field)?;
        }
        (0..n).map(|_| self.f32(field)).collect()
    }

    /// Skips a `float32[]` (as intensities are).
    pub fn skip_f32_array(&mut self, field: &'static str) -> Result<(), WireError> {
        let n = self.count(4, u64::MAX, field)?;
        if n > 0 {
            self.align(4, field)?;
            self.take(n * 4, field)?;
        }
        Ok(())
    }

    /// Skips `n` `float64`s (covariances).
    pub fn skip_f64s(&mut self, n: usize, field: &'static str) -> Result<(), WireError> {
        if n > 0 {
            self.align(8, field)?;
            self.take(n * 8, field)?;
        }
        Ok(())
    }

    /// A `std_msgs/Header` (ROS 1 with its `seq`).
    pub fn header(&mut self) -> Result<Header, WireError> {
        let (sec, nanosec) = match self.encoding {
            Encoding::Ros1 => {
                self.u32("header.seq")?;
                let sec = self.u32("header.stamp.sec")?;
                (i64::from(sec), self.u32("header.stamp.nsec")?)
            }
            Encoding::Cdr => {
                let sec = self.i32("header.stamp.sec")?;
                (i64::from(sec), self.u32("header.stamp.nanosec")?)
            }
        };
        let frame_id = self.string("header.frame_id")?;
        Ok(Header {
            sec,
            nanosec,
            frame_id,
        })
    }
}
