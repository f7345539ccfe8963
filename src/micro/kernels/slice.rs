//! SLICE: a box of a tensor copied out in order, as TFLite's reference kernel does
//! (litert-torch writes it for `x[:, :4]` and `torch.chunk`). Values are copied as stored, so
//! a quantized slice keeps its input's scale and zero point.

use crate::micro::MAX_RANK;

/// Copies the box starting at `begin` (one index per dimension of `in_dims`) of the output's
/// shape `out_dims` from `x` into `y`, elements of `width` bytes. The caller has checked that
/// the box lies inside the input (`begin[d] + out_dims[d] ≤ in_dims[d]`, rank ≤ `MAX_RANK`) and
/// that `x` and `y` hold their shapes; a mismatch copies nothing more than fits.
#[inline(never)]
pub fn slice(
    x: &[u8],
    y: &mut [u8],
    in_dims: &[u32],
    out_dims: &[u32],
    begin: &[u32],
    width: usize,
) {
    let rank = in_dims.len().min(out_dims.len()).min(begin.len());
    if rank == 0 || rank > MAX_RANK || out_dims.contains(&0) {
        // A scalar is copied whole; an empty box has nothing to copy.
        if rank == 0 {
            let n = width.min(x.len()).min(y.len());
            y[..n].copy_from_slice(&x[..n]);
        }
        return;
    }
    // Element strides of the input, innermost last.
    let mut stride = [0usize; MAX_RANK];
    let mut s = 1usize;
    for d in (0..rank).rev() {
        stride[d] = s;
        s = s.saturating_mul(in_dims[d] as usize);
    }
    let run = out_dims[rank - 1] as usize * width;
    let mut index = [0u32; MAX_RANK];
    let mut out = 0usize;
    loop {
        let start = (0..rank)
            .map(|d| (begin[d] + index[d]) as usize * stride[d])
            .sum::<usize>()
            * width;
        let (Some(from), Some(to)) = (x.get(start..start + run), y.get_mut(out..out + run)) else {
            return;
        };
        to.copy_from_slice(from);
        out += run;
        // The next run: the odometer over every dimension but the innermost.
        let mut d = rank - 1;
        loop {
            if d == 0 {
                return;
            }
            d -= 1;
            index[d] += 1;
            if index[d] < out_dims[d] {
                break;
            }
            index[d] = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_of_a_3d_tensor_comes_out_in_order() {
        // x[i][j][k] = 100 i + 10 j + k over [2, 3, 4]; the box begins at [1, 1, 1], shape
        // [1, 2, 2].
        let x: Vec<u8> = (0..2)
            .flat_map(|i| {
                (0..3).flat_map(move |j| (0..4).map(move |k| (100 * i + 10 * j + k) as u8))
            })
            .collect();
        let mut y = [0u8; 4];
        slice(&x, &mut y, &[2, 3, 4], &[1, 2, 2], &[1, 1, 1], 1);
        assert_eq!(y, [111, 112, 121, 122]);
        // The last two columns of a [1, 6] row of f32.
        let row: Vec<u8> = (0..6).flat_map(|v| (v as f32).to_le_bytes()).collect();
        let mut tail = [0u8; 8];
        slice(&row, &mut tail, &[1, 6], &[1, 2], &[0, 4], 4);
        assert_eq!(tail[..4], 4.0f32.to_le_bytes());
        assert_eq!(tail[4..], 5.0f32.to_le_bytes());
    }
}
