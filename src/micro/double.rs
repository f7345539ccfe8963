//! TFLite's few computations in `double`, done exactly in integer arithmetic.
//!
//! TFLite forms some quantization parameters in `double`: the multiplier ratio of three
//! scales, DEQUANTIZE's product for zero points far outside int8, and the hybrid kernels'
//! asymmetric input zero point. The Cortex-M4F's FPU is single precision, so `f64` there is
//! software floating point (about 3 KB of it for these few uses). Each function here gives
//! exactly the IEEE `double` result (round to nearest, ties to even, at every step) from the
//! operands' bits, and is checked against `f64` on the host over millions of bit patterns.

/// Sign, significand and exponent of a finite, nonzero `f32`: `|x| = m · 2^e`, `m < 2^24`.
pub(crate) fn unpack_f32(x: f32) -> (bool, u64, i32) {
    let bits = x.to_bits();
    let biased = ((bits >> 23) & 0xff) as i32;
    let fraction = u64::from(bits & 0x7f_ffff);
    let (m, e) = if biased == 0 {
        (fraction, -149)
    } else {
        (fraction | 1 << 23, biased - 150)
    };
    (bits >> 31 != 0, m, e)
}

/// The `f64` with sign `negative`, significand `m` in `[2^52, 2^53)` and value `m · 2^e`, for
/// an `e` that keeps it a normal number.
fn pack_f64(negative: bool, m: u64, e: i32) -> f64 {
    let biased = e + 52 + 1023;
    debug_assert!((1..2047).contains(&biased) && m >> 52 == 1);
    f64::from_bits(u64::from(negative) << 63 | (biased as u64) << 52 | (m & ((1 << 52) - 1)))
}

/// `m · 2^-drop` rounded to nearest, ties to even (`sticky`: nonzero bits below `m`'s).
fn round_shift(m: u64, drop: u32, sticky: bool) -> u64 {
    if drop == 0 {
        return m;
    }
    let kept = m >> drop;
    let rest = m & ((1 << drop) - 1);
    let half = 1 << (drop - 1);
    if rest > half || (rest == half && (sticky || kept & 1 == 1)) {
        kept + 1
    } else {
        kept
    }
}

/// `f64::from(x)`, exactly, from the bits: no software floating point on a board whose FPU is
/// single precision.
pub fn widen_f32(x: f32) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x.is_infinite() || x == 0.0 {
        let sign = u64::from(x.is_sign_negative()) << 63;
        let magnitude = if x == 0.0 { 0 } else { f64::INFINITY.to_bits() };
        return f64::from_bits(sign | magnitude);
    }
    let (negative, m, e) = unpack_f32(x);
    let lead = m.leading_zeros() - 11; // to [2^52, 2^53)
    pack_f64(negative, m << lead, e - lead as i32)
}

/// `f64::from(a) * f64::from(b) / f64::from(c)` as IEEE `double` computes it (the product is
/// exact, the quotient rounded once to nearest even), in integer arithmetic: the multiplier
/// ratio TFLite forms from three scales. NaN, infinities and zeros follow IEEE.
pub fn product_ratio(a: f32, b: f32, c: f32) -> f64 {
    let negative = a.is_sign_negative() ^ b.is_sign_negative() ^ c.is_sign_negative();
    let special = |bits: u64| f64::from_bits(u64::from(negative) << 63 | bits);
    let inf = f64::INFINITY.to_bits();
    if a.is_nan() || b.is_nan() || c.is_nan() {
        return f64::NAN;
    }
    let (zero, infinite) = (a == 0.0 || b == 0.0, a.is_infinite() || b.is_infinite());
    match (zero, infinite, c == 0.0, c.is_infinite()) {
        (true, true, _, _) | (true, _, true, _) | (_, true, _, true) => return f64::NAN,
        (_, true, _, _) | (_, _, true, _) => return special(inf),
        (true, _, _, _) | (_, _, _, true) => return special(0),
        _ => {}
    }
    let ((_, ma, ea), (_, mb, eb), (_, mc, ec)) = (unpack_f32(a), unpack_f32(b), unpack_f32(c));
    // Finite nonzero f32 operands keep the quotient within [2^-426, 2^405]: normal in f64.
    product_quotient(negative, ma * mb, ea + eb, mc, ec)
}

/// `f64::from(a) * f64::from(b) / c` as IEEE `double` computes it (the product exact, the
/// quotient rounded once to nearest even), for finite, nonzero `a` and `b` and a positive
/// normal `c` that keep the result normal: TFLite's int16 SOFTMAX multiplier
/// `s_in · β / (10 / 65535)`.
#[cfg(all(feature = "elementwise", feature = "int16"))]
pub fn product_over_f64(a: f32, b: f32, c: f64) -> f64 {
    let ((na, ma, ea), (nb, mb, eb)) = (unpack_f32(a), unpack_f32(b));
    let bits = c.to_bits();
    let mc = bits & ((1 << 52) - 1) | 1 << 52;
    let ec = ((bits >> 52) & 0x7ff) as i32 - 1075;
    product_quotient(na ^ nb, ma * mb, ea + eb, mc, ec)
}

/// `2^k / d` as IEEE `double` computes it from an exact power of two and an integer (one
/// rounding), for `d > 0` and a `k` that keeps it normal: TFLite's LOG_SOFTMAX reverse
/// scaling `(1 << (31 − left_shift)) / (double) multiplier`.
#[cfg(feature = "elementwise")]
pub fn pow2_over(k: i32, d: u32) -> f64 {
    product_quotient(false, 1, k, u64::from(d), 0)
}

/// `±(p · 2^ep) / (d · 2^ed)` rounded once to the nearest `double`, ties to even, for nonzero
/// `p < 2^48` and `d < 2^53` whose quotient is a normal `double`: the long division both
/// ratios above share. Inlined: a call would put its frame on the loader's deepest chain.
#[inline(always)]
fn product_quotient(negative: bool, p: u64, ep: i32, d: u64, ed: i32) -> f64 {
    // p to [2^47, 2^48), d to [2^52, 2^53): p · 2^61 / d then lies in (2^55, 2^57).
    let (lp, ld) = (p.leading_zeros() - 16, d.leading_zeros() - 11);
    let (p, d) = (p << lp, d << ld);
    let mut e = ep - lp as i32 - (ed - ld as i32) - 61;
    // Long division of p · 2^61 by d, the remainder for the sticky bit (r < d < 2^53).
    let (mut q, mut r) = (0u64, 0u64);
    for i in (0..109).rev() {
        let bit = if i >= 61 { (p >> (i - 61)) & 1 } else { 0 };
        r = (r << 1) | bit;
        q <<= 1;
        if r >= d {
            r -= d;
            q |= 1;
        }
    }
    let drop = (64 - q.leading_zeros()) - 53;
    let mut m = round_shift(q, drop, r != 0);
    e += drop as i32;
    if m == 1 << 53 {
        m >>= 1;
        e += 1;
    }
    pack_f64(negative, m, e)
}

/// `f64::from(a) * f64::from(b) * 2^k`, exactly (two 24-bit significands fit `double`'s 53),
/// for finite, nonzero `a` and `b` and a `k` that keeps the result normal (|k| ≤ 600): the
/// product TFLite forms in `double` from a float option and a scale (SOFTMAX's `β · s_in`).
pub fn scaled_product(a: f32, b: f32, k: i32) -> f64 {
    let ((na, ma, ea), (nb, mb, eb)) = (unpack_f32(a), unpack_f32(b));
    let m = ma * mb;
    let lead = m.leading_zeros() - 11; // to [2^52, 2^53)
    pack_f64(na ^ nb, m << lead, ea + eb + k - lead as i32)
}

/// `(f64::from(scale) * f64::from(d)) as f32`, as TFLite's DEQUANTIZE computes it (the
/// product rounded to `double`, then to `float`), in integer arithmetic, for `|d| > 2^24`
/// (below, one `f32` multiply gives the same result, see `quant::dequantize_i8`).
pub fn widened_product_f32(scale: f32, d: i32) -> f32 {
    if scale == 0.0 || !scale.is_finite() || d.unsigned_abs() <= 1 << 24 {
        // Zeros, infinities, NaN and small d: the f32 product is the same value.
        return scale * d as f32;
    }
    let (negative, ms, es) = unpack_f32(scale);
    let negative = negative ^ (d < 0);
    // |value| = p · 2^e exactly; p ≥ 2^24 (d > 2^24, ms ≥ 1), p < 2^55.
    let p = ms * u64::from(d.unsigned_abs());
    let mut e = es;
    // Rounded to double's 53 bits...
    let bits = 64 - p.leading_zeros();
    let (mut m, drop) = if bits > 53 {
        (round_shift(p, bits - 53, false), bits - 53)
    } else {
        (p, 0)
    };
    e += drop as i32;
    // ... then to float's 24 (|value| ≥ 2^-125: never subnormal).
    let bits = 64 - m.leading_zeros();
    m = round_shift(m, bits - 24, false);
    e += (bits - 24) as i32;
    if m == 1 << 24 {
        m >>= 1;
        e += 1;
    }
    let biased = e + 23 + 127;
    let sign = u32::from(negative) << 31;
    if biased >= 255 {
        return f32::from_bits(sign | f32::INFINITY.to_bits());
    }
    f32::from_bits(sign | (biased as u32) << 23 | (m as u32 & 0x7f_ffff))
}

/// A finite `double` taken apart: `(−1)^negative · m · 2^e`, `m` in `[2^52, 2^53)`, or 0.
#[derive(Clone, Copy, Debug)]
struct Soft {
    negative: bool,
    m: u64,
    e: i32,
}

impl Soft {
    const ZERO: Soft = Soft {
        negative: false,
        m: 0,
        e: 0,
    };

    /// A finite `f32`, exactly.
    fn from_f32(x: f32) -> Soft {
        if x == 0.0 {
            return Soft::ZERO;
        }
        let (negative, m, e) = unpack_f32(x);
        let lead = m.leading_zeros() - 11;
        Soft {
            negative,
            m: m << lead,
            e: e - lead as i32,
        }
    }

    /// A small integer, exactly.
    fn int(k: i32) -> Soft {
        if k == 0 {
            return Soft::ZERO;
        }
        let m = u64::from(k.unsigned_abs());
        let lead = m.leading_zeros() - 11;
        Soft {
            negative: k < 0,
            m: m << lead,
            e: -(lead as i32),
        }
    }

    fn neg(self) -> Soft {
        Soft {
            negative: !self.negative,
            ..self
        }
    }

    /// `w · 2^e` (plus a nonzero amount below `w`'s last bit when `sticky`), rounded to 53
    /// bits, to nearest even.
    fn round(negative: bool, w: u64, e: i32, sticky: bool) -> Soft {
        if w == 0 {
            return Soft::ZERO;
        }
        let bits = 64 - w.leading_zeros();
        if bits <= 53 {
            // Exact (no bits were lost where this happens: see `add`).
            let up = 53 - bits;
            return Soft {
                negative,
                m: w << up,
                e: e - up as i32,
            };
        }
        let drop = bits - 53;
        let mut m = round_shift(w, drop, sticky);
        let mut e = e + drop as i32;
        if m == 1 << 53 {
            m >>= 1;
            e += 1;
        }
        Soft { negative, m, e }
    }

    /// `x + y`, rounded once.
    fn add(x: Soft, y: Soft) -> Soft {
        if x.m == 0 {
            return y;
        }
        if y.m == 0 {
            return x;
        }
        let (x, y) = if x.e >= y.e { (x, y) } else { (y, x) };
        // GUARD bits below x's significand (63 bits in all), y's shifted down into them; what
        // falls below them only sets the sticky flag.
        const GUARD: u32 = 10;
        let d = (x.e - y.e) as u32;
        let xw = x.m << GUARD;
        let yw = y.m << GUARD;
        let (yw, sticky) = if d < 64 {
            (yw >> d, d > GUARD && yw & ((1u64 << d) - 1) != 0)
        } else {
            (0, true)
        };
        let e = x.e - GUARD as i32;
        if x.negative == y.negative {
            // Both below 2^63: the sum fits.
            return Soft::round(x.negative, xw + yw, e, sticky);
        }
        // Opposite signs. With lost bits (d > GUARD) x is far larger than y: the exact
        // difference lies strictly between xw − yw − 1 and xw − yw, and keeps at least 61
        // bits, so the rounding to 53 sees it whole through the sticky flag. Without
        // (d ≤ GUARD), it is exact, and a cancellation down to 53 bits or fewer is exact too.
        if xw > yw {
            let w = if sticky { xw - yw - 1 } else { xw - yw };
            Soft::round(x.negative, w, e, sticky)
        } else if yw > xw {
            Soft::round(y.negative, yw - xw, e, false)
        } else {
            Soft::ZERO
        }
    }

    /// `x / y` (`y` nonzero), rounded once.
    fn div(x: Soft, y: Soft) -> Soft {
        if x.m == 0 {
            return Soft::ZERO;
        }
        // floor(x.m · 2^55 / y.m) in [2^54, 2^56), the remainder for the sticky bit.
        let (mut q, mut r) = (0u64, 0u64);
        for i in (0..108).rev() {
            let bit = if i >= 55 { (x.m >> (i - 55)) & 1 } else { 0 };
            r = (r << 1) | bit;
            q <<= 1;
            if r >= y.m {
                r -= y.m;
                q |= 1;
            }
        }
        Soft::round(x.negative != y.negative, q, x.e - y.e - 55, r != 0)
    }

    /// `x < y`.
    fn lt(x: Soft, y: Soft) -> bool {
        let sign = |v: Soft| {
            if v.m == 0 {
                0
            } else if v.negative {
                -1
            } else {
                1
            }
        };
        let (sx, sy) = (sign(x), sign(y));
        if sx != sy {
            return sx < sy;
        }
        if sx == 0 {
            return false;
        }
        // Same sign, both nonzero: compare magnitudes (normalised, so exponent first).
        let less = (x.e, x.m) < (y.e, y.m);
        let equal = (x.e, x.m) == (y.e, y.m);
        if sx > 0 {
            less
        } else {
            !less && !equal
        }
    }

    /// C's `round` (half away from zero), for |x| < 2^31.
    fn round_half_away(self) -> i32 {
        if self.m == 0 {
            return 0;
        }
        let magnitude = if self.e >= 0 {
            (self.m << self.e) as i64
        } else if self.e <= -64 {
            0 // below 2^-11
        } else {
            let sh = (-self.e) as u32;
            let int = self.m >> sh;
            let frac = self.m & ((1u64 << sh) - 1);
            (int + u64::from(frac >= 1u64 << (sh - 1))) as i64
        };
        (if self.negative { -magnitude } else { magnitude }) as i32
    }
}

/// TFLite's asymmetric zero point of the range `[rmin, rmax]` (`rmin ≤ 0 ≤ rmax`, not both 0,
/// no NaN), as `AsymmetricQuantizeFloats` computes it in `double`: the candidate from `rmin`
/// or from `rmax` with the smaller error, clamped, rounded half away from zero.
///
/// An infinite end makes the `double` formula meet ∞/∞: with `rmax = ∞` the chosen candidate
/// is NaN, which converts to 0; with only `rmin = −∞` it is `127 − rmax/∞ = 127`.
pub fn asymmetric_zero_point(rmin: f32, rmax: f32) -> i32 {
    let (a, b) = (-rmin, rmax);
    if b.is_infinite() {
        return 0;
    }
    if a.is_infinite() {
        return 127;
    }
    let (sa, sb) = (Soft::from_f32(a), Soft::from_f32(b));
    // scale = (rmax − rmin) / 255; rmin/scale = −a/s, rmax/scale = b/s.
    let s = Soft::div(Soft::add(sb, sa), Soft::int(255));
    let (x, y) = (Soft::div(sa, s), Soft::div(sb, s));
    let zp_from_min = Soft::add(Soft::int(-128), x);
    let zp_from_max = Soft::add(Soft::int(127), y.neg());
    let err_min = Soft::add(Soft::int(128), x);
    let err_max = Soft::add(Soft::int(127), y);
    let zp = if Soft::lt(err_min, err_max) {
        zp_from_min
    } else {
        zp_from_max
    };
    if !Soft::lt(Soft::int(-128), zp) {
        -128
    } else if !Soft::lt(zp, Soft::int(127)) {
        127
    } else {
        zp.round_half_away()
    }
}

/// TFLite's check of a per-tensor quantized FULLY_CONNECTED's bias scale at load:
/// `|double(s_x) · double(s_w) − double(s_b)| / double(s_y) ≤ 0.02` (a bias step off the
/// product by at most 2 % of an output step), as IEEE `double` computes it: the product
/// exact, the difference and the quotient each rounded once. `false` for a scale that is not
/// finite, or an input, weight or output scale that is not positive (the loader refuses
/// those first).
pub fn bias_scale_within(s_x: f32, s_w: f32, s_b: f32, s_y: f32) -> bool {
    let positive = |v: f32| v.is_finite() && v > 0.0;
    if !(positive(s_x) && positive(s_w) && positive(s_y) && s_b.is_finite()) {
        return false;
    }
    let ((_, mx, ex), (_, mw, ew)) = (unpack_f32(s_x), unpack_f32(s_w));
    // Below 2^48: exact.
    let product = Soft::round(false, mx * mw, ex + ew, false);
    let diff = Soft::add(product, Soft::from_f32(s_b).neg());
    let magnitude = Soft {
        negative: false,
        ..diff
    };
    let ratio = Soft::div(magnitude, Soft::from_f32(s_y));
    // 0.02 as a double (0x3F94_7AE1_47AE_147B).
    let limit = Soft {
        negative: false,
        m: 1 << 52 | 0x4_7AE1_47AE_147B,
        e: 0x3F9 - 1075,
    };
    !Soft::lt(limit, ratio)
}

/// The `double` formula itself, as TFLite writes it: the reference the tests hold
/// [`asymmetric_zero_point`] and the kernels' fast path to.
#[cfg(test)]
pub(crate) fn asymmetric_zero_point_f64(rmin: f32, rmax: f32) -> i32 {
    let (qmin, qmax) = (-128.0f64, 127.0f64);
    let scale = (f64::from(rmax) - f64::from(rmin)) / (qmax - qmin);
    let (rmin, rmax) = (f64::from(rmin), f64::from(rmax));
    let zp_from_min = qmin - rmin / scale;
    let zp_from_max = qmax - rmax / scale;
    let err_min = qmin.abs() + (rmin / scale).abs();
    let err_max = qmax.abs() + (rmax / scale).abs();
    let zp_real = if err_min < err_max {
        zp_from_min
    } else {
        zp_from_max
    };
    if zp_real <= qmin {
        -128
    } else if zp_real >= qmax {
        127
    } else {
        zp_real.round() as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `scaled_product` is `f64` multiplication (exact for two floats) times a power of two,
    /// on random bit patterns of either sign, subnormals included.
    #[test]
    fn scaled_product_is_the_exact_double_product() {
        let mut rng = 0x5eed_0025u64;
        for _ in 0..200_000 {
            let a = f32::from_bits(xorshift(&mut rng) as u32);
            let b = f32::from_bits(xorshift(&mut rng) as u32);
            if !a.is_finite() || !b.is_finite() || a == 0.0 || b == 0.0 {
                continue;
            }
            let k = (xorshift(&mut rng) % 61) as i32 - 30;
            let want = f64::from(a) * f64::from(b) * 2f64.powi(k);
            assert_eq!(
                scaled_product(a, b, k).to_bits(),
                want.to_bits(),
                "{a:e} {b:e} {k}"
            );
        }
    }

    /// The next xorshift64 state.
    fn xorshift(rng: &mut u64) -> u64 {
        *rng ^= *rng << 13;
        *rng ^= *rng >> 7;
        *rng ^= *rng << 17;
        *rng
    }

    /// A `Soft` as the `f64` it stands for (normal or zero).
    fn soft_to_f64(v: Soft) -> f64 {
        if v.m == 0 {
            0.0
        } else {
            pack_f64(v.negative, v.m, v.e)
        }
    }

    /// Random `f32` bit patterns with the exponent spread over the whole range, subnormals,
    /// zeros, infinities and NaN included, plus values near powers of two.
    fn spread_f32(rng: &mut u64) -> f32 {
        let r = xorshift(rng);
        match r % 16 {
            0 => [
                0.0,
                -0.0,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NAN,
                f32::MIN_POSITIVE,
            ][(r >> 8) as usize % 6],
            1 => f32::from_bits((r >> 32) as u32 & 0x807f_ffff), // subnormal
            2 => f32::from_bits(((r >> 20) as u32 & 0xff80_0000) | (r as u32 & 3)), // near 2^k
            3 => f32::from_bits(((r >> 20) as u32 & 0xff80_0000) | 0x7f_fffc | (r as u32 & 3)),
            _ => f32::from_bits((r >> 16) as u32),
        }
    }

    fn same_f64(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    #[test]
    fn product_ratio_is_the_f64_expression() {
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..2_000_000 {
            let (a, b, c) = (
                spread_f32(&mut rng),
                spread_f32(&mut rng),
                spread_f32(&mut rng),
            );
            let want = f64::from(a) * f64::from(b) / f64::from(c);
            let got = product_ratio(a, b, c);
            assert!(
                same_f64(got, want),
                "{a:e} {b:e} {c:e}: {got:e} vs {want:e}"
            );
            let got1 = product_ratio(a, 1.0, c);
            assert!(same_f64(got1, f64::from(a) / f64::from(c)), "{a:e} / {c:e}");
        }
        // Typical quantization scales, ties of the quotient's rounding among them.
        for (a, b, c) in [
            (0.5f32, 0.25f32, 3.0f32),
            (1e-3, 2e-3, 0.0371),
            (3.0, 1.0, 3.0),
        ] {
            let want = f64::from(a) * f64::from(b) / f64::from(c);
            assert_eq!(product_ratio(a, b, c).to_bits(), want.to_bits());
        }
    }

    #[cfg(all(feature = "elementwise", feature = "int16"))]
    #[test]
    fn product_over_f64_is_the_f64_expression() {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let c = 10.0 / 65535.0;
        for _ in 0..1_000_000 {
            let (a, b) = (spread_f32(&mut rng), spread_f32(&mut rng));
            let (a, b) = (a.clamp(-1e30, 1e30), b.clamp(-1e30, 1e30));
            if a == 0.0 || b == 0.0 || !a.is_finite() || !b.is_finite() {
                continue;
            }
            let want = f64::from(a) * f64::from(b) / c;
            let got = product_over_f64(a, b, c);
            assert!(same_f64(got, want), "{a:e} {b:e}: {got:e} vs {want:e}");
            let d = f64::from_bits(0x3ff0_0000_0000_0000 | (rng >> 12));
            let want = f64::from(a) * f64::from(b) / d;
            assert!(
                same_f64(product_over_f64(a, b, d), want),
                "{a:e} {b:e} / {d:e}"
            );
        }
        for s in [1.0f32 / 32768.0, 1e-3, 0.0123, 3.0, 1e-6] {
            for beta in [1.0f32, 0.5, 2.7] {
                let want = f64::from(s) * f64::from(beta) / c;
                assert_eq!(product_over_f64(s, beta, c).to_bits(), want.to_bits());
            }
        }
    }

    #[cfg(feature = "elementwise")]
    #[test]
    fn pow2_over_is_the_f64_quotient() {
        let mut rng = 0x1234_5678_9abc_def1u64;
        for _ in 0..200_000 {
            let d = (xorshift(&mut rng) as u32).max(1);
            let k = (xorshift(&mut rng) % 60) as i32 - 10;
            let want = 2f64.powi(k) / f64::from(d);
            assert_eq!(pow2_over(k, d).to_bits(), want.to_bits(), "2^{k} / {d}");
        }
    }

    #[test]
    fn bias_scale_within_is_the_f64_check() {
        let reference = |x: f32, w: f32, b: f32, y: f32| {
            let d = (f64::from(x) * f64::from(w) - f64::from(b)).abs() / f64::from(y);
            d <= 0.02
        };
        let mut rng = 0x0b1a_5c4e_d00d_f00du64;
        let mut near = 0;
        for _ in 0..1_000_000 {
            let (x, w, y) = (
                spread_f32(&mut rng),
                spread_f32(&mut rng),
                spread_f32(&mut rng),
            );
            let valid = |v: f32| v.is_finite() && v > 0.0;
            // The bias scale as a converter writes it (the f32 product), or off it by a
            // fraction of an output step, or anything.
            let b = match xorshift(&mut rng) % 3 {
                0 => x * w,
                1 => {
                    (f64::from(x) * f64::from(w)
                        + f64::from(y) * ((xorshift(&mut rng) % 1000) as f64 / 25_000.0 - 0.02))
                        as f32
                }
                _ => spread_f32(&mut rng),
            };
            let want = valid(x) && valid(w) && valid(y) && b.is_finite() && reference(x, w, b, y);
            near += usize::from(want);
            assert_eq!(
                bias_scale_within(x, w, b, y),
                want,
                "{x:e} {w:e} {b:e} {y:e}"
            );
        }
        assert!(near > 10_000, "{near}");
        // Products about 1.5·10⁶ output steps (the fuzz finding's magnitude, see
        // tests/robustness_fuzz.rs), where float arithmetic's rounding exceeds 0.02 steps.
        let y = 1.831_110_6e-4_f32;
        for k in 0..10_000u32 {
            let (x, w) = (0.013_f32 + k as f32 * 1e-6, 20_590.3_f32);
            for b in [
                x * w,
                (f64::from(x) * f64::from(w) + 0.019 * f64::from(y)) as f32,
            ] {
                assert_eq!(
                    bias_scale_within(x, w, b, y),
                    reference(x, w, b, y),
                    "{x:e} {b:e}"
                );
            }
        }
    }

    #[test]
    fn widen_f32_is_from() {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..1_000_000 {
            let x = spread_f32(&mut rng);
            assert!(same_f64(widen_f32(x), f64::from(x)), "{x:e}");
        }
        for x in [
            0.0f32,
            -0.0,
            f32::MAX,
            f32::MIN_POSITIVE,
            f32::from_bits(1),
            -1.5,
        ] {
            assert_eq!(widen_f32(x).to_bits(), f64::from(x).to_bits());
        }
    }

    #[test]
    fn widened_product_f32_rounds_twice_as_tflite() {
        let mut rng = 0xdead_beef_cafe_f00du64;
        let mut ds = vec![
            i32::MIN,
            i32::MAX,
            (1 << 24) + 1,
            -(1 << 24) - 1,
            1 << 30,
            0,
            1,
            -7,
        ];
        for _ in 0..1_000_000 {
            let x = spread_f32(&mut rng);
            xorshift(&mut rng);
            let d = if rng.is_multiple_of(4) {
                ds[(rng >> 8) as usize % ds.len()]
            } else {
                (rng >> 16) as i32
            };
            let want = (f64::from(x) * f64::from(d)) as f32;
            let got = widened_product_f32(x, d);
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{x:e} × {d}: {got:e} vs {want:e}"
            );
            if ds.len() < 64 {
                ds.push(d);
            }
        }
        // A product whose double rounding differs from a single rounding to f32: the exact
        // value lies just above a tie of f32's rounding and f64's rounding lands on the tie.
        let s = f32::from_bits(0x3f80_0001); // 1 + 2^-23
        let d = (1 << 29) + 1;
        assert_eq!(
            widened_product_f32(s, d).to_bits(),
            ((f64::from(s) * f64::from(d)) as f32).to_bits()
        );
    }

    #[test]
    fn asymmetric_zero_point_is_the_f64_formula() {
        let check = |a: f32, b: f32| {
            if a >= 0.0 && b >= 0.0 && !(a == 0.0 && b == 0.0) {
                assert_eq!(
                    asymmetric_zero_point(-a, b),
                    asymmetric_zero_point_f64(-a, b),
                    "a {a:e} ({:#x}) b {b:e} ({:#x})",
                    a.to_bits(),
                    b.to_bits()
                );
            }
        };
        // Exact ties V = 255·a/(a + b) = k + 1/2 and their neighbours, at many magnitudes.
        for k in 0..255i64 {
            let (num, den) = (2 * k + 1, 509 - 2 * k); // a/b = num/den
            for scale in [1.0f32, 1e-20, 1e20, 2f32.powi(-120), 2f32.powi(100), 3.0] {
                let (a, b) = (num as f32 * scale, den as f32 * scale);
                for d in -40i32..=40 {
                    let a2 = f32::from_bits((a.to_bits() as i32 + d) as u32);
                    check(a2, b);
                    check(a, f32::from_bits((b.to_bits() as i32 + d) as u32));
                }
            }
        }
        for a in 0..=300 {
            for b in 0..=300 {
                check(a as f32, b as f32);
                check(a as f32 / 7.0, b as f32 / 7.0);
                check(a as f32 * 1e-30, b as f32 * 1e-30);
            }
        }
        let mut rng = 0x0bad_5eed_1234_5678u64;
        for _ in 0..3_000_000 {
            let (a, b) = (spread_f32(&mut rng).abs(), spread_f32(&mut rng).abs());
            if !a.is_nan() && !b.is_nan() {
                check(a, b);
            }
        }
        for (a, b) in [
            (f32::INFINITY, 1.0),
            (1.0, f32::INFINITY),
            (f32::INFINITY, f32::INFINITY),
            (0.0, f32::INFINITY),
            (f32::INFINITY, 0.0),
            (f32::MAX, f32::MAX),
            (f32::from_bits(1), f32::MAX),
            (f32::MAX, f32::from_bits(1)),
            (0.0, f32::from_bits(1)),
            (f32::from_bits(1), 0.0),
        ] {
            check(a, b);
        }
    }

    #[test]
    fn soft_add_and_div_round_as_f64() {
        let mut rng = 0x1357_9bdf_2468_ace0u64;
        for _ in 0..1_000_000 {
            let (x, y) = (spread_f32(&mut rng), spread_f32(&mut rng));
            if !x.is_finite() || !y.is_finite() {
                continue;
            }
            let (sx, sy) = (Soft::from_f32(x), Soft::from_f32(y));
            let (fx, fy) = (f64::from(x), f64::from(y));
            assert_eq!(soft_to_f64(Soft::add(sx, sy)), fx + fy, "{x:e} + {y:e}");
            assert_eq!(
                soft_to_f64(Soft::add(sx, sy.neg())),
                fx - fy,
                "{x:e} - {y:e}"
            );
            if y != 0.0 {
                let q = Soft::div(sx, sy);
                assert_eq!(soft_to_f64(q), fx / fy, "{x:e} / {y:e}");
                // And on 53-bit operands: the quotient's own sum and quotient.
                let (fq, fs) = (fx / fy, fx + fy);
                if fs != 0.0 && fs.is_finite() && fq.is_finite() && fq != 0.0 {
                    let ss = Soft::add(sx, sy);
                    assert_eq!(soft_to_f64(Soft::add(q, ss)), fq + fs, "{fq:e} + {fs:e}");
                    assert_eq!(soft_to_f64(Soft::div(q, ss)), fq / fs, "{fq:e} / {fs:e}");
                }
            }
            assert_eq!(Soft::lt(sx, sy), fx < fy, "{x:e} < {y:e}");
        }
    }

    /// `Soft::add` on full 53-bit significands at every exponent distance around its guard
    /// bits (0 to 70: exact alignment, sticky bits, cancellation of one operand by the
    /// other), both signs, against `f64`.
    #[test]
    fn soft_add_rounds_53_bit_operands_as_f64() {
        let mut rng = 0x2468_ace0_1357_9bdfu64;
        let mut next = || xorshift(&mut rng);
        let soft = |v: f64| {
            let bits = v.to_bits();
            Soft {
                negative: bits >> 63 != 0,
                m: (bits & ((1 << 52) - 1)) | 1 << 52,
                e: ((bits >> 52) & 0x7ff) as i32 - 1075,
            }
        };
        for i in 0..1_000_000u64 {
            let d = i % 71;
            let r = next();
            // Significands with runs of ones and zeros now and then (carries, exact halves).
            let m = match r % 4 {
                0 => (1 << 52) - 1,
                1 => 1 << 51 | (r >> 12) & 0xff,
                _ => r >> 12,
            };
            let x = f64::from_bits((1023 + 20) << 52 | m & ((1 << 52) - 1));
            let ym = next() >> 12;
            let y = f64::from_bits((1023 + 20 - d) << 52 | ym & ((1 << 52) - 1));
            for (a, b) in [(x, y), (x, -y), (-x, y), (y, -x)] {
                assert_eq!(
                    soft_to_f64(Soft::add(soft(a), soft(b))),
                    a + b,
                    "{a:e} + {b:e}"
                );
            }
        }
    }
}
