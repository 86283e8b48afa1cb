//! Writes generated pairs as coloured PLY files, so that a user can look at what the
//! network will see (the library side of `cargo xtask udge-preview`).

use std::path::{Path, PathBuf};

use msreg_geometry::PointCloud;
use msreg_geometry::ports::PairSource;
use msreg_io::write_ply;

use crate::error::{Error, Result};

/// Grey for points without a positive.
const UNMATCHED: [u8; 3] = [150, 150, 150];

/// Writes pairs `0..n` of `source` (indices wrapping at `source.len()`) under `seed` as
/// `pair_<k>_src.ply` and `pair_<k>_tgt.ply` in `out_dir` (created if needed), and returns
/// the paths in that order. A positive's two points get the same colour, distinct colours
/// for different positives; other points are grey.
///
/// # Errors
/// [`Error::NoData`] for an empty source, [`Error::Source`] if a pair cannot be made,
/// [`Error::Io`] / [`Error::File`] if a file cannot be written.
pub fn preview_pairs(
    source: &impl PairSource,
    n: usize,
    seed: u64,
    out_dir: &Path,
) -> Result<Vec<PathBuf>> {
    if source.is_empty() {
        return Err(Error::NoData {
            path: out_dir.to_path_buf(),
            what: "the pair source is empty".into(),
        });
    }
    std::fs::create_dir_all(out_dir)
        .map_err(|source| Error::Io { path: out_dir.to_path_buf(), source })?;
    let mut paths = Vec::with_capacity(2 * n);
    for k in 0..n {
        let index = k % source.len();
        let pair = source.pair(index, seed).map_err(|e| Error::Source {
            epoch: 0,
            index,
            source: Box::new(e),
        })?;
        let mut src_colors = vec![UNMATCHED; pair.src.len()];
        let mut tgt_colors = vec![UNMATCHED; pair.tgt.len()];
        for (m, c) in pair.positives.iter().enumerate() {
            let colour = palette(m);
            if let (Some(s), Some(t)) =
                (src_colors.get_mut(c.src as usize), tgt_colors.get_mut(c.tgt as usize))
            {
                *s = colour;
                *t = colour;
            }
        }
        for (side, cloud, colors) in
            [("src", &pair.src, src_colors), ("tgt", &pair.tgt, tgt_colors)]
        {
            let path = out_dir.join(format!("pair_{k:03}_{side}.ply"));
            write_ply(&path, &coloured(cloud, colors)?)?;
            paths.push(path);
        }
    }
    Ok(paths)
}

fn coloured(cloud: &PointCloud, colors: Vec<[u8; 3]>) -> Result<PointCloud> {
    let mut out = PointCloud::new(cloud.positions().to_vec());
    if let Some(n) = cloud.normals() {
        out.set_normals(n.to_vec())?;
    }
    Ok(out.with_colors(colors)?)
}

/// A saturated colour for positive `m`: hues spread by the golden angle, so that
/// neighbouring positives differ.
fn palette(m: usize) -> [u8; 3] {
    let h = (m as f64 * 0.618_033_988_75).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|v: f64| (40.0 + 215.0 * v) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_is_never_grey() {
        for m in 0..1000 {
            let c = palette(m);
            assert_ne!(c, UNMATCHED);
            assert!(c.iter().max().unwrap() - c.iter().min().unwrap() > 100, "{c:?}");
        }
    }
}
