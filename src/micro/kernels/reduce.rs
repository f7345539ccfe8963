//! MEAN over a tensor's innermost axes (Keras' `LayerNormalization` becomes MEAN,
//! SQUARED_DIFFERENCE, MEAN, ADD, RSQRT, MUL, SUB, MUL), float32 as TFLite's reference kernel:
//! each row summed in order from +0.0, then divided once by its length; int8 as its reference
//! `QuantizedMeanOrSum`, in integers.

use crate::micro::fixed_point::multiply_by_quantized_multiplier_double_rounding as mbqm;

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

/// An int8 MEAN's requantization, as TFLite's reference `QuantizedMeanOrSum` forms it: the
/// multiplier of `s_in / s_out` with `1 / n` folded in (`(M · 2^k) / n` truncated, the shift
/// lowered by `k = min(⌊log2 n⌋, 32, 31 + shift)`), applied to each row's
/// `sum − zp_in · n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanI8 {
    pub multiplier: i32,
    pub shift: i32,
    pub input_zero_point: i32,
    pub output_zero_point: i32,
}

impl MeanI8 {
    /// The parameters for rows of `n ≥ 1` values from the multiplier and shift of
    /// `s_in / s_out` (from `quantize_multiplier`, shift ≥ −31).
    pub fn new(multiplier: i32, shift: i32, n: u32, zero_points: (i32, i32)) -> MeanI8 {
        let n = n.max(1);
        let k = (31 - n.leading_zeros() as i32)
            .min(32)
            .min(31 + shift)
            .max(0);
        // TFLite's multipliers are positive: the truncating quotient is the floor.
        let scaled = (u64::from(multiplier.max(0) as u32) << k) / u64::from(n);
        MeanI8 {
            multiplier: scaled as i32,
            shift: shift - k,
            input_zero_point: zero_points.0,
            output_zero_point: zero_points.1,
        }
    }
}

/// int8 MEAN of each row of `depth` values of `x` into one output value each.
#[inline(never)]
pub fn mean_i8(x: &[i8], y: &mut [i8], depth: usize, p: &MeanI8) {
    if depth == 0 {
        return;
    }
    let offset = i64::from(p.input_zero_point) * depth as i64;
    for (row, out) in x.chunks_exact(depth).zip(y.iter_mut()) {
        let sum = row.iter().fold(0i32, |s, &v| s.wrapping_add(i32::from(v)));
        let shifted = (i64::from(sum) - offset) as i32;
        let v = mbqm(shifted, p.multiplier, p.shift).saturating_add(p.output_zero_point);
        *out = v.clamp(-128, 127) as i8;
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

    /// The folded multiplier: `M · 2^k / n` with `k = ⌊log2 n⌋` (bounded by 31 + shift), so
    /// a mean of equal values is that value, and the row's zero-point offset is removed.
    #[test]
    fn int8_mean_folds_one_over_n_into_the_multiplier() {
        // s_in = s_out: M = 2^30, shift 1 (a multiplier of 1).
        let p = MeanI8::new(1 << 30, 1, 64, (-128, -128));
        assert_eq!((p.multiplier, p.shift), (1 << 30, 1 - 6));
        let p3 = MeanI8::new(1 << 30, 1, 3, (5, 5));
        assert_eq!((p3.multiplier, p3.shift), (((1i64 << 31) / 3) as i32, 0));
        let mut y = [0i8; 2];
        mean_i8(&[7i8; 128], &mut y, 64, &p);
        assert_eq!(y, [7, 7]);
        // Rows 1, 2, 4 (mean 7/3) and −1, −2, −4 around the zero point 5.
        let mut y = [0i8; 2];
        mean_i8(&[6, 7, 9, 4, 3, 1], &mut y, 3, &p3);
        assert_eq!(y, [5 + 2, 5 - 2]);
        // A shift of −31 leaves no room for k: the multiplier stays, n divides it.
        let tiny = MeanI8::new(1 << 30, -31, 8, (0, 0));
        assert_eq!((tiny.multiplier, tiny.shift), ((1 << 30) / 8, -31));
    }
}
