//! Element-wise ADD, SUB and MUL of two tensors with NumPy broadcasting, float32, int8 and
//! int16 (16x8 models), as TFLite's reference kernels compute them. In the MLPs this crate serves they come from
//! Keras layers the converter does not fold into a FULLY_CONNECTED: `Normalization` and
//! `Rescaling` on the input (a tensor and a constant of the same shape, or a scalar), and
//! `Add`, `Subtract`, `Multiply` of two activations (residual and gated layers).

use super::{requantize_twice, FloatActivation};
use crate::micro::fixed_point::multiply_by_quantized_multiplier_double_rounding as mbqm;

/// Which element-wise operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinaryOp {
    /// `a + b`.
    Add,
    /// `a − b`.
    Sub,
    /// `a · b`.
    Mul,
    /// `a / b` (float32 only).
    Div,
    /// `(a − b)²`: int8 only (float32 has its own kernel, [`squared_difference_f32`]).
    SquaredDifference,
}

/// The most dimensions a broadcast spans (the interpreter's rank limit).
pub const BROADCAST_RANK: usize = 6;

/// How the elements of two operands meet in their output, NumPy's rule: shapes right-aligned,
/// each operand's size 1 (repeated) or the output's in every dimension. A view of the three
/// shapes (no stride tables: the loader's and the kernel's frames stay small); the usual
/// cases (equal shapes, a scalar or single element) take a direct path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Broadcast<'s> {
    a: &'s [u32],
    b: &'s [u32],
    out: &'s [u32],
}

/// Size of dimension `d` (counted from the last, 0-based) of `shape`; 1 past its rank.
#[inline(always)]
fn from_last(shape: &[u32], d: usize) -> u32 {
    if d < shape.len() {
        shape[shape.len() - 1 - d]
    } else {
        1
    }
}

/// The row-major index, in an operand of `shape` broadcast onto `out` (NumPy's rule, as
/// [`Broadcast`] checks it), of the element that meets output element `o`.
#[inline(always)]
pub(crate) fn broadcast_index(shape: &[u32], out: &[u32], o: usize) -> usize {
    let (mut rest, mut index, mut stride) = (o, 0, 1);
    for d in 0..out.len() {
        let size = from_last(out, d).max(1) as usize;
        let k = rest % size;
        rest /= size;
        let x = from_last(shape, d) as usize;
        if x != 1 {
            index += k * stride;
            stride *= x;
        }
    }
    index
}

/// How an operand's elements meet the output's: one each (the output's shape), all the
/// same one (a single element), or by [`broadcast_index`]. Found once per call, so the
/// per-element index costs no shape comparison.
#[cfg(feature = "elementwise")]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reach {
    Full,
    One,
    General,
}

#[cfg(feature = "elementwise")]
impl Reach {
    /// The reach of an operand of `shape` onto `out`.
    pub(crate) fn of(shape: &[u32], out: &[u32]) -> Reach {
        if shape == out {
            Reach::Full
        } else if shape.iter().all(|&d| d == 1) {
            Reach::One
        } else {
            Reach::General
        }
    }

    /// The operand's element at output element `o`.
    #[inline(always)]
    pub(crate) fn index(self, shape: &[u32], out: &[u32], o: usize) -> usize {
        match self {
            Reach::Full => o,
            Reach::One => 0,
            Reach::General => broadcast_index(shape, out, o),
        }
    }
}

impl<'s> Broadcast<'s> {
    /// The broadcast of shapes `a` and `b` onto `out`, or `None` where they do not broadcast
    /// to exactly `out` or a shape has more than [`BROADCAST_RANK`] dimensions.
    pub fn new(a: &'s [u32], b: &'s [u32], out: &'s [u32]) -> Option<Broadcast<'s>> {
        if a.len() > out.len() || b.len() > out.len() || out.len() > BROADCAST_RANK {
            return None;
        }
        for d in 0..out.len() {
            let (n, x, y) = (from_last(out, d), from_last(a, d), from_last(b, d));
            if !(x == n || x == 1) || !(y == n || y == 1) || n != x.max(y) {
                return None;
            }
        }
        Some(Broadcast { a, b, out })
    }

    /// The operands' reaches ([`Reach`]) and, through them, the indices of the elements
    /// that meet at output element `o`: a smaller form of [`for_each`](Self::for_each), for
    /// kernels where size matters more.
    #[cfg(feature = "elementwise")]
    pub(crate) fn reaches(&self) -> (Reach, Reach) {
        (Reach::of(self.a, self.out), Reach::of(self.b, self.out))
    }

    /// See [`reaches`](Self::reaches).
    #[cfg(feature = "elementwise")]
    #[inline(always)]
    pub(crate) fn indices(&self, (ra, rb): (Reach, Reach), o: usize) -> (usize, usize) {
        (ra.index(self.a, self.out, o), rb.index(self.b, self.out, o))
    }

    /// Calls `f(o, ia, ib)` for the first `n` output elements in order, with the indices of
    /// the operands' elements that meet there.
    #[inline(always)]
    fn for_each(&self, n: usize, mut f: impl FnMut(usize, usize, usize)) {
        let single = |s: &[u32]| s.iter().all(|&d| d == 1);
        let full = |s: &[u32]| s.len() == self.out.len() && s == self.out;
        match (full(self.a), full(self.b)) {
            (true, true) => (0..n).for_each(|o| f(o, o, o)),
            (true, false) if single(self.b) => (0..n).for_each(|o| f(o, o, 0)),
            (false, true) if single(self.a) => (0..n).for_each(|o| f(o, 0, o)),
            _ => {
                for o in 0..n {
                    f(
                        o,
                        broadcast_index(self.a, self.out, o),
                        broadcast_index(self.b, self.out, o),
                    );
                }
            }
        }
    }
}

/// float32 `out = act(a op b)`, TFLite's `ActivationFunctionWithMinMax` around the
/// operation. `a` and `b` are little-endian f32 bytes (in the arena or, for a constant, in
/// place in the model: no alignment needed). Elements past the shorter operand read as 0;
/// the loader guarantees the shapes agree with `broadcast`.
pub fn binary_f32(
    op: BinaryOp,
    activation: FloatActivation,
    a: &[u8],
    b: &[u8],
    out: &mut [f32],
    broadcast: &Broadcast<'_>,
) {
    let read = |x: &[u8], i: usize| {
        x.get(4 * i..4 * i + 4)
            .map_or(0.0, |v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
    };
    let n = out.len();
    broadcast.for_each(n, |o, ia, ib| {
        let (x, y) = (read(a, ia), read(b, ib));
        let v = match op {
            BinaryOp::Add => x + y,
            BinaryOp::Sub => x - y,
            BinaryOp::Mul => x * y,
            BinaryOp::Div => x / y,
            BinaryOp::SquaredDifference => (x - y) * (x - y),
        };
        if let Some(slot) = out.get_mut(o) {
            *slot = activation.apply_bounded(v);
        }
    });
}

/// float32 PRELU: `x ≥ 0 ? x : x · alpha`, alpha broadcast onto the input (TFLite's
/// `ApplyPrelu`; −0 stays −0). `x` and `alpha` are little-endian f32 bytes, as in
/// [`binary_f32`].
pub fn prelu_f32(x: &[u8], alpha: &[u8], out: &mut [f32], broadcast: &Broadcast<'_>) {
    let read = |v: &[u8], i: usize| {
        v.get(4 * i..4 * i + 4)
            .map_or(0.0, |v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
    };
    let n = out.len();
    broadcast.for_each(n, |o, ix, ia| {
        let v = read(x, ix);
        if let Some(slot) = out.get_mut(o) {
            *slot = if v >= 0.0 { v } else { v * read(alpha, ia) };
        }
    });
}

/// MAXIMUM (`max`) or MINIMUM of two broadcast operands, as TFLite's `el1 > el2 ? el1 : el2`
/// (`el1 < el2 ? el1 : el2`): float32 (`WIDTH` 4, a NaN in `b` passes, one in `a` does not) or
/// int8 or int16 on the raw values (`WIDTH` 1 or 2, little-endian; TFLite compares them as
/// stored, its converter giving the operands and the output one quantization). `out` is the
/// output's bytes.
#[inline(never)]
pub fn min_max<const WIDTH: usize>(
    a: &[u8],
    b: &[u8],
    out: &mut [u8],
    max: bool,
    broadcast: &Broadcast<'_>,
) {
    let n = out.len() / WIDTH;
    broadcast.for_each(n, |o, ia, ib| {
        let (Some(x), Some(y), Some(slot)) = (
            a.get(WIDTH * ia..WIDTH * ia + WIDTH),
            b.get(WIDTH * ib..WIDTH * ib + WIDTH),
            out.get_mut(WIDTH * o..WIDTH * o + WIDTH),
        ) else {
            return;
        };
        let first = if WIDTH == 4 {
            let (x, y) = (
                f32::from_le_bytes([x[0], x[1], x[2], x[3]]),
                f32::from_le_bytes([y[0], y[1], y[2], y[3]]),
            );
            if max {
                x > y
            } else {
                x < y
            }
        } else if WIDTH == 2 {
            let (x, y) = (
                i16::from_le_bytes([x[0], x[1]]),
                i16::from_le_bytes([y[0], y[1]]),
            );
            if max {
                x > y
            } else {
                x < y
            }
        } else {
            let (x, y) = (x[0] as i8, y[0] as i8);
            if max {
                x > y
            } else {
                x < y
            }
        };
        slot.copy_from_slice(if first { x } else { y });
    });
}

/// float32 SQUARED_DIFFERENCE of two broadcast operands, TFLite's `d = a − b; d · d`
/// (`a`, `b`, `out` little-endian f32 bytes).
#[inline(never)]
pub fn squared_difference_f32(a: &[u8], b: &[u8], out: &mut [u8], broadcast: &Broadcast<'_>) {
    let f = |s: &[u8], i: usize| {
        s.get(4 * i..4 * i + 4)
            .map(|v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
    };
    let n = out.len() / 4;
    broadcast.for_each(n, |o, ia, ib| {
        if let (Some(x), Some(y), Some(slot)) = (f(a, ia), f(b, ib), out.get_mut(4 * o..4 * o + 4))
        {
            let d = x - y;
            slot.copy_from_slice(&(d * d).to_le_bytes());
        }
    });
}

/// Parameters of an int8 PRELU, as TFLite's `Prepare` computes them: zero points, and two Q31
/// multipliers with their exponents, `s_in / s_out` (`identity`) and `s_in · s_alpha / s_out`
/// (`alpha`), each ratio in float and widened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PreluParams {
    /// Input zero point.
    pub input_zero_point: i32,
    /// Alpha's zero point.
    pub alpha_zero_point: i32,
    /// Output zero point.
    pub output_zero_point: i32,
    /// `s_in / s_out`.
    pub identity: (i32, i32),
    /// `s_in · s_alpha / s_out`.
    pub alpha: (i32, i32),
}

/// int8 PRELU (TFLite's `BroadcastPrelu4DSlow`): `v = x − zp_in`; `MBQM(v, identity)` where
/// `v ≥ 0`, else `MBQM(v · (a − zp_alpha), alpha)`; plus `zp_out`, saturated to int8. `MBQM`
/// rounds twice, as LiteRT's does (`tests/activations_litert.rs`). `alpha` is int8 bytes (in
/// the arena or in place in the model).
pub fn prelu_i8(
    x: &[i8],
    alpha: &[u8],
    out: &mut [i8],
    p: &PreluParams,
    broadcast: &Broadcast<'_>,
) {
    let n = out.len();
    broadcast.for_each(n, |o, ix, ia| {
        let v = x.get(ix).map_or(0, |&v| i32::from(v)) - p.input_zero_point;
        let r = if v >= 0 {
            requantize_twice(v, p.identity.0, p.identity.1)
        } else {
            let a = alpha.get(ia).map_or(0, |&a| i32::from(a as i8)) - p.alpha_zero_point;
            requantize_twice(v * a, p.alpha.0, p.alpha.1)
        };
        if let Some(slot) = out.get_mut(o) {
            *slot = p.output_zero_point.saturating_add(r).clamp(-128, 127) as i8;
        }
    });
}

/// Parameters of an int8 or int16 ADD, SUB or MUL, computed once at load as TFLite's
/// `Prepare` does (its general rescaling; int16 zero points are 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QuantBinaryParams {
    /// Which operator.
    pub op: BinaryOp,
    /// `−zp_a`.
    pub a_offset: i16,
    /// `−zp_b`.
    pub b_offset: i16,
    /// `zp_out`.
    pub output_offset: i16,
    /// Lower clamp (fused activation folded in), inside the element type's range.
    pub min: i16,
    /// Upper clamp.
    pub max: i16,
    /// ADD and SUB: the exponents of `a`'s and `b`'s multipliers; MUL: unused.
    pub a_shift: i8,
    /// See `a_shift`.
    pub b_shift: i8,
    /// The output multiplier's exponent.
    pub output_shift: i8,
    /// ADD and SUB: `s_a / (2·max(s_a, s_b))` as a Q31 multiplier; MUL: unused.
    pub a_multiplier: i32,
    /// ADD and SUB: `s_b / (2·max(s_a, s_b))`; MUL: unused.
    pub b_multiplier: i32,
    /// ADD and SUB: `2·max(s_a, s_b) / (2^L·s_out)` (`L` the type's left shift, 20 or 15);
    /// MUL: `s_a·s_b / s_out`.
    pub output_multiplier: i32,
}

impl QuantBinaryParams {
    /// Offsets, shifts and multipliers of 0 and the int8 range as the clamp: to be filled in
    /// from the tensors' quantization.
    pub const fn unset(op: BinaryOp) -> QuantBinaryParams {
        QuantBinaryParams {
            op,
            a_offset: 0,
            b_offset: 0,
            output_offset: 0,
            min: -128,
            max: 127,
            a_shift: 0,
            b_shift: 0,
            output_shift: 0,
            a_multiplier: 0,
            b_multiplier: 0,
            output_multiplier: 0,
        }
    }
}

/// ADD and SUB scale both inputs up by 2^20 before rescaling them to a common scale (int8).
pub const INT8_ADD_LEFT_SHIFT: i32 = 20;
/// SQUARED_DIFFERENCE scales its int8 inputs up by 2^7 only: the square of their difference
/// must fit 32 bits.
pub const SQUARED_DIFFERENCE_LEFT_SHIFT: i32 = 7;
/// The same for int16 (TFLite's general int16 path): `65535 · 2^15 < 2^31`.
pub const INT16_ADD_LEFT_SHIFT: i32 = 15;

/// int8 `out = clamp(…)` of TFLite's reference integer ADD, SUB, MUL, DIV and
/// SQUARED_DIFFERENCE, element by element with `broadcast`:
/// - ADD/SUB: `v_x = MBQM((q_x − zp_x)·2^20, M_x, shift_x)` for each input, then
///   `zp_out + MBQM(v_a ± v_b, M_out, shift_out)`;
/// - SQUARED_DIFFERENCE: the same `v_x` with 2^7 for 2^20, then `zp_out + MBQM((v_a − v_b)²,
///   M_out, shift_out)`;
/// - MUL: `zp_out + MBQM((q_a − zp_a)·(q_b − zp_b), M_out, shift_out)`.
///
/// `MBQM` here is the double-rounding form (`RDBPOT(SRDHM(x, M), −shift)`): LiteRT's
/// element-wise kernels round that way, where its FULLY_CONNECTED rounds once (measured:
/// of every int8 pair of 300 random scale sets, the pairs where the two forms differ all
/// come out as the double-rounding form, for ADD, SUB and MUL alike). Shifts are at most 30
/// (`QuantizeMultiplier` saturates there); a positive one scales `x` with a wrapping
/// multiply, as TFLite's `x * (1 << shift)` does on two's-complement hardware.
///
/// Elements past the shorter operand read as the zero point.
pub fn binary_i8(
    a: &[i8],
    b: &[i8],
    out: &mut [i8],
    p: &QuantBinaryParams,
    broadcast: &Broadcast<'_>,
) {
    let (a, b) = (bytemuck::cast_slice(a), bytemuck::cast_slice(b));
    binary_quantized(a, b, out, p, broadcast, INT8_ADD_LEFT_SHIFT);
}

/// int16 ADD, SUB and MUL (16x8 models): [`binary_i8`]'s arithmetic on int16 values with
/// zero points 0, ADD and SUB shifting by 2^15 instead of 2^20 — TFLite's general int16 path,
/// which it takes when the operator's `pot_scale_int16` is false (what the converter writes)
/// or a scale is not a power of two. `a` and `b` are little-endian int16 bytes (in the arena
/// or, for a constant, in place in the model: no alignment needed).
#[cfg(feature = "int16")]
pub fn binary_i16(
    a: &[u8],
    b: &[u8],
    out: &mut [i16],
    p: &QuantBinaryParams,
    broadcast: &Broadcast<'_>,
) {
    binary_quantized(a, b, out, p, broadcast, INT16_ADD_LEFT_SHIFT);
}

/// int16 ADD and SUB on TFLite's power-of-two path (`pot_scale_int16` true and every scale a
/// power of two, zero points 0): no multipliers, one input taken as it is and the other
/// divided by `2^shift` with rounding (half away from zero, gemmlowp's `RoundingDivideByPOT`),
/// then a saturating int16 sum or difference and the clamp. `p.a_shift` and `p.b_shift` are
/// `log2(s_x) − log2(s_out)`: both ≤ 0, one of them 0, the other ≥ −15 (the loader checks).
/// `a` and `b` are little-endian int16 bytes, as in [`binary_i16`].
#[cfg(feature = "int16")]
pub fn binary_i16_pot(
    a: &[u8],
    b: &[u8],
    out: &mut [i16],
    p: &QuantBinaryParams,
    broadcast: &Broadcast<'_>,
) {
    use crate::micro::fixed_point::rounding_divide_by_pot;
    let n = out.len();
    let (sa, sb) = (-i32::from(p.a_shift), -i32::from(p.b_shift));
    broadcast.for_each(n, |o, ia, ib| {
        let x = rounding_divide_by_pot(i16::at(a, ia).unwrap_or(0), sa);
        let y = rounding_divide_by_pot(i16::at(b, ib).unwrap_or(0), sb);
        let v = match p.op {
            BinaryOp::Sub => x - y,
            _ => x + y,
        };
        if let Some(slot) = out.get_mut(o) {
            let v = v.clamp(i32::from(i16::MIN), i32::from(i16::MAX));
            *slot = v.clamp(i32::from(p.min), i32::from(p.max)) as i16;
        }
    });
}

/// An int8 or int16 element (the two integer types the element-wise kernels take).
trait Lane: Copy {
    /// Element `i` of little-endian `bytes`, or `None` past their end.
    fn at(bytes: &[u8], i: usize) -> Option<i32>;
    /// `v`, which the caller has clamped into the type's range.
    fn from_clamped(v: i32) -> Self;
}

impl Lane for i8 {
    #[inline(always)]
    fn at(bytes: &[u8], i: usize) -> Option<i32> {
        bytes.get(i).map(|&v| i32::from(v as i8))
    }
    #[inline(always)]
    fn from_clamped(v: i32) -> Self {
        v as i8
    }
}

impl Lane for i16 {
    #[inline(always)]
    fn at(bytes: &[u8], i: usize) -> Option<i32> {
        bytes
            .get(2 * i..2 * i + 2)
            .map(|v| i32::from(i16::from_le_bytes([v[0], v[1]])))
    }
    #[inline(always)]
    fn from_clamped(v: i32) -> Self {
        v as i16
    }
}

/// The shared loop of [`binary_i8`] and [`binary_i16`]; `left_shift` is the type's.
#[inline(always)]
fn binary_quantized<T: Lane>(
    a: &[u8],
    b: &[u8],
    out: &mut [T],
    p: &QuantBinaryParams,
    broadcast: &Broadcast<'_>,
    left_shift: i32,
) {
    let n = out.len();
    let (za, zb) = (i32::from(p.a_offset), i32::from(p.b_offset));
    let (oa, ob, oo) = (
        i32::from(p.a_shift),
        i32::from(p.b_shift),
        i32::from(p.output_shift),
    );
    broadcast.for_each(n, |o, ia, ib| {
        let x = T::at(a, ia).map_or(0, |v| v + za);
        let y = T::at(b, ib).map_or(0, |v| v + zb);
        let scaled = match p.op {
            BinaryOp::Mul => mbqm(x * y, p.output_multiplier, oo),
            BinaryOp::Div => quotient(x, y, p.output_multiplier, oo),
            // TFLite's int8 SquaredDifference: ADD's rescaling to a common scale with a left
            // shift of 7, then the square (at most (2^7 · 255)² < 2^31), then the output
            // multiplier.
            BinaryOp::SquaredDifference => {
                let x = mbqm(x << SQUARED_DIFFERENCE_LEFT_SHIFT, p.a_multiplier, oa);
                let y = mbqm(y << SQUARED_DIFFERENCE_LEFT_SHIFT, p.b_multiplier, ob);
                let d = x.wrapping_sub(y);
                mbqm(d.wrapping_mul(d), p.output_multiplier, oo)
            }
            op => {
                let x = mbqm(x << left_shift, p.a_multiplier, oa);
                let y = mbqm(y << left_shift, p.b_multiplier, ob);
                let raw = if op == BinaryOp::Add {
                    x.wrapping_add(y)
                } else {
                    x.wrapping_sub(y)
                };
                mbqm(raw, p.output_multiplier, oo)
            }
        };
        let v = i32::from(p.output_offset).saturating_add(scaled);
        if let Some(slot) = out.get_mut(o) {
            *slot = T::from_clamped(v.clamp(i32::from(p.min), i32::from(p.max)));
        }
    });
}

/// TFLite's quantized DIV of two offset inputs (`DivElementwise`): the divisor's sign moved to
/// the dividend, the reciprocal of the divisor in Q0.31 (`GetReciprocal(y, 31, …)`), the
/// dividend scaled up by its headroom and multiplied by it, then the output multiplier and
/// the total shift (`output_shift − reciprocal shift − headroom`), as gemmlowp's double
/// rounding computes them. A shift past 31 bits (a quotient far below one output step) is
/// undefined in C; it is computed as x86 does it (shift counts masked), which is what LiteRT
/// runs. A zero divisor gives 0 (the interpreter refuses one before the kernel runs, as
/// TFLite's `Eval` does).
fn quotient(x: i32, y: i32, output_multiplier: i32, output_shift: i32) -> i32 {
    use crate::micro::fixed_point::{
        count_leading_sign_bits, reciprocal, saturating_rounding_doubling_high_mul as srdhm,
    };
    if y == 0 {
        return 0;
    }
    let (x, y) = if y < 0 {
        (x.wrapping_neg(), y.wrapping_neg())
    } else {
        (x, y)
    };
    let (inverse, recip_shift) = reciprocal(y, 31);
    let headroom = count_leading_sign_bits(x);
    let unscaled = srdhm(x.wrapping_shl(headroom as u32), inverse);
    // MultiplyByQuantizedMultiplierSmallerThanOneExp: RoundingDivideByPOT(SRDHM(·), −shift),
    // with x86's masked shift counts (64-bit for the mask, 32-bit for the shift).
    let exponent = (recip_shift + headroom - output_shift) as u32;
    let v = srdhm(unscaled, output_multiplier);
    let mask = 1i64.wrapping_shl(exponent).wrapping_sub(1) as i32;
    let remainder = v & mask;
    let threshold = (mask >> 1) + i32::from(v < 0);
    v.wrapping_shr(exponent) + i32::from(remainder > threshold)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every total shift, 63 (2^63 − 1 wraps, as x86 computes it) included, gives a value and
    /// no overflow (the `model` fuzzer found the 63).
    #[test]
    fn quotient_is_total_over_every_shift() {
        for shift in -80..=40 {
            for (x, y) in [(1, 1), (-255, 3), (255, -1), (0, 7), (i32::MIN, 1)] {
                let _ = quotient(x, y, 1 << 30, shift);
            }
        }
    }

    fn pairs(a: &[u32], b: &[u32], out: &[u32]) -> Vec<(usize, usize)> {
        let bc = Broadcast::new(a, b, out).unwrap();
        let n = out.iter().product::<u32>() as usize;
        let mut v = Vec::new();
        bc.for_each(n, |o, ia, ib| {
            assert_eq!(o, v.len());
            v.push((ia, ib));
        });
        v
    }

    #[test]
    fn broadcast_follows_numpy() {
        // Same shape: element for element.
        assert_eq!(pairs(&[1, 3], &[1, 3], &[1, 3]), [(0, 0), (1, 1), (2, 2)]);
        // A scalar repeats.
        assert_eq!(
            pairs(&[2, 2], &[], &[2, 2]),
            [(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        // A row repeats down the rows, a column across the columns.
        assert_eq!(
            pairs(&[2, 3], &[3], &[2, 3]),
            [(0, 0), (1, 1), (2, 2), (3, 0), (4, 1), (5, 2)]
        );
        assert_eq!(
            pairs(&[2, 1], &[1, 3], &[2, 3]),
            [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
        );
        // Against an index computed the long way for a rank-4 case.
        let (a, b, out) = ([3u32, 1, 4, 1], [2u32, 1, 5], [3u32, 2, 4, 5]);
        let got = pairs(&a, &b, &out);
        let mut k = 0;
        for i in 0..3 {
            for j in 0..2 {
                for l in 0..4 {
                    for m in 0..5 {
                        let ia = (i * 4 + l) as usize;
                        let ib = (j * 5 + m) as usize;
                        assert_eq!(got[k], (ia, ib), "at {i},{j},{l},{m}");
                        k += 1;
                        let _ = m;
                    }
                }
            }
        }
    }

    #[test]
    fn broadcast_refuses_what_numpy_refuses() {
        assert!(Broadcast::new(&[2, 3], &[2], &[2, 3]).is_none());
        // The output must be the broadcast shape, not a larger one.
        assert!(Broadcast::new(&[1, 3], &[1, 3], &[2, 3]).is_none());
        assert!(Broadcast::new(&[1, 3], &[1, 3], &[3]).is_none());
        assert!(Broadcast::new(&[1; 7], &[1], &[1; 7]).is_none());
        assert!(Broadcast::new(&[2, 3], &[1, 1, 3], &[2, 3]).is_none());
    }

    #[test]
    fn float_ops_and_clamps() {
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let (a, b) = (bytes(&[1.0, -2.0, 3.5]), bytes(&[0.5]));
        let bc = Broadcast::new(&[1, 3], &[1], &[1, 3]).unwrap();
        let mut out = [0f32; 3];
        binary_f32(BinaryOp::Add, FloatActivation::None, &a, &b, &mut out, &bc);
        assert_eq!(out, [1.5, -1.5, 4.0]);
        binary_f32(BinaryOp::Sub, FloatActivation::Relu, &a, &b, &mut out, &bc);
        assert_eq!(out, [0.5, 0.0, 3.0]);
        binary_f32(
            BinaryOp::Mul,
            FloatActivation::ReluN1To1,
            &a,
            &b,
            &mut out,
            &bc,
        );
        assert_eq!(out, [0.5, -1.0, 1.0]);
        // TFLite's NONE clamps to ±FLT_MAX, so an overflow is the largest finite value.
        let big = bytes(&[f32::MAX]);
        let bc1 = Broadcast::new(&[1], &[1], &[1]).unwrap();
        let mut one = [0f32; 1];
        binary_f32(
            BinaryOp::Add,
            FloatActivation::None,
            &big,
            &big,
            &mut one,
            &bc1,
        );
        assert_eq!(one, [f32::MAX]);
    }

    #[test]
    fn int8_add_and_mul_by_hand() {
        // s_a = s_b = s_out = 0.5, zero points 0: ADD is q_a + q_b, saturating at the bounds.
        // M_a = M_b = 0.5 (2^30, shift 0); M_out = 2·0.5 / (2^20·0.5) = 2^-19 (2^30, −18).
        let p = QuantBinaryParams {
            output_shift: -18,
            a_multiplier: 1 << 30,
            b_multiplier: 1 << 30,
            output_multiplier: 1 << 30,
            ..QuantBinaryParams::unset(BinaryOp::Add)
        };
        let bc = Broadcast::new(&[4], &[4], &[4]).unwrap();
        let mut out = [0i8; 4];
        binary_i8(&[1, -5, 100, -100], &[2, 3, 100, -100], &mut out, &p, &bc);
        assert_eq!(out, [3, -2, 127, -128]);
        let sub = QuantBinaryParams {
            op: BinaryOp::Sub,
            ..p
        };
        binary_i8(&[1, -5, 100, -100], &[2, 3, -100, 100], &mut out, &sub, &bc);
        assert_eq!(out, [-1, -8, 127, -128]);
        // MUL with s_a·s_b / s_out = 0.25 (2^30, shift −1), input zero points 1 and −2.
        let mul = QuantBinaryParams {
            op: BinaryOp::Mul,
            a_offset: -1,
            b_offset: 2,
            output_shift: -1,
            ..p
        };
        // (3 − 1)(6 + 2)/4 = 4; (−7)(−2 + 2) = 0; (9)(1 + 2)/4 = 6.75 → 7; (−11)(2)/4 = −5.5
        // → −6: the double rounding takes halves away from zero (the single rounding of the
        // FC would give −5).
        binary_i8(&[3, -6, 10, -10], &[6, -2, 1, 0], &mut out, &mul, &bc);
        assert_eq!(out, [4, 0, 7, -6]);
    }
}
