//! The obviously-correct reference convolution, composed from candle ops.
//!
//! `index_select → matmul → index_add` per kernel offset, so candle's autograd gives the
//! reference gradients. Slow (6–8× the fused op) and only meant for tests.

use candle_core::Tensor;

use crate::conv::ConvDirection;
use crate::error::{Error, Result};
use crate::kernel_map::KernelMap;

/// Same contract as [`sparse_conv`](crate::conv::sparse_conv), built from candle ops.
///
/// # Errors
/// [`Error::ShapeMismatch`] if rows or offsets disagree with `map`; [`Error::Candle`] for
/// other shape errors.
pub fn sparse_conv_slow(
    features: &Tensor,
    weight: &Tensor,
    map: &KernelMap,
    direction: ConvDirection,
) -> Result<Tensor> {
    let (n, _c_in) = features.dims2()?;
    let (k, _, c_out) = weight.dims3()?;
    if n != direction.n_src(map) || k != map.num_offsets() {
        return Err(Error::ShapeMismatch {
            op: "sparse_conv_slow",
            detail: format!("{n} rows / {k} offsets do not fit the map"),
        });
    }
    let n_dst = direction.n_dst(map);
    let device = features.device();
    let mut out = Tensor::zeros((n_dst, c_out), features.dtype(), device)?;
    for (k, pairs) in map.pairs().iter().enumerate() {
        if pairs.is_empty() {
            continue;
        }
        let (src_rows, dst_rows) = match direction {
            ConvDirection::Forward => (&pairs.in_rows, &pairs.out_rows),
            ConvDirection::Transposed => (&pairs.out_rows, &pairs.in_rows),
        };
        let src_idx = Tensor::from_slice(src_rows, src_rows.len(), device)?;
        let dst_idx = Tensor::from_slice(dst_rows, dst_rows.len(), device)?;
        let gathered = features.index_select(&src_idx, 0)?;
        let product = gathered.matmul(&weight.get(k)?)?;
        out = out.index_add(&dst_idx, &product, 0)?;
    }
    Ok(out)
}
