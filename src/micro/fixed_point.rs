//! TFLite's reference integer arithmetic: quantized multipliers, the rounding doubling high
//! multiply, the rounding right shift and round-half-away-from-zero.
//!
//! These are the public rules of TensorFlow Lite's reference kernels; matching them bit for
//! bit is what makes int8 outputs identical. The official runtime (LiteRT 2.3, checked
//! against its BUILTIN_REF kernels on the fixtures) is built with `TFLITE_SINGLE_ROUNDING`:
//! the accumulator is multiplied and shifted once, with one rounding. The older
//! double-rounding form (SRDHM then RDBPOT) is kept beside it, because it rounds ties
//! differently (see the tests) and other builds use it.

/// Rounds half away from zero, like C's `roundf` (TFLite's `TfLiteRound` on floats).
pub fn round_half_away_f32(x: f32) -> f32 {
    libm::roundf(x)
}

/// `round_half_away_f32(y) as i32` (saturating, NaN → 0) without the call: truncate, then
/// step by one where the (exact) fraction `y − trunc(y)` reaches ±0.5. The fraction is exact
/// for |y| < 2^23; above, `y` is an integer and the fraction is 0 (or the cast saturated and
/// the saturating step keeps it there).
#[inline]
pub fn round_half_away_to_i32(y: f32) -> i32 {
    let t = y as i32;
    let f = y - t as f32;
    if f >= 0.5 {
        t.saturating_add(1)
    } else if f <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// Rounds half away from zero, like C's `round` on doubles.
pub fn round_half_away_f64(x: f64) -> f64 {
    libm::round(x)
}

/// Splits a positive real multiplier into a Q31 mantissa and a power-of-two exponent
/// (`M ≈ multiplier · 2^(shift − 31)`), as TFLite's `QuantizeMultiplier` does.
/// A positive shift is a left shift. Zero, and multipliers below 2^-32, give `(0, 0)`.
///
/// TFLite computes `round(frexp(real).q · 2^31)` in `double`. Both steps are exact on the
/// IEEE fields (`q` is the 53-bit significand over 2^53, the product a shift by 2^31), so
/// this takes them from the bits in integer arithmetic: the same results, with no software
/// floating point on a board without a double-precision FPU (a model's loader calls this
/// once per quantized operator).
pub fn quantize_multiplier(real: f64) -> (i32, i32) {
    if real == 0.0 || !real.is_finite() {
        return (0, 0);
    }
    let bits = real.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    // |real| = significand · 2^(shift − 53) with the significand in [2^52, 2^53), which is
    // frexp's q = significand / 2^53 in [0.5, 1) and exponent `shift`.
    let (significand, shift) = if biased == 0 {
        // Subnormal (fraction ≠ 0, as real ≠ 0): normalised, as frexp does.
        let lead = fraction.leading_zeros() - 11;
        (fraction << lead, -1021 - lead as i32)
    } else {
        (fraction | 1u64 << 52, biased - 1022)
    };
    // q · 2^31 = significand / 2^22, rounded half away from zero (the sign applied after).
    let magnitude = ((significand + (1u64 << 21)) >> 22) as i64;
    let q_fixed = if bits >> 63 == 0 {
        magnitude
    } else {
        -magnitude
    };
    renormalise(q_fixed, shift)
}

/// The end of `QuantizeMultiplier`: a mantissa rounded up to 2^31 is halved (shift + 1), a
/// multiplier below 2^-32 flushes to zero, and the shift is clamped to the 30 the
/// single-rounding multiply supports.
fn renormalise(mut q_fixed: i64, mut shift: i32) -> (i32, i32) {
    if q_fixed == 1i64 << 31 {
        q_fixed /= 2;
        shift += 1;
    }
    if shift < -31 {
        shift = 0;
        q_fixed = 0;
    }
    if shift > 30 {
        shift = 30;
        q_fixed = (1i64 << 31) - 1;
    }
    (q_fixed as i32, shift)
}

/// `(a · b · 2) >> 32` with rounding to nearest, saturating the one overflowing case
/// (`a = b = i32::MIN`); gemmlowp's `SaturatingRoundingDoublingHighMul`.
pub fn saturating_rounding_doubling_high_mul(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    let ab = a as i64 * b as i64;
    let nudge = if ab >= 0 {
        1i64 << 30
    } else {
        1 - (1i64 << 30)
    };
    // Rust's `/` truncates toward zero, as C's does.
    ((ab + nudge) / (1i64 << 31)) as i32
}

/// `x / 2^exponent` rounded to nearest, ties away from zero; gemmlowp's `RoundingDivideByPOT`.
/// `exponent` must lie in 0..=31.
pub fn rounding_divide_by_pot(x: i32, exponent: i32) -> i32 {
    let mask = ((1i64 << exponent) - 1) as i32;
    let remainder = x & mask;
    let threshold = (mask >> 1) + i32::from(x < 0);
    (x >> exponent) + i32::from(remainder > threshold)
}

/// Whether [`multiply_by_quantized_multiplier`] takes its single-word arm for this
/// multiplier and shift (shift in −31..=−1, a real multiplier below 0.5; multiplier above
/// i32::MIN + 1): every per-channel pair TFLite's converters produce for a layer whose
/// output scale exceeds twice its input and weight scales' product.
#[inline(always)]
pub fn single_word_range(multiplier: i32, shift: i32) -> bool {
    (-31..0).contains(&shift) && multiplier > i32::MIN + 1
}

/// `x · M` for a quantized multiplier from [`quantize_multiplier`]: TFLite's
/// `MultiplyByQuantizedMultiplier` as LiteRT builds it (single rounding):
/// `(x · multiplier + 2^(30 − shift)) >> (31 − shift)` in 64 bits.
///
/// TFLite only debug-asserts that the result fits an i32; a model whose scale ratio is near
/// 2^31 (valid scales, absurd ratio) would wrap there. Saturating instead keeps such a model
/// monotonic: every out-of-range value clamps at the output's int8 bounds afterwards.
#[inline(always)]
pub fn multiply_by_quantized_multiplier(x: i32, multiplier: i32, shift: i32) -> i32 {
    if single_word_range(multiplier, shift) {
        // The usual case (real multiplier < 0.5, total shift s = 31 − shift in 32..=62),
        // without 64-bit shifts: ⌊(p + 2^(s−1)) / 2^s⌋ = ⌊(⌊p / 2^(s−1)⌋ + 1) / 2⌋ and
        // ⌊p / 2^(s−1)⌋ = ⌊p / 2^31⌋ >> (−1 − shift), for any integer p. With |multiplier| ≤
        // 2^31 − 2, −2^31·(2^31 − 1) ≤ p ≤ 2^31·(2^31 − 2), so t = ⌊p / 2^31⌋ lies in
        // [−2^31 + 1, 2^31 − 2], t + 1 fits, and the result (|·| < 2^30) needs no
        // saturation. (TFLite's multipliers are ≥ 0; not assuming it keeps the multiply a
        // single signed 32×32→64 one.)
        let t = ((i64::from(x) * i64::from(multiplier)) >> 31) as i32;
        return ((t >> (-1 - shift)) + 1) >> 1;
    }
    multiply_by_quantized_multiplier_wide(x, multiplier, shift)
}

/// The general case of [`multiply_by_quantized_multiplier`]: 64-bit rounding shift and
/// saturation (out of line: the usual multipliers never get here).
#[inline(never)]
fn multiply_by_quantized_multiplier_wide(x: i32, multiplier: i32, shift: i32) -> i32 {
    let total_shift = (31 - shift).clamp(1, 62);
    let round = 1i64 << (total_shift - 1);
    ((x as i64 * multiplier as i64 + round) >> total_shift).clamp(i32::MIN as i64, i32::MAX as i64)
        as i32
}

/// `x · M`, double-rounding form (`RDBPOT(SRDHM(x · 2^left, M), right)`), the build of
/// TFLite without `TFLITE_SINGLE_ROUNDING`.
pub fn multiply_by_quantized_multiplier_double_rounding(
    x: i32,
    multiplier: i32,
    shift: i32,
) -> i32 {
    let left = if shift > 0 { shift } else { 0 };
    let right = if shift > 0 { 0 } else { -shift };
    rounding_divide_by_pot(
        saturating_rounding_doubling_high_mul(x.wrapping_mul(1i32 << left), multiplier),
        right,
    )
}

/// gemmlowp's `exp_on_interval_between_negative_one_quarter_and_0_excl`: `exp(a)` for `a` in
/// [−1/4, 0), both Q0.31, by its Taylor expansion around −1/8.
fn exp_on_quarter_interval(a: i32) -> i32 {
    const EXP_MINUS_ONE_EIGHTH: i32 = 1_895_147_668;
    const ONE_THIRD: i32 = 715_827_883;
    let x = a + (1 << 28);
    let x2 = saturating_rounding_doubling_high_mul(x, x);
    let x3 = saturating_rounding_doubling_high_mul(x2, x);
    let x4 = saturating_rounding_doubling_high_mul(x2, x2);
    let x4_over_4 = rounding_divide_by_pot(x4, 2);
    let sum = saturating_rounding_doubling_high_mul(x4_over_4.wrapping_add(x3), ONE_THIRD)
        .wrapping_add(x2);
    let poly = rounding_divide_by_pot(sum, 1);
    EXP_MINUS_ONE_EIGHTH.wrapping_add(saturating_rounding_doubling_high_mul(
        EXP_MINUS_ONE_EIGHTH,
        x.wrapping_add(poly),
    ))
}

/// gemmlowp's `exp_on_negative_values` for a Q5.26 input `a ≤ 0`: `exp(a)` in Q0.31, the
/// fraction's quarter through [`exp_on_quarter_interval`], then one multiply by
/// `exp(−2^k)` for each set bit `k` (−2 to 4) of the rest; `a = 0` gives 2^31 − 1.
pub fn exp_on_negative_values_q5_26(a: i32) -> i32 {
    const FRACTIONAL_BITS: i32 = 26;
    const QUARTER: i32 = 1 << (FRACTIONAL_BITS - 2);
    // exp(−2^k) in Q0.31 for k = −2 ..= 4.
    const BARREL: [(i32, i32); 7] = [
        (-2, 1_672_461_947),
        (-1, 1_302_514_674),
        (0, 790_015_084),
        (1, 290_630_308),
        (2, 39_332_535),
        (3, 720_401),
        (4, 242),
    ];
    let mod_quarter_minus_quarter = (a & (QUARTER - 1)) - QUARTER;
    // Rescale<0> of a Q5.26 value in [−1/4, 0): a left shift by 5, in range.
    let mut result = exp_on_quarter_interval(mod_quarter_minus_quarter << 5);
    let remainder = mod_quarter_minus_quarter.wrapping_sub(a);
    for (k, multiplier) in BARREL {
        if remainder & (1 << (FRACTIONAL_BITS + k)) != 0 {
            result = saturating_rounding_doubling_high_mul(result, multiplier);
        }
    }
    if a == 0 {
        i32::MAX
    } else {
        result
    }
}

/// gemmlowp's `SaturatingRoundingMultiplyByPOT<exponent>` for a left shift (`exponent` in
/// 1..=30): `x · 2^exponent`, saturated where `|x|` passes `2^(31 − exponent) − 1`.
fn saturating_shift_left(x: i32, exponent: u32) -> i32 {
    let threshold = (1i32 << (31 - exponent)) - 1;
    if x > threshold {
        i32::MAX
    } else if x < -threshold {
        i32::MIN
    } else {
        x << exponent
    }
}

/// gemmlowp's `one_over_one_plus_x_for_x_in_0_1`: `1 / (1 + a)` for `a` in [0, 1), Q0.31,
/// by three Newton–Raphson steps in Q2.29 from 48/17 − 32/17 · d.
fn one_over_one_plus_x(a: i32) -> i32 {
    const FORTY_EIGHT_SEVENTEENTHS: i32 = 1_515_870_810;
    const MINUS_THIRTY_TWO_SEVENTEENTHS: i32 = -1_010_580_540;
    const ONE_Q2_29: i32 = 1 << 29;
    // RoundingHalfSum(a, 1): (a + (2^31 − 1) + 1) / 2, the sum non-negative.
    let half_denominator = ((i64::from(a) + i64::from(i32::MAX) + 1) / 2) as i32;
    let mut x = FORTY_EIGHT_SEVENTEENTHS.wrapping_add(saturating_rounding_doubling_high_mul(
        half_denominator,
        MINUS_THIRTY_TWO_SEVENTEENTHS,
    ));
    for _ in 0..3 {
        let half_denominator_times_x = saturating_rounding_doubling_high_mul(half_denominator, x);
        let one_minus = ONE_Q2_29.wrapping_sub(half_denominator_times_x);
        // Q2.29 · Q2.29 is Q4.27; Rescale<2> shifts it back.
        let step = saturating_shift_left(saturating_rounding_doubling_high_mul(x, one_minus), 2);
        x = x.wrapping_add(step);
    }
    // ExactMulByPot<−1> (Q1.30, the same bits), then Rescale<0>.
    saturating_shift_left(x, 1)
}

/// gemmlowp's `SaturatingRoundingMultiplyByPOT` with a run-time exponent (TFLite's
/// `SaturatingRoundingMultiplyByPOTParam` and `Rescale`): a saturating left shift for
/// `exponent` in 1..=30, `x` itself for 0, a rounding right shift for −31..=−1.
#[cfg(feature = "elementwise")]
fn multiply_by_pot(x: i32, exponent: i32) -> i32 {
    match exponent {
        0 => x,
        e if e > 0 => saturating_shift_left(x, e as u32),
        e => rounding_divide_by_pot(x, -e),
    }
}

/// TFLite's `log_x_for_x_greater_than_or_equal_to_1<output_bits>` of `x` (fixed point with
/// `input_bits` integer bits, positive): `ln x` with `output_bits` integer bits. The input's
/// power of two is taken from its leading zeros twice (once after a premultiplication by
/// √½) and the nearer one to √√½ kept; the logarithm of the remaining factor comes from a
/// rational approximation with gemmlowp's Newton–Raphson `1 / (1 + x)`, accumulated with one
/// more integer bit before the final rescale. Each step in gemmlowp's saturating and rounding
/// arithmetic, so the result is TFLite's bit for bit (LOG_SOFTMAX's log-sum).
#[cfg(feature = "elementwise")]
#[inline(never)]
pub fn log_x_ge_1(x: i32, input_bits: i32, output_bits: i32) -> i32 {
    const LOG_2: i32 = 1_488_522_236;
    const SQRT_SQRT_HALF: i32 = 1_805_811_301;
    const SQRT_HALF: i32 = 1_518_500_250;
    const ONE_QUARTER: i32 = 536_870_912;
    // 11/240 · ⁴√2, 1/20 · ⁴√2, 2/⁴√2 − ⁴√2 and ⁴√2 / 4, in Q0.31.
    const ALPHA_N: i32 = 117_049_297;
    const ALPHA_D: i32 = 127_690_142;
    const ALPHA_I: i32 = 1_057_819_769;
    const ALPHA_F: i32 = 638_450_708;
    let mul = saturating_rounding_doubling_high_mul;
    let saturate = |v: i64| v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
    let accum_bits = output_bits + 1;
    let shifted_quarter = multiply_by_pot(ONE_QUARTER, -accum_bits);
    // The input read as Q0.31; its power of two counted from the leading zeros.
    let z_a_headroom_plus_1 = (x as u32).leading_zeros() as i32;
    let r_a = multiply_by_pot(
        mul(multiply_by_pot(x, z_a_headroom_plus_1 - 1), SQRT_HALF),
        1,
    );
    let z_a_pow_2_adj = saturate(
        i64::from(multiply_by_pot(
            input_bits - z_a_headroom_plus_1,
            31 - accum_bits,
        )) + i64::from(shifted_quarter),
    );
    let z_b_headroom = (mul(x, SQRT_HALF) as u32).leading_zeros() as i32 - 1;
    let r_b = multiply_by_pot(x, z_b_headroom);
    let z_b_pow_2_adj = saturate(
        i64::from(multiply_by_pot(input_bits - z_b_headroom, 31 - accum_bits))
            - i64::from(shifted_quarter),
    );
    let r = r_a.min(r_b);
    let z_pow_2_adj = z_a_pow_2_adj.max(z_b_pow_2_adj);
    // RoundingHalfSum(r, √√½): the sum's half, rounded away from zero.
    let sum = i64::from(r) + i64::from(SQRT_SQRT_HALF);
    let p = ((sum + if sum >= 0 { 1 } else { -1 }) / 2) as i32;
    let q = r.wrapping_sub(SQRT_SQRT_HALF).wrapping_mul(2);
    let common_sq = mul(q, q);
    let num = mul(q, r).wrapping_add(mul(mul(q, common_sq), ALPHA_N));
    let denom_minus_one = mul(
        p,
        ALPHA_I
            .wrapping_add(q)
            .wrapping_add(mul(ALPHA_D, common_sq)),
    )
    .wrapping_add(mul(ALPHA_F, q));
    let recip_denom = one_over_one_plus_x(denom_minus_one);
    let num_scaled = multiply_by_pot(num, -accum_bits);
    let log = mul(z_pow_2_adj, LOG_2).wrapping_add(mul(num_scaled, recip_denom));
    multiply_by_pot(log, accum_bits - output_bits)
}

/// TFLite's `GetReciprocal(x, integer_digits, …)` for a positive `x` with `integer_digits`
/// integer bits: the reciprocal of `x` normalised to [1, 2) in Q0.31, and how many bits `x`'s
/// leading one lies above the unit.
pub fn reciprocal(x: i32, integer_digits: i32) -> (i32, i32) {
    let headroom_plus_one = (x as u32).leading_zeros();
    let bits_over_unit = integer_digits - headroom_plus_one as i32;
    let shifted_minus_one =
        ((x as u32).wrapping_shl(headroom_plus_one)).wrapping_sub(1 << 31) as i32;
    (one_over_one_plus_x(shifted_minus_one), bits_over_unit)
}

/// TFLite's `GetInvSqrtQuantizedMultiplierExp(x, kReverseShift, …)` for `x ≥ 0`: `1 / √x` as a
/// Q0.31 multiplier and a left shift (`1/√x ≈ m · 2^(shift − 31)`), as int8 RSQRT takes it.
/// `x` is normalised by powers of four into [2^27, 2^29), read as a Q3.28 value, and gemmlowp's
/// five Newton–Raphson steps `x ← 3/2·x − u/2·x³` from 1 run in that format (each product a
/// saturating rounding doubling high multiply, each `Rescale<3>` a saturating left shift), then
/// one multiply by √2/2. `x ≤ 1` gives `(2^31 − 1, 0)`, as TFLite's (0 is not a valid input).
#[cfg(feature = "elementwise")]
pub fn inv_sqrt_multiplier(x: i32) -> (i32, i32) {
    if x <= 1 {
        return (i32::MAX, 0);
    }
    let mut input = x;
    let mut shift: i32 = 11;
    while input >= 1 << 29 {
        input /= 4;
        shift += 1;
    }
    // input in (1, 2^29): at least 3 leading zeros, so the pair count below is at least 0.
    let max_left_shift_bits = (input as u32).leading_zeros() - 1;
    let left_shift_bit_pairs = max_left_shift_bits / 2 - 1;
    shift -= left_shift_bit_pairs as i32;
    input <<= 2 * left_shift_bit_pairs;
    let mul = saturating_rounding_doubling_high_mul;
    // Q3.28: the input halved, half of that (a rounding halving), 3/2 and one.
    let half_input = rounding_divide_by_pot(input >> 1, 1);
    const HALF_THREE: i32 = (1 << 28) + (1 << 27);
    let mut v: i32 = 1 << 28;
    for _ in 0..5 {
        // x·x·x is Q9.22; Rescale<3> takes it back to Q3.28 (a saturating shift by 6).
        let x3 = saturating_shift_left(mul(mul(v, v), v), 6);
        // Both products are Q6.25; their difference (a plain wrapping subtraction, as
        // gemmlowp's operator-) goes back to Q3.28 by a saturating shift by 3.
        let step = mul(HALF_THREE, v).wrapping_sub(mul(half_input, x3));
        v = saturating_shift_left(step, 3);
    }
    const HALF_SQRT_2: i32 = 1_518_500_250;
    let mut m = mul(v, HALF_SQRT_2);
    if shift < 0 {
        m <<= -shift;
        shift = 0;
    }
    // kReverseShift: TFLite's right shift becomes a left shift.
    (m, -shift)
}

/// The redundant sign bits of `x` (GCC's `__builtin_clrsb`, TFLite's `CountLeadingSignBits`):
/// 31 for 0 and −1.
pub fn count_leading_sign_bits(x: i32) -> i32 {
    let v = if x < 0 { !x } else { x };
    (v as u32).leading_zeros() as i32 - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// gemmlowp's inverse square root: `m · 2^(shift − 31)` within 4·10^-6 relative of `1/√x`
    /// over the whole int8 RSQRT input range and beyond, and TFLite's `(2^31 − 1, 0)` at 0 and 1.
    #[cfg(feature = "elementwise")]
    #[test]
    fn inv_sqrt_multiplier_follows_the_inverse_square_root() {
        assert_eq!(inv_sqrt_multiplier(0), (i32::MAX, 0));
        assert_eq!(inv_sqrt_multiplier(1), (i32::MAX, 0));
        let mut worst = 0.0f64;
        for x in (2..=4096).chain((1..200).map(|k| k * 9_973_331)) {
            let (m, shift) = inv_sqrt_multiplier(x);
            assert!(m > 0, "{x}");
            let got = f64::from(m) * 2f64.powi(shift - 31);
            let want = 1.0 / f64::from(x).sqrt();
            worst = worst.max((got / want - 1.0).abs());
        }
        assert!(worst < 4e-6, "worst relative error {worst}");
    }

    #[cfg(feature = "elementwise")]
    #[test]
    fn log_x_ge_1_follows_ln() {
        // Q12.19 inputs from 1 to 4096, output Q5.26: within a few units of 2^-26 of ln.
        let mut worst = 0.0f64;
        let mut previous = i32::MIN;
        for k in 0..190_000 {
            let x = (1 << 19) + k * 10_737;
            let got = log_x_ge_1(x, 12, 5);
            let want = (f64::from(x) / f64::from(1 << 19)).ln() * f64::from(1 << 26);
            worst = worst.max((f64::from(got) - want).abs());
            assert!(got >= previous, "not increasing at {x}");
            previous = got;
        }
        assert!(worst < 64.0, "worst error {worst} units of 2^-26");
        assert!(log_x_ge_1(1 << 19, 12, 5).abs() < 64);
    }

    /// gemmlowp's exponential stays within 2^10 units of Q0.31 (5·10^-7; 487 measured) of
    /// `exp` over the whole Q5.26 range it serves (0 down to −32), is 1 − 2^-31 at 0, and
    /// never increases.
    #[test]
    fn exp_on_negative_values_follows_exp() {
        assert_eq!(exp_on_negative_values_q5_26(0), i32::MAX);
        let mut previous = i32::MAX;
        let mut worst = 0.0f64;
        for k in 0..(32 << 12) {
            let a = -(k << 14); // steps of 2^-12 down to just above −32
            let got = exp_on_negative_values_q5_26(a);
            let want = libm::exp(f64::from(a) / f64::from(1 << 26)) * 2f64.powi(31);
            worst = worst.max((f64::from(got) - want).abs());
            assert!(got <= previous, "not decreasing at {a}");
            previous = got;
        }
        assert!(worst < 1024.0, "worst error {worst} units of 2^-31");
        // One step below zero (2^-26) is exp(-1.49e-8): just under one.
        assert!(exp_on_negative_values_q5_26(-1) > i32::MAX - 1024);
    }

    /// `1 / x` for sums `x` in Q12.19 from just over one to near 2^12: the normalised
    /// reciprocal times 2^-bits_over_unit is 1/x to 2^-28.
    #[test]
    fn reciprocal_of_q12_sums() {
        for x in [
            1 << 19,
            (1 << 19) + 1,
            3 << 18,
            5 << 19,
            1_234_567,
            999 << 19,
            i32::MAX >> 1,
        ] {
            let (r, bits) = reciprocal(x, 12);
            let got = f64::from(r) / 2f64.powi(31) / 2f64.powi(bits);
            let want = f64::from(1 << 19) / f64::from(x);
            assert!(
                (got - want).abs() <= want * 2f64.powi(-27),
                "1/{x}: {got} vs {want} ({bits} bits over unit)"
            );
        }
        // Exactly one: no bits over the unit, a reciprocal of one (saturated).
        assert_eq!(reciprocal(1 << 19, 12), (i32::MAX, 0));
    }

    #[test]
    fn multiplier_of_powers_of_two_and_halves() {
        // 0.5 = 0.5 · 2^0 → mantissa 2^30, shift 0.
        assert_eq!(quantize_multiplier(0.5), (1 << 30, 0));
        // 1.0 = 0.5 · 2^1.
        assert_eq!(quantize_multiplier(1.0), (1 << 30, 1));
        // 0.75 = 0.75 · 2^0 → 0.75 · 2^31 = 1610612736.
        assert_eq!(quantize_multiplier(0.75), (1_610_612_736, 0));
        // 0.1 = 0.8 · 2^-3 → round(0.8 · 2^31) = 1717986918.4 → 1717986918.
        assert_eq!(quantize_multiplier(0.1), (1_717_986_918, -3));
        assert_eq!(quantize_multiplier(0.0), (0, 0));
        // Below 2^-32 the multiplier flushes to zero.
        assert_eq!(quantize_multiplier(1e-12), (0, 0));
    }

    /// TFLite's `QuantizeMultiplier` as written there, in `double`: `frexp`, then
    /// `round(q · 2^31)`; the renormalising and clamping after are shared
    /// ([`renormalise`], checked by the other tests here).
    fn quantize_multiplier_in_f64(real: f64) -> (i32, i32) {
        if real == 0.0 || !real.is_finite() {
            return (0, 0);
        }
        let (q, shift) = libm::frexp(real);
        renormalise(libm::round(q * (1u64 << 31) as f64) as i64, shift)
    }

    #[test]
    fn multiplier_from_the_bits_equals_the_double_arithmetic() {
        let mut cases: std::vec::Vec<f64> = std::vec![
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 3.0,
            f64::from_bits(1),
            f64::MAX,
            2f64.powi(-32),
            2f64.powi(-33),
            2f64.powi(-32) * (1.0 - 2f64.powi(-30)),
            2f64.powi(30),
            2f64.powi(31),
            1.0 - 2f64.powi(-33),
            1.0 - 2f64.powi(-32),
            1.0 - 2f64.powi(-31),
            -0.75,
            -(1.0 - 2f64.powi(-40)),
        ];
        // Significands whose 22 dropped bits are exactly a tie, one below and one above,
        // at exponents across the whole range; and pseudo-random bit patterns.
        for e in [-1100, -1060, -40, -33, -31, -8, -1, 0, 1, 29, 30, 31, 40] {
            for low in [(1u64 << 21) - 1, 1 << 21, (1 << 21) + 1, (1 << 22) - 1] {
                for high in [0u64, 1, 0x5_5555_5555, (1 << 30) - 1] {
                    let m = (1u64 << 52) | (high << 22) | low;
                    let v = m as f64 * 2f64.powi(e - 52);
                    cases.push(v);
                    cases.push(-v);
                }
            }
        }
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            cases.push(f64::from_bits(x));
            // And ordinary multipliers (s_x · s_w / s_y lies near 2^-10 .. 1).
            cases.push(f64::from_bits((x >> 12) | (1013u64 << 52)));
        }
        for v in cases {
            assert_eq!(
                quantize_multiplier(v),
                quantize_multiplier_in_f64(v),
                "{v:e} ({:#x})",
                v.to_bits()
            );
        }
    }

    #[test]
    fn mantissa_rounding_up_to_one_renormalises() {
        // 1 - 2^-40: frexp gives q just under 1; q · 2^31 rounds to 2^31 → halve, shift + 1.
        let m = 1.0 - 2f64.powi(-40);
        assert_eq!(quantize_multiplier(m), (1 << 30, 1));
    }

    #[test]
    fn srdhm_rounds_and_saturates() {
        assert_eq!(
            saturating_rounding_doubling_high_mul(i32::MIN, i32::MIN),
            i32::MAX
        );
        // 2^30 · 2^30 · 2 / 2^32 = 2^29.
        assert_eq!(
            saturating_rounding_doubling_high_mul(1 << 30, 1 << 30),
            1 << 29
        );
        // 3 · 2^30 · 2 / 2^32 = 1.5 → 2 (nudge + truncation).
        assert_eq!(saturating_rounding_doubling_high_mul(3, 1 << 30), 2);
        // -3 · 2^30: p = -3·2^30, (p + 1 - 2^30) / 2^31 = (-4·2^30 + 1)/2^31 → -1.99.. → -1.
        assert_eq!(saturating_rounding_doubling_high_mul(-3, 1 << 30), -1);
        assert_eq!(saturating_rounding_doubling_high_mul(1, 1 << 30), 1);
        assert_eq!(saturating_rounding_doubling_high_mul(-1, 1 << 30), 0);
    }

    #[test]
    fn rdbpot_ties_away_from_zero() {
        assert_eq!(rounding_divide_by_pot(5, 1), 3); // 2.5 → 3
        assert_eq!(rounding_divide_by_pot(-5, 1), -3); // -2.5 → -3
        assert_eq!(rounding_divide_by_pot(7, 2), 2); // 1.75 → 2
        assert_eq!(rounding_divide_by_pot(-7, 2), -2);
        assert_eq!(rounding_divide_by_pot(6, 2), 2); // 1.5 → 2
        assert_eq!(rounding_divide_by_pot(-6, 2), -2); // -1.5 → -2
        assert_eq!(rounding_divide_by_pot(5, 2), 1); // 1.25 → 1
        assert_eq!(rounding_divide_by_pot(123, 0), 123);
        assert_eq!(rounding_divide_by_pot(i32::MAX, 31), 1);
    }

    #[test]
    fn mbqm_applies_real_multiplier() {
        let (m, s) = quantize_multiplier(0.1);
        let double = multiply_by_quantized_multiplier_double_rounding;
        // 1000 · 0.1 = 100.
        assert_eq!(double(1000, m, s), 100);
        assert_eq!(multiply_by_quantized_multiplier(1000, m, s), 100);
        // 15 · 0.1 = 1.5 (just below: the mantissa rounds 0.8 down) → double rounding 2,
        // single rounding 1; -15 · 0.1 → -2 and -1.
        assert_eq!(double(15, m, s), 2);
        assert_eq!(double(-15, m, s), -2);
        assert_eq!(multiply_by_quantized_multiplier(15, m, s), 1);
        assert_eq!(multiply_by_quantized_multiplier(-15, m, s), -1);
        let (m, s) = quantize_multiplier(3.0);
        assert_eq!(double(7, m, s), 21);
        assert_eq!(multiply_by_quantized_multiplier(7, m, s), 21);
    }

    #[test]
    fn single_and_double_rounding_differ_on_a_near_tie() {
        // 1933 · 1457483484 · 2^-37 = 20.4987: single rounding gives 20. Double rounding
        // first rounds 1933 · 1457483484 · 2^-31 = 1311.97 to 1312, then 1312 / 64 = 20.5
        // rounds away to 21. (A real case from the official per-tensor int8 fixture.)
        assert_eq!(
            multiply_by_quantized_multiplier(1933, 1_457_483_484, -6),
            20
        );
        assert_eq!(
            multiply_by_quantized_multiplier_double_rounding(1933, 1_457_483_484, -6),
            21
        );
        // Negative values round half up (toward +inf) in the single form: -1.5 → -1.
        let (m, s) = quantize_multiplier(0.5);
        assert_eq!(multiply_by_quantized_multiplier(-3, m, s), -1);
        assert_eq!(multiply_by_quantized_multiplier(3, m, s), 2);
    }

    /// The 64-bit single-rounding formula, as TFLite writes it.
    fn mbqm_reference(x: i32, multiplier: i32, shift: i32) -> i32 {
        let total_shift = (31 - shift).clamp(1, 62);
        let round = 1i64 << (total_shift - 1);
        ((x as i64 * multiplier as i64 + round) >> total_shift)
            .clamp(i32::MIN as i64, i32::MAX as i64) as i32
    }

    #[test]
    fn fast_mbqm_equals_the_64_bit_formula() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let xs = [
            i32::MIN,
            i32::MIN + 1,
            -1,
            0,
            1,
            i32::MAX,
            1 << 30,
            -(1 << 30),
        ];
        // Negative multipliers too (TFLite never makes them; the fast path takes them).
        let ms = [
            0,
            1,
            1 << 30,
            i32::MAX,
            i32::MAX - 1,
            1_457_483_484,
            -1,
            i32::MIN + 2,
            i32::MIN + 1,
            i32::MIN,
            -(1 << 30),
        ];
        for shift in -40..=31 {
            for &x in &xs {
                for &m in &ms {
                    assert_eq!(
                        multiply_by_quantized_multiplier(x, m, shift),
                        mbqm_reference(x, m, shift),
                        "{x} {m} {shift}"
                    );
                }
            }
            for _ in 0..20_000 {
                let r = next();
                let x = r as i32 >> (r >> 59);
                let m = (r >> 32) as i32;
                let m = if r & 0x200 == 0 { m & i32::MAX } else { m };
                // Ties: values whose dropped bits are exactly one half.
                let x = if r & 0x100 == 0 { x } else { x & !0xff | 0x80 };
                assert_eq!(
                    multiply_by_quantized_multiplier(x, m, shift),
                    mbqm_reference(x, m, shift),
                    "{x} {m} {shift}"
                );
            }
        }
    }

    #[test]
    fn fast_rounding_to_i32_equals_roundf_then_cast() {
        let check = |y: f32| {
            assert_eq!(
                round_half_away_to_i32(y),
                round_half_away_f32(y) as i32,
                "{y:e}"
            );
        };
        for y in [
            0.5f32,
            -0.5,
            1.5,
            -1.5,
            2.5,
            0.49999997,
            -0.49999997,
            8388607.5,
            8388608.5,
        ] {
            check(y);
        }
        for y in [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            2147483648.0,
            -2147483648.0,
            3e9,
            -3e9,
        ] {
            check(y);
        }
        // Every 97th bit pattern: all exponents, both signs, NaNs included.
        let mut bits = 0u32;
        while let Some(b) = bits.checked_add(97) {
            check(f32::from_bits(bits));
            bits = b;
        }
        // Near-ties: k + 0.5 and its neighbours.
        for k in -300i32..300 {
            let t = k as f32 + 0.5;
            for y in [
                t,
                f32::from_bits(t.to_bits() + 1),
                f32::from_bits(t.to_bits() - 1),
            ] {
                check(y);
            }
        }
    }

    #[test]
    fn large_multipliers_clamp_the_shift() {
        assert_eq!(quantize_multiplier(2f64.powi(40)), (i32::MAX, 30));
    }

    #[test]
    fn round_half_away() {
        assert_eq!(round_half_away_f32(2.5), 3.0);
        assert_eq!(round_half_away_f32(-2.5), -3.0);
        assert_eq!(round_half_away_f32(0.49999997), 0.0);
        assert_eq!(round_half_away_f64(-0.5), -1.0);
    }
}
