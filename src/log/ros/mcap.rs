//! ROS 2 MCAP files (chunks uncompressed, zstd or lz4), read with the `mcap` crate, which
//! checks every record length against the file and decompresses chunks incrementally.

use super::error::RosError;
use super::source::BagMessage;
use super::wire::Encoding;
use std::path::Path;

/// First bytes of an MCAP file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Calls `visit` with every message of the MCAP file at `path`, in file order.
pub(crate) fn read(
    path: &Path,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError> {
    let bytes = std::fs::read(path).map_err(|source| RosError::Open {
        file: file.to_string(),
        source,
    })?;
    read_bytes(&bytes, file, visit)
}

/// As [`read`], from the file's bytes.
pub(crate) fn read_bytes(
    bytes: &[u8],
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError> {
    let corrupt = |n: u64, e: ::mcap::McapError| RosError::Corrupt {
        file: file.to_string(),
        format: "MCAP",
        detail: format!(
            "after {n} messages: {e} (a file cut off during recording ends like this; \
             `mcap recover` can repair it)"
        ),
    };
    let stream = ::mcap::MessageStream::new(bytes).map_err(|e| corrupt(0, e))?;
    let mut n = 0u64;
    for message in stream {
        let message = message.map_err(|e| corrupt(n, e))?;
        n += 1;
        let channel = &message.channel;
        let type_name = channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let encoding = match channel.message_encoding.as_str() {
            "ros1" => Encoding::Ros1,
            _ => Encoding::Cdr,
        };
        if !matches!(channel.message_encoding.as_str(), "cdr" | "ros1")
            && super::messages::MessageKind::of(type_name) != super::messages::MessageKind::Other
        {
            return Err(RosError::Corrupt {
                file: file.to_string(),
                format: "MCAP",
                detail: format!(
                    "topic '{}' has message encoding '{}'; gridslam reads 'cdr' and 'ros1'",
                    channel.topic, channel.message_encoding
                ),
            });
        }
        visit(BagMessage {
            topic: &channel.topic,
            type_name,
            encoding,
            log_time_ns: message.log_time,
            data: &message.data,
        })?;
    }
    Ok(())
}
