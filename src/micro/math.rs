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
//! - [`log_f32`] is correctly rounded too. glibc's `logf` is within 0.82 ULP: it differs from
//!   this one on 416,908 of the 2,139,095,039 positive finite inputs (0.019 %), where the
//!   `libm` crate's `logf` (musl's) differs from glibc's on 13,575,147 (0.63 %), which made
//!   LOG (and the softplus and mish the converter builds from it) drift from LiteRT in the last
//!   bit on about one output in twenty of our random models.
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

/// `2^10 / c` rounded, `c` the centre of the `i`-th 64th of `[1, 2)`; 1024 (no reduction) for the
/// first, and for the last, which [`log_f32`] takes as `m / 2` in `[1 − 2^-7, 1)`.
const LOG_INV_C: [u16; 64] = [
    1024, 1001, 986, 971, 957, 943, 930, 917, 904, 892, 880, 868, 857, 846, 835, 824, 814, 804,
    794, 785, 776, 767, 758, 749, 741, 732, 724, 716, 708, 701, 694, 686, 679, 672, 665, 659, 652,
    646, 639, 633, 627, 621, 615, 610, 604, 599, 593, 588, 583, 577, 572, 567, 563, 558, 553, 548,
    544, 539, 535, 531, 526, 522, 518, 1024,
];
/// `ln(1024 / LOG_INV_C[i])` in Q96, rounded to nearest: its high 64 bits.
const LOG_C_HI: [u64; 64] = [
    0x0000_0000_0000_0000,
    0x05d0_c874_f401_b4a6,
    0x09ae_45fd_5098_357d,
    0x0d9a_eecd_ac5d_5674,
    0x1152_b799_bb3c_c89a,
    0x1518_8742_2613_0a1d,
    0x18a6_477a_91dc_28c0,
    0x1c40_d642_5a5c_b112,
    0x1fe8_9139_dbd5_6594,
    0x2354_56fc_47ee_53c7,
    0x26cb_f960_2b20_2c5f,
    0x2a4f_cbc9_436b_19f4,
    0x2d93_a0fa_407f_8e30,
    0x30e2_426e_a1d3_28eb,
    0x343b_f881_e36f_e1f0,
    0x37a1_0e70_77b1_5a1d,
    0x3ac1_42ff_206a_291f,
    0x3deb_5bc9_b9ff_cbbd,
    0x411f_9833_7a0e_def8,
    0x440a_b028_d730_7021,
    0x46fe_658d_69ae_5376,
    0x49fa_ebd6_3632_733b,
    0x4d00_784a_bb2e_838c,
    0x500f_421b_3a9e_6ef5,
    0x52cf_01dc_99fa_692e,
    0x55ef_dd4f_2347_eb7b,
    0x58c0_0c2c_eab1_24ee,
    0x5b98_3b9a_bc65_c859,
    0x5e78_99a1_f3ec_f63e,
    0x6103_c784_999f_c03b,
    0x6395_7e6c_d26e_0de2,
    0x668d_570c_ef5a_e735,
    0x692d_8291_b977_4b33,
    0x6bd4_a549_2337_419d,
    0x6e82_e48b_9d3c_867e,
    0x70d4_e0f2_2142_bcb7,
    0x7390_bc60_191d_0d07,
    0x75ee_9eb6_79f6_7eea,
    0x78b8_a34f_5c07_305c,
    0x7b22_e81b_456b_6236,
    0x7d93_1052_e49b_1207,
    0x8009_38f3_8b0a_c32f,
    0x8285_7fd2_b38d_2b19,
    0x849c_7d72_ec74_d7ee,
    0x8724_4c30_8e67_0a66,
    0x8945_1278_ecd7_f9cf,
    0x8bd8_d60b_e5ea_d89d,
    0x8e03_c24d_7300_3959,
    0x9033_6bba_039b_f32e,
    0x92d9_62ae_6abb_1237,
    0x9513_c368_7608_3695,
    0x9753_261f_cbb2_a594,
    0x9923_1f5e_e9a7_4f78,
    0x9b6b_bf4e_9a7e_b5f9,
    0x9db9_a25f_2018_8bb6,
    0xa00c_e109_2e54_98c3,
    0xa1ec_ff97_c91e_267b,
    0xa44a_22f7_ffe6_5f30,
    0xa632_4d7f_8770_ad8c,
    0xa81e_21e6_c75b_401f,
    0xaa8a_27ed_e5eb_13ac,
    0xac7e_6ee7_0026_1c6f,
    0xae76_8f0b_e1ae_2ad0,
    0x0000_0000_0000_0000,
];
/// The low 32 bits of the same.
const LOG_C_LO: [u32; 64] = [
    0x0000_0000,
    0x90fe_9478,
    0x5ef9_eb35,
    0xd6cf_558e,
    0xdf1f_9efb,
    0x9625_8b3e,
    0xaf9b_d6df,
    0x1d19_30dd,
    0xd82f_7a82,
    0x221c_4c9a,
    0x5046_96e5,
    0x72b4_bee3,
    0x1409_9349,
    0x42f9_af75,
    0xffb0_c87f,
    0xd355_f6a5,
    0x903d_f2c7,
    0xd534_88e4,
    0x869c_bf9e,
    0x1010_14bd,
    0xa8a3_dedb,
    0xffa5_a12d,
    0xaa91_d6e3,
    0x7448_7308,
    0x5fbe_b518,
    0x7b97_503c,
    0x0c67_2900,
    0x5f08_8b62,
    0x977e_8bbc,
    0xddc7_f361,
    0x7637_63bb,
    0x3543_8beb,
    0x0fba_62d4,
    0x56c4_5dd4,
    0xfd85_e59d,
    0x7b67_98b7,
    0x9827_0b2a,
    0x23ba_e6d2,
    0xd389_891a,
    0x5a50_b441,
    0xa3e0_9a98,
    0x45d8_3da6,
    0xc354_771e,
    0x0a1c_ec13,
    0x01e0_05d0,
    0x4df3_75e6,
    0x5b93_a4b8,
    0xbdda_e1cd,
    0x828f_9c6c,
    0x401e_a501,
    0xf3cb_c417,
    0x5bea_37cd,
    0xee4d_2b61,
    0xeaf9_eea0,
    0x943a_0521,
    0x6787_9c5a,
    0x0b7e_fae1,
    0x6a23_dcbd,
    0x8b65_64c1,
    0x872c_6597,
    0xd4ca_45c2,
    0xfcba_57a3,
    0x2541_558d,
    0x0000_0000,
];
/// `(−1)^n / (n + 1)` for `n` in `0..=10`, Q62, rounded to nearest: `ln(1 + r) / r`.
const LOG1P_OVER_R: [i64; 11] = [
    4611686018427387904,
    -2305843009213693952,
    1537228672809129301,
    -1152921504606846976,
    922337203685477581,
    -768614336404564651,
    658812288346769701,
    -576460752303423488,
    512409557603043100,
    -461168601842738790,
    419244183493398900,
];
/// `ln 2` in Q96, rounded to nearest.
const LN2_Q96: u128 = 0xb172_17f7_d1cf_79ab_c9e3_b398;

/// The bound on the error of [`log_f32`]'s Q96 result (in units of 2^-96) where it carries a
/// table or `e · ln 2` term: their rounding, at most `150 · 2^-97` from `e · ln 2` and 2^-97
/// from the table, below 76 units.
const LOG_TABLE_ERROR: u128 = 128;

/// `ln x`, correctly rounded to the nearest `f32` (ties to even); `ln 1` is +0, `ln ±0` −∞,
/// `ln ∞` ∞, NaN for NaN and for `x < 0`.
pub fn log_f32(x: f32) -> f32 {
    log_core(x).0
}

/// [`log_f32`] and whether the rounding was within the error bound of a halfway point; for the
/// exhaustive test.
pub fn log_f32_checked(x: f32) -> (f32, bool) {
    log_core(x)
}

/// `x = m · 2^(e − 23)` with `m` in `[2^23, 2^24)`; the top six fraction bits of `m` pick `c`
/// (`LOG_INV_C`), `r = m · (1024 / c) / 2^33 − 1` is exact and `|r| < 2^-6`, and
/// `ln x = e · ln 2 + ln c + ln(1 + r)`, with `ln(1 + r) = r · P(r)` (`P` to `r^10/11`, the next
/// term below 2^-66) in Q62. Near 1 (the first 64th of `[1, 2)` and the last, as `m / 2`, of the
/// binade below) the first two terms are 0 and the result keeps the relative precision of
/// `P`, about 2^-60; elsewhere `|ln x| > 2^-7` and the absolute error is below 2^-89.
#[inline(always)]
fn log_core(x: f32) -> (f32, bool) {
    let bits = x.to_bits();
    if x.is_nan() {
        return (x + x, false);
    }
    if bits & 0x7fff_ffff == 0 {
        return (f32::NEG_INFINITY, false);
    }
    if bits >> 31 != 0 {
        return (f32::NAN, false);
    }
    if bits == 0x7f80_0000 {
        return (x, false);
    }
    let (m, mut e) = if bits >> 23 == 0 {
        // Subnormal: the significand shifted up to bit 23.
        let shift = bits.leading_zeros() - 8;
        (bits << shift, -126 - shift as i32)
    } else {
        ((bits & 0x7f_ffff) | 0x80_0000, (bits >> 23) as i32 - 127)
    };
    let i = ((m >> 17) & 63) as usize;
    // r in Q62: m · LOG_INV_C[i] · 2^29 − 2^62 (m / 2 and e + 1 in the last 64th).
    let shift = if i == 63 {
        e += 1;
        28
    } else {
        29
    };
    let r = ((u64::from(m) * u64::from(LOG_INV_C[i])) << shift) as i64 - (1 << 62);
    let mut p = LOG1P_OVER_R[10];
    for &c in LOG1P_OVER_R[..10].iter().rev() {
        p = c + ((i128::from(r) * i128::from(p)) >> 62) as i64;
    }
    let log1p = (i128::from(r) * i128::from(p)) >> 28; // Q96
    let table = u128::from(LOG_C_HI[i]) << 32 | u128::from(LOG_C_LO[i]);
    let sum = i128::from(e) * LN2_Q96 as i128 + table as i128 + log1p;
    if sum == 0 {
        return (0.0, false); // x = 1
    }
    // P's relative error (below 4 units of 2^-62) and the shift's truncation, plus the
    // table's and ln 2's where they take part.
    let mut bound = (log1p.unsigned_abs() >> 59) + 2;
    if e != 0 || table != 0 {
        bound += LOG_TABLE_ERROR;
    }
    let magnitude = sum.unsigned_abs();
    // |ln x| ≥ ln(1 + 2^-23) > 2^-24: at least 72 bits, a normal f32.
    let width = 128 - magnitude.leading_zeros();
    let drop = width - 24;
    let mut q = (magnitude >> drop) as u32;
    let rem = magnitude & ((1 << drop) - 1);
    let half = 1u128 << (drop - 1);
    let near_half = rem.abs_diff(half) <= bound;
    let mut exponent = width as i32 - 1 - 96;
    if rem > half || (rem == half && q & 1 == 1) {
        q += 1;
        if q == 1 << 24 {
            q >>= 1;
            exponent += 1;
        }
    }
    let sign = u32::from(sum < 0) << 31;
    let bits = sign | ((exponent + 127) as u32) << 23 | (q & 0x7f_ffff);
    (f32::from_bits(bits), near_half)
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
    use super::{exp_f32, log_f32, tanh_f32};

    #[test]
    fn log_special_values() {
        assert!(log_f32(f32::NAN).is_nan());
        assert!(log_f32(-1.0).is_nan());
        assert!(log_f32(f32::NEG_INFINITY).is_nan());
        assert!(log_f32(-f32::MIN_POSITIVE).is_nan());
        assert_eq!(log_f32(0.0), f32::NEG_INFINITY);
        assert_eq!(log_f32(-0.0), f32::NEG_INFINITY);
        assert_eq!(log_f32(f32::INFINITY), f32::INFINITY);
        assert_eq!(log_f32(1.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(log_f32(2.0), core::f32::consts::LN_2);
        // The f32 nearest e lies 8.3e-8 below it: ln is 1 − 3.04e-8, nearer 1 − 2^-24 than 1.
        assert_eq!(log_f32(core::f32::consts::E), 1.0f32.next_down());
        // Next to 1, on both sides: ln(1 + 2^-23) = 2^-23 − 2^-47 + …, ln(1 − 2^-24) just
        // below −2^-24.
        assert_eq!(log_f32(1.0f32.next_up()), f32::from_bits(0x33ff_ffff));
        assert_eq!(log_f32(1.0f32.next_down()), f32::from_bits(0xb380_0000));
        // The ends: the smallest subnormal, the largest finite value.
        assert_eq!(log_f32(f32::from_bits(1)), -103.278_93);
        assert_eq!(log_f32(f32::MAX), 88.722_84);
        // The first input where the libm crate's logf and glibc's differ that we met:
        // softplus' LOG in a random model, ln(1.6096871) = 0.47603980 (glibc's and this one).
        assert_eq!(log_f32(f32::from_bits(0x3fce_0a3a)).to_bits(), 0x3ef3_bb7d);
    }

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
