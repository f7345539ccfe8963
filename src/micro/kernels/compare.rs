//! Comparisons into bool tensors (LESS, LESS_EQUAL, GREATER, GREATER_EQUAL, EQUAL, NOT_EQUAL),
//! SELECT_V2 on them, ZEROS_LIKE and CAST, as TFLite's reference kernels compute them. The
//! official converter writes them for Keras activations that branch on the sign or a
//! threshold: `selu` (GREATER, SELECT_V2), `ELU(alpha ≠ 1)`, `ReLU(threshold)`,
//! `ThresholdedReLU` (GREATER, CAST), `hard_shrink`, `soft_shrink` and `sparse_plus` (LESS,
//! LESS_EQUAL, ZEROS_LIKE).
//!
//! A bool is one byte, 0 or 1 (C++'s `bool`). Every kernel walks its output once in order; the
//! operands meet it by NumPy broadcasting.

use super::binary::{Broadcast, Reach};
use crate::micro::fixed_point::{
    multiply_by_quantized_multiplier_double_rounding as mbqm, quantize_multiplier,
};
use crate::micro::ElementType;

/// Which comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompareOp {
    /// `a < b`.
    Less,
    /// `a ≤ b`.
    LessEqual,
    /// `a > b`.
    Greater,
    /// `a ≥ b`.
    GreaterEqual,
    /// `a == b`.
    Equal,
    /// `a != b`.
    NotEqual,
}

/// TFLite's int8 comparison parameters (`ComparisonsPrepare`): each side is `((q − zp) · 2^8)`
/// times its own scale as a Q31 multiplier (`QuantizeMultiplierSmallerThanOneExp`, so the
/// scale must lie in (0, 1)), double-rounding, and the two results are compared as integers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompareI8Params {
    /// `−zp` of each input.
    pub offsets: [i32; 2],
    /// Each input's scale as a Q31 multiplier.
    pub multipliers: [i32; 2],
    /// Each multiplier's exponent, ≤ 0.
    pub shifts: [i32; 2],
}

/// The left shift TFLite applies to both sides of an 8-bit comparison.
pub const COMPARE_LEFT_SHIFT: i32 = 8;

impl CompareI8Params {
    /// A placeholder until the loader computes the parameters.
    pub const UNSET: CompareI8Params = CompareI8Params {
        offsets: [0; 2],
        multipliers: [0; 2],
        shifts: [0; 2],
    };

    /// The parameters for inputs quantized as `(scale, zero_point)` each, or `None` where a
    /// scale is not in (0, 1) or rounds to a multiplier of 1 (LiteRT's `Prepare` aborts on
    /// those).
    pub fn new(a: (f32, i32), b: (f32, i32)) -> Option<CompareI8Params> {
        let side = |(scale, zero_point): (f32, i32)| -> Option<(i32, i32, i32)> {
            if !(scale > 0.0 && scale < 1.0) {
                return None;
            }
            let (multiplier, shift) = quantize_multiplier(crate::micro::double::widen_f32(scale));
            (shift <= 0).then_some((-zero_point, multiplier, shift))
        };
        let (oa, ma, sa) = side(a)?;
        let (ob, mb, sb) = side(b)?;
        Some(CompareI8Params {
            offsets: [oa, ob],
            multipliers: [ma, mb],
            shifts: [sa, sb],
        })
    }

    /// Input `k`'s value `q` as TFLite compares it.
    #[inline(always)]
    fn scaled(&self, k: usize, q: i8) -> i32 {
        let shifted = (i32::from(q) + self.offsets[k]) * (1 << COMPARE_LEFT_SHIFT);
        mbqm(shifted, self.multipliers[k], self.shifts[k])
    }
}

/// Outcome bits of a comparison, and each operator's set of outcomes that make it true.
const LESS: u8 = 1;
const EQUAL: u8 = 2;
const GREATER: u8 = 4;
/// A NaN on either side: only NOT_EQUAL holds.
const UNORDERED: u8 = 8;

impl CompareOp {
    /// The outcomes for which the comparison holds.
    fn mask(self) -> u8 {
        match self {
            CompareOp::Less => LESS,
            CompareOp::LessEqual => LESS | EQUAL,
            CompareOp::Greater => GREATER,
            CompareOp::GreaterEqual => GREATER | EQUAL,
            CompareOp::Equal => EQUAL,
            CompareOp::NotEqual => LESS | GREATER | UNORDERED,
        }
    }
}

/// The outcome bit of comparing `x` with `y` (C++'s `<`, `==`, `>`: a NaN is none of them).
#[inline(always)]
fn outcome<T: PartialOrd>(x: T, y: T) -> u8 {
    if x < y {
        LESS
    } else if x == y {
        EQUAL
    } else if x > y {
        GREATER
    } else {
        UNORDERED
    }
}

/// `out[o] = a[o] op b[o]` over the broadcast, one bool byte per output element: float32
/// (`a`, `b` little-endian f32 bytes) or, with `int8`, int8 on TFLite's rescaled values
/// ([`CompareI8Params`]).
#[inline(never)]
pub fn compare(
    a: &[u8],
    b: &[u8],
    out: &mut [u8],
    op: CompareOp,
    int8: Option<&CompareI8Params>,
    broadcast: &Broadcast<'_>,
) {
    let mask = op.mask();
    let f = |s: &[u8], i: usize| {
        s.get(4 * i..4 * i + 4)
            .map(|v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
    };
    let reaches = broadcast.reaches();
    for (o, slot) in out.iter_mut().enumerate() {
        let (ia, ib) = broadcast.indices(reaches, o);
        let bit = match int8 {
            Some(p) => match (a.get(ia), b.get(ib)) {
                (Some(&x), Some(&y)) => outcome(p.scaled(0, x as i8), p.scaled(1, y as i8)),
                _ => return,
            },
            None => match (f(a, ia), f(b, ib)) {
                (Some(x), Some(y)) => outcome(x, y),
                _ => return,
            },
        };
        *slot = u8::from(mask & bit != 0);
    }
}

/// The shapes of a SELECT_V2: the condition's, the two value inputs' and the output's, each
/// operand broadcasting onto the output (every dimension 1 or the output's, the output's
/// the largest of the three).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SelectShapes<'s> {
    /// The condition's shape.
    pub condition: &'s [u32],
    /// The shape of the value taken where the condition holds.
    pub x: &'s [u32],
    /// The shape of the value taken elsewhere.
    pub y: &'s [u32],
    /// The output's shape.
    pub out: &'s [u32],
}

impl SelectShapes<'_> {
    /// Whether the three operands broadcast to exactly the output's shape (at most
    /// [`BROADCAST_RANK`](super::BROADCAST_RANK) dimensions).
    pub fn broadcast(&self) -> bool {
        let rank = self.out.len();
        let operands = [self.condition, self.x, self.y];
        if rank > super::BROADCAST_RANK || operands.iter().any(|s| s.len() > rank) {
            return false;
        }
        (0..rank).all(|d| {
            let n = self.out[rank - 1 - d];
            let size = |s: &[u32]| {
                if d < s.len() {
                    s[s.len() - 1 - d]
                } else {
                    1
                }
            };
            let mut largest = 1;
            for s in operands {
                let m = size(s);
                if m != 1 && m != n {
                    return false;
                }
                largest = largest.max(m);
            }
            largest == n
        })
    }
}

/// SELECT_V2: `out[o] = condition[o] ? x[o] : y[o]`, elements of `width` bytes copied as
/// stored (TFLite's kernel copies quantized values unchanged; its converter gives `x`, `y` and
/// the output one quantization). `condition` holds bools; any non-zero byte is true.
#[inline(never)]
pub fn select(
    condition: &[u8],
    x: &[u8],
    y: &[u8],
    out: &mut [u8],
    width: usize,
    shapes: &SelectShapes<'_>,
) {
    if width == 0 {
        return;
    }
    let operands = [shapes.condition, shapes.x, shapes.y];
    let [rc, rx, ry] = operands.map(|shape| Reach::of(shape, shapes.out));
    let n = out.len() / width;
    for o in 0..n {
        let (from, at) = match condition.get(rc.index(shapes.condition, shapes.out, o)) {
            Some(&c) if c != 0 => (x, rx.index(shapes.x, shapes.out, o)),
            Some(_) => (y, ry.index(shapes.y, shapes.out, o)),
            None => return,
        };
        let (Some(v), Some(slot)) = (
            from.get(width * at..width * at + width),
            out.get_mut(width * o..width * o + width),
        ) else {
            return;
        };
        // Fixed-length copies for the usual widths (no `memcpy` call per element).
        match width {
            4 => slot[..4].copy_from_slice(&v[..4]),
            1 => slot[0] = v[0],
            _ => slot.copy_from_slice(v),
        }
    }
}

/// The element types CAST converts between.
pub fn cast_supported(from: ElementType, to: ElementType) -> bool {
    use ElementType as T;
    let integral = |t: T| matches!(t, T::Bool | T::I8 | T::U8 | T::I16 | T::I32);
    match (from, to) {
        // C++'s float-to-integer conversion is undefined out of range, so LiteRT's results
        // there are the host's; only the float → bool test is defined everywhere.
        (T::F32, T::Bool) | (T::F32, T::F32) => true,
        (f, t) => integral(f) && (integral(t) || t == T::F32),
    }
}

/// One element as stored: an integer type's value, or a float's.
#[derive(Clone, Copy)]
enum Value {
    Int(i32),
    Float(f32),
}

/// Element `i` of `bytes`, of type `ty`.
#[inline(always)]
fn load(bytes: &[u8], ty: ElementType, i: usize) -> Option<Value> {
    use ElementType as T;
    let word = |w: usize| bytes.get(w * i..w * i + w);
    Some(match ty {
        T::Bool => Value::Int(i32::from(*bytes.get(i)? != 0)),
        T::I8 => Value::Int(i32::from(*bytes.get(i)? as i8)),
        T::U8 => Value::Int(i32::from(*bytes.get(i)?)),
        T::I16 => {
            let v = word(2)?;
            Value::Int(i32::from(i16::from_le_bytes([v[0], v[1]])))
        }
        T::I32 => {
            let v = word(4)?;
            Value::Int(i32::from_le_bytes([v[0], v[1], v[2], v[3]]))
        }
        T::F32 => {
            let v = word(4)?;
            Value::Float(f32::from_le_bytes([v[0], v[1], v[2], v[3]]))
        }
        _ => return None,
    })
}

/// CAST, TFLite's `static_cast` per element: to bool `v != 0` (a NaN is true); between
/// integers the low bits (two's complement wrapping); an integer to float rounded to nearest.
/// `from` → `to` must be [`cast_supported`]; `x` holds the input's elements, `y` the output's.
#[inline(never)]
pub fn cast(x: &[u8], from: ElementType, y: &mut [u8], to: ElementType) {
    use ElementType as T;
    let width = to.size();
    if width == 0 {
        return;
    }
    for (i, slot) in y.chunks_exact_mut(width).enumerate() {
        let Some(v) = load(x, from, i) else {
            return;
        };
        match (to, v) {
            (T::Bool, Value::Int(n)) => slot[0] = u8::from(n != 0),
            (T::Bool, Value::Float(f)) => slot[0] = u8::from(f != 0.0),
            (T::I8 | T::U8, Value::Int(n)) => slot[0] = n as u8,
            (T::I16, Value::Int(n)) => slot.copy_from_slice(&(n as i16).to_le_bytes()),
            (T::I32, Value::Int(n)) => slot.copy_from_slice(&n.to_le_bytes()),
            (T::F32, Value::Int(n)) => slot.copy_from_slice(&(n as f32).to_le_bytes()),
            (T::F32, Value::Float(f)) => slot.copy_from_slice(&f.to_le_bytes()),
            _ => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn int8_sides_rescale_as_tflite_does() {
        // scale 0.5 is 2^30 · 2^-0 in Q31 with shift 0: (q − zp) · 256 · 0.5.
        let p = CompareI8Params::new((0.5, 3), (0.25, -2)).unwrap();
        assert_eq!(p.scaled(0, 5), 256);
        assert_eq!(p.scaled(1, 2), 256);
        assert_eq!(p.scaled(1, -128), -126 * 64);
        // Scales outside (0, 1) are LiteRT's aborts.
        for s in [0.0, 1.0, 2.5, -0.5, f32::NAN] {
            assert!(CompareI8Params::new((s, 0), (0.5, 0)).is_none(), "{s}");
        }
        // Just under 1 the Q31 mantissa rounds to 2^31: the shift becomes 1, refused too.
        assert!(CompareI8Params::new((1.0 - f32::EPSILON / 4.0, 0), (0.5, 0)).is_none());
    }

    #[test]
    fn small_scales_merge_neighbouring_values() {
        // At a scale of 2^-10 four neighbouring int8 values rescale to the same integer, so
        // GREATER between them is false where the raw values differ.
        let p = CompareI8Params::new((1.0 / 1024.0, 0), (1.0 / 1024.0, 0)).unwrap();
        assert_eq!(p.scaled(0, 1), p.scaled(1, 0));
        assert_ne!(p.scaled(0, 2), p.scaled(1, 0));
    }

    #[test]
    fn select_broadcasts_each_operand() {
        let out_shape = [2u32, 3];
        let shapes = SelectShapes {
            condition: &[2, 1],
            x: &[3],
            y: &[1],
            out: &out_shape,
        };
        assert!(shapes.broadcast());
        let mut out = [0u8; 6];
        select(&[1, 0], &[10, 11, 12], &[99], &mut out, 1, &shapes);
        assert_eq!(out, [10, 11, 12, 99, 99, 99]);
        let bad = SelectShapes {
            condition: &[2, 2],
            ..shapes
        };
        assert!(!bad.broadcast());
        let smaller = SelectShapes {
            condition: &[1],
            x: &[1],
            y: &[1],
            out: &out_shape,
        };
        assert!(
            !smaller.broadcast(),
            "the output is larger than every operand"
        );
    }

    #[test]
    fn casts_follow_static_cast() {
        let mut y = [0u8; 12];
        cast(&[0, 1, 7], ElementType::Bool, &mut y, ElementType::F32);
        assert_eq!(y[..4], 0f32.to_le_bytes());
        assert_eq!(y[4..8], 1f32.to_le_bytes());
        assert_eq!(y[8..], 1f32.to_le_bytes());
        let mut b = [9u8; 3];
        let x: Vec<u8> = [0.0f32, -0.0, f32::NAN]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        cast(&x, ElementType::F32, &mut b, ElementType::Bool);
        assert_eq!(b, [0, 0, 1]);
        let mut w = [0u8; 2];
        cast(
            &300i32.to_le_bytes(),
            ElementType::I32,
            &mut w[..1],
            ElementType::I8,
        );
        assert_eq!(w[0] as i8, 44);
        let mut f = [0u8; 4];
        cast(
            &16_777_217i32.to_le_bytes(),
            ElementType::I32,
            &mut f,
            ElementType::F32,
        );
        assert_eq!(f32::from_le_bytes(f), 16_777_216.0);
        assert!(!cast_supported(ElementType::F32, ElementType::I8));
        assert!(cast_supported(ElementType::Bool, ElementType::F32));
    }
}
