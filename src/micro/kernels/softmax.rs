//! SOFTMAX over the last dimension: float32 as TFLite's reference kernel computes it, and
//! int8 → int8 in TFLite's reference fixed point (gemmlowp's `exp_on_negative_values` and
//! Newton–Raphson reciprocal, [`fixed_point`](crate::micro::fixed_point)), bit for bit.

use crate::micro::fixed_point::{
    exp_on_negative_values_q5_26, reciprocal, rounding_divide_by_pot,
    saturating_rounding_doubling_high_mul,
};
use crate::micro::math::exp_f32;

/// The longest int8 row: past 511 values the sum of exponentials can reach 2^28, and the
/// final shift of TFLite's reference kernel (`num_bits_over_unit + 23`) would pass 31, where
/// its C arithmetic is undefined.
pub const SOFTMAX_I8_MAX_DEPTH: usize = 511;

/// An int8 SOFTMAX's constants, as TFLite's `Prepare` computes them (`PreprocessSoftmaxScaling`
/// with 5 integer bits, `CalculateInputRadius`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoftmaxParams {
    /// `β · s_in · 2^26` as a Q31 multiplier (at most 2^30 − 1 before quantization)…
    pub multiplier: i32,
    /// … and its left shift (0 to 30).
    pub left_shift: i32,
    /// Differences from the row's maximum below this contribute nothing (their output is
    /// −128): `−⌊31 · 2^26 / 2^left_shift⌋`.
    pub diff_min: i32,
}

/// float32 SOFTMAX of each row of `depth` values: `e_c = exp((x_c − max) · β)` in float (the
/// exponential correctly rounded, [`exp_f32`]), summed in order, each divided by the sum.
/// Rows past the shorter of `x` and `y` are left alone; `depth` 0 does nothing.
#[inline(never)]
pub fn softmax_f32(x: &[f32], y: &mut [f32], depth: usize, beta: f32) {
    if depth == 0 {
        return;
    }
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = xs.iter().fold(f32::MIN, |m, &v| if v > m { v } else { m });
        let mut sum = 0.0f32;
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            let e = exp_f32((v - max) * beta);
            *o = e;
            sum += e;
        }
        for o in ys.iter_mut() {
            *o /= sum;
        }
    }
}

/// float32 LOG_SOFTMAX of each row of `depth` values, as TFLite's reference kernel: the row's
/// maximum, the float sum of `exp(x − max)` in order, its logarithm in `double` (C's `log`;
/// measured: a float `logf` differs from LiteRT on 11 of 320 values) rounded to float, and each
/// output `(x − max) − log_sum`.
#[inline(never)]
pub fn log_softmax_f32(x: &[f32], y: &mut [f32], depth: usize) {
    if depth == 0 {
        return;
    }
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = xs.iter().fold(f32::MIN, |m, &v| if v > m { v } else { m });
        let sum = xs.iter().fold(0.0f32, |s, &v| s + exp_f32(v - max));
        let log_sum = libm::log(f64::from(sum)) as f32;
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            *o = (v - max) - log_sum;
        }
    }
}

/// int8 SOFTMAX of each row of `depth` values (at most [`SOFTMAX_I8_MAX_DEPTH`]), the output
/// quantized with scale 1/256 and zero point −128, as TFLite's reference kernel: each
/// difference from the row's maximum rescaled to Q5.26, its exponential in Q0.31, the sum in
/// Q12.19, one reciprocal per row, and each output `RDBPOT(SRDHM(1/sum, e), n + 23) − 128`.
#[inline(never)]
pub fn softmax_i8(x: &[i8], y: &mut [i8], depth: usize, p: &SoftmaxParams) {
    if depth == 0 || depth > SOFTMAX_I8_MAX_DEPTH {
        return;
    }
    let exp_of = |diff: i32| {
        let rescaled = saturating_rounding_doubling_high_mul(diff << p.left_shift, p.multiplier);
        exp_on_negative_values_q5_26(rescaled)
    };
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = i32::from(xs.iter().copied().max().unwrap_or(i8::MIN));
        let mut sum = 0i32;
        for &v in xs {
            let diff = i32::from(v) - max;
            if diff >= p.diff_min {
                // Rescale<12>: the Q0.31 exponential as Q12.19. At most 511 terms of at
                // most 2^19 each: no overflow.
                sum = sum.wrapping_add(rounding_divide_by_pot(exp_of(diff), 12));
            }
        }
        // The maximum's own term is 2^19, so the sum is positive.
        // The Q12.19 sum's reciprocal (`GetReciprocal(sum, 12, …)`).
        let (scale, bits_over_unit) = reciprocal(sum, 12);
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            let diff = i32::from(v) - max;
            *o = if diff >= p.diff_min {
                let e = saturating_rounding_doubling_high_mul(scale, exp_of(diff));
                let unsat = rounding_divide_by_pot(e, bits_over_unit + 23);
                (unsat - 128).clamp(-128, 127) as i8
            } else {
                i8::MIN
            };
        }
    }
}
