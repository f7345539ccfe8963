//! Int8 FULLY_CONNECTED in the *stream layout*: the weights, biases and requantization
//! constants of one layer laid out once, ahead of time, as the words the kernel reads in
//! order, and activations widened to 16-bit lanes. This is for a board that knows its model
//! at build time (the compiled firmware, [`compile`](crate::micro::compile)); the generic
//! interpreter keeps the file's int8 weights and [`fully_connected_i8`](super::fully_connected_i8).
//!
//! Why it is faster on the Cortex-M4: an int8 weight must be widened to a 16-bit lane before
//! the dual multiply-accumulate (SMLAD) can use it, which costs as much again as the SMLAD.
//! Stored already widened, a word holds the two weights one SMLAD takes, four of them come
//! in with one LDM, and the inputs (16-bit too) with one LDRD: 46 instructions per 64
//! multiply-accumulates. The requantization is folded into constants as well, so each row
//! costs one SMMLA, one ASR and one SSAT (see [`stream_words`]). The price is flash: 16-bit
//! weights take twice the bytes of the file's.
//!
//! The results are TFLite's reference int8 results bit for bit (the single-rounding
//! `MultiplyByQuantizedMultiplier` of [`fixed_point`](crate::micro::fixed_point)); where the
//! folding could change a result, [`stream_words`] refuses the layer instead.

use super::{
    quantize_row_offset_nonnegative, quantize_row_offset_nonzero, FloatActivation,
    InputQuantization, Int8FcParams, Requantize,
};
use crate::micro::fixed_point::multiply_by_quantized_multiplier;

/// Rows per group: the kernel computes four output rows per pass over the input.
pub const STREAM_ROWS: usize = 4;
/// Inputs per chunk (two words of 16-bit lanes).
pub const STREAM_CHUNK: usize = 4;
/// Words of per-group constants besides the weights: 4 biases, 4 (multiplier, constant)
/// pairs, 4 shifts.
const GROUP_CONSTANTS: usize = 4 + 8 + 4;
/// The same for a hybrid group: 4 zero initial sums, 4 weight scales, 4 float biases.
const HYBRID_CONSTANTS: usize = 4 + 4 + 4;

/// Why a layer cannot take the stream layout (it then runs on `fully_connected_i8`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamRefusal {
    /// No rows or no inputs, or the weights, bias or multipliers are shorter than the shape.
    Shape,
    /// A negative multiplier (TFLite's are never negative).
    Multiplier,
    /// A multiplier of 32 or more (shift > 5): the weights would not stay 16-bit.
    LargeMultiplier,
    /// A multiplier so small (shift < −23) that the folded rounding constant would overflow.
    SmallMultiplier,
    /// The accumulator bound, scaled for the rounding, could reach 2^31.
    Bound,
    /// A clamp outside [−128, 127].
    Clamp,
}

impl StreamRefusal {
    /// What is wrong, in words.
    pub fn as_str(self) -> &'static str {
        match self {
            StreamRefusal::Shape => "a shape without rows or inputs, or short constants",
            StreamRefusal::Multiplier => "a negative requantization multiplier",
            StreamRefusal::LargeMultiplier => "a requantization multiplier of 32 or more",
            StreamRefusal::SmallMultiplier => "a requantization shift below -23",
            StreamRefusal::Bound => "an accumulator bound near 2^31",
            StreamRefusal::Clamp => "a clamp outside the int8 range",
        }
    }
}

/// A layer's geometry in the stream layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamShape {
    /// Groups of [`STREAM_ROWS`] output rows (the rows rounded up).
    pub groups: usize,
    /// Chunks of [`STREAM_CHUNK`] inputs (the inputs rounded up).
    pub chunks: usize,
}

impl StreamShape {
    /// The shape for `out_dim` rows of `in_dim` inputs.
    pub const fn new(in_dim: usize, out_dim: usize) -> Self {
        StreamShape {
            groups: out_dim.div_ceil(STREAM_ROWS),
            chunks: in_dim.div_ceil(STREAM_CHUNK),
        }
    }

    /// Words of the layer's stream.
    pub const fn words(&self) -> usize {
        self.groups * (2 * STREAM_ROWS * self.chunks + GROUP_CONSTANTS)
    }

    /// Words of the layer's hybrid stream ([`stream_words_hybrid`]).
    pub const fn hybrid_words(&self) -> usize {
        self.groups * (2 * STREAM_ROWS * self.chunks + HYBRID_CONSTANTS)
    }

    /// 16-bit input lanes the kernel reads (the inputs rounded up to a chunk; the lanes past
    /// the real inputs meet zero weights).
    pub const fn input_len(&self) -> usize {
        self.chunks * STREAM_CHUNK
    }

    /// 16-bit output lanes the kernel writes (the rows rounded up to a group).
    pub const fn output_len(&self) -> usize {
        self.groups * STREAM_ROWS
    }
}

/// One layer in the stream layout, as [`fully_connected_i8_stream`] takes it.
#[derive(Debug, Clone, Copy)]
pub struct StreamLayer<'a> {
    /// The words [`stream_words`] wrote.
    pub words: &'a [i32],
    /// Their geometry.
    pub shape: StreamShape,
    /// The clamp `(act_min, act_max)` where it is narrower than [−128, 127]; `None` for the
    /// full int8 range (the saturation alone).
    pub clamp: Option<(i32, i32)>,
}

/// One row's requantization, folded: `v = (SMMLA(acc', m, c)) >> k` is
/// `MBQM(acc, multiplier, shift) + output_offset`, with `acc' = acc · 2^j`.
struct Folded {
    /// Weights and bias scale (`acc' = acc · 2^j`).
    j: u32,
    /// The Q31 multiplier.
    m: i32,
    /// `2^(k−1) + output_offset · 2^k`.
    c: i32,
    /// The right shift after the high multiply.
    k: i32,
}

/// Folds one row's multiplier and shift (TFLite's single rounding:
/// `(acc · M + 2^(30 − shift)) >> (31 − shift)`) and the output offset, for an accumulator
/// bounded by `bound` in magnitude.
///
/// With `acc' = acc · 2^j` and `k = j − 1 − shift ≥ 1`, `31 − shift = 32 + k − j`, so
/// `⌊(acc·M + 2^(30−shift)) / 2^(31−shift)⌋ = ⌊(acc'·M + 2^(31+k)) / 2^(32+k)⌋
/// = ⌊(⌊acc'·M / 2^32⌋ + 2^(k−1)) / 2^k⌋` (2^(31+k) is a multiple of 2^32), which is SMMLA
/// (high word of the product plus a constant) then ASR. The output offset rides in the
/// constant as `offset · 2^k`. `j = max(0, 2 + shift)` makes `k ≥ 1`; `j > 0` is exact only
/// when `acc'` cannot wrap, hence the bound. For `j = 0` the identity holds for the wrapped
/// i32 accumulator itself, as TFLite computes it.
fn fold(
    multiplier: i32,
    shift: i32,
    output_offset: i32,
    bound: u64,
) -> Result<Folded, StreamRefusal> {
    if multiplier < 0 {
        return Err(StreamRefusal::Multiplier);
    }
    if shift > 5 {
        return Err(StreamRefusal::LargeMultiplier);
    }
    let j = (2 + shift).max(0) as u32;
    let k = j as i32 - 1 - shift;
    // |c| ≤ 2^(k−1) + 128 · 2^k ≤ 2^30 for k ≤ 22 (|output_offset| ≤ 128 from the clamp
    // check): the high word (|·| < 2^30) plus c never wraps.
    if k > 22 {
        return Err(StreamRefusal::SmallMultiplier);
    }
    if j > 0 && bound << j >= 1 << 31 {
        return Err(StreamRefusal::Bound);
    }
    let c = (1i64 << (k - 1)) + i64::from(output_offset) * (1i64 << k);
    Ok(Folded {
        j,
        m: multiplier,
        c: c as i32,
        k,
    })
}

/// Writes the stream words of one int8 FULLY_CONNECTED layer (row-major `[out_dim, in_dim]`
/// weights, the bias as little-endian i32 bytes or empty, the interpreter's zero points and
/// clamp, and each row's `(multiplier, shift)`, see [`row_requantization`]) through `emit`,
/// in order, and returns its shape; nothing is emitted when the layer is refused.
///
/// Per group of four rows: the four biases `(bias + input_offset · Σ_d W[r, d]) · 2^j`
/// (wrapping, as TFLite's i32 accumulator: the input offset is folded out of the loop); then
/// per chunk of four inputs `d`, for each row, the words `W[r, d] | W[r, d+1] << 16` and
/// `W[r, d+2] | W[r, d+3] << 16` (16-bit lanes, times 2^j); then `m0, c0, m1, c1`,
/// `m2, c2, m3, c3` and `k0..k3` (see [`fold`]). Rows and inputs past the layer's are zero.
pub fn stream_words(
    weights: &[i8],
    bias: &[u8],
    in_dim: usize,
    out_dim: usize,
    params: Int8FcParams,
    requantize: &dyn Fn(usize) -> Option<(i32, i32)>,
    emit: &mut dyn FnMut(i32),
) -> Result<StreamShape, StreamRefusal> {
    let shape = StreamShape::new(in_dim, out_dim);
    if in_dim == 0 || out_dim == 0 || weights.len() < in_dim * out_dim {
        return Err(StreamRefusal::Shape);
    }
    if !bias.is_empty() && bias.len() < 4 * out_dim {
        return Err(StreamRefusal::Shape);
    }
    let p = params;
    let int8 = -128..=127;
    if !int8.contains(&p.act_min) || !int8.contains(&p.act_max) {
        return Err(StreamRefusal::Clamp);
    }
    // |x + input_offset| for x in [−128, 127].
    let x_max = (i64::from(p.input_offset) - 128)
        .unsigned_abs()
        .max((i64::from(p.input_offset) + 127).unsigned_abs());
    // Fold every row first: a refusal emits nothing.
    let row = |r: usize| -> Result<(Folded, i64), StreamRefusal> {
        let w = &weights[r * in_dim..(r + 1) * in_dim];
        let b = bias
            .get(4 * r..4 * r + 4)
            .map_or(0, |b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        let abs: u64 = w.iter().map(|&v| u64::from(v.unsigned_abs())).sum();
        let sum: i64 = w.iter().map(|&v| i64::from(v)).sum();
        let bound = u64::from(b.unsigned_abs()) + abs * x_max;
        let (m, s) = requantize(r).ok_or(StreamRefusal::Shape)?;
        let f = match fold(m, s, p.output_offset, bound) {
            // A row without weights (a pruned unit; TF gives it a weight scale near 4·10^-9, so
            // a shift near −25) always gives the same output, TFLite's requantized bias,
            // computed here: it rides in the folded constant with a zero multiplier.
            Err(StreamRefusal::SmallMultiplier) if abs == 0 => {
                let y = multiply_by_quantized_multiplier(b, m, s).saturating_add(p.output_offset);
                fold(0, 0, y.max(p.act_min).min(p.act_max), 0)?
            }
            other => other?,
        };
        // The folded bias in wrapping i32 (for j > 0 the bound keeps it exact).
        let folded = (i64::from(b) + i64::from(p.input_offset) * sum) as i32;
        let scaled = i64::from(folded.wrapping_mul(1 << f.j));
        Ok((f, scaled))
    };
    for r in 0..out_dim {
        row(r)?;
    }
    let lane = |r: usize, d: usize, j: u32| -> u32 {
        if r < out_dim && d < in_dim {
            (i32::from(weights[r * in_dim + d]) << j) as u16 as u32
        } else {
            0
        }
    };
    for g in 0..shape.groups {
        let mut folded: [Option<(Folded, i64)>; STREAM_ROWS] = [None, None, None, None];
        for (i, f) in folded.iter_mut().enumerate() {
            let r = g * STREAM_ROWS + i;
            if r < out_dim {
                *f = Some(row(r)?);
            }
        }
        for f in &folded {
            emit(f.as_ref().map_or(0, |f| f.1 as i32));
        }
        for chunk in 0..shape.chunks {
            for (i, f) in folded.iter().enumerate() {
                let r = g * STREAM_ROWS + i;
                let j = f.as_ref().map_or(0, |f| f.0.j);
                let d = chunk * STREAM_CHUNK;
                for pair in [d, d + 2] {
                    emit((lane(r, pair, j) | lane(r, pair + 1, j) << 16) as i32);
                }
            }
        }
        for f in &folded {
            let (m, c) = f.as_ref().map_or((0, 0), |f| (f.0.m, f.0.c));
            emit(m);
            emit(c);
        }
        for f in &folded {
            emit(f.as_ref().map_or(0, |f| f.0.k));
        }
    }
    Ok(shape)
}

/// Row `r`'s `(multiplier, shift)` of a [`Requantize`] (`None` past per-channel tables).
pub fn row_requantization(requantize: Requantize<'_>, r: usize) -> Option<(i32, i32)> {
    match requantize {
        Requantize::PerTensor { multiplier, shift } => Some((multiplier, shift)),
        Requantize::PerChannel {
            multipliers,
            shifts,
        } => Some((*multipliers.get(r)?, i32::from(*shifts.get(r)?))),
    }
}

/// Int8 FULLY_CONNECTED on a stream layer: `x` holds the int8 inputs widened to i16 (at
/// least `shape.input_len()` lanes; those past the layer's inputs may hold anything), `y`
/// receives the int8 outputs as i16, `shape.output_len()` lanes (those past the layer's rows
/// hold the clamp of a zero accumulator). A layer whose words do not match its shape, or
/// buffers too short, leave `y` untouched.
#[inline(always)]
pub fn fully_connected_i8_stream(x: &[i16], y: &mut [i16], layer: &StreamLayer<'_>) {
    let s = layer.shape;
    if s.groups == 0
        || s.chunks == 0
        || layer.words.len() != s.words()
        || x.len() < s.input_len()
        || y.len() < s.output_len()
    {
        return;
    }
    #[cfg(tflite_arm_dsp)]
    {
        // LDRD and STRD need word alignment.
        if (x.as_ptr() as usize).is_multiple_of(4) && (y.as_ptr() as usize).is_multiple_of(4) {
            let (lo, hi) = layer.clamp.unwrap_or((-128, 127));
            let mut a = asm::Args {
                w: layer.words.as_ptr(),
                x: x.as_ptr(),
                // SAFETY: input_len() ≤ x.len(): one past the read lanes, in the slice.
                x_end: unsafe { x.as_ptr().add(s.input_len()) },
                y: y.as_mut_ptr().cast(),
                // SAFETY: words() = words.len(): the end of the slice.
                w_end: unsafe { layer.words.as_ptr().add(s.words()) },
                rem: (s.chunks % 4) as u32,
                lo: super::simd::pack2(lo),
                hi: super::simd::pack2(hi),
                clamp: u32::from(layer.clamp.is_some()),
                scale: 0,
                max: 0,
            };
            // SAFETY: the words hold `groups` whole groups of `chunks` chunks (checked
            // above), x has input_len() lanes and y output_len() lanes, both word-aligned;
            // `a` is a valid exclusive reference.
            unsafe { asm::fc_stream(&mut a) };
            return;
        }
    }
    portable(x, y, layer);
}

/// The kernel's arithmetic in Rust, in the same order: the host's path, and the board's for
/// unaligned buffers.
#[inline(never)]
fn portable(x: &[i16], y: &mut [i16], layer: &StreamLayer<'_>) {
    let s = layer.shape;
    let mut words = layer.words.iter().map(|&w| w as u32);
    let mut next = || words.next().unwrap_or(0);
    for g in 0..s.groups {
        let mut acc = [0i32; STREAM_ROWS];
        for a in acc.iter_mut() {
            *a = next() as i32;
        }
        for chunk in x[..s.input_len()].chunks_exact(STREAM_CHUNK) {
            for a in acc.iter_mut() {
                *a = smlad(*a, next(), chunk[0], chunk[1]);
                *a = smlad(*a, next(), chunk[2], chunk[3]);
            }
        }
        let mut mc = [(0i32, 0i32); STREAM_ROWS];
        for v in mc.iter_mut() {
            *v = (next() as i32, next() as i32);
        }
        let (lo, hi) = layer.clamp.unwrap_or((-128, 127));
        for (r, (&a, &(m, c))) in acc.iter().zip(&mc).enumerate() {
            let k = next();
            let high = ((i64::from(a) * i64::from(m)) >> 32) as i32;
            let v = (high.wrapping_add(c) >> (k & 31)).clamp(-128, 127);
            y[g * STREAM_ROWS + r] = v.max(lo).min(hi) as i16;
        }
    }
}

/// Writes the hybrid stream words of one FULLY_CONNECTED layer with int8 weights and float
/// activations (row-major `[out_dim, in_dim]` weights; each row's weight scale `scale(r)`,
/// per tensor or per channel, and float bias `bias(r)`, 0.0 without one) through `emit`.
///
/// Per group of four rows: four zero initial sums; per chunk of four inputs, for each row,
/// the words `W[r, d] | W[r, d+1] << 16` and `W[r, d+2] | W[r, d+3] << 16`; then the four
/// rows' scales and biases as f32 bits. Rows and inputs past the layer's are zero.
pub fn stream_words_hybrid(
    weights: &[i8],
    scale: &dyn Fn(usize) -> f32,
    bias: &dyn Fn(usize) -> f32,
    in_dim: usize,
    out_dim: usize,
    emit: &mut dyn FnMut(i32),
) -> Result<StreamShape, StreamRefusal> {
    let shape = StreamShape::new(in_dim, out_dim);
    if in_dim == 0 || out_dim == 0 || weights.len() < in_dim * out_dim {
        return Err(StreamRefusal::Shape);
    }
    let lane = |r: usize, d: usize| -> u32 {
        if r < out_dim && d < in_dim {
            i32::from(weights[r * in_dim + d]) as u16 as u32
        } else {
            0
        }
    };
    for g in 0..shape.groups {
        let rows = g * STREAM_ROWS..(g + 1) * STREAM_ROWS;
        for _ in rows.clone() {
            emit(0);
        }
        for chunk in 0..shape.chunks {
            let d = chunk * STREAM_CHUNK;
            for r in rows.clone() {
                emit((lane(r, d) | lane(r, d + 1) << 16) as i32);
                emit((lane(r, d + 2) | lane(r, d + 3) << 16) as i32);
            }
        }
        for r in rows.clone() {
            emit(if r < out_dim {
                scale(r).to_bits() as i32
            } else {
                0
            });
        }
        for r in rows {
            emit(if r < out_dim {
                bias(r).to_bits() as i32
            } else {
                0
            });
        }
    }
    Ok(shape)
}

/// One hybrid layer in the stream layout, as [`fully_connected_hybrid_stream`] takes it.
#[derive(Debug, Clone, Copy)]
pub struct HybridLayer<'a> {
    /// The words [`stream_words_hybrid`] wrote.
    pub words: &'a [i32],
    /// Their geometry.
    pub shape: StreamShape,
    /// The layer's inputs and rows (at most the shape's, and more than one group less).
    pub in_dim: usize,
    pub out_dim: usize,
    /// How each input row is quantized.
    pub mode: InputQuantization,
    /// The fused activation.
    pub activation: FloatActivation,
    /// RELU may run on the bits (a set sign bit means below zero) when the input's scaling
    /// factor is at most this: then every `sf · s_w` is finite (at most 2^127), so no
    /// `bias + acc · (sf · s_w)` is NaN, and no bias is −0.0, so none is −0.0 either. 0.0
    /// (never) for a layer with a −0.0 bias, a non-finite constant, or another activation.
    /// See [`relu_bits_bound`].
    pub relu_bits_below: f32,
}

/// [`HybridLayer::relu_bits_below`] for a layer's per-row weight scales and biases.
pub fn relu_bits_bound(
    activation: FloatActivation,
    rows: usize,
    scale: &dyn Fn(usize) -> f32,
    bias: &dyn Fn(usize) -> f32,
) -> f32 {
    let mut max_scale = 0f32;
    for r in 0..rows {
        let (s, b) = (scale(r), bias(r));
        if !s.is_finite() || !b.is_finite() || (b == 0.0 && b.is_sign_negative()) {
            return 0.0;
        }
        max_scale = max_scale.max(libm::fabsf(s));
    }
    if activation != FloatActivation::Relu {
        return 0.0;
    }
    if max_scale == 0.0 {
        return f32::MAX;
    }
    // 2^127 / max_scale, rounded down: sf ≤ it gives sf · s_w ≤ 2^127 exactly, so the
    // rounded product is finite.
    // 2^127 exactly.
    let two_127 = f64::from_bits(0x47e0_0000_0000_0000);
    let t = (two_127 / f64::from(max_scale)).min(f64::from(f32::MAX));
    let mut bound = t as f32;
    if f64::from(bound) > t {
        bound = f32::from_bits(bound.to_bits() - 1);
    }
    bound
}

impl HybridLayer<'_> {
    /// Row `r`'s (scale, bias) from the words.
    fn constants(&self, r: usize) -> (f32, f32) {
        let per_group = 2 * STREAM_ROWS * self.shape.chunks + HYBRID_CONSTANTS;
        let at = (r / STREAM_ROWS) * per_group + per_group - 2 * STREAM_ROWS + r % STREAM_ROWS;
        let word = |i: usize| f32::from_bits(self.words.get(i).map_or(0, |&w| w as u32));
        (word(at), word(at + STREAM_ROWS))
    }
}

/// Hybrid FULLY_CONNECTED (batch 1) on a stream layer, TFLite's `EvalHybridDense` bit for
/// bit (as [`fully_connected_hybrid`](super::fully_connected_hybrid)): `x` (at least
/// `in_dim` floats) is quantized by [`quantize_row_offset_nonzero`] into `lanes` (at least
/// `shape.input_len()`; the lanes past `in_dim` meet zero weights), the sums run on the
/// 16-bit weights, and `y[r] = act(bias[r] + (f32)acc[r] · (scale · s_w[r]))` for the
/// `out_dim` rows. With `y` as long as `shape.output_len()`, the four rows of each group are
/// stored at once (the rows past `out_dim` get values no layer reads); with a shorter `y`,
/// nothing past
/// `out_dim` is written (the last group goes through a copy). An input that is zero
/// everywhere gives `act(bias)` (then nothing past `out_dim` is written). A layer whose words
/// or sizes do not fit leaves `y` untouched.
pub fn fully_connected_hybrid_stream(
    x: &[f32],
    lanes: &mut [i16],
    y: &mut [f32],
    layer: &HybridLayer<'_>,
) {
    fully_connected_hybrid_stream_ranged(x, lanes, y, layer, None);
}

/// [`fully_connected_hybrid_stream`] that also passes the range along: with `x_max` the
/// largest input's bits of an input that is all +0.0 or more (no NaN, no −0.0: what a
/// previous call returned for exactly this `x`), the quantizer skips its pass over the row;
/// the result is the largest output's bits when the RELU ran on the bits (every output,
/// padding rows included, is then +0.0 or more, no NaN), else `None`.
#[inline(always)]
pub fn fully_connected_hybrid_stream_ranged(
    x: &[f32],
    lanes: &mut [i16],
    y: &mut [f32],
    layer: &HybridLayer<'_>,
    x_max: Option<u32>,
) -> Option<u32> {
    let s = layer.shape;
    let (n, rows) = (layer.in_dim, layer.out_dim);
    if n == 0
        || rows == 0
        || n > s.input_len()
        || rows > s.output_len()
        || rows + STREAM_ROWS <= s.output_len()
        || layer.words.len() != s.hybrid_words()
        || x.len() < n
        || lanes.len() < s.input_len()
        || y.len() < rows
    {
        return None;
    }
    let x = &x[..n];
    let q = &mut lanes[..n];
    let scale = match x_max {
        Some(m) => quantize_row_offset_nonnegative(x, q, layer.mode, m),
        None => quantize_row_offset_nonzero(x, q, layer.mode),
    };
    let Some(scale) = scale else {
        // Zero everywhere (either sign).
        for (r, y) in y[..rows].iter_mut().enumerate() {
            *y = layer.activation.apply(layer.constants(r).1);
        }
        return None;
    };
    let lanes = &lanes[..s.input_len()];
    if y.len() >= s.output_len() {
        return groups_hybrid(lanes, layer.words, &mut y[..s.output_len()], scale, layer);
    }
    partial_groups(lanes, y, scale, layer)
}

/// The hybrid groups into a `y` shorter than whole groups: whole groups straight in, the
/// last one through four floats here (out of line: the usual padded call keeps no copy).
#[inline(never)]
fn partial_groups(
    lanes: &[i16],
    y: &mut [f32],
    scale: f32,
    layer: &HybridLayer<'_>,
) -> Option<u32> {
    let (s, rows) = (layer.shape, layer.out_dim);
    let whole = rows / STREAM_ROWS;
    let per_group = s.hybrid_words() / s.groups;
    let (head, tail) = layer.words.split_at(whole * per_group);
    let head_max = groups_hybrid(lanes, head, &mut y[..whole * STREAM_ROWS], scale, layer);
    if tail.is_empty() {
        return head_max;
    }
    let mut last = [0f32; STREAM_ROWS];
    let tail_ran = groups_hybrid(lanes, tail, &mut last, scale, layer);
    let k = rows - whole * STREAM_ROWS;
    y[whole * STREAM_ROWS..rows].copy_from_slice(&last[..k]);
    // The maximum of the rows kept (the copy's other lanes are gone); both parts must have
    // had the RELU on the bits (the head only when there is one).
    tail_ran?;
    let tail_max = last[..k].iter().map(|v| v.to_bits()).max()?;
    match (head.is_empty(), head_max) {
        (true, _) => Some(tail_max),
        (false, Some(h)) => Some(h.max(tail_max)),
        (false, None) => None,
    }
}

/// The hybrid groups in `words` (whole groups; `y` four floats per group); the largest
/// output's bits when the RELU ran on the bits (`None` otherwise, and for no groups).
fn groups_hybrid(
    lanes: &[i16],
    words: &[i32],
    y: &mut [f32],
    scale: f32,
    layer: &HybridLayer<'_>,
) -> Option<u32> {
    if words.is_empty() {
        return None;
    }
    let (lo, hi, clamp) = match layer.activation {
        FloatActivation::None => (f32::NEG_INFINITY, f32::INFINITY, 0),
        FloatActivation::Relu if scale <= layer.relu_bits_below => (0.0, f32::INFINITY, 3),
        FloatActivation::Relu => (0.0, f32::INFINITY, 1),
        FloatActivation::ReluN1To1 => (-1.0, 1.0, 2),
        FloatActivation::Relu6 => (0.0, 6.0, 2),
    };
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    {
        // LDRD needs word-aligned lanes (f32 is aligned already).
        if (lanes.as_ptr() as usize).is_multiple_of(4) {
            let mut a = asm::Args {
                w: words.as_ptr(),
                x: lanes.as_ptr(),
                // SAFETY: one past the lanes' end, in the slice's allocation.
                x_end: unsafe { lanes.as_ptr().add(lanes.len()) },
                y: y.as_mut_ptr().cast(),
                // SAFETY: one past the words' end.
                w_end: unsafe { words.as_ptr().add(words.len()) },
                rem: (layer.shape.chunks % 4) as u32,
                lo: lo.to_bits(),
                hi: hi.to_bits(),
                clamp,
                scale: scale.to_bits(),
                max: 0,
            };
            // SAFETY: `words` holds whole hybrid groups of `chunks` chunks (its length is a
            // multiple of the group's, checked by the caller), the lanes are `chunks` whole
            // chunks, word-aligned, and `y` has four floats per group; `a` is a valid
            // exclusive reference.
            unsafe { asm::fc_stream_hybrid(&mut a) };
            return (clamp == 3).then_some(a.max);
        }
    }
    groups_hybrid_portable(lanes, words, y, scale, (lo, hi, clamp))
}

/// [`groups_hybrid`]'s arithmetic in Rust (the host's path; the board's for unaligned lanes),
/// out of line so that the assembly's caller keeps a small frame.
#[inline(never)]
fn groups_hybrid_portable(
    lanes: &[i16],
    words: &[i32],
    y: &mut [f32],
    scale: f32,
    (lo, hi, clamp): (f32, f32, u32),
) -> Option<u32> {
    let mut max = 0u32;
    let mut it = words.iter().map(|&w| w as u32);
    let mut next = || it.next().unwrap_or(0);
    for y in y.chunks_exact_mut(STREAM_ROWS) {
        let mut acc = [0i32; STREAM_ROWS];
        for a in acc.iter_mut() {
            *a = next() as i32;
        }
        for chunk in lanes.chunks_exact(STREAM_CHUNK) {
            for a in acc.iter_mut() {
                *a = smlad(*a, next(), chunk[0], chunk[1]);
                *a = smlad(*a, next(), chunk[2], chunk[3]);
            }
        }
        let mut scales = [0f32; STREAM_ROWS];
        for v in scales.iter_mut() {
            *v = f32::from_bits(next());
        }
        for ((y, &a), &w) in y.iter_mut().zip(&acc).zip(&scales) {
            let v = f32::from_bits(next()) + a as f32 * (scale * w);
            if clamp == 3 {
                let b = v.to_bits();
                let b = b & !(((b as i32) >> 31) as u32);
                max = max.max(b);
                *y = f32::from_bits(b);
                continue;
            }
            *y = if v < lo {
                lo
            } else if v > hi {
                hi
            } else {
                v
            };
        }
    }
    (clamp == 3).then_some(max)
}

/// SMLAD: `acc + w.lo · x0 + w.hi · x1`, wrapping.
fn smlad(acc: i32, w: u32, x0: i16, x1: i16) -> i32 {
    acc.wrapping_add(i32::from(w as u16 as i16) * i32::from(x0))
        .wrapping_add(i32::from((w >> 16) as u16 as i16) * i32::from(x1))
}

#[cfg(tflite_arm_dsp)]
#[allow(unsafe_code)]
mod asm {
    /// The call's arguments (offsets fixed: the assembly reads them).
    #[repr(C)]
    pub(super) struct Args {
        /// The first group's words, and the end of the last one's.
        pub w: *const i32,
        /// The 16-bit input lanes, and the end of the chunks.
        pub x: *const i16,
        pub x_end: *const i16,
        /// Where the first group's four outputs go (i16 lanes or f32).
        pub y: *mut u8,
        pub w_end: *const i32,
        /// The chunk count mod 4: where each group's loop enters the four unrolled chunks.
        pub rem: u32,
        /// int8: the clamp bounds in both 16-bit lanes; float: the bounds' bits.
        pub lo: u32,
        pub hi: u32,
        /// int8: non-zero to apply `lo`/`hi` after the saturation. Float: 0 no clamp, 1
        /// the lower bound only, 2 both, 3 RELU on the bits (no −0.0 or NaN possible).
        pub clamp: u32,
        /// Float: the input's scaling factor (bits).
        pub scale: u32,
        /// Out, float with `clamp` 3: the largest output's bits (all are non-negative).
        pub max: u32,
    }

    /// Saves registers, copies the per-call arguments into the frame ([sp] y, [sp+4]
    /// w_end, [sp+8] the loop entry for the chunk count mod 4 with the Thumb bit,
    /// [sp+12] lo, [sp+16] hi, [sp+20] clamp, [sp+24] the running maximum, 0, [sp+28]
    /// the arguments' address) and loads r0 = w, r1 = x, r3 = x_end.
    macro_rules! prologue {
        () => {
            concat!(
                "push {{r4-r11, lr}}\n",
                "sub sp, sp, #32\n",
                "str r0, [sp, #28]\n",
                "movs r2, #0\n",
                "str r2, [sp, #24]\n",
                "ldr r2, [r0, #12]\n",
                "str r2, [sp, #0]\n",
                "ldr r2, [r0, #16]\n",
                "str r2, [sp, #4]\n",
                "ldr r2, [r0, #20]\n",
                "adr.w r8, 5f\n",
                "cmp r2, #3\n",
                "it eq\n",
                "adreq.w r8, 6f\n",
                "cmp r2, #2\n",
                "it eq\n",
                "adreq.w r8, 7f\n",
                "cmp r2, #1\n",
                "it eq\n",
                "adreq.w r8, 8f\n",
                "orr r8, r8, #1\n",
                "str r8, [sp, #8]\n",
                "ldr r2, [r0, #24]\n",
                "str r2, [sp, #12]\n",
                "ldr r2, [r0, #28]\n",
                "str r2, [sp, #16]\n",
                "ldr r2, [r0, #32]\n",
                "str r2, [sp, #20]\n",
                "ldr r1, [r0, #4]\n",
                "ldr r3, [r0, #8]\n",
                "ldr r0, [r0, #0]\n",
            )
        };
    }

    /// One chunk: two input words (four 16-bit lanes) against two words per row.
    macro_rules! chunk {
        () => {
            concat!(
                "ldrd r8, r9, [r2], #8\n",
                "ldm r0!, {{r10, r11, r12, lr}}\n",
                "smlad r4, r10, r8, r4\n",
                "smlad r4, r11, r9, r4\n",
                "smlad r5, r12, r8, r5\n",
                "smlad r5, lr, r9, r5\n",
                "ldm r0!, {{r10, r11, r12, lr}}\n",
                "smlad r6, r10, r8, r6\n",
                "smlad r6, r11, r9, r6\n",
                "smlad r7, r12, r8, r7\n",
                "smlad r7, lr, r9, r7\n",
            )
        };
    }

    /// Label 1: a group starts (its four initial sums into r4-r7, the input cursor r2 back
    /// to the start, the jump to the loop entry); labels 5 to 8: the four chunks of a loop
    /// turn (a chunk count `c` enters at the `c mod 4`-th from the end, so the first turn
    /// runs the remainder); after the loop the group's constants follow in the words.
    macro_rules! group_loop {
        () => {
            concat!(
                "1:\n",
                "ldm r0!, {{r4-r7}}\n",
                "mov r2, r1\n",
                "ldr pc, [sp, #8]\n",
                "5:\n",
                chunk!(),
                "6:\n",
                chunk!(),
                "7:\n",
                chunk!(),
                "8:\n",
                chunk!(),
                "cmp r2, r3\n",
                "bne 5b\n",
            )
        };
    }

    /// After a group's epilogue: the next group, or the end.
    macro_rules! next_group {
        () => {
            concat!(
                "ldr r8, [sp, #4]\n",
                "cmp r0, r8\n",
                "bne 1b\n",
                "add sp, sp, #32\n",
                "pop {{r4-r11, pc}}\n",
            )
        };
    }

    /// [`next_group`] that also writes the running maximum to the arguments at the end.
    macro_rules! next_group_max {
        () => {
            concat!(
                "ldr r8, [sp, #4]\n",
                "cmp r0, r8\n",
                "bne 1b\n",
                "ldr r2, [sp, #28]\n",
                "ldr r3, [sp, #24]\n",
                "str r3, [r2, #40]\n",
                "add sp, sp, #32\n",
                "pop {{r4-r11, pc}}\n",
            )
        };
    }

    /// The hybrid epilogue's lower bound: `v < lo → lo` for s8-s11 (lo in s13; a NaN fails
    /// the compare and passes).
    macro_rules! lower_clamp {
        () => {
            concat!(
                "vcmp.f32 s8, s13\n",
                "vmrs APSR_nzcv, fpscr\n",
                "it mi\n",
                "vmovmi.f32 s8, s13\n",
                "vcmp.f32 s9, s13\n",
                "vmrs APSR_nzcv, fpscr\n",
                "it mi\n",
                "vmovmi.f32 s9, s13\n",
                "vcmp.f32 s10, s13\n",
                "vmrs APSR_nzcv, fpscr\n",
                "it mi\n",
                "vmovmi.f32 s10, s13\n",
                "vcmp.f32 s11, s13\n",
                "vmrs APSR_nzcv, fpscr\n",
                "it mi\n",
                "vmovmi.f32 s11, s13\n",
            )
        };
    }

    /// The int8 layer: each group's chunks (four per loop turn), then the requantization
    /// of its four rows (SMMLA, ASR, SSAT; the clamp on packed lanes with SSUB16/SEL) and
    /// one STRD of the four 16-bit outputs (the clamp's code reached through an address the
    /// prologue stored). Naked: it needs all 14 usable registers (r7, the Thumb frame
    /// pointer, included).
    ///
    /// # Safety
    /// `a.w .. a.w_end` must hold whole int8 groups for the chunk count
    /// `(a.x_end − a.x) / 4` (at least one), `a.x` readable and `a.y` writable for 4 lanes
    /// per chunk and per group, both word-aligned.
    #[unsafe(naked)]
    pub(super) unsafe extern "C" fn fc_stream(a: *mut Args) {
        core::arch::naked_asm!(
            prologue!(),
            // The epilogue's way for the clamp, at [sp+20] (Thumb bit set): straight to the
            // store (2), or through the clamp (13).
            "ldr r2, [sp, #20]",
            "adr.w r8, 2f",
            "adr.w r9, 13f",
            "cmp r2, #0",
            "it ne",
            "movne r8, r9",
            "orr r8, r8, #1",
            "str r8, [sp, #20]",
            group_loop!(),
            // Requantize the four rows.
            "ldm r0!, {{r8-r11}}",
            "smmla r4, r4, r8, r9",
            "smmla r5, r5, r10, r11",
            "ldm r0!, {{r8-r11}}",
            "smmla r6, r6, r8, r9",
            "smmla r7, r7, r10, r11",
            "ldm r0!, {{r8-r11}}",
            "asr r4, r4, r8",
            "asr r5, r5, r9",
            "asr r6, r6, r10",
            "asr r7, r7, r11",
            "ssat r4, #8, r4",
            "ssat r5, #8, r5",
            "ssat r6, #8, r6",
            "ssat r7, #8, r7",
            "pkhbt r4, r4, r5, lsl #16",
            "pkhbt r6, r6, r7, lsl #16",
            "ldr pc, [sp, #20]",
            "13:",
            "ldr r8, [sp, #12]",
            "ssub16 r9, r4, r8",
            "sel r4, r4, r8",
            "ssub16 r9, r6, r8",
            "sel r6, r6, r8",
            "ldr r8, [sp, #16]",
            "ssub16 r9, r8, r4",
            "sel r4, r4, r8",
            "ssub16 r9, r8, r6",
            "sel r6, r6, r8",
            "2:",
            "ldr r8, [sp, #0]",
            "strd r4, r6, [r8], #8",
            "str r8, [sp, #0]",
            next_group!(),
        )
    }

    /// The hybrid layer: the same groups over the quantized input (initial sums zero), then
    /// per row `bias + (f32)acc · (scale · s_w)` (VCVT, VMUL, VMLA: VFPv4's VMLA rounds the
    /// product before the sum, as the separate operations of the reference do), the clamp
    /// (`v < lo → lo`, then `v > hi → hi`; NaN passes both) and one VSTM of the four floats.
    /// s12-s14 hold scale, lo and hi (caller-saved registers: no VPUSH). Each group's
    /// epilogue jumps to its clamp's code through an address the prologue stored.
    ///
    /// # Safety
    /// As [`fc_stream`], with hybrid groups and `a.y` writable for 4 floats per group.
    #[cfg(target_abi = "eabihf")]
    #[unsafe(naked)]
    pub(super) unsafe extern "C" fn fc_stream_hybrid(a: *mut Args) {
        core::arch::naked_asm!(
            ".fpu fpv4-sp-d16",
            "vldr s12, [r0, #36]",
            "vldr s13, [r0, #24]",
            "vldr s14, [r0, #28]",
            prologue!(),
            // The epilogue's way for the clamp mode, at [sp+20] (Thumb bit set): 0 the store
            // (2), 1 the lower bound (13), 2 both bounds (14), 3 RELU on the bits (9).
            "ldr r2, [sp, #20]",
            "adr.w r8, 2f",
            "cmp r2, #1",
            "it eq",
            "adreq.w r8, 13f",
            "cmp r2, #2",
            "it eq",
            "adreq.w r8, 14f",
            "cmp r2, #3",
            "it eq",
            "adreq.w r8, 9f",
            "orr r8, r8, #1",
            "str r8, [sp, #20]",
            group_loop!(),
            "vmov s0, s1, r4, r5",
            "vmov s2, s3, r6, r7",
            "vcvt.f32.s32 s0, s0",
            "vcvt.f32.s32 s1, s1",
            "vcvt.f32.s32 s2, s2",
            "vcvt.f32.s32 s3, s3",
            "vldmia r0!, {{s4-s11}}",
            "vmul.f32 s4, s12, s4",
            "vmul.f32 s5, s12, s5",
            "vmul.f32 s6, s12, s6",
            "vmul.f32 s7, s12, s7",
            "vmla.f32 s8, s0, s4",
            "vmla.f32 s9, s1, s5",
            "vmla.f32 s10, s2, s6",
            "vmla.f32 s11, s3, s7",
            "ldr pc, [sp, #20]",
            "13:",
            lower_clamp!(),
            "b 2f",
            "14:",
            lower_clamp!(),
            "vcmp.f32 s8, s14",
            "vmrs APSR_nzcv, fpscr",
            "it gt",
            "vmovgt.f32 s8, s14",
            "vcmp.f32 s9, s14",
            "vmrs APSR_nzcv, fpscr",
            "it gt",
            "vmovgt.f32 s9, s14",
            "vcmp.f32 s10, s14",
            "vmrs APSR_nzcv, fpscr",
            "it gt",
            "vmovgt.f32 s10, s14",
            "vcmp.f32 s11, s14",
            "vmrs APSR_nzcv, fpscr",
            "it gt",
            "vmovgt.f32 s11, s14",
            "2:",
            "ldr r8, [sp, #0]",
            "vstmia r8!, {{s8-s11}}",
            "str r8, [sp, #0]",
            next_group_max!(),
            // RELU on the bits (the caller proved no −0.0 or NaN can occur): a set sign bit
            // means below zero, which becomes +0.0; the outputs' maximum (as unsigned bits:
            // all are non-negative) rides along for the next layer's quantizer.
            "9:",
            "vmov r4, r5, s8, s9",
            "vmov r6, r7, s10, s11",
            "bic r4, r4, r4, asr #31",
            "bic r5, r5, r5, asr #31",
            "bic r6, r6, r6, asr #31",
            "bic r7, r7, r7, asr #31",
            "ldr r8, [sp, #0]",
            "stmia r8!, {{r4-r7}}",
            "str r8, [sp, #0]",
            "ldr r2, [sp, #24]",
            "cmp r4, r2",
            "it hi",
            "movhi r2, r4",
            "cmp r5, r2",
            "it hi",
            "movhi r2, r5",
            "cmp r6, r2",
            "it hi",
            "movhi r2, r6",
            "cmp r7, r2",
            "it hi",
            "movhi r2, r7",
            "str r2, [sp, #24]",
            next_group_max!(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::fully_connected_i8;
    use super::*;
    use crate::micro::fixed_point::quantize_multiplier;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn i8(&mut self) -> i8 {
            self.next() as i8
        }
        fn range(&mut self, lo: i32, hi: i32) -> i32 {
            lo + (self.next() % (hi - lo + 1) as u64) as i32
        }
    }

    /// Builds the stream of a layer, runs it, and compares every row with
    /// `fully_connected_i8` (the reference kernel).
    #[allow(clippy::too_many_arguments)]
    fn check(
        w: &[i8],
        bias: Option<&[i32]>,
        x: &[i8],
        in_dim: usize,
        out_dim: usize,
        params: Int8FcParams,
        rq: Requantize<'_>,
    ) -> Result<(), StreamRefusal> {
        let mut words = Vec::new();
        let bias_bytes: Vec<u8> = bias
            .map(|b| b.iter().flat_map(|v| v.to_le_bytes()).collect())
            .unwrap_or_default();
        let per_row = |r| row_requantization(rq, r);
        let shape = stream_words(
            w,
            &bias_bytes,
            in_dim,
            out_dim,
            params,
            &per_row,
            &mut |v| words.push(v),
        )?;
        assert_eq!(words.len(), shape.words());
        let clamp = (params.act_min != -128 || params.act_max != 127)
            .then_some((params.act_min, params.act_max));
        let layer = StreamLayer {
            words: &words,
            shape,
            clamp,
        };
        // Lanes past the inputs hold garbage: the zero weights must ignore it.
        let mut xs = vec![0x5a5ai16; shape.input_len()];
        for (l, &v) in xs.iter_mut().zip(x) {
            *l = i16::from(v);
        }
        let mut y = vec![0x7777i16; shape.output_len() + 1];
        fully_connected_i8_stream(&xs, &mut y, &layer);
        let mut want = vec![0i8; out_dim];
        fully_connected_i8(x, w, &bias_bytes, &mut want, in_dim, out_dim, params, rq);
        for r in 0..out_dim {
            assert_eq!(
                y[r],
                i16::from(want[r]),
                "row {r} of {out_dim}x{in_dim}, {params:?}"
            );
        }
        assert_eq!(y[shape.output_len()], 0x7777, "wrote past the output lanes");
        Ok(())
    }

    #[test]
    fn stream_equals_the_reference_kernel_on_random_layers() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut checked = 0;
        for case in 0..600 {
            let in_dim = 1 + (rng.next() % 40) as usize + if case % 7 == 0 { 90 } else { 0 };
            let out_dim = 1 + (rng.next() % 13) as usize;
            let w: Vec<i8> = (0..in_dim * out_dim).map(|_| rng.i8()).collect();
            let x: Vec<i8> = (0..in_dim).map(|_| rng.i8()).collect();
            let bias: Vec<i32> = (0..out_dim).map(|_| rng.range(-40_000, 40_000)).collect();
            let lo = if case % 3 == 0 {
                rng.range(-128, 20)
            } else {
                -128
            };
            let hi = if case % 5 == 0 {
                rng.range(lo, 127)
            } else {
                127
            };
            let params = Int8FcParams {
                input_offset: rng.range(-127, 128),
                output_offset: rng.range(-128, 127),
                act_min: lo,
                act_max: hi,
            };
            // Real multipliers from 2^-20 to 4: every shift the fold handles, k = 0 rows
            // (shift −1) and left shifts included.
            let mut real = || 2f64.powf(f64::from(rng.range(-2000, 200)) / 100.0);
            let (mults, shifts): (Vec<i32>, Vec<i8>) = (0..out_dim)
                .map(|_| {
                    let (m, s) = quantize_multiplier(real());
                    (m, s as i8)
                })
                .unzip();
            let (pm, ps) = quantize_multiplier(real());
            let rq = if case % 2 == 0 {
                Requantize::PerChannel {
                    multipliers: &mults,
                    shifts: &shifts,
                }
            } else {
                Requantize::PerTensor {
                    multiplier: pm,
                    shift: ps,
                }
            };
            let b = (case % 4 != 3).then_some(&bias[..]);
            if check(&w, b, &x, in_dim, out_dim, params, rq).is_ok() {
                checked += 1;
            }
        }
        assert!(
            checked > 550,
            "only {checked} of 600 layers took the stream"
        );
    }

    /// Pruned units (rows of zero weights) with multipliers too small for the fold (shifts
    /// −24 to −31, TF's scales for them) and biases up to ±2^31: the layer takes the stream,
    /// each such row its constant output, and every row equals the reference kernel's.
    #[test]
    fn rows_without_weights_take_the_stream_whatever_their_multiplier() {
        let mut rng = Rng(0x5851_f42d_4c95_7f2d);
        for case in 0..200 {
            let (in_dim, out_dim) = (
                1 + (rng.next() % 20) as usize,
                2 + (rng.next() % 9) as usize,
            );
            let mut w: Vec<i8> = (0..in_dim * out_dim).map(|_| rng.i8()).collect();
            let pruned = |r: usize| r % 3 == 1;
            for r in (0..out_dim).filter(|&r| pruned(r)) {
                w[r * in_dim..(r + 1) * in_dim].fill(0);
            }
            let bias: Vec<i32> = (0..out_dim)
                .map(|r| {
                    if pruned(r) && case % 2 == 0 {
                        rng.next() as i32
                    } else {
                        rng.range(-40_000, 40_000)
                    }
                })
                .collect();
            let x: Vec<i8> = (0..in_dim).map(|_| rng.i8()).collect();
            let (mults, shifts): (Vec<i32>, Vec<i8>) = (0..out_dim)
                .map(|r| {
                    let e = if pruned(r) {
                        rng.range(-3100, -2400)
                    } else {
                        rng.range(-1500, 0)
                    };
                    let (m, s) = quantize_multiplier(2f64.powf(f64::from(e) / 100.0));
                    (m, s as i8)
                })
                .unzip();
            let params = Int8FcParams {
                input_offset: rng.range(-127, 128),
                output_offset: rng.range(-128, 127),
                act_min: if case % 3 == 0 { 0 } else { -128 },
                act_max: 127,
            };
            let rq = Requantize::PerChannel {
                multipliers: &mults,
                shifts: &shifts,
            };
            check(&w, Some(&bias), &x, in_dim, out_dim, params, rq)
                .unwrap_or_else(|e| panic!("case {case}: refused: {}", e.as_str()));
        }
        // With a weight left in the row, the small multiplier is still refused.
        let p = Int8FcParams {
            input_offset: 0,
            output_offset: 0,
            act_min: -128,
            act_max: 127,
        };
        let rq = Requantize::PerTensor {
            multiplier: 1 << 30,
            shift: -26,
        };
        assert_eq!(
            check(&[0, 1], Some(&[5]), &[3, 4], 2, 1, p, rq),
            Err(StreamRefusal::SmallMultiplier)
        );
    }

    #[test]
    fn ties_and_extremes_round_as_the_reference() {
        // One input, weight 1: the accumulator is exactly x + offset + bias, so every
        // accumulator value near the rounding ties of a shift can be aimed at.
        for shift in [-1, -2, -3, -9, -23, 0, 1, 5] {
            for m in [1 << 30, (1 << 30) + 1, i32::MAX, 1_717_986_918] {
                for bias in (-600..600).step_by(7).chain([-1 << 20, 1 << 20]) {
                    for x in [-128i8, -1, 0, 1, 127] {
                        let params = Int8FcParams {
                            input_offset: 3,
                            output_offset: -5,
                            act_min: -128,
                            act_max: 127,
                        };
                        let rq = Requantize::PerTensor {
                            multiplier: m,
                            shift,
                        };
                        check(&[1], Some(&[bias]), &[x], 1, 1, params, rq).unwrap();
                    }
                }
            }
        }
    }

    #[test]
    fn refusals_name_the_reason_and_emit_nothing() {
        let p = Int8FcParams {
            input_offset: 0,
            output_offset: 0,
            act_min: -128,
            act_max: 127,
        };
        let big: Vec<u8> = [1i32 << 29, 0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut n = 0;
        let mut count = |_| n += 1;
        let tensor = |multiplier, shift| Requantize::PerTensor { multiplier, shift };
        let w = [1i8, 2, 3, 4];
        let run = |rq, bias: &[u8], p, emit: &mut dyn FnMut(i32)| {
            stream_words(&w, bias, 2, 2, p, &|r| row_requantization(rq, r), emit)
        };
        assert_eq!(
            run(tensor(-5, -3), &[], p, &mut count),
            Err(StreamRefusal::Multiplier)
        );
        assert_eq!(
            run(tensor(1 << 30, 6), &[], p, &mut count),
            Err(StreamRefusal::LargeMultiplier)
        );
        assert_eq!(
            run(tensor(1 << 30, -24), &[], p, &mut count),
            Err(StreamRefusal::SmallMultiplier)
        );
        assert_eq!(
            run(tensor(1 << 30, 0), &big, p, &mut count),
            Err(StreamRefusal::Bound)
        );
        let wide = Int8FcParams { act_min: -129, ..p };
        assert_eq!(
            run(tensor(1 << 30, -3), &[], wide, &mut count),
            Err(StreamRefusal::Clamp)
        );
        let per_tensor = |_| Some((1 << 30, -3));
        assert_eq!(
            stream_words(&w, &[], 3, 2, p, &per_tensor, &mut count),
            Err(StreamRefusal::Shape)
        );
        let short = Requantize::PerChannel {
            multipliers: &[1 << 30],
            shifts: &[-3],
        };
        assert_eq!(run(short, &[], p, &mut count), Err(StreamRefusal::Shape));
        assert_eq!(
            run(tensor(1 << 30, -3), &[0; 4], p, &mut count),
            Err(StreamRefusal::Shape)
        );
        assert_eq!(n, 0);
        assert!(!StreamRefusal::Bound.as_str().is_empty());
    }

    #[test]
    fn hybrid_stream_equals_the_reference_kernel() {
        use super::super::{fully_connected_hybrid, FloatData, WeightScales};
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let acts = [
            FloatActivation::None,
            FloatActivation::Relu,
            FloatActivation::ReluN1To1,
            FloatActivation::Relu6,
        ];
        for case in 0..800 {
            let in_dim = 1 + (rng.next() % 40) as usize + if case % 9 == 0 { 70 } else { 0 };
            let out_dim = 1 + (rng.next() % 13) as usize;
            let w: Vec<i8> = (0..in_dim * out_dim).map(|_| rng.i8()).collect();
            let mut x: Vec<f32> = (0..in_dim)
                .map(|_| (rng.range(-100_000, 100_000) as f32) * 1e-4)
                .collect();
            match case % 11 {
                0 => x.iter_mut().for_each(|v| *v = 0.0),
                1 => x.iter_mut().for_each(|v| *v = -0.0),
                2 => x[0] = 0.0,
                3 => x.iter_mut().for_each(|v| *v = v.abs()),
                4 => x.iter_mut().for_each(|v| *v = -v.abs() * 1e30),
                // Ranges near f32::MAX: sf · s_w may overflow, RELU then takes the compares.
                5 => x.iter_mut().for_each(|v| *v *= 3.4e38),
                _ => {}
            }
            let scales: Vec<f32> = (0..out_dim)
                .map(|_| rng.range(1, 10_000) as f32 * 1e-5)
                .collect();
            let scale_bytes: Vec<u8> = scales.iter().flat_map(|v| v.to_le_bytes()).collect();
            let bias: Vec<f32> = (0..out_dim)
                .map(|r| {
                    if case % 7 == 0 && r % 5 == 4 {
                        -0.0
                    } else {
                        rng.range(-3000, 3000) as f32 * 1e-3
                    }
                })
                .collect();
            let per_channel = case % 2 == 0;
            let with_bias = case % 3 != 2;
            let mode = if case % 4 < 2 {
                InputQuantization::Asymmetric
            } else {
                InputQuantization::Symmetric
            };
            let act = acts[case % 4];
            let tensor_scale = scales[0];
            let scale_of = |r: usize| if per_channel { scales[r] } else { tensor_scale };
            let bias_of = |r: usize| if with_bias { bias[r] } else { 0.0 };
            let mut words = Vec::new();
            let shape = stream_words_hybrid(&w, &scale_of, &bias_of, in_dim, out_dim, &mut |v| {
                words.push(v)
            })
            .unwrap();
            assert_eq!(words.len(), shape.hybrid_words());
            let layer = HybridLayer {
                words: &words,
                shape,
                in_dim,
                out_dim,
                mode,
                activation: act,
                relu_bits_below: relu_bits_bound(act, out_dim, &scale_of, &bias_of),
            };
            let mut lanes = vec![0x5a5ai16; shape.input_len()];
            // Short output (exactly the rows, then a guard), and padded to whole groups.
            let mut y = vec![f32::from_bits(0x7fa5_a5a5); out_dim + 1];
            fully_connected_hybrid_stream(&x, &mut lanes, &mut y[..out_dim], &layer);
            let mut padded = vec![f32::from_bits(0x7fa5_a5a5); shape.output_len() + 1];
            fully_connected_hybrid_stream(&x, &mut lanes, &mut padded, &layer);
            let bias_data = FloatData::Native(&bias);
            let ws = if per_channel {
                WeightScales::PerChannel(&scale_bytes)
            } else {
                WeightScales::PerTensor(tensor_scale)
            };
            let mut want = vec![0f32; out_dim];
            let mut scratch = vec![0i8; in_dim];
            fully_connected_hybrid(
                &x,
                &w,
                ws,
                with_bias.then_some(bias_data),
                &mut want,
                &mut scratch,
                in_dim,
                out_dim,
                mode,
                act,
            );
            for r in 0..out_dim {
                assert_eq!(
                    y[r].to_bits(),
                    want[r].to_bits(),
                    "case {case} row {r} of {out_dim}x{in_dim}: {} vs {}",
                    y[r],
                    want[r]
                );
            }
            assert_eq!(y[out_dim].to_bits(), 0x7fa5_a5a5, "wrote past the rows");
            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&padded[..out_dim]), bits(&y[..out_dim]));
            // The padding rows' values are the kernel's business; nothing past them.
            assert_eq!(padded[shape.output_len()].to_bits(), 0x7fa5_a5a5);
        }
    }

    #[test]
    fn a_relu_layers_maximum_feeds_the_next_quantizer_unchanged() {
        let mut rng = Rng(0x0123_4567_89ab_cdef);
        let mut fast = 0;
        for case in 0..300 {
            let n = 1 + (rng.next() % 30) as usize;
            let (a_rows, b_rows) = (
                1 + (rng.next() % 12) as usize,
                1 + (rng.next() % 9) as usize,
            );
            let layer_words = |rows: usize, inputs: usize, rng: &mut Rng| {
                let w: Vec<i8> = (0..rows * inputs).map(|_| rng.i8()).collect();
                let sc: Vec<f32> = (0..rows)
                    .map(|_| rng.range(1, 5000) as f32 * 1e-5)
                    .collect();
                let bi: Vec<f32> = (0..rows)
                    .map(|_| rng.range(-500, 500) as f32 * 1e-3)
                    .collect();
                let mut words = Vec::new();
                let shape =
                    stream_words_hybrid(&w, &|r| sc[r], &|r| bi[r], inputs, rows, &mut |v| {
                        words.push(v)
                    })
                    .unwrap();
                let relu = relu_bits_bound(FloatActivation::Relu, rows, &|r| sc[r], &|r| bi[r]);
                (words, shape, relu)
            };
            let (wa, sa, ra) = layer_words(a_rows, n, &mut rng);
            let (wb, sb, rb) = layer_words(b_rows, a_rows, &mut rng);
            let mode = if case % 2 == 0 {
                InputQuantization::Asymmetric
            } else {
                InputQuantization::Symmetric
            };
            let a = HybridLayer {
                words: &wa,
                shape: sa,
                in_dim: n,
                out_dim: a_rows,
                mode,
                activation: FloatActivation::Relu,
                relu_bits_below: ra,
            };
            let b = HybridLayer {
                words: &wb,
                shape: sb,
                in_dim: a_rows,
                out_dim: b_rows,
                mode,
                activation: FloatActivation::None,
                relu_bits_below: rb,
            };
            let x: Vec<f32> = (0..n)
                .map(|_| rng.range(-9999, 9999) as f32 * 1e-3)
                .collect();
            let mut lanes = vec![0i16; 64];
            // Padded output (one call) on even cases, exact rows (the partial path) on odd.
            let len = if case % 4 < 2 {
                sa.output_len()
            } else {
                a_rows
            };
            let mut ya = vec![0f32; len];
            let max = fully_connected_hybrid_stream_ranged(&x, &mut lanes, &mut ya, &a, None);
            if let Some(m) = max {
                fast += 1;
                let real = ya[..a_rows].iter().map(|v| v.to_bits()).max().unwrap();
                assert_eq!(m, real, "case {case}: the maximum of the rows");
                assert!(ya[..a_rows]
                    .iter()
                    .all(|v| v.to_bits() >> 31 == 0 && !v.is_nan()));
            }
            let (mut y1, mut y2) = (vec![0f32; b_rows], vec![0f32; b_rows]);
            fully_connected_hybrid_stream_ranged(&ya, &mut lanes, &mut y1, &b, max);
            fully_connected_hybrid_stream_ranged(&ya, &mut lanes, &mut y2, &b, None);
            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&y1), bits(&y2), "case {case}");
        }
        assert!(fast > 250, "only {fast} cases passed a maximum on");
    }
}
