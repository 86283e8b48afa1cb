//! Size limits and checked size arithmetic shared by every reader.
//!
//! A header is untrusted: it can claim 10¹² points in a 100-byte file. Readers therefore size
//! every allocation from the bytes that are actually there, never from a count alone, and
//! compute every size with checked arithmetic so that an absurd count becomes an error
//! instead of an overflow.

use std::path::PathBuf;

use crate::error::{Error, Result};

/// Largest file a reader loads into memory, bytes (4 GiB: a 100-million-point binary cloud
/// with normals and colours is 2.7 GB).
pub const MAX_FILE_BYTES: u64 = 4 << 30;

/// Largest decompressed content of a `.gz` file or of a PCD `binary_compressed` body, bytes.
///
/// The same bound as [`MAX_FILE_BYTES`]: decompression must not let a small file claim more
/// memory than an uncompressed one could.
pub const MAX_DECOMPRESSED_BYTES: u64 = MAX_FILE_BYTES;

/// Largest header a PLY or PCD reader scans for its end marker, bytes. Real headers are a few
/// hundred bytes; the bound keeps a binary file without a header from being scanned as one.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Largest number of elements or fields a header may declare; real files have fewer than 20.
pub const MAX_HEADER_ENTRIES: usize = 4096;

/// Largest ratio of output to input bytes that an LZF stream can reach: a 3-byte
/// back-reference expands to at most 264 bytes. A PCD header whose uncompressed size exceeds
/// this times the compressed size is lying, and is rejected before allocating.
pub const LZF_MAX_EXPANSION: u64 = 88;

/// `count * size_each`, or a parse error naming `what` if it overflows `usize`.
///
/// # Errors
/// [`Error::Parse`] on overflow.
pub(crate) fn checked_bytes(name: &str, what: &str, count: u64, size_each: usize) -> Result<usize> {
    count.checked_mul(size_each as u64).and_then(|b| usize::try_from(b).ok()).ok_or_else(|| {
        Error::Parse {
            path: PathBuf::from(name),
            message: format!("{what}: {count} × {size_each} bytes overflows the address space"),
        }
    })
}

/// How many items to preallocate for `count` declared items when at least
/// `min_bytes_each` bytes of the remaining `remaining_bytes` encode each one: never more than
/// the input can hold, so a lying header cannot reserve memory the file does not back.
pub(crate) fn prealloc(count: u64, remaining_bytes: usize, min_bytes_each: usize) -> usize {
    let fits = remaining_bytes / min_bytes_each.max(1);
    usize::try_from(count).map_or(fits, |c| c.min(fits))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checked_bytes_overflows_into_an_error() {
        assert_eq!(checked_bytes("m", "vertex", 10, 12).unwrap(), 120);
        let err = checked_bytes("m", "vertex", u64::MAX / 2, 12).unwrap_err();
        assert!(err.to_string().contains("overflows"), "{err}");
    }

    #[test]
    fn prealloc_is_bounded_by_the_input() {
        assert_eq!(prealloc(1_000_000_000_000, 100, 2), 50);
        assert_eq!(prealloc(10, 100, 2), 10);
        assert_eq!(prealloc(10, 100, 0), 10);
    }
}
