//! Quantize and dequantize helpers for int8 inputs and outputs, with TFLite's rounding.

use super::fixed_point::round_half_away_f32;

/// `clamp(round_half_away(x / scale) + zero_point, -128, 127)`, the division in f32, as
/// TFLite's QUANTIZE kernel does. NaN maps to the zero point.
///
/// ```
/// use tflite_rs::micro::quant::quantize_i8;
/// assert_eq!(quantize_i8(0.25, 0.1, -3), 0); // 2.5 rounds away from zero to 3
/// assert_eq!(quantize_i8(100.0, 0.1, 0), 127);
/// ```
pub fn quantize_i8(x: f32, scale: f32, zero_point: i32) -> i8 {
    let q = round_half_away_f32(x / scale);
    // `as` saturates (and maps NaN to 0), so huge values clamp instead of wrapping.
    let q = (q as i32).saturating_add(zero_point);
    q.clamp(-128, 127) as i8
}

/// `scale · (q − zero_point)`, as TFLite's DEQUANTIZE kernel.
///
/// ```
/// use tflite_rs::micro::quant::dequantize_i8;
/// assert_eq!(dequantize_i8(-1, 0.5, -3), 1.0);
/// ```
pub fn dequantize_i8(q: i8, scale: f32, zero_point: i32) -> f32 {
    // The product of an f32 and a small integer is exact in f64, so one rounding to f32
    // matches TFLite's double-precision product.
    (f64::from(scale) * f64::from(i32::from(q) - zero_point)) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantize_rounds_half_away_and_clamps() {
        assert_eq!(quantize_i8(0.05, 0.1, 0), 1); // 0.05/0.1 = 0.5 in f32 → 1
        assert_eq!(quantize_i8(-0.05, 0.1, 0), -1);
        assert_eq!(quantize_i8(-1000.0, 0.1, 5), -128);
        assert_eq!(quantize_i8(f32::NAN, 0.1, 7), 7);
        assert_eq!(quantize_i8(1.0, 0.5, -128), -126);
    }

    #[test]
    fn dequantize_by_hand() {
        assert_eq!(dequantize_i8(127, 0.5, -128), 127.5);
        assert_eq!(dequantize_i8(-128, 0.25, 0), -32.0);
    }
}
