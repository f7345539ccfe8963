//! Quantize and dequantize helpers for int8 and int16 inputs and outputs, with TFLite's
//! rounding.

use super::double::widened_product_f32;
use super::fixed_point::round_half_away_f32;

/// `round_half_away(x / scale)` (the division in f32) converted to i32 as TFLite's
/// `static_cast<int32_t>` is where LiteRT runs (x86's `cvttss2si`): a quotient outside the
/// i32 range, or NaN, becomes `i32::MIN`. C++ leaves that conversion undefined; this
/// reproduces LiteRT's QUANTIZE bit for bit for such inputs too (measured on its int8 and
/// int16 QUANTIZE: with zero point −128, −1e30, +1e30, ±∞ and NaN all give 127, because
/// `INT_MIN + zp` wraps), where the Cortex-M4's saturating `VCVT` would give other values.
///
/// ```
/// use tflite_rs::micro::quant::quantize_i32;
/// assert_eq!(quantize_i32(0.25, 0.1), 3); // 2.5 rounds away from zero
/// assert_eq!(quantize_i32(3e9, 1.0), i32::MIN);
/// assert_eq!(quantize_i32(f32::NAN, 1.0), i32::MIN);
/// assert_eq!(quantize_i32(-2147483648.0, 1.0), i32::MIN); // in range
/// ```
pub fn quantize_i32(x: f32, scale: f32) -> i32 {
    let q = round_half_away_f32(x / scale);
    // One compare: |q| < 2^31 (exact in f32) is the range but for −2^31 itself, which
    // converts to i32::MIN anyway; NaN fails it.
    if q.abs() < 2_147_483_648.0 {
        q as i32
    } else {
        i32::MIN
    }
}

/// `clamp(round_half_away(x / scale) + zero_point, -128, 127)`, the division in f32, the
/// conversion and the wrapping addition of the zero point as LiteRT's QUANTIZE computes them
/// ([`quantize_i32`]).
///
/// ```
/// use tflite_rs::micro::quant::quantize_i8;
/// assert_eq!(quantize_i8(0.25, 0.1, -3), 0); // 2.5 rounds away from zero to 3
/// assert_eq!(quantize_i8(100.0, 0.1, 0), 127);
/// assert_eq!(quantize_i8(-1e30, 0.1, -128), 127); // INT_MIN − 128 wraps, as in LiteRT
/// ```
pub fn quantize_i8(x: f32, scale: f32, zero_point: i32) -> i8 {
    quantize_i32(x, scale)
        .wrapping_add(zero_point)
        .clamp(-128, 127) as i8
}

/// QUANTIZE's rounding onto uint8: `clamp(round(x / scale) + zero_point, 0, 255)`, as
/// [`quantize_i8`] onto int8.
///
/// ```
/// use tflite_rs::micro::quant::quantize_u8;
/// assert_eq!(quantize_u8(0.25, 0.1, 125), 128);
/// assert_eq!(quantize_u8(-100.0, 0.1, 3), 0);
/// ```
pub fn quantize_u8(x: f32, scale: f32, zero_point: i32) -> u8 {
    quantize_i32(x, scale)
        .wrapping_add(zero_point)
        .clamp(0, 255) as u8
}

/// `scale · (q − zero_point)` for a uint8 value, as [`dequantize_i8`].
///
/// ```
/// use tflite_rs::micro::quant::dequantize_u8;
/// assert_eq!(dequantize_u8(130, 0.5, 128), 1.0);
/// ```
pub fn dequantize_u8(q: u8, scale: f32, zero_point: i32) -> f32 {
    dequantize_offset(i32::from(q) - zero_point, scale)
}

/// `scale · (q − zero_point)`, as TFLite's DEQUANTIZE kernel.
///
/// ```
/// use tflite_rs::micro::quant::dequantize_i8;
/// assert_eq!(dequantize_i8(-1, 0.5, -3), 1.0);
/// ```
pub fn dequantize_i8(q: i8, scale: f32, zero_point: i32) -> f32 {
    dequantize_offset(i32::from(q) - zero_point, scale)
}

/// `scale · d` as TFLite's DEQUANTIZE computes it for an 8-bit value minus its zero point.
fn dequantize_offset(d: i32, scale: f32) -> f32 {
    // TFLite multiplies in f64 and rounds to f32. With |d| ≤ 2^24, d is exact in f32 and
    // the product of 24 and 25 significant bits is exact in f64 (49 ≤ 53), so TFLite's
    // result is the exact product rounded once to f32 (subnormal and infinite results
    // included: f64 reaches past f32's range both ways), which is what an f32 multiply
    // gives. Other d (zero points far outside the type's range) take the f64 product's two
    // roundings, computed from the bits.
    if d.unsigned_abs() <= 1 << 24 {
        scale * d as f32
    } else {
        widened_product_f32(scale, d)
    }
}

/// `clamp(round_half_away(x / scale) + zero_point, -32768, 32767)`: [`quantize_i8`] for an
/// int16 tensor (int16 QUANTIZE, a 16x8 file's int16 input).
///
/// ```
/// use tflite_rs::micro::quant::quantize_i16;
/// assert_eq!(quantize_i16(0.25, 0.1, 0), 3);
/// assert_eq!(quantize_i16(1.5, 1.0 / 32768.0, 0), 32767); // 49,152 clamps
/// // A quotient beyond i32 converts to INT_MIN, as on LiteRT: the lowest value.
/// assert_eq!(quantize_i16(1e6, 1.0 / 32768.0, 0), -32768);
/// ```
pub fn quantize_i16(x: f32, scale: f32, zero_point: i32) -> i16 {
    quantize_i32(x, scale)
        .wrapping_add(zero_point)
        .clamp(-32768, 32767) as i16
}

/// `scale · (q − zero_point)`, as TFLite's int16 DEQUANTIZE. TFLite multiplies in f64 and
/// rounds to f32; `q − zp` is exact in f32 (|q − zp| < 2^17 for the int16 zero points the
/// loader accepts) and the product of 24 and 17 significant bits is exact in f64, so one f32
/// multiply rounds the same exact product once.
///
/// ```
/// use tflite_rs::micro::quant::dequantize_i16;
/// assert_eq!(dequantize_i16(-3, 0.5, 0), -1.5);
/// ```
pub fn dequantize_i16(q: i16, scale: f32, zero_point: i32) -> f32 {
    scale * (i32::from(q) - zero_point) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantize_rounds_half_away_and_clamps() {
        assert_eq!(quantize_i8(0.05, 0.1, 0), 1); // 0.05/0.1 = 0.5 in f32 → 1
        assert_eq!(quantize_i8(-0.05, 0.1, 0), -1);
        assert_eq!(quantize_i8(-1000.0, 0.1, 5), -128);
        assert_eq!(quantize_i8(1.0, 0.5, -128), -126);
    }

    /// What LiteRT's int8 QUANTIZE gave for these inputs on x86 (probed through its
    /// intermediate tensors, scale 0.025490196, zero point −128): out-of-range quotients and
    /// NaN convert to INT_MIN, and INT_MIN + zp wraps.
    #[test]
    fn out_of_range_quotients_convert_as_litert_does() {
        let (s, zp) = (0.025_490_196_f32, -128);
        let edge = 2147483648.0 * s; // the quotient 2^31
        for (x, want) in [
            (1e30, 127),
            (-1e30, 127),
            (f32::INFINITY, 127),
            (f32::NEG_INFINITY, 127),
            (f32::NAN, 127),
            (3.4e38, 127),
            (-3.4e38, 127),
            (1e6, 127),
            (-1e6, -128),
            (edge, 127),
            (-edge, 127),
            (1e5, 127),
            (-1e5, -128),
        ] {
            assert_eq!(quantize_i8(x, s, zp), want, "{x}");
        }
        // With zero point 0 the same inputs give −128 (INT_MIN clamps).
        assert_eq!(quantize_i8(f32::NAN, 0.1, 0), -128);
        assert_eq!(quantize_i8(1e30, 0.1, 0), -128);
    }

    #[test]
    fn dequantize_in_f32_equals_the_f64_product() {
        // Scales over the whole f32 range (subnormal, near overflow, random mantissas)
        // times every int8 value and zero points inside and far outside int8.
        let mut r = 0x2545_f491_4f6c_dd1du64;
        let mut scales = vec![
            f32::from_bits(1),
            f32::MIN_POSITIVE,
            f32::MAX,
            1.0,
            0.1,
            3e-39,
        ];
        for _ in 0..4000 {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            scales.push(f32::from_bits((r as u32) & 0x7fff_ffff).min(f32::MAX));
        }
        for s in scales {
            for zp in [-128, -1, 0, 5, 127, 1 << 24, -(1 << 24) - 200, i32::MAX / 2] {
                for q in i8::MIN..=i8::MAX {
                    let want = (f64::from(s) * f64::from(i32::from(q) - zp)) as f32;
                    let got = dequantize_i8(q, s, zp);
                    assert!(
                        got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                        "{s:e} {zp} {q}: {got:e} vs {want:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn dequantize_by_hand() {
        assert_eq!(dequantize_i8(127, 0.5, -128), 127.5);
        assert_eq!(dequantize_i8(-128, 0.25, 0), -32.0);
    }
}
