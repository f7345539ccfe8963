//! MEAN over a tensor's innermost axes (Keras' `LayerNormalization` becomes MEAN,
//! SQUARED_DIFFERENCE, MEAN, ADD, RSQRT, MUL, SUB, MUL), float32 as TFLite's reference kernel:
//! each row summed in order from +0.0, then divided once by its length.

/// float32 MEAN of each row of `depth` values of `x` (little-endian f32 bytes) into one output
/// value each (`y`, f32 bytes).
#[inline(never)]
pub fn mean_f32(x: &[u8], y: &mut [u8], depth: usize) {
    if depth == 0 {
        return;
    }
    let n = depth as f32;
    for (row, out) in x.chunks_exact(4 * depth).zip(y.chunks_exact_mut(4)) {
        let mut sum = 0.0f32;
        for v in row.chunks_exact(4) {
            sum += f32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        }
        out.copy_from_slice(&(sum / n).to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_summed_in_order_then_divided() {
        let x: Vec<u8> = [1.0f32, 2.0, 4.0, 1e8, 1.0, -1e8]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut y = [0u8; 8];
        mean_f32(&x, &mut y, 3);
        assert_eq!(f32::from_le_bytes(y[..4].try_into().unwrap()), 7.0 / 3.0);
        // (1e8 + 1) rounds to 1e8 in f32 before the −1e8: the mean is 0, as in order.
        assert_eq!(f32::from_le_bytes(y[4..].try_into().unwrap()), 0.0);
    }
}
