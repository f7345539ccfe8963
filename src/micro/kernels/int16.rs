//! int16 activations with int8 weights ("16x8": TF's converter with
//! `EXPERIMENTAL_TFLITE_BUILTINS_ACTIVATIONS_INT16_WEIGHTS_INT8`), as TFLite's reference
//! kernels compute them: FULLY_CONNECTED with an int64 accumulator and bias, TANH and
//! LOGISTIC by interpolation in a 256-entry sigmoid table, QUANTIZE from and DEQUANTIZE to
//! float32. TFLite requires the int16 zero points to be 0 (checked at load), so
//! no kernel here has an input or output offset.

use super::simd;
use super::stream::row_requantization;
use super::Requantize;
use crate::micro::double::unpack_f32;
use crate::micro::quant::{dequantize_i16, quantize_i16};

/// TFLite's `MultiplyByQuantizedMultiplier(int64_t x, int32_t multiplier, int shift)` as
/// LiteRT builds it (single rounding), the requantization of int16 layers: `(x·m +
/// 2^(30 − shift)) >> (31 − shift)` with the whole Q31 multiplier, one rounding, halves up,
/// the product exact in 128 bits. (TFLite's other build rounds the multiplier to 16 bits
/// first; measured on LiteRT's intermediate tensors, its int16 layers agree with this form at
/// every one of 95,400 outputs and with that one at 96%.) `shift` must lie in `-63..=30`
/// (TFLite's multipliers are within `-31..=30`; the loader refuses ratios that would need
/// more), and the result is truncated to 32 bits as
/// C++'s cast does.
///
/// ```
/// use tflite_rs::micro::kernels::multiply_by_quantized_multiplier_i64;
/// // 0.75 = 0x6000_0000 · 2^-31: 1000 · 0.75 = 750.
/// assert_eq!(multiply_by_quantized_multiplier_i64(1000, 0x6000_0000, 0), 750);
/// ```
#[inline]
pub fn multiply_by_quantized_multiplier_i64(x: i64, multiplier: i32, shift: i32) -> i32 {
    let total = (31 - shift).clamp(1, 94) as u32;
    // The usual accumulator fits in 32 bits: the product then fits in 62 bits and the
    // rounding constant beside it in 64 (no 128-bit multiply on the Cortex-M4).
    if let (Ok(x32), true) = (i32::try_from(x), total <= 62) {
        let p = i64::from(x32) * i64::from(multiplier);
        if total >= 33 {
            // The rounding constant 2^(total−1) is a multiple of 2^32: it adds to the high
            // word alone, and ⌊(p + 2^(total−1)) / 2^total⌋ is that high word shifted
            // (|p| ≤ 2^62, so the high word and the constant stay below 2^31): the product's
            // high word (one SMULL), an add and an arithmetic shift.
            let high = (p >> 32) as i32;
            return (high + (1i32 << (total - 33))) >> (total - 32);
        }
        return ((p + (1i64 << (total - 1))) >> total) as i32;
    }
    mbqm_i128(x, multiplier, total)
}

/// The 128-bit arm of [`multiply_by_quantized_multiplier_i64`] (an accumulator beyond i32, or a
/// shift of 62 bits or more), out of line so that the usual arm keeps a small frame.
#[cold]
#[inline(never)]
fn mbqm_i128(x: i64, multiplier: i32, total: u32) -> i32 {
    let round = 1i128 << (total - 1);
    ((i128::from(x) * i128::from(multiplier) + round) >> total) as i32
}

/// Bias `c` from little-endian i64 bytes read in place from the model (0 past the end: no
/// bias).
#[inline]
fn bias_i64(bias: &[u8], c: usize) -> i64 {
    bias.get(8 * c..8 * c + 8).map_or(0, |b| {
        i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
    })
}

/// The most inputs for which an int16 × int8 dot product cannot leave i32: each product is at
/// most 128 · 32768 = 2^22 in magnitude, so 511 of them sum to less than 2^31. Up to this
/// length the sums are exact in i32 (the dual 16-bit multiply-accumulate); longer rows take
/// TFLite's i64 accumulation term by term.
pub const INT16_DOT_I32_MAX: usize = 511;

/// Two int16 values as the 16-bit lanes of a word (`lo` in the low half).
#[inline(always)]
fn lanes(lo: i16, hi: i16) -> u32 {
    u32::from(lo as u16) | u32::from(hi as u16) << 16
}

/// Four weights of a row as a word (byte `k` the `k`-th).
#[inline(always)]
fn weight_word(w: &[i8]) -> u32 {
    u32::from_le_bytes([w[0] as u8, w[1] as u8, w[2] as u8, w[3] as u8])
}

/// The portable body of [`dot4_rows`] (the emulated instructions of [`simd`]; the Cortex-M4
/// runs [`asm::dot4_body`] instead): per four inputs, the inputs as the lane pairs
/// `(x0, x2)`, `(x1, x3)`, built once for the four rows, and each row's weight word split by
/// SXTB16 into `(w0, w2)`, `(w1, w3)`, two SMLADs a row. Sums over the first `4·⌊n/4⌋`
/// inputs of `x` against rows `w4[0..n]`, `w4[n..2n]`, … (`w4` holds four rows of
/// `n = x.len()` weights).
#[cfg(not(tflite_arm_dsp))]
fn dot4_body(x: &[i16], w4: &[i8]) -> [i32; 4] {
    let n = x.len();
    let body = n & !3;
    let row = |r: usize| &w4[r * n..r * n + body];
    let mut acc = [0i32; 4];
    for (r, a) in acc.iter_mut().enumerate() {
        for (c, w) in x[..body].chunks_exact(4).zip(row(r).chunks_exact(4)) {
            let w = weight_word(w);
            *a = simd::smlad(simd::ext_even(w), lanes(c[0], c[2]), *a);
            *a = simd::smlad(simd::ext_odd(w), lanes(c[1], c[3]), *a);
        }
    }
    acc
}

/// The Cortex-M4 body of the four-row int16 dot product ([`dot4_rows`]).
#[cfg(tflite_arm_dsp)]
#[allow(unsafe_code)]
mod asm {
    /// Arguments and results of [`dot4_i16_words`].
    #[repr(C)]
    struct Dot4I16 {
        /// First weight of row 0; rows 1..3 follow at `stride`.
        w: *const i8,
        /// Bytes between rows (the row length).
        stride: usize,
        /// First input.
        x: *const i16,
        /// Groups of four inputs to consume.
        quads: usize,
        /// Out: the four i32 sums.
        acc: [i32; 4],
    }

    /// The body of [`dot4_rows`](super::dot4_rows) on the Cortex-M4: per four inputs, two input words made into the
    /// lane pairs `(x0, x2)` and `(x1, x3)` by PKHBT/PKHTB, then for each of four rows one weight
    /// word split by SXTB16 (plain and ROR 8) and two SMLADs: 26 instructions per 16
    /// multiply-accumulates, with all 14 usable registers (hence a naked function: inline
    /// assembly may not take r7). Rows 1..3 are addressed from row 0's pointer (`stride`,
    /// `2·stride`, `3·stride`), so one weight pointer advances. Word loads of the inputs and
    /// weights need not be aligned (single-word LDR on the M4).
    ///
    /// # Safety
    /// `a.x` must be readable for `8 · a.quads` bytes and, for each r in 0..4,
    /// `a.w + r · a.stride` for `4 · a.quads` bytes.
    #[unsafe(naked)]
    unsafe extern "C" fn dot4_i16_words(a: *mut Dot4I16) {
        core::arch::naked_asm!(
            "push {{r4-r11, lr}}",
            "push {{r0}}",
            "ldr r1, [r0, #4]",
            "ldr r2, [r0, #8]",
            "ldr r3, [r0, #12]",
            "ldr r0, [r0, #0]",
            "add r4, r1, r1, lsl #1",
            "add r3, r2, r3, lsl #3",
            "movs r6, #0",
            "movs r7, #0",
            "mov r8, #0",
            "mov r9, #0",
            "cmp r2, r3",
            "beq 2f",
            "1:",
            "ldr r10, [r2], #4",
            "ldr r11, [r2], #4",
            "pkhbt r5, r10, r11, lsl #16",
            "pkhtb r11, r11, r10, asr #16",
            "ldr r12, [r0, r1]",
            "sxtb16 lr, r12",
            "sxtb16 r12, r12, ror #8",
            "smlad r7, lr, r5, r7",
            "smlad r7, r12, r11, r7",
            "ldr r12, [r0, r1, lsl #1]",
            "sxtb16 lr, r12",
            "sxtb16 r12, r12, ror #8",
            "smlad r8, lr, r5, r8",
            "smlad r8, r12, r11, r8",
            "ldr r12, [r0, r4]",
            "sxtb16 lr, r12",
            "sxtb16 r12, r12, ror #8",
            "smlad r9, lr, r5, r9",
            "smlad r9, r12, r11, r9",
            "ldr r12, [r0], #4",
            "sxtb16 lr, r12",
            "sxtb16 r12, r12, ror #8",
            "smlad r6, lr, r5, r6",
            "smlad r6, r12, r11, r6",
            "cmp r2, r3",
            "bne 1b",
            "2:",
            "pop {{r0}}",
            "add r0, r0, #16",
            "stm r0, {{r6-r9}}",
            "pop {{r4-r11, pc}}",
        )
    }

    /// The sums of the first `4·⌊n/4⌋` inputs of `x` (`n = x.len()`) against the four rows of
    /// `n` weights that `w4` starts with ([`dot4_i16_words`]); zeros if `w4` is shorter than
    /// four rows.
    pub(super) fn dot4_body(x: &[i16], w4: &[i8]) -> [i32; 4] {
        let n = x.len();
        if w4.len() < 4 * n {
            return [0; 4];
        }
        let mut a = Dot4I16 {
            w: w4.as_ptr(),
            stride: n,
            x: x.as_ptr(),
            quads: n / 4,
            acc: [0; 4],
        };
        // SAFETY: `w4` holds four rows of n ≥ 4·quads bytes, n apart (checked above); `x`
        // holds n ≥ 4·quads int16 values, 8·quads bytes.
        unsafe { dot4_i16_words(&mut a) };
        a.acc
    }
}

/// The sums of rows `c0 .. c0 + 4` of the `[rows, n]` matrix `w` against `x` (`n = x.len()
/// ≤ INT16_DOT_I32_MAX`, `c0 + 4 ≤ rows`): the whole groups of four inputs by
/// [`asm::dot4_body`] on the Cortex-M4 or the portable `dot4_body` elsewhere (the same i32
/// sums: integer addition is associative; the firmware tests on QEMU compare every answer
/// with the host's), then the last `n mod 4` inputs.
#[inline(always)]
fn dot4_rows(x: &[i16], w: &[i8], c0: usize) -> [i32; 4] {
    let n = x.len();
    let w4 = &w[c0 * n..(c0 + 4) * n];
    #[cfg(tflite_arm_dsp)]
    let mut acc = asm::dot4_body(x, w4);
    #[cfg(not(tflite_arm_dsp))]
    let mut acc = dot4_body(x, w4);
    // The last n mod 4 inputs.
    for (d, &v) in x.iter().enumerate().skip(n & !3) {
        for (r, a) in acc.iter_mut().enumerate() {
            *a += i32::from(w4[r * n + d]) * i32::from(v);
        }
    }
    acc
}

/// [`dot4_rows`] for one row (a layer of fewer than four outputs).
#[inline(never)]
fn dot_i16(x: &[i16], row: &[i8]) -> i32 {
    let n = x.len();
    let body = n & !3;
    let row = &row[..n];
    let mut a = 0i32;
    for (c, w) in x[..body].chunks_exact(4).zip(row[..body].chunks_exact(4)) {
        let w = weight_word(w);
        a = simd::smlad(simd::ext_even(w), lanes(c[0], c[2]), a);
        a = simd::smlad(simd::ext_odd(w), lanes(c[1], c[3]), a);
    }
    x[body..]
        .iter()
        .zip(&row[body..])
        .fold(a, |s, (&v, &w)| s + i32::from(w) * i32::from(v))
}

/// int16 × int8 FULLY_CONNECTED, TFLite's reference `FullyConnected` /
/// `FullyConnectedPerChannel` for int16 inputs: per output `acc = Σ w·x + bias` in int64,
/// requantized by [`multiply_by_quantized_multiplier_i64`] with the channel's multiplier,
/// clamped to `act_min..=act_max` (the fused activation). `weights` are `[out_dim, in_dim]`
/// row-major and symmetric; `bias` holds `out_dim` little-endian i64 values or is empty;
/// `input.len()` is a multiple of `in_dim` (one row per batch) and `output` has `out_dim`
/// values per batch.
///
/// Rows of at most [`INT16_DOT_I32_MAX`] inputs sum in i32, exactly (so the int64 result is
/// TFLite's), four rows per pass with the Cortex-M4's dual multiply-accumulate; longer rows
/// sum term by term in i64.
#[allow(clippy::too_many_arguments)]
pub fn fully_connected_i16(
    input: &[i16],
    weights: &[i8],
    bias: &[u8],
    output: &mut [i16],
    in_dim: usize,
    out_dim: usize,
    (act_min, act_max): (i32, i32),
    requantize: Requantize<'_>,
) {
    if in_dim == 0 || out_dim == 0 || weights.len() < in_dim * out_dim {
        return;
    }
    // Row c's output from its dot product: bias, requantization, clamp.
    let finish = |c: usize, dot: i64, out: &mut i16| {
        let acc = dot.wrapping_add(bias_i64(bias, c));
        let (m, s) = row_requantization(requantize, c).unwrap_or((0, 0));
        *out = multiply_by_quantized_multiplier_i64(acc, m, s).clamp(act_min, act_max) as i16;
    };
    for (x, y) in input
        .chunks_exact(in_dim)
        .zip(output.chunks_exact_mut(out_dim))
    {
        if in_dim > INT16_DOT_I32_MAX {
            for (c, (row, out)) in weights.chunks_exact(in_dim).zip(y.iter_mut()).enumerate() {
                let dot = row
                    .iter()
                    .zip(x)
                    .fold(0i64, |acc, (&w, &v)| acc + i64::from(w) * i64::from(v));
                finish(c, dot, out);
            }
            continue;
        }
        if out_dim < 4 {
            for (c, out) in y.iter_mut().enumerate() {
                let row = &weights[c * in_dim..(c + 1) * in_dim];
                finish(c, i64::from(dot_i16(x, row)), out);
            }
            continue;
        }
        // Passes of four rows; where out_dim is not a multiple of 4 the last pass overlaps
        // the one before (at out_dim − 4) and keeps only the rows not yet written.
        let mut c = 0;
        while c < out_dim {
            let c0 = c.min(out_dim - 4);
            let sums = dot4_rows(x, weights, c0);
            for (r, &dot) in sums.iter().enumerate().skip(c - c0) {
                finish(c0 + r, i64::from(dot), &mut y[c0 + r]);
            }
            c = c0 + 4;
        }
    }
}

/// QUANTIZE float → int16: `clamp(round(x / scale) + zp, -32768, 32767)`, the division in
/// f32, the rounding half away from zero, the conversion and the zero point's addition as
/// LiteRT computes them ([`quantize_i32`](crate::micro::quant::quantize_i32): with zero point 0, NaN and every quotient beyond
/// i32 give −32768).
pub fn quantize_f32_to_i16(input: &[f32], output: &mut [i16], scale: f32, zero_point: i32) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = quantize_i16(*x, scale, zero_point);
    }
}

/// DEQUANTIZE int16 → float: `scale · (q − zp)` ([`dequantize_i16`]: one f32 multiply is
/// TFLite's f64 product rounded once).
pub fn dequantize_i16_to_f32(input: &[i16], output: &mut [f32], scale: f32, zero_point: i32) {
    for (q, y) in input.iter().zip(output.iter_mut()) {
        *y = dequantize_i16(*q, scale, zero_point);
    }
}

/// The sigmoid table of TFLite's int16 TANH and LOGISTIC: entry `i` is about
/// `65536 · sigmoid(i / 24)` (sigmoid(0) = 32768 … sigmoid(10.6) ≈ 65535), not the rounded
/// values (212 of the 256 are; the others differ by up to 1.1, tuned for the interpolation).
/// Recovered by measurement, not copied: every entry was solved, uniquely, from LiteRT's
/// outputs for all 65,536 int16 inputs of one-operator TANH models at 16 input scales (an
/// entry pair fixes the slope of a segment of 256 inputs), and the kernels below with this
/// table then reproduce LiteRT at every input of TANH and LOGISTIC at every scale tried
/// (`tests/int16_activations.rs` checks it live).
const SIGMOID_TABLE: [u16; 256] = [
    32768, 33451, 34133, 34813, 35493, 36169, 36843, 37513, 38180, 38841, 39498, 40149, 40794,
    41432, 42064, 42688, 43304, 43912, 44511, 45102, 45683, 46255, 46817, 47369, 47911, 48443,
    48964, 49475, 49975, 50464, 50942, 51409, 51865, 52311, 52745, 53169, 53581, 53983, 54374,
    54755, 55125, 55485, 55834, 56174, 56503, 56823, 57133, 57433, 57724, 58007, 58280, 58544,
    58800, 59048, 59288, 59519, 59743, 59959, 60168, 60370, 60565, 60753, 60935, 61110, 61279,
    61441, 61599, 61750, 61896, 62036, 62172, 62302, 62428, 62549, 62666, 62778, 62886, 62990,
    63090, 63186, 63279, 63368, 63454, 63536, 63615, 63691, 63765, 63835, 63903, 63968, 64030,
    64090, 64148, 64204, 64257, 64308, 64357, 64405, 64450, 64494, 64536, 64576, 64614, 64652,
    64687, 64721, 64754, 64786, 64816, 64845, 64873, 64900, 64926, 64950, 64974, 64997, 65019,
    65039, 65060, 65079, 65097, 65115, 65132, 65149, 65164, 65179, 65194, 65208, 65221, 65234,
    65246, 65258, 65269, 65280, 65291, 65301, 65310, 65319, 65328, 65337, 65345, 65352, 65360,
    65367, 65374, 65381, 65387, 65393, 65399, 65404, 65410, 65415, 65420, 65425, 65429, 65433,
    65438, 65442, 65445, 65449, 65453, 65456, 65459, 65462, 65465, 65468, 65471, 65474, 65476,
    65479, 65481, 65483, 65485, 65488, 65489, 65491, 65493, 65495, 65497, 65498, 65500, 65501,
    65503, 65504, 65505, 65507, 65508, 65509, 65510, 65511, 65512, 65513, 65514, 65515, 65516,
    65517, 65517, 65518, 65519, 65520, 65520, 65521, 65522, 65522, 65523, 65523, 65524, 65524,
    65525, 65525, 65526, 65526, 65526, 65527, 65527, 65528, 65528, 65528, 65529, 65529, 65529,
    65529, 65530, 65530, 65530, 65530, 65531, 65531, 65531, 65531, 65531, 65532, 65532, 65532,
    65532, 65532, 65532, 65533, 65533, 65533, 65533, 65533, 65533, 65533, 65533, 65534, 65534,
    65534, 65534, 65534, 65534, 65534, 65534, 65534, 65534, 65535,
];

/// Which function an int16 table kernel computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SigmoidFunction {
    /// `tanh(x)`, output scale 2^-15: −32767..=32767.
    Tanh,
    /// `1 / (1 + e^−x)`, output scale 2^-15: 1..=32767.
    Logistic,
}

/// TFLite's input rescaling for int16 TANH and LOGISTIC: the table wants inputs at 3·4096
/// steps per unit, so the multiplier is `scale · 3 · 4096`, doubled (the shift counting the
/// doublings, at most 31) until it exceeds 32767/2, then truncated to an integer. Computed
/// exactly from the float's bits (the product has 26 significant bits), as TFLite's `double`
/// arithmetic does; `None` for a scale that is not positive and finite, whose multiplier is
/// 2^31 or more (a scale over 174,762) or truncates to 0 (under about 1.3·10⁻¹³), where
/// TFLite's own arithmetic is undefined or takes another path.
pub fn sigmoid_input_scaling(scale: f32) -> Option<(i32, u32)> {
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    // scale = m · 2^e exactly; the multiplier is v · 2^p with v = 3m (< 2^26).
    let (_, m, e) = unpack_f32(scale);
    let v = 3 * m;
    let mut p = e + 12;
    // v · 2^p ≤ 16383.5, i.e. 2v · 2^p ≤ 32767, exactly.
    let at_most_half = |p: i32| -> bool {
        if p >= 0 {
            p < 16 && (2 * v) << p <= 32767
        } else {
            -p >= 38 || 2 * v <= 32767u64 << -p
        }
    };
    let mut shift = 0u32;
    while at_most_half(p) && shift <= 30 {
        shift += 1;
        p += 1;
    }
    let multiplier = if p >= 0 {
        if p > 31 {
            return None;
        }
        v << p
    } else if -p >= 64 {
        0
    } else {
        v >> -p
    };
    match i32::try_from(multiplier) {
        Ok(0) | Err(_) => None,
        Ok(m) => Some((m, shift)),
    }
}

/// int16 TANH or LOGISTIC as TFLite's reference kernels compute them: the input rescaled by
/// `(x · multiplier + round) >> shift` (from [`sigmoid_input_scaling`]; 32-bit, wrapping
/// as LiteRT's does on overflow), its magnitude split into a table index and a fraction
/// (8 bits for tanh, which reads sigmoid at twice its argument; 9 for the logistic), linear
/// interpolation between two [`SIGMOID_TABLE`] entries, saturation past the table's end,
/// the negative side by symmetry with its own rounding constant, and the result at 2^-15
/// per step.
pub fn sigmoid_i16(
    input: &[i16],
    output: &mut [i16],
    func: SigmoidFunction,
    multiplier: i32,
    shift: u32,
) {
    let round = if shift > 0 { 1i32 << (shift - 1) } else { 0 };
    let frac_bits = match func {
        SigmoidFunction::Tanh => 8,
        SigmoidFunction::Logistic => 9,
    };
    for (x, y) in input.iter().zip(output.iter_mut()) {
        let d = i32::from(*x).wrapping_mul(multiplier).wrapping_add(round) >> shift;
        let a = d.unsigned_abs();
        let index = (a >> frac_bits) as usize;
        let sigmoid = match (SIGMOID_TABLE.get(index), SIGMOID_TABLE.get(index + 1)) {
            (Some(&lo), Some(&hi)) if index < 255 => {
                let t = a & ((1 << frac_bits) - 1);
                // hi ≥ lo: the table rises.
                (u32::from(lo) << frac_bits) + t * u32::from(hi - lo)
            }
            // Past the table: 1 − 2^-16 (tanh) or 1 − 2^-15 (logistic), as TFLite saturates.
            _ => match func {
                SigmoidFunction::Tanh => 0xFFFF << 8,
                SigmoidFunction::Logistic => 0x7FFF << 10,
            },
        } as i32;
        let r = match (func, d >= 0) {
            // tanh = 2·sigmoid(2x) − 1; 2^24 per unit before the final shift by 8.
            (SigmoidFunction::Tanh, true) => (sigmoid - (1 << 23) + (1 << 7)) >> 8,
            (SigmoidFunction::Tanh, false) => (-sigmoid + (1 << 23) + (1 << 7) - 1) >> 8,
            // 2^25 per unit before the final shift by 10.
            (SigmoidFunction::Logistic, true) => (sigmoid + (1 << 9)) >> 10,
            (SigmoidFunction::Logistic, false) => ((1 << 25) - sigmoid + (1 << 9) - 1) >> 10,
        };
        // In range by construction (−32767..=32767); the clamp only documents it.
        *y = r.clamp(-32768, 32767) as i16;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact rational result `x·m / 2^(31 − shift)` rounded half up, by floor division
    /// with the remainder (not by shifting).
    fn reference(x: i64, m: i32, shift: i32) -> i32 {
        let d = 1i128 << (31 - shift);
        let p = i128::from(x) * i128::from(m);
        let (q, r) = (p.div_euclid(d), p.rem_euclid(d));
        (q + i128::from(2 * r >= d)) as i32
    }

    #[test]
    fn int64_requantization_is_tflite_s_formula() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let multipliers = [
            0,
            1 << 30,
            0x4000_7FFF,
            0x4000_8000,
            0x7FFE_FFFF,
            0x7FFF_0000,
            i32::MAX,
        ];
        for &m in &multipliers {
            for shift in -63..=7 {
                for x in [
                    0i64,
                    1,
                    -1,
                    1 << 46,
                    -(1 << 47),
                    (1 << 47) - 1,
                    12345,
                    -12345,
                    i64::from(i32::MAX),
                    i64::from(i32::MIN),
                ] {
                    assert_eq!(
                        multiply_by_quantized_multiplier_i64(x, m, shift),
                        reference(x, m, shift),
                        "{x} {m:#x} {shift}"
                    );
                }
            }
        }
        for k in 0..400_000 {
            // Half within ±2^46, half within i32 (the 64-bit path).
            let x = (next() as i64) >> if k % 2 == 0 { 17 } else { 33 };
            let m = (next() as u32 >> 1) as i32 | (1 << 30);
            let shift = (next() % 71) as i32 - 63;
            assert_eq!(
                multiply_by_quantized_multiplier_i64(x, m, shift),
                reference(x, m, shift)
            );
        }
        // Ties go up (towards +∞): 3 · 0.5 = 1.5 → 2, −1.5 → −1.
        assert_eq!(multiply_by_quantized_multiplier_i64(3, 1 << 30, 0), 2);
        assert_eq!(multiply_by_quantized_multiplier_i64(-3, 1 << 30, 0), -1);
    }

    #[test]
    fn fully_connected_i16_by_hand() {
        // 2 inputs, 2 units, per channel: the Q31 multiplier 2^30 (0.5) with shifts 0 and −1,
        // so unit 0 is scaled by 0.5 and unit 1 by 0.25.
        let x = [1000i16, -2000];
        let w = [3i8, -1, 127, 127];
        let mut bias = Vec::new();
        for b in [10i64, -20] {
            bias.extend_from_slice(&b.to_le_bytes());
        }
        let mut y = [0i16; 2];
        let (m, s) = ([1 << 30, 1 << 30], [0i8, -1]);
        fully_connected_i16(
            &x,
            &w,
            &bias,
            &mut y,
            2,
            2,
            (-32768, 32767),
            Requantize::PerChannel {
                multipliers: &m,
                shifts: &s,
            },
        );
        // unit 0: 3000 + 2000 + 10 = 5010 → ·0.5 = 2505; unit 1: 127000 − 254000 − 20 =
        // −127020 → ·0.25 = −31755.
        assert_eq!(y, [2505, -31755]);
        // RELU clamps at 0; a larger result saturates at the clamp, not by wrapping.
        fully_connected_i16(
            &x,
            &w,
            &bias,
            &mut y,
            2,
            2,
            (0, 32767),
            Requantize::PerTensor {
                multiplier: 1 << 30,
                shift: 4,
            },
        );
        assert_eq!(y, [32767, 0]);
    }

    /// The blocked i32 sums (four rows per pass, lane pairs, the tail) against TFLite's i64
    /// term-by-term loop, on random shapes across the i32 bound (511 inputs), the extreme
    /// inputs and weights (−32768, −128) included, per-channel multipliers and biases.
    #[test]
    fn fully_connected_i16_matches_the_i64_loop() {
        let mut seed = 0x16fc_u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for case in 0..300 {
            let in_dim = match case % 5 {
                0 => 1 + (next() % 8) as usize,
                1 => 505 + (next() % 12) as usize,
                _ => 1 + (next() % 120) as usize,
            };
            let out_dim = 1 + (next() % 11) as usize;
            let extreme = case % 7 == 0;
            let x: Vec<i16> = (0..in_dim * 2)
                .map(|_| if extreme { -32768 } else { next() as i16 })
                .collect();
            let w: Vec<i8> = (0..in_dim * out_dim)
                .map(|_| if extreme { -128 } else { next() as i8 })
                .collect();
            let bias: Vec<u8> = (0..out_dim)
                .flat_map(|_| ((next() as i64) >> 30).to_le_bytes())
                .collect();
            let multipliers: Vec<(i32, i32)> = (0..out_dim)
                .map(|_| {
                    (
                        0x4000_0000 + (next() % 0x3fff_ffff) as i32,
                        -((next() % 20) as i32),
                    )
                })
                .collect();
            let m: Vec<i32> = multipliers.iter().map(|p| p.0).collect();
            let sh: Vec<i8> = multipliers.iter().map(|p| p.1 as i8).collect();
            let rq = Requantize::PerChannel {
                multipliers: &m,
                shifts: &sh,
            };
            let mut got = vec![0i16; 2 * out_dim];
            fully_connected_i16(
                &x,
                &w,
                &bias,
                &mut got,
                in_dim,
                out_dim,
                (-32768, 32767),
                rq,
            );
            for (b, xb) in x.chunks_exact(in_dim).enumerate() {
                for c in 0..out_dim {
                    let acc = w[c * in_dim..(c + 1) * in_dim]
                        .iter()
                        .zip(xb)
                        .fold(0i64, |a, (&w, &v)| a + i64::from(w) * i64::from(v))
                        + bias_i64(&bias, c);
                    let want = multiply_by_quantized_multiplier_i64(acc, m[c], i32::from(sh[c]))
                        .clamp(-32768, 32767) as i16;
                    assert_eq!(
                        got[b * out_dim + c],
                        want,
                        "case {case} ({in_dim}x{out_dim}) row {c}"
                    );
                }
            }
        }
    }

    #[test]
    fn quantize_and_dequantize_i16() {
        let mut q = [0i16; 7];
        quantize_f32_to_i16(
            &[0.0, 0.75, -0.75, 1e9, f32::NEG_INFINITY, f32::NAN, 0.25],
            &mut q,
            0.5,
            0,
        );
        // 1.5 and −1.5 round away from zero, 0.5 too; 2e9 is within i32 and clamps; −∞
        // and NaN convert to INT_MIN (LiteRT's x86 conversion).
        assert_eq!(q, [0, 2, -2, 32767, -32768, -32768, 1]);
        quantize_f32_to_i16(
            &[1e30, -1e30, 2147483648.0, -2147483648.0],
            &mut q[..4],
            1.0,
            0,
        );
        assert_eq!(q[..4], [-32768, -32768, -32768, -32768]);
        let mut f = [0f32; 3];
        dequantize_i16_to_f32(&[-32768, 0, 32767], &mut f, 0.5, 0);
        assert_eq!(f, [-16384.0, 0.0, 16383.5]);
    }

    #[test]
    fn sigmoid_scaling_is_tflite_s_doubling_loop() {
        // The reference: the same loop in f64 (exact here: 26 significant bits).
        fn reference(scale: f32) -> (i64, u32) {
            let mut m = f64::from(scale) * 4096.0 * 3.0;
            let mut shift = 0;
            while m <= 32767.0 / 2.0 && shift <= 30 {
                shift += 1;
                m *= 2.0;
            }
            (m as i64, shift)
        }
        let mut scales = vec![
            1.0 / 4096.0,
            1.0 / 2048.0,
            1.0 / 32768.0,
            3e-4,
            1.125_582_7e-4,
            1e-5,
            0.01,
            1.0,
            1.333_333_4,
            5.0,
            1000.0,
            1e-9,
            f32::from_bits(1),
        ];
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        for _ in 0..20_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            // Positive floats from 2^-40 to 2^20.
            let bits = (((seed >> 40) as u32 % 60 + 87) << 23) | (seed as u32 & 0x7f_ffff);
            scales.push(f32::from_bits(bits));
        }
        for s in scales {
            let (m, shift) = reference(s);
            let want = (m > 0 && m <= i64::from(i32::MAX)).then_some((m as i32, shift));
            assert_eq!(sigmoid_input_scaling(s), want, "scale {s:e}");
        }
        assert_eq!(sigmoid_input_scaling(1.0 / 4096.0), Some((24576, 13)));
        assert_eq!(sigmoid_input_scaling(0.0), None);
        assert_eq!(sigmoid_input_scaling(f32::INFINITY), None);
        assert_eq!(sigmoid_input_scaling(2e5), None);
    }

    #[test]
    fn sigmoid_kernels_are_monotone_odd_and_near_the_functions() {
        let scale = 1.0 / 4096.0;
        let (m, s) = sigmoid_input_scaling(scale).unwrap();
        let x: std::vec::Vec<i16> = (i16::MIN..=i16::MAX).collect();
        let mut t = std::vec![0i16; x.len()];
        let mut l = std::vec![0i16; x.len()];
        sigmoid_i16(&x, &mut t, SigmoidFunction::Tanh, m, s);
        sigmoid_i16(&x, &mut l, SigmoidFunction::Logistic, m, s);
        for k in 0..x.len() {
            let v = f64::from(x[k]) * f64::from(scale);
            // Table interpolation: within 2.5 steps of 2^-15.
            assert!(
                (f64::from(t[k]) - v.tanh() * 32768.0).abs() < 2.5,
                "tanh {v}"
            );
            let sig = 1.0 / (1.0 + (-v).exp());
            assert!(
                (f64::from(l[k]) - sig * 32768.0).abs() < 2.5,
                "logistic {v}"
            );
            if k > 0 {
                assert!(t[k] >= t[k - 1] && l[k] >= l[k - 1], "monotone at {}", x[k]);
            }
        }
        // tanh is odd where the input is exactly representable (scale 2^-12: d = 3x).
        for k in 1..32768usize {
            assert_eq!(t[32768 + k], -t[32768 - k], "x = {k}");
        }
        assert_eq!((t[32768], l[32768]), (0, 16384));
        assert_eq!((t[0], t[65535], l[0], l[65535]), (-32767, 32767, 11, 32757));
    }
}
