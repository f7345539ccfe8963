//! int16 activations with int8 weights ("16x8": TF's converter with
//! `EXPERIMENTAL_TFLITE_BUILTINS_ACTIVATIONS_INT16_WEIGHTS_INT8`), as TFLite's reference
//! kernels compute them: FULLY_CONNECTED with an int64 accumulator and bias, QUANTIZE from and
//! DEQUANTIZE to float32. TFLite requires the int16 zero points to be 0 (checked at load), so
//! no kernel here has an input or output offset.

use super::Requantize;
use crate::micro::quant::quantize_i32;

/// TFLite's `MultiplyByQuantizedMultiplier(int64_t x, int32_t multiplier, int shift)` as
/// LiteRT builds it (single rounding), the requantization of int16 layers: `(x·m +
/// 2^(30 − shift)) >> (31 − shift)` with the whole Q31 multiplier, one rounding, halves up,
/// the product exact in 128 bits. (TFLite's other build rounds the multiplier to 16 bits
/// first; measured on LiteRT's intermediate tensors, its int16 layers agree with this form at
/// every one of 95,400 outputs and with that one at 96%.) `shift` must lie in `-63..=30`
/// (checked at load; TFLite asks for `-31..=30`), and the result is truncated to 32 bits as
/// C++'s cast does.
///
/// ```
/// use tflite_rs::micro::kernels::multiply_by_quantized_multiplier_i64;
/// // 0.75 = 0x6000_0000 · 2^-31: 1000 · 0.75 = 750.
/// assert_eq!(multiply_by_quantized_multiplier_i64(1000, 0x6000_0000, 0), 750);
/// ```
#[inline]
pub fn multiply_by_quantized_multiplier_i64(x: i64, multiplier: i32, shift: i32) -> i32 {
    let total = (31 - shift).clamp(1, 94) as u32;
    // The usual accumulator fits in 32 bits: the product then fits in 62 bits and the
    // rounding constant beside it in 64 (no 128-bit multiply on the Cortex-M4).
    if let (Ok(x32), true) = (i32::try_from(x), total <= 62) {
        let p = i64::from(x32) * i64::from(multiplier);
        return ((p + (1i64 << (total - 1))) >> total) as i32;
    }
    let round = 1i128 << (total - 1);
    ((i128::from(x) * i128::from(multiplier) + round) >> total) as i32
}

/// Bias `c` from little-endian i64 bytes read in place from the model (0 past the end: no
/// bias).
#[inline]
fn bias_i64(bias: &[u8], c: usize) -> i64 {
    bias.get(8 * c..8 * c + 8).map_or(0, |b| {
        i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
    })
}

/// int16 × int8 FULLY_CONNECTED, TFLite's reference `FullyConnected` /
/// `FullyConnectedPerChannel` for int16 inputs: per output `acc = Σ w·x + bias` in int64,
/// requantized by [`multiply_by_quantized_multiplier_i64`] with the channel's multiplier,
/// clamped to `act_min..=act_max` (the fused activation). `weights` are `[out_dim, in_dim]`
/// row-major and symmetric; `bias` holds `out_dim` little-endian i64 values or is empty;
/// `input.len()` is a multiple of `in_dim` (one row per batch) and `output` has `out_dim`
/// values per batch.
#[allow(clippy::too_many_arguments)]
pub fn fully_connected_i16(
    input: &[i16],
    weights: &[i8],
    bias: &[u8],
    output: &mut [i16],
    in_dim: usize,
    out_dim: usize,
    (act_min, act_max): (i32, i32),
    requantize: Requantize<'_>,
) {
    if in_dim == 0 || out_dim == 0 {
        return;
    }
    for (x, y) in input
        .chunks_exact(in_dim)
        .zip(output.chunks_exact_mut(out_dim))
    {
        for (c, (row, out)) in weights.chunks_exact(in_dim).zip(y.iter_mut()).enumerate() {
            let acc = row
                .iter()
                .zip(x)
                .fold(0i64, |acc, (&w, &v)| acc + i64::from(w) * i64::from(v))
                .wrapping_add(bias_i64(bias, c));
            let (m, s) = match requantize {
                Requantize::PerTensor { multiplier, shift } => (multiplier, shift),
                Requantize::PerChannel {
                    multipliers,
                    shifts,
                } => (
                    multipliers.get(c).copied().unwrap_or(0),
                    shifts.get(c).map_or(0, |&s| i32::from(s)),
                ),
            };
            let scaled = multiply_by_quantized_multiplier_i64(acc, m, s);
            *out = scaled.clamp(act_min, act_max) as i16;
        }
    }
}

/// QUANTIZE float → int16: `clamp(round(x / scale) + zp, -32768, 32767)`, the division in
/// f32, the rounding half away from zero, the conversion and the zero point's addition as
/// LiteRT computes them ([`quantize_i32`]: with zero point 0, NaN and every quotient beyond
/// i32 give −32768).
pub fn quantize_f32_to_i16(input: &[f32], output: &mut [i16], scale: f32, zero_point: i32) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = quantize_i32(*x, scale)
            .wrapping_add(zero_point)
            .clamp(-32768, 32767) as i16;
    }
}

/// DEQUANTIZE int16 → float: `scale · (q − zp)`. TFLite multiplies in f64 and rounds to f32;
/// `q − zp` is exact in f32 (|q − zp| < 2^17 for the int16 zero points the loader accepts) and
/// the product of 24 and 17 significant bits is exact in f64, so one f32 multiply rounds the
/// same exact product once.
pub fn dequantize_i16_to_f32(input: &[i16], output: &mut [f32], scale: f32, zero_point: i32) {
    for (q, y) in input.iter().zip(output.iter_mut()) {
        *y = scale * (i32::from(*q) - zero_point) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact rational result `x·m / 2^(31 − shift)` rounded half up, by floor division
    /// with the remainder (not by shifting).
    fn reference(x: i64, m: i32, shift: i32) -> i32 {
        let d = 1i128 << (31 - shift);
        let p = i128::from(x) * i128::from(m);
        let (q, r) = (p.div_euclid(d), p.rem_euclid(d));
        (q + i128::from(2 * r >= d)) as i32
    }

    #[test]
    fn int64_requantization_is_tflite_s_formula() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let multipliers = [
            0,
            1 << 30,
            0x4000_7FFF,
            0x4000_8000,
            0x7FFE_FFFF,
            0x7FFF_0000,
            i32::MAX,
        ];
        for &m in &multipliers {
            for shift in -63..=7 {
                for x in [
                    0i64,
                    1,
                    -1,
                    1 << 46,
                    -(1 << 47),
                    (1 << 47) - 1,
                    12345,
                    -12345,
                ] {
                    assert_eq!(
                        multiply_by_quantized_multiplier_i64(x, m, shift),
                        reference(x, m, shift),
                        "{x} {m:#x} {shift}"
                    );
                }
            }
        }
        for k in 0..400_000 {
            // Half within ±2^46, half within i32 (the 64-bit path).
            let x = (next() as i64) >> if k % 2 == 0 { 17 } else { 33 };
            let m = (next() as u32 >> 1) as i32 | (1 << 30);
            let shift = (next() % 71) as i32 - 63;
            assert_eq!(
                multiply_by_quantized_multiplier_i64(x, m, shift),
                reference(x, m, shift)
            );
        }
        // Ties go up (towards +∞): 3 · 0.5 = 1.5 → 2, −1.5 → −1.
        assert_eq!(multiply_by_quantized_multiplier_i64(3, 1 << 30, 0), 2);
        assert_eq!(multiply_by_quantized_multiplier_i64(-3, 1 << 30, 0), -1);
    }

    #[test]
    fn fully_connected_i16_by_hand() {
        // 2 inputs, 2 units, per channel: the Q31 multiplier 2^30 (0.5) with shifts 0 and −1,
        // so unit 0 is scaled by 0.5 and unit 1 by 0.25.
        let x = [1000i16, -2000];
        let w = [3i8, -1, 127, 127];
        let mut bias = Vec::new();
        for b in [10i64, -20] {
            bias.extend_from_slice(&b.to_le_bytes());
        }
        let mut y = [0i16; 2];
        let (m, s) = ([1 << 30, 1 << 30], [0i8, -1]);
        fully_connected_i16(
            &x,
            &w,
            &bias,
            &mut y,
            2,
            2,
            (-32768, 32767),
            Requantize::PerChannel {
                multipliers: &m,
                shifts: &s,
            },
        );
        // unit 0: 3000 + 2000 + 10 = 5010 → ·0.5 = 2505; unit 1: 127000 − 254000 − 20 =
        // −127020 → ·0.25 = −31755.
        assert_eq!(y, [2505, -31755]);
        // RELU clamps at 0; a larger result saturates at the clamp, not by wrapping.
        fully_connected_i16(
            &x,
            &w,
            &bias,
            &mut y,
            2,
            2,
            (0, 32767),
            Requantize::PerTensor {
                multiplier: 1 << 30,
                shift: 4,
            },
        );
        assert_eq!(y, [32767, 0]);
    }

    #[test]
    fn quantize_and_dequantize_i16() {
        let mut q = [0i16; 7];
        quantize_f32_to_i16(
            &[0.0, 0.75, -0.75, 1e9, f32::NEG_INFINITY, f32::NAN, 0.25],
            &mut q,
            0.5,
            0,
        );
        // 1.5 and −1.5 round away from zero, 0.5 too; 2e9 is within i32 and clamps; −∞
        // and NaN convert to INT_MIN (LiteRT's x86 conversion).
        assert_eq!(q, [0, 2, -2, 32767, -32768, -32768, 1]);
        quantize_f32_to_i16(
            &[1e30, -1e30, 2147483648.0, -2147483648.0],
            &mut q[..4],
            1.0,
            0,
        );
        assert_eq!(q[..4], [-32768, -32768, -32768, -32768]);
        let mut f = [0f32; 3];
        dequantize_i16_to_f32(&[-32768, 0, 32767], &mut f, 0.5, 0);
        assert_eq!(f, [-16384.0, 0.0, 16383.5]);
    }
}
