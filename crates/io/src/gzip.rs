//! Bounded gzip decompression for `.gz` files.

use std::io::Read as _;
use std::path::PathBuf;

use flate2::read::MultiGzDecoder;

use crate::error::{Error, Result};
use crate::limits::MAX_DECOMPRESSED_BYTES;
use crate::parse_error;

/// The decompressed content of a gzip file (all members, as `gzip -d` does).
///
/// # Errors
/// [`Error::Parse`] for a stream that is not gzip, is truncated or fails its CRC;
/// [`Error::TooLarge`] once the output passes [`MAX_DECOMPRESSED_BYTES`] (a zip bomb is
/// stopped at the limit, not after filling memory).
pub(crate) fn decompress(bytes: &[u8], name: &str) -> Result<Vec<u8>> {
    decompress_with_limit(bytes, name, MAX_DECOMPRESSED_BYTES)
}

fn decompress_with_limit(bytes: &[u8], name: &str, limit: u64) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    MultiGzDecoder::new(bytes)
        .take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| parse_error(name, format!("corrupt gzip stream: {e}")))?;
    if out.len() as u64 > limit {
        return Err(Error::TooLarge {
            path: PathBuf::from(name),
            what: "the decompressed content",
            size: out.len() as u64,
            limit,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::io::Write as _;

    use super::*;

    fn gz(data: &[u8]) -> Vec<u8> {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(data).unwrap();
        enc.finish().unwrap()
    }

    #[test]
    fn decompresses_and_caps_the_output() {
        let zeros = vec![0u8; 100_000];
        let packed = gz(&zeros);
        assert_eq!(decompress(&packed, "m").unwrap(), zeros);
        let err = decompress_with_limit(&packed, "m", 1000).unwrap_err();
        assert!(matches!(err, Error::TooLarge { limit: 1000, .. }), "{err}");
    }

    #[test]
    fn corrupt_and_truncated_streams_are_errors() {
        let packed = gz(b"ply\nformat ascii 1.0\n");
        let err = decompress(&packed[..packed.len() - 5], "t.gz").unwrap_err();
        assert!(err.to_string().starts_with("t.gz: corrupt gzip"), "{err}");
        assert!(decompress(b"\x1f\x8bjunkjunkjunk", "t.gz").is_err());
        assert!(decompress(b"", "t.gz").is_err());
    }
}
