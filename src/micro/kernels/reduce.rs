//! MEAN over a tensor's innermost axes (Keras' `LayerNormalization` becomes MEAN,
//! SQUARED_DIFFERENCE, MEAN, ADD, RSQRT, MUL, SUB, MUL), float32 as TFLite's reference kernel:
//! each row summed in order from +0.0, then divided once by its length; int8 as its reference
//! `QuantizedMeanOrSum`, in integers. SUM, REDUCE_MAX and REDUCE_MIN over the same rows
//! (litert-torch writes them for `torch.sum`, `amax`, `norm`): float32 and int8 as TFLite's
//! generic reduction, an int8 SUM between two quantizations as `QuantizedMeanOrSum`.

use crate::micro::fixed_point::multiply_by_quantized_multiplier_double_rounding as mbqm;
use crate::micro::fixed_point::round_half_away_f32;

/// How a reduction's input meets its output: the input viewed as `[outer, depth, inner]`,
/// output `o · inner + i` reduces `x[o, 0..depth, i]` in order of the middle index, which is
/// the order TFLite's reducer meets them (it walks the input in memory order). `inner` is 1
/// when the reduced axes are the innermost; more for a pooling over a middle axis
/// (`x.mean(dim=1)` on `[1, T, C]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReduceRows {
    pub depth: u32,
    pub inner: u32,
}

impl ReduceRows {
    /// ReduceRows of the `depth` innermost values.
    pub const fn innermost(depth: u32) -> ReduceRows {
        ReduceRows { depth, inner: 1 }
    }

    /// The input indices output `k` reduces, in order.
    fn of(self, k: usize) -> impl Iterator<Item = usize> {
        let (depth, inner) = (self.depth as usize, (self.inner as usize).max(1));
        let start = (k / inner) * depth * inner + k % inner;
        (0..depth).map(move |d| start + d * inner)
    }
}

/// Element `e` of little-endian f32 bytes (0 past the end: the shapes were checked at load).
fn f32_at(x: &[u8], e: usize) -> f32 {
    x.get(4 * e..4 * e + 4)
        .map_or(0.0, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// The int8 values output `k` reduces.
fn i8_row(x: &[i8], rows: ReduceRows, k: usize) -> impl Iterator<Item = i8> + '_ {
    rows.of(k).map(|e| x.get(e).copied().unwrap_or(0))
}

/// float32 MEAN of each row ([`ReduceRows`]) of `x` (little-endian f32 bytes) into one output value
/// each (`y`, f32 bytes).
#[inline(never)]
pub fn mean_f32(x: &[u8], y: &mut [u8], rows: ReduceRows) {
    if rows.depth == 0 {
        return;
    }
    let n = rows.depth as f32;
    for (k, out) in y.chunks_exact_mut(4).enumerate() {
        let mut sum = 0.0f32;
        for e in rows.of(k) {
            sum += f32_at(x, e);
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

/// int8 MEAN of each row ([`ReduceRows`]) of `x` into one output value each.
#[inline(never)]
pub fn mean_i8(x: &[i8], y: &mut [i8], rows: ReduceRows, p: &MeanI8) {
    if rows.depth == 0 {
        return;
    }
    let offset = i64::from(p.input_zero_point) * i64::from(rows.depth);
    for (k, out) in y.iter_mut().enumerate() {
        let sum = i8_row(x, rows, k).fold(0i32, |s, v| s.wrapping_add(i32::from(v)));
        let shifted = (i64::from(sum) - offset) as i32;
        let v = mbqm(shifted, p.multiplier, p.shift).saturating_add(p.output_zero_point);
        *out = v.clamp(-128, 127) as i8;
    }
}

/// A reduction TFLite computes with its generic reducer: the running value starts at the
/// reducer's initial value and takes each element of the row in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReduceOp {
    /// SUM: from 0, `current + x` (in the element type: int8 wraps, as TFLite's `T` sum does).
    Sum,
    /// REDUCE_MAX: from the type's lowest value, `x > current ? x : current` (a NaN never
    /// replaces the running value, and a row of −∞ gives −FLT_MAX, as in TFLite).
    Max,
    /// REDUCE_MIN: from the type's highest value, `x < current ? x : current`.
    Min,
}

/// float32 SUM, REDUCE_MAX or REDUCE_MIN of each row ([`ReduceRows`]) of `x` (f32 bytes) into one
/// output value each (`y`).
#[inline(never)]
pub fn reduce_f32(x: &[u8], y: &mut [u8], rows: ReduceRows, op: ReduceOp) {
    if rows.depth == 0 {
        return;
    }
    let init = match op {
        ReduceOp::Sum => 0.0,
        ReduceOp::Max => f32::MIN,
        ReduceOp::Min => f32::MAX,
    };
    for (k, out) in y.chunks_exact_mut(4).enumerate() {
        let mut acc = init;
        for e in rows.of(k) {
            let v = f32_at(x, e);
            acc = match op {
                ReduceOp::Sum => acc + v,
                ReduceOp::Max if v > acc => v,
                ReduceOp::Min if v < acc => v,
                _ => acc,
            };
        }
        out.copy_from_slice(&acc.to_le_bytes());
    }
}

/// An int8 SUM into another quantization, as TFLite's `QuantizedMeanOrSum` computes it (in
/// float): `scale = s_in / s_out`, `bias = (−zp_in · scale) · n`, and each row's stored sum `S`
/// gives `round(S · scale + bias) + zp_out` (half away from zero), clamped to int8. (LiteRT's
/// builtin SUM clamps; the reference formula's plain cast would wrap, and LiteRT 2.3's
/// reference SUM kernel answers −1 whatever the input, so the builtin one is the truth here.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SumI8 {
    pub scale: f32,
    pub bias: f32,
    pub output_zero_point: i32,
}

impl SumI8 {
    /// The parameters for rows of `n` values between the two quantizations.
    pub fn new(s_in: f32, zp_in: i32, s_out: f32, zp_out: i32, n: u32) -> SumI8 {
        let scale = s_in / s_out;
        SumI8 {
            scale,
            bias: -(zp_in as f32) * scale * n as f32,
            output_zero_point: zp_out,
        }
    }
}

/// int8 SUM of each row ([`ReduceRows`]) of `x` into another quantization ([`SumI8`]).
#[inline(never)]
pub fn sum_i8(x: &[i8], y: &mut [i8], rows: ReduceRows, p: &SumI8) {
    if rows.depth == 0 {
        return;
    }
    for (k, out) in y.iter_mut().enumerate() {
        let sum = i8_row(x, rows, k).fold(0i32, |s, v| s.wrapping_add(i32::from(v)));
        let v = round_half_away_f32(sum as f32 * p.scale + p.bias) as i32;
        *out = v.saturating_add(p.output_zero_point).clamp(-128, 127) as i8;
    }
}

/// int8 SUM (wrapping), REDUCE_MAX or REDUCE_MIN of each row ([`ReduceRows`]) of stored values, the
/// output holding its input's quantization (TFLite reduces the stored values).
#[inline(never)]
pub fn reduce_i8(x: &[i8], y: &mut [i8], rows: ReduceRows, op: ReduceOp) {
    if rows.depth == 0 {
        return;
    }
    for (k, out) in y.iter_mut().enumerate() {
        let row = i8_row(x, rows, k);
        *out = match op {
            ReduceOp::Sum => row.fold(0i8, |s, v| s.wrapping_add(v)),
            ReduceOp::Max => row.fold(i8::MIN, |m, v| m.max(v)),
            ReduceOp::Min => row.fold(i8::MAX, |m, v| m.min(v)),
        };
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
        mean_f32(&x, &mut y, ReduceRows::innermost(3));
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
        mean_i8(&[7i8; 128], &mut y, ReduceRows::innermost(64), &p);
        assert_eq!(y, [7, 7]);
        // ReduceRows 1, 2, 4 (mean 7/3) and −1, −2, −4 around the zero point 5.
        let mut y = [0i8; 2];
        mean_i8(&[6, 7, 9, 4, 3, 1], &mut y, ReduceRows::innermost(3), &p3);
        assert_eq!(y, [5 + 2, 5 - 2]);
        // A shift of −31 leaves no room for k: the multiplier stays, n divides it.
        let tiny = MeanI8::new(1 << 30, -31, 8, (0, 0));
        assert_eq!((tiny.multiplier, tiny.shift), ((1 << 30) / 8, -31));
    }

    fn f32_bytes(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn f32_values(b: &[u8]) -> Vec<f32> {
        b.chunks_exact(4)
            .map(|v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
            .collect()
    }

    #[test]
    fn float_reductions_follow_tflites_reducers() {
        let x = f32_bytes(&[
            1.0,
            f32::NAN,
            -3.0,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
            1e8,
            1.0,
            -1e8,
        ]);
        let mut y = [0u8; 12];
        reduce_f32(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Max);
        // The NaN never wins a `>`; a row of −∞ keeps the start, −FLT_MAX.
        assert_eq!(f32_values(&y), [1.0, f32::MIN, 1e8]);
        reduce_f32(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Min);
        assert_eq!(f32_values(&y), [-3.0, f32::NEG_INFINITY, -1e8]);
        reduce_f32(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Sum);
        let sums = f32_values(&y);
        assert!(sums[0].is_nan());
        assert_eq!(sums[1..], [f32::NEG_INFINITY, 0.0]);
    }

    #[test]
    fn int8_reductions_work_on_stored_values() {
        let x = [100i8, 100, -1, -128, 5, 127];
        let mut y = [0i8; 2];
        reduce_i8(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Sum);
        // 199 wraps to −57, as TFLite's int8 sum does; −128 + 5 + 127 = 4.
        assert_eq!(y, [-57, 4]);
        reduce_i8(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Max);
        assert_eq!(y, [100, 127]);
        reduce_i8(&x, &mut y, ReduceRows::innermost(3), ReduceOp::Min);
        assert_eq!(y, [-1, -128]);
    }

    /// TFLite's float rescale, worked by hand: s_in / s_out = 0.25, zp_in = −128 (bias
    /// 32 · 0.25 · 3 = 96 for rows of 3), zp_out = −100.
    #[test]
    fn int8_sum_into_another_quantization_rounds_in_float_and_clamps() {
        let p = SumI8::new(0.5, -128, 2.0, -100, 3);
        assert_eq!((p.scale, p.bias), (0.25, 96.0));
        let mut y = [0i8; 3];
        // Sums −384 (→ 0), −382 (0.5 rounds away: 1), 381 (95.25 + 96 = 191.25 → 191).
        sum_i8(
            &[-128, -128, -128, -127, -127, -128, 127, 127, 127],
            &mut y,
            ReduceRows::innermost(3),
            &p,
        );
        assert_eq!(y, [-100, -99, 91]);
        // Past int8 both ways: 191 + 100 → 127, and −191 − 100 → −128.
        let mut y = [0i8; 2];
        let high = SumI8::new(0.5, -128, 2.0, 100, 3);
        sum_i8(&[127; 6], &mut y, ReduceRows::innermost(3), &high);
        assert_eq!(y, [127, 127]);
        let low = SumI8::new(0.5, 128, 2.0, -100, 3);
        sum_i8(
            &[-127, -127, -127, -128, -128, -128],
            &mut y,
            ReduceRows::innermost(3),
            &low,
        );
        assert_eq!(y, [-128, -128]);
    }

    /// A pooling over the middle axis of [2, 3, 2]: output (o, i) reduces x[o, 0..3, i] in
    /// order.
    #[test]
    fn a_middle_axis_reduces_strided_rows_in_order() {
        let rows = ReduceRows { depth: 3, inner: 2 };
        // x[o][d][i] = 100 o + 10 d + i.
        let x: Vec<i8> = (0..2)
            .flat_map(|o| {
                (0..3).flat_map(move |d| (0..2).map(move |i| (100 * o + 10 * d + i) as i8))
            })
            .collect();
        let mut y = [0i8; 4];
        reduce_i8(&x, &mut y, rows, ReduceOp::Max);
        assert_eq!(y, [20, 21, 120, 121]);
        let xf = f32_bytes(&x.iter().map(|&v| f32::from(v)).collect::<Vec<_>>());
        let mut yf = [0u8; 16];
        mean_f32(&xf, &mut yf, rows);
        assert_eq!(f32_values(&yf), [10.0, 11.0, 110.0, 111.0]);
        reduce_f32(&xf, &mut yf, rows, ReduceOp::Sum);
        assert_eq!(f32_values(&yf), [30.0, 33.0, 330.0, 333.0]);
    }
}
