//! int8 RSQRT and SQRT as TFLite's `elementwise.cc` computes them (a full-integer
//! `LayerNormalization` takes the RSQRT of its variance plus epsilon): RSQRT in integer
//! arithmetic, gemmlowp's inverse square root and two quantized multiplies; SQRT through float.

use crate::micro::fixed_point::{
    inv_sqrt_multiplier, multiply_by_quantized_multiplier_double_rounding as mbqm,
};

/// What an int8 RSQRT or SQRT needs besides its input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RootI8 {
    /// RSQRT: `zp_out + M·(1/√(q − zp_in))` with the multiplier `1 / (√s_in · s_out)` (its Q31
    /// mantissa and left shift); an input at its zero point gives 127.
    Rsqrt {
        input_zero_point: i32,
        output_zero_point: i32,
        multiplier: i32,
        shift: i32,
    },
    /// SQRT: `zp_out + trunc(√(s_in·(q − zp_in)) / s_out)`, in float.
    Sqrt {
        input_scale: f32,
        input_zero_point: i32,
        output_scale: f32,
        output_zero_point: i32,
    },
}

impl RootI8 {
    /// Zero parameters of the operator (RSQRT or SQRT), to be filled in from the tensors'
    /// quantization.
    pub const fn placeholder(rsqrt: bool) -> RootI8 {
        if rsqrt {
            RootI8::Rsqrt {
                input_zero_point: 0,
                output_zero_point: 0,
                multiplier: 0,
                shift: 0,
            }
        } else {
            RootI8::Sqrt {
                input_scale: 1.0,
                input_zero_point: 0,
                output_scale: 1.0,
                output_zero_point: 0,
            }
        }
    }

    /// The input's zero point: no input may lie below it (a negative real).
    pub fn input_zero_point(&self) -> i32 {
        match *self {
            RootI8::Rsqrt {
                input_zero_point, ..
            }
            | RootI8::Sqrt {
                input_zero_point, ..
            } => input_zero_point,
        }
    }
}

/// TFLite's RSQRT keeps `1/√v` scaled by 2^20 between its two multiplies.
const RSQRT_SHIFT: i32 = 20;

/// int8 RSQRT or SQRT of every element of `input` into `output`. Returns `false`, having
/// written nothing, when an input lies below its zero point (a negative real, which TFLite's
/// kernel refuses at invoke).
pub fn root_i8(input: &[i8], output: &mut [i8], params: &RootI8) -> bool {
    let zero = params.input_zero_point();
    if input.iter().any(|&q| i32::from(q) < zero) {
        return false;
    }
    for (&q, y) in input.iter().zip(output.iter_mut()) {
        let v = i32::from(q) - zero;
        let out = match *params {
            RootI8::Rsqrt {
                output_zero_point,
                multiplier,
                shift,
                ..
            } => {
                if v == 0 {
                    127
                } else {
                    let (m, s) = inv_sqrt_multiplier(v);
                    let scaled = mbqm(1, m, s + RSQRT_SHIFT);
                    mbqm(scaled, multiplier, shift - RSQRT_SHIFT).saturating_add(output_zero_point)
                }
            }
            RootI8::Sqrt {
                input_scale,
                output_scale,
                output_zero_point,
                ..
            } => {
                let root = libm::sqrtf(input_scale * v as f32);
                // The loader bounds √(s_in·255) / s_out below 2^30: the cast is exact C.
                ((root / output_scale) as i32).saturating_add(output_zero_point)
            }
        };
        *y = out.clamp(-128, 127) as i8;
    }
    true
}
