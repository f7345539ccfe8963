//! HARD_SWISH, `x · relu6(x + 3) / 6`: float32 as TFLite's reference kernel, int8 in its
//! 16-bit fixed point (the input on a finer scale, a "relu-ish" factor in [0, 1] from the
//! input rescaled so that 3 is 2^15, one doubling high multiply), bit for bit.

use crate::micro::fixed_point::{quantize_multiplier, rounding_divide_by_pot};

/// An int8 HARD_SWISH's constants, as TFLite's `Prepare` computes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HardSwishParams {
    /// The input's zero point.
    pub input_zero_point: i32,
    /// The output's zero point.
    pub output_zero_point: i32,
    /// `(s_in / 128) / (3 / 32768)` as a Q15 multiplier…
    pub reluish_multiplier: i16,
    /// … and its exponent (a left shift when positive).
    pub reluish_exponent: i32,
    /// `(s_in / 128) / s_out` as a Q15 multiplier…
    pub output_multiplier: i16,
    /// … and its exponent (0 or below).
    pub output_exponent: i32,
}

/// TFLite's `DownScaleInt32ToInt16Multiplier`: a Q31 multiplier rounded to Q15.
fn down_scale_to_i16(m: i32) -> i16 {
    const ROUNDING: i32 = 1 << 15;
    if m >= i32::MAX - ROUNDING {
        return i16::MAX;
    }
    ((m + ROUNDING) >> 16) as i16
}

impl HardSwishParams {
    /// The constants for input `(s_in, zp_in)` and output `(s_out, zp_out)`, the ratios in
    /// float as TFLite forms them; `None` where TFLite's `Prepare` fails (an output exponent
    /// above 0: an output scale below `s_in / 256`) or a ratio is not finite and positive.
    pub fn new(s_in: f32, zp_in: i32, s_out: f32, zp_out: i32) -> Option<Self> {
        let hires_input_scale = (1.0f32 / 128.0) * s_in;
        let reluish_scale = 3.0f32 / 32768.0;
        let output_ratio = hires_input_scale / s_out;
        let reluish_ratio = hires_input_scale / reluish_scale;
        if !(output_ratio.is_finite()
            && output_ratio > 0.0
            && reluish_ratio.is_finite()
            && reluish_ratio > 0.0)
        {
            return None;
        }
        let (om, oe) = quantize_multiplier(crate::micro::double::widen_f32(output_ratio));
        let (rm, re) = quantize_multiplier(crate::micro::double::widen_f32(reluish_ratio));
        // TFLite ensures the output exponent is at most 0; beyond 15 its int16 rounding shift
        // would be undefined, so such scales (an output 2^15 times coarser) are refused too.
        if !(-15..=0).contains(&oe) || re < -15 || om == 0 || rm == 0 {
            return None;
        }
        Some(HardSwishParams {
            input_zero_point: zp_in,
            output_zero_point: zp_out,
            reluish_multiplier: down_scale_to_i16(rm),
            reluish_exponent: re,
            output_multiplier: down_scale_to_i16(om),
            output_exponent: oe,
        })
    }
}

/// gemmlowp's `SaturatingRoundingDoublingHighMul` on int16.
fn srdhm16(a: i16, b: i16) -> i16 {
    if a == i16::MIN && b == i16::MIN {
        return i16::MAX;
    }
    let ab = i32::from(a) * i32::from(b);
    let nudge = if ab >= 0 { 1 << 14 } else { 1 - (1 << 14) };
    ((ab + nudge) / (1 << 15)) as i16
}

/// TFLite's `SaturatingDoublingHighMul` on int16 (no rounding: the quotient truncates).
fn sdhm16(a: i16, b: i16) -> i16 {
    if a == i16::MIN && b == i16::MIN {
        return i16::MAX;
    }
    ((i32::from(a) * i32::from(b)) / (1 << 15)) as i16
}

/// `value · 2^amount`, saturated to int16.
fn saturating_left_shift16(value: i16, amount: i32) -> i16 {
    (i64::from(value) << amount.clamp(0, 40)).clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i16
}

/// gemmlowp's `RoundingDivideByPOT` on an int16 value: the int32 one, which gives the same
/// result on it (`exponent` 0 to 15, which the parameters ensure).
fn rounding_divide_by_pot16(x: i16, exponent: i32) -> i16 {
    rounding_divide_by_pot(i32::from(x), exponent.clamp(0, 15)) as i16
}

/// int8 HARD_SWISH of each value.
pub fn hard_swish_i8(x: &[i8], y: &mut [i8], p: &HardSwishParams) {
    for (&v, o) in x.iter().zip(y.iter_mut()) {
        let input = (i32::from(v) - p.input_zero_point) as i16;
        let hires = input.wrapping_mul(1 << 7);
        let preshift_output_scale = srdhm16(hires, p.output_multiplier);
        let mut reluish = hires;
        if p.reluish_exponent > 0 {
            reluish = saturating_left_shift16(reluish, p.reluish_exponent - 1);
        }
        reluish = srdhm16(reluish, p.reluish_multiplier);
        if p.reluish_exponent > 0 {
            reluish = saturating_left_shift16(reluish, 1);
        }
        if p.reluish_exponent < 0 {
            reluish = rounding_divide_by_pot16(reluish, -p.reluish_exponent);
        }
        let reluish = ((i32::from(reluish) + (1 << 15)) >> 1) as i16;
        let preshift_output = sdhm16(reluish, preshift_output_scale);
        let out = i32::from(rounding_divide_by_pot16(
            preshift_output,
            -p.output_exponent,
        )) + p.output_zero_point;
        *o = out.clamp(-128, 127) as i8;
    }
}

/// float32 HARD_SWISH as TFLite's reference: `x · min(6, max(0, x + 3)) / 6`.
pub fn hard_swish_f32(x: f32) -> f32 {
    // A NaN input gives NaN either way (TFLite's max(0, NaN) is 0, times NaN).
    x * (x + 3.0).clamp(0.0, 6.0) / 6.0
}
