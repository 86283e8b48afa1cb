//! The descriptor cache: one file per prepared fragment (its descriptor-level cloud with
//! normals, its descriptors and its refinement-level cloud), so that a fragment shared by
//! many pairs, or a re-run after an interruption, is described once.
//!
//! A file is named by a 64-bit FNV-1a hash of its key (dataset, fragment path, the transform
//! applied to it, preprocessing and descriptor parameters) and stores the key itself: a file
//! whose key differs, or that is truncated or of another version, is a miss, never an error.
//! Files are written to a temporary name and renamed, so a killed run leaves no half file.

use std::path::{Path, PathBuf};

use crate::error::ResultExt as _;
use msreg_geometry::{Descriptors, PointCloud};
use nalgebra::{Point3, Vector3};

use msreg::Prepared;

/// Version 2: the FPFH-grid cloud is optional (absent for a base-grid descriptor) and the
/// descriptors carry their row count (version 1 read a base-grid descriptor's rows as if
/// they were the FPFH grid's, so such entries never loaded).
const MAGIC: &[u8; 8] = b"MSREGFR2";

/// A prepared, described fragment.
#[derive(Debug, Clone)]
pub struct CachedFragment {
    /// The descriptor-level and refinement-level clouds.
    pub prepared: Prepared,
    /// One descriptor per point of the described cloud (`prepared.described(..)`).
    pub descriptors: Descriptors,
}

/// FNV-1a, 64 bits: stable across Rust versions and platforms, unlike `DefaultHasher`.
pub fn fnv1a64(text: &str) -> u64 {
    text.bytes()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The cache file of `key` under `dir`.
pub fn path_for(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{:016x}.frag", fnv1a64(key)))
}

fn put_u32(out: &mut Vec<u8>, v: usize) -> crate::Result<()> {
    out.extend_from_slice(
        &u32::try_from(v).ok().context("cache: count exceeds u32")?.to_le_bytes(),
    );
    Ok(())
}

fn put_cloud(out: &mut Vec<u8>, cloud: &PointCloud) -> crate::Result<()> {
    put_u32(out, cloud.len())?;
    for p in cloud.positions() {
        for v in [p.x, p.y, p.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    let normals = cloud.normals().context("cache: a prepared cloud has normals")?;
    for n in normals {
        for v in [n.x, n.y, n.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(())
}

/// Writes `fragment` as the entry of `key`.
///
/// # Errors
/// If the folder cannot be created or the file written.
pub fn store(dir: &Path, key: &str, fragment: &CachedFragment) -> crate::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    put_u32(&mut out, key.len())?;
    out.extend_from_slice(key.as_bytes());
    match &fragment.prepared.coarse {
        Some(coarse) => {
            out.push(1);
            put_cloud(&mut out, coarse)?;
        }
        None => out.push(0),
    }
    put_u32(&mut out, fragment.descriptors.len())?;
    put_u32(&mut out, fragment.descriptors.dim())?;
    for v in fragment.descriptors.as_slice() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    put_cloud(&mut out, &fragment.prepared.fine)?;
    let path = path_for(dir, key);
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &out).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// A little-endian reader over a byte slice that answers `None` past the end.
struct Reader<'a> {
    bytes: &'a [u8],
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        if self.bytes.len() < n {
            return None;
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Some(head)
    }

    fn u32(&mut self) -> Option<usize> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?) as usize)
    }

    fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
        let bytes = self.take(n.checked_mul(4)?)?;
        Some(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    fn cloud(&mut self) -> Option<PointCloud> {
        let n = self.u32()?;
        let p = self.f32s(n.checked_mul(3)?)?;
        let q = self.f32s(n.checked_mul(3)?)?;
        let positions = p.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect();
        let normals = q.chunks_exact(3).map(|c| Vector3::new(c[0], c[1], c[2])).collect();
        PointCloud::new(positions).with_normals(normals).ok()
    }
}

/// The entry of `key`, or `None` when there is none or it does not decode to this key.
pub fn load(dir: &Path, key: &str) -> Option<CachedFragment> {
    let bytes = std::fs::read(path_for(dir, key)).ok()?;
    let mut r = Reader { bytes: &bytes };
    if r.take(MAGIC.len())? != MAGIC {
        return None;
    }
    let key_len = r.u32()?;
    if r.take(key_len)? != key.as_bytes() {
        return None;
    }
    let coarse = match r.take(1)? {
        [0] => None,
        [1] => Some(r.cloud()?),
        _ => return None,
    };
    let rows = r.u32()?;
    let dim = r.u32()?;
    let descriptors = Descriptors::new(dim, r.f32s(rows.checked_mul(dim)?)?).ok()?;
    let fine = r.cloud()?;
    if !r.bytes.is_empty() {
        return None;
    }
    // The viewpoint is not stored: the caller knows it from the dataset.
    Some(CachedFragment { prepared: Prepared { coarse, fine, viewpoint: None }, descriptors })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_other_keys_and_truncation() {
        let dir = std::env::temp_dir().join(format!("msreg-cache-test-{}", std::process::id()));
        let cloud = |n: usize| {
            PointCloud::new((0..n).map(|i| Point3::new(i as f32, 0.5, -1.0)).collect())
                .with_normals(vec![Vector3::z(); n])
                .unwrap()
        };
        let fragment = CachedFragment {
            prepared: Prepared { coarse: Some(cloud(3)), fine: cloud(5), viewpoint: None },
            descriptors: Descriptors::new(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap(),
        };
        store(&dir, "key a", &fragment).unwrap();
        let back = load(&dir, "key a").unwrap();
        assert_eq!(back.prepared.coarse, fragment.prepared.coarse);
        assert_eq!(back.prepared.fine, fragment.prepared.fine);
        assert_eq!(back.descriptors, fragment.descriptors);
        // A base-grid descriptor's entry: no FPFH grid, one descriptor per fine point.
        let learned = CachedFragment {
            prepared: Prepared { coarse: None, fine: cloud(5), viewpoint: None },
            descriptors: Descriptors::new(1, vec![0.5; 5]).unwrap(),
        };
        store(&dir, "key c", &learned).unwrap();
        let back = load(&dir, "key c").unwrap();
        assert_eq!(back.prepared.coarse, None);
        assert_eq!(back.prepared.fine, learned.prepared.fine);
        assert_eq!(back.descriptors, learned.descriptors);
        assert!(load(&dir, "key b").is_none());
        let path = path_for(&dir, "key a");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        assert!(load(&dir, "key a").is_none());
        assert_eq!(fnv1a64(""), 0xcbf2_9ce4_8422_2325);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
