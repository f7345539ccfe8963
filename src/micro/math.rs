//! The float functions of TFLite's activations, computed as its reference platforms compute
//! them, the same on the host and on the Cortex-M4F (integer and `f32` arithmetic only; no
//! software double precision is linked on the board).
//!
//! TFLite's float LOGISTIC is `1 / (1 + exp(−x))` and its float TANH `tanh(x)`, with the
//! platform's `expf` and `tanhf`: glibc's on Linux (LiteRT), newlib's on a microcontroller
//! (TFLM). The `libm` crate's differ from glibc 2.36's on 0.45 % (`expf`) and 0.40 % (`tanhf`)
//! of all finite `f32` inputs (measured over every one), so LOGISTIC and TANH drifted from
//! LiteRT in the last bit. Here:
//!
//! - [`exp_f32`] is correctly rounded (to nearest, ties to even). glibc's and newlib's `expf`
//!   are within 0.502 ULP, so they give the correctly rounded value except where the exact
//!   value lies very near a halfway point: glibc's differs from this one on 170,645 of the
//!   4,278,190,080 finite inputs (0.004 %).
//! - [`tanh_f32`] is fdlibm's formula (glibc's and newlib's `tanhf`): for `|x|` below 22,
//!   `t = expm1(2|x|)`, `1 − 2/(t + 2)` from 1 up, `t = expm1(−2|x|)`, `−t/(t + 2)` below; `x`
//!   itself below 2^-55 and ±1 from 22. Over the `libm` crate's `expm1f` (fdlibm's too) it
//!   differs from glibc's `tanhf` on 742 of all finite inputs.
//!
//! `exp_f32`'s method: `|x|·log₂e` in 64 fractional bits (`k + f`, `k` integer, `0 ≤ f < 1`),
//! then `2^f = 2^(j/8) · e^(r·ln 2)` with an 8-entry table and a degree-12 Taylor polynomial,
//! all in fixed point; the result `M · 2^k` with `M ∈ [1, 2)` in Q63 carries an error below 48
//! units of its last place, and is rounded once to the `f32` (or subnormal) grid.
//! [`exp_f32_checked`] says where that error could have decided the rounding (the remainder
//! within [`ERROR_BOUND`] of half a unit): over every finite `f32` no input is (the exhaustive
//! mode of `tests/math.rs`), which with the error bound proves every result correctly rounded.

/// `log₂ e` in Q64 (65 bits), rounded to nearest.
const LOG2E_Q64: u128 = 0x1_7154_7652_b82f_e177;
/// `ln 2` in Q64, rounded to nearest.
const LN2_Q64: u64 = 0xb172_17f7_d1cf_79ac;
/// `2^(j/8)` for `j` in `0..8`, Q63, rounded to nearest.
const EXP2_TABLE: [u64; 8] = [
    0x8000_0000_0000_0000,
    0x8b95_c1e3_ea8b_d6e7,
    0x9837_f051_8db8_a96f,
    0xa5fe_d6a9_b151_38ea,
    0xb504_f333_f9de_6484,
    0xc567_2a11_5506_dadd,
    0xd744_fcca_d69d_6af4,
    0xeac0_c6e7_dd24_392f,
];
/// `1/n!` for `n` in `2..=12`, Q64, rounded to nearest.
const INV_FACTORIAL: [u64; 11] = [
    0x8000_0000_0000_0000,
    0x2aaa_aaaa_aaaa_aaab,
    0x0aaa_aaaa_aaaa_aaab,
    0x0222_2222_2222_2222,
    0x005b_05b0_5b05_b05b,
    0x000d_00d0_0d00_d00d,
    0x0001_a01a_01a0_1a02,
    0x0000_2e3b_c74a_ad8e,
    0x0000_049f_93ed_de28,
    0x0000_006b_9915_9fd5,
    0x0000_0008_f76c_77fc,
];

/// The bound on the error of `M` (Q63 units) used by [`exp_f32_checked`]; the analysis gives
/// below 48: 37 from `log₂e` and the truncation of `|x|·log₂e` (|x| < 104), about 5 from the
/// polynomial, the table and the products.
pub const ERROR_BOUND: u128 = 128;

/// The high 64 bits of a 64 × 64-bit product (a call on the Cortex-M4F, where each is a dozen
/// instructions: `exp_f32` stays small enough for the 64 KB firmware).
#[cfg_attr(target_arch = "arm", inline(never))]
#[cfg_attr(not(target_arch = "arm"), inline(always))]
fn mul_hi(a: u64, b: u64) -> u64 {
    ((u128::from(a) * u128::from(b)) >> 64) as u64
}

/// `e^x`, correctly rounded to the nearest `f32` (ties to even); NaN stays NaN, `e^−∞` is 0 and
/// `e^∞` is ∞, results beyond `f32::MAX` are ∞ and below half the smallest subnormal 0.
pub fn exp_f32(x: f32) -> f32 {
    exp_core(x).0
}

/// [`exp_f32`] and whether the rounding was within [`ERROR_BOUND`] of a halfway point (where
/// the fixed-point error could in principle have decided it); for the exhaustive test.
pub fn exp_f32_checked(x: f32) -> (f32, bool) {
    exp_core(x)
}

#[inline(always)]
fn exp_core(x: f32) -> (f32, bool) {
    let bits = x.to_bits();
    let abs = bits & 0x7fff_ffff;
    let negative = bits >> 31 != 0;
    if abs > 0x7f80_0000 {
        return (x + x, false); // NaN, quieted
    }
    if abs < 0x3300_0000 {
        // |x| < 2^-25: e^x lies within 2^-25 of 1, less than half a unit either side.
        return (1.0, false);
    }
    if !negative && abs >= 0x42b2_0000 {
        return (f32::INFINITY, false); // x ≥ 89 > ln(f32::MAX)
    }
    if negative && abs >= 0x42d0_0000 {
        return (0.0, false); // x ≤ −104: e^x < 2^-150, half the smallest subnormal
    }
    // |x| = m · 2^e, m in [2^23, 2^24), e in [−48, −17]; m · 2^(e + 48) is an integer below
    // 2^55, so |x| · log₂e in Q64 is its product with log₂e's Q64 shifted by a constant 48.
    let scaled = u64::from((abs & 0x7f_ffff) | 0x80_0000) << ((abs >> 23) - 102);
    let t = (u128::from(scaled) * LOG2E_Q64) >> 48; // |x| · log₂e, Q64, < 151 · 2^64
    let (whole, frac) = ((t >> 64) as i32, t as u64);
    let (k, f) = if !negative {
        (whole, frac)
    } else if frac == 0 {
        (-whole, 0)
    } else {
        (-whole - 1, frac.wrapping_neg())
    };
    // 2^f = 2^(j/8) · e^y, y = (f − j/8) · ln 2 in [0, ln2/8); e^y − 1 to y^12/12! (the next
    // term is below 2^-78).
    let y = mul_hi(f & ((1 << 61) - 1), LN2_Q64);
    let mut p = INV_FACTORIAL[10];
    for &c in INV_FACTORIAL[..10].iter().rev() {
        p = c + mul_hi(y, p);
    }
    let e_minus_1 = y + mul_hi(y, mul_hi(y, p)); // e^y − 1, Q64
    let table = EXP2_TABLE[(f >> 61) as usize];
    // M = 2^f in Q63, in [2^63, 2^64): the top bit is set. It saturates rather than wraps
    // should the constants' rounding carry it to 2^64 (f within 2^-63 of 1): 2^64 − 1 rounds
    // to the same 2^24 · 2^-23 as 2^64 would.
    round_to_f32(table.saturating_add(mul_hi(table, e_minus_1)), k)
}

/// `mantissa · 2^(k − 63)` (the mantissa's top bit set) rounded to nearest-even `f32`, with the
/// near-halfway flag.
#[inline(always)]
fn round_to_f32(mantissa: u64, k: i32) -> (f32, bool) {
    // Bits below the result's last place: 40 for a normal result (a 24-bit significand), more
    // for a subnormal one (whose last place is 2^-149).
    let drop = 40 + (-126 - k).max(0) as u32;
    if drop > 64 {
        return (0.0, false); // below 2^-150 (k ≤ −151 cannot occur for x > −104)
    }
    let (mut q, rem, half) = if drop == 64 {
        (0, mantissa, 1u64 << 63)
    } else {
        (
            mantissa >> drop,
            mantissa & ((1 << drop) - 1),
            1 << (drop - 1),
        )
    };
    let near_half = u128::from(rem.abs_diff(half)) <= ERROR_BOUND;
    if rem > half || (rem == half && q & 1 == 1) {
        q += 1;
    }
    // q · 2^(last place): q in [2^23, 2^24] for a normal result (2^24 carries into the
    // exponent), below 2^23 for a subnormal one (2^23 is the smallest normal).
    let exponent_field = (k.max(-126) + 126) as u64;
    let bits = (exponent_field << 23) + q;
    if bits >= 0x7f80_0000 {
        return (f32::INFINITY, near_half);
    }
    (f32::from_bits(bits as u32), near_half)
}

/// `tanh(x)` as fdlibm computes it (glibc's and newlib's `tanhf`), over the `libm` crate's
/// `expm1f`; ±0, ±1 beyond 22, `x·(1 + x)` (which is `x`) below 2^-55, NaN for NaN.
pub fn tanh_f32(x: f32) -> f32 {
    let abs_bits = x.to_bits() & 0x7fff_ffff;
    if abs_bits >= 0x7f80_0000 {
        // ±∞ → ±1; NaN stays NaN.
        return if x.is_nan() {
            x + x
        } else {
            1.0f32.copysign(x)
        };
    }
    let a = f32::from_bits(abs_bits);
    let z = if abs_bits >= 0x41b0_0000 {
        1.0 // |x| ≥ 22
    } else if abs_bits == 0 {
        return x;
    } else if abs_bits < 0x2400_0000 {
        return x * (1.0 + x); // |x| < 2^-55
    } else if abs_bits >= 0x3f80_0000 {
        let t = libm::expm1f(2.0 * a); // |x| ≥ 1
        1.0 - 2.0 / (t + 2.0)
    } else {
        let t = libm::expm1f(-2.0 * a);
        -t / (t + 2.0)
    };
    z.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::{exp_f32, tanh_f32};

    #[test]
    fn tanh_special_values() {
        assert!(tanh_f32(f32::NAN).is_nan());
        assert_eq!(tanh_f32(f32::INFINITY), 1.0);
        assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
        assert_eq!(tanh_f32(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh_f32(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh_f32(1e-20), 1e-20);
        assert_eq!(tanh_f32(30.0), 1.0);
        assert_eq!(tanh_f32(-30.0), -1.0);
        // Where the libm crate's tanhf and glibc's differ (measured): glibc's value.
        assert_eq!(tanh_f32(0.255_451_2), 0.250_036);
        assert_eq!(tanh_f32(-0.257_828_95), -0.252_263_75);
    }

    #[test]
    fn special_values() {
        assert!(exp_f32(f32::NAN).is_nan());
        assert_eq!(exp_f32(f32::INFINITY), f32::INFINITY);
        assert_eq!(exp_f32(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp_f32(0.0), 1.0);
        assert_eq!(exp_f32(-0.0), 1.0);
        assert_eq!(exp_f32(1.0), core::f32::consts::E);
        assert_eq!(exp_f32(core::f32::consts::LN_2), 2.0);
        // e^(2^-24) = 1 + 2^-24 + 2^-49 + … lies above the halfway point 1 + 2^-24.
        assert_eq!(exp_f32(f32::from_bits(0x3380_0000)), 1.000_000_1);
        // The largest finite result, and the first input past it.
        assert_eq!(
            exp_f32(f32::from_bits(0x42b1_7217)),
            f32::from_bits(0x7f7f_ff84)
        );
        assert_eq!(exp_f32(f32::from_bits(0x42b1_7218)), f32::INFINITY);
        // Subnormal results: e^-100 = 26.547 · 2^-149; e^x for x = −103.97208 is 0.5000003 ·
        // 2^-149 (rounds up), for the next f32 below 0.4999927 · 2^-149 (rounds to 0).
        assert_eq!(exp_f32(-100.0), f32::from_bits(27));
        assert_eq!(exp_f32(f32::from_bits(0xc2cf_f1b4)), f32::from_bits(1));
        assert_eq!(exp_f32(f32::from_bits(0xc2cf_f1b6)), 0.0);
    }
}
