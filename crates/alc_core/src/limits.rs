//! Resource limits against crafted inputs: every length, count, ratio or size a log declares is
//! checked against one of these bounds before anything is allocated for it.
//!
//! The limits are a value, passed to every reader when it is opened (from the configuration's
//! `[limits]` table; no process-wide state). A claim over a limit is a `limit_exceeded`
//! diagnostic (or an error when nothing can be read) naming the file offset, what was claimed
//! and what is allowed, with the name of the limit to raise; the rest of the log is still read
//! where the format allows. docs/reliability.md has the table and the tests.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

const MIB: u64 = 1 << 20;

/// The bounds a read enforces. Every field has a default; a configuration sets only what it
/// changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Longest record a container may declare (an MCAP record or chunk, a ROS 1 bag record, a
    /// rosbag2 message row), bytes.
    pub max_record_bytes: u64,
    /// Most bytes one chunk (MCAP, ROS 1 bag) or one compressed message may decompress to.
    pub max_decompressed_bytes: u64,
    /// Most bytes a zstd-compressed rosbag2 storage file may decompress to (it is decompressed
    /// to a temporary file, not into memory).
    pub max_decompressed_file_bytes: u64,
    /// Largest ratio of decompressed to compressed size accepted for outputs above
    /// [`Limits::RATIO_FLOOR_BYTES`] (a compression bomb expands far beyond what real data does).
    pub max_compression_ratio: u64,
    /// Largest MCAP summary section read into memory, bytes.
    pub max_summary_bytes: u64,
    /// Most channels (MCAP channels, ROS 1 connections, rosbag2 topics) and, separately, most
    /// schemas one log may define.
    pub max_channels: u64,
    /// Deepest nesting of a JSON message (objects and arrays).
    pub max_json_depth: u32,
    /// Most elements of one array in a decoded message (JSON arrays; CDR and ROS 1 arrays of
    /// non-numeric elements — numeric arrays are stored packed).
    pub max_array_len: u64,
    /// Widest or tallest camera frame decoded, pixels (checked from the header, before decoding).
    pub max_image_side: u32,
    /// Most pixels of one camera frame.
    pub max_image_pixels: u64,
    /// Most pages a rosbag2 SQLite file may declare.
    pub max_sqlite_pages: u64,
    /// Memory SQLite may use per open storage file (its hard heap limit), bytes.
    pub sqlite_heap_bytes: u64,
    /// Most 8-byte words one Cap'n Proto message (an OpenPilot rlog event) may make the reader
    /// traverse: bounds amplification through pointers that point at the same data again.
    pub max_capnp_traversal_words: u64,
}

impl Limits {
    /// Decompressed outputs up to this size are accepted whatever their ratio.
    pub const RATIO_FLOOR_BYTES: u64 = 16 * MIB;

    pub const DEFAULT: Limits = Limits {
        max_record_bytes: 256 * MIB,
        max_decompressed_bytes: 256 * MIB,
        max_decompressed_file_bytes: 64 << 30,
        max_compression_ratio: 1000,
        max_summary_bytes: 256 * MIB,
        max_channels: 10_000,
        max_json_depth: 64,
        max_array_len: 1 << 20,
        max_image_side: 16_384,
        max_image_pixels: 64 * MIB,
        max_sqlite_pages: 256 * MIB,
        sqlite_heap_bytes: 256 * MIB,
        max_capnp_traversal_words: 8 * MIB,
    };

    /// Checks a decompression claim: `out` bytes from `compressed` bytes, against
    /// `max_decompressed_bytes` (or `max` for files) and the ratio. Returns why it is refused.
    pub fn check_decompression(&self, compressed: u64, out: u64, max: u64, max_name: &str) -> Result<(), String> {
        if out > max {
            return Err(format!("claims {out} decompressed bytes; limits.{max_name} allows {max}"));
        }
        if out > Self::RATIO_FLOOR_BYTES && out / compressed.max(1) > self.max_compression_ratio {
            return Err(format!(
                "claims {out} decompressed bytes from {compressed} compressed (ratio {}); limits.max_compression_ratio allows {} above {} bytes",
                out / compressed.max(1),
                self.max_compression_ratio,
                Self::RATIO_FLOOR_BYTES
            ));
        }
        Ok(())
    }

    /// Whether the names of the fields are the names a configuration uses (for error texts).
    pub fn field_names() -> [&'static str; 13] {
        [
            "max_record_bytes",
            "max_decompressed_bytes",
            "max_decompressed_file_bytes",
            "max_compression_ratio",
            "max_summary_bytes",
            "max_channels",
            "max_json_depth",
            "max_array_len",
            "max_image_side",
            "max_image_pixels",
            "max_sqlite_pages",
            "sqlite_heap_bytes",
            "max_capnp_traversal_words",
        ]
    }

    /// Refuses zero bounds (which would refuse every log) and a JSON depth beyond what the JSON
    /// parser itself supports.
    pub fn validate(&self) -> Result<(), String> {
        let values = [
            self.max_record_bytes,
            self.max_decompressed_bytes,
            self.max_decompressed_file_bytes,
            self.max_compression_ratio,
            self.max_summary_bytes,
            self.max_channels,
            u64::from(self.max_json_depth),
            self.max_array_len,
            u64::from(self.max_image_side),
            self.max_image_pixels,
            self.max_sqlite_pages,
            self.sqlite_heap_bytes,
            self.max_capnp_traversal_words,
        ];
        if let Some((name, _)) = Self::field_names().into_iter().zip(values).find(|(_, v)| *v == 0) {
            return Err(format!("limits.{name} must be positive"));
        }
        if self.max_json_depth > 127 {
            return Err(format!(
                "limits.max_json_depth is {}; the JSON parser supports at most 127",
                self.max_json_depth
            ));
        }
        Ok(())
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decompression_claims_are_checked_by_size_and_ratio() {
        let l = Limits::DEFAULT;
        assert!(
            l.check_decompression(1, Limits::RATIO_FLOOR_BYTES, u64::MAX, "x").is_ok(),
            "small outputs pass at any ratio"
        );
        let bomb = l.check_decompression(20_000, 64 * MIB, u64::MAX, "x").expect_err("ratio 3355");
        assert!(bomb.contains("ratio 3355") && bomb.contains("max_compression_ratio"), "{bomb}");
        assert!(l.check_decompression(MIB, 64 * MIB, u64::MAX, "x").is_ok(), "ratio 64 is real data");
        let big = l
            .check_decompression(200 * MIB, 300 * MIB, l.max_decompressed_bytes, "max_decompressed_bytes")
            .expect_err("over the size");
        assert!(big.contains("limits.max_decompressed_bytes allows 268435456"), "{big}");
    }

    #[test]
    fn validation_names_the_bad_bound() {
        assert!(Limits::DEFAULT.validate().is_ok());
        let e = Limits { max_channels: 0, ..Limits::DEFAULT }.validate().expect_err("zero");
        assert_eq!(e, "limits.max_channels must be positive");
        assert!(Limits { max_json_depth: 128, ..Limits::DEFAULT }.validate().is_err());
    }
}
