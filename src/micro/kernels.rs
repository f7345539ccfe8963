//! Kernels: small pure functions over slices, one per (operator, type combination).
//!
//! They follow TensorFlow Lite's reference kernels: float sums run in ascending input
//! order; int8 uses the fixed-point rules of [`fixed_point`](super::fixed_point); the hybrid
//! kernel quantizes each input row exactly as TFLite's `EvalHybridDense` does.

use super::fixed_point::{
    multiply_by_quantized_multiplier, multiply_by_quantized_multiplier_double_rounding,
    round_half_away_f32, round_half_away_to_i32, single_word_range,
};
#[cfg(feature = "elementwise")]
use super::math::log_f32;
use super::math::{exp_f32, tanh_f32};

#[allow(unsafe_code)]
#[macro_use]
mod simd;
#[allow(unsafe_code)]
mod stream;

pub use stream::{
    fully_connected_hybrid_stream, fully_connected_hybrid_stream_ranged, fully_connected_i8_stream,
    relu_bits_bound, row_requantization, stream_words, stream_words_hybrid, HybridLayer,
    StreamLayer, StreamRefusal, StreamShape, STREAM_CHUNK, STREAM_ROWS,
};

#[allow(unsafe_code)]
mod quant_asm;

#[cfg(feature = "int16")]
mod int16;
#[cfg(feature = "int16")]
pub use int16::{
    dequantize_i16_to_f32, fully_connected_i16, multiply_by_quantized_multiplier_i64,
    quantize_f32_to_i16, sigmoid_i16, sigmoid_input_scaling, SigmoidFunction,
};

mod binary;
pub use binary::{
    binary_f32, binary_i8, min_max, prelu_f32, prelu_i8, squared_difference_f32, BinaryOp,
    Broadcast, PreluParams, QuantBinaryParams, BROADCAST_RANK, INT16_ADD_LEFT_SHIFT,
    INT8_ADD_LEFT_SHIFT, SQUARED_DIFFERENCE_LEFT_SHIFT,
};
#[cfg(feature = "int16")]
pub use binary::{binary_i16, binary_i16_pot};

#[cfg(feature = "elementwise")]
mod reduce;
#[cfg(feature = "elementwise")]
pub use reduce::{
    mean_f32, mean_i8, reduce_f32, reduce_i8, sum_i8, MeanI8, ReduceOp, ReduceRows, SumI8,
};
#[cfg(feature = "elementwise")]
mod slice;
#[cfg(feature = "elementwise")]
pub use slice::slice;
#[cfg(feature = "elementwise")]
mod root;
#[cfg(feature = "elementwise")]
pub use root::{root_i8, RootI8};
#[cfg(feature = "elementwise")]
mod compare;
#[cfg(feature = "elementwise")]
pub use compare::{
    cast, cast_supported, compare, select, CompareI8Params, CompareOp, SelectShapes,
    COMPARE_LEFT_SHIFT,
};
#[cfg(feature = "elementwise")]
mod hard_swish;
#[cfg(feature = "elementwise")]
pub use hard_swish::{hard_swish_f32, hard_swish_i8, HardSwishParams};
#[cfg(feature = "elementwise")]
mod softmax;
#[cfg(all(feature = "elementwise", feature = "int16"))]
pub use softmax::{build_int16_table, lookup_i16, softmax_i16, LUT_I16_LEN, SOFTMAX_I16_MAX_DEPTH};
#[cfg(feature = "elementwise")]
pub use softmax::{
    log_softmax_f32, log_softmax_i8, softmax_f32, softmax_i8, LogSoftmaxParams, SoftmaxParams,
    SOFTMAX_I8_MAX_DEPTH,
};

/// Output rows computed per pass of the dot-product cores: each input value is loaded once
/// and used for this many rows.
const ROWS: usize = 4;

/// `Σ_d W[d] · (x[d] + offset)` for one row `w` (at least `x.len()` bytes), wrapping in
/// i32 as TFLite's accumulators do: whole words through the dual 16-bit multiply-accumulate
/// (the offset added to both lanes of the input pair, so it costs nothing), then the last
/// `n mod 4` bytes. Integer addition is associative (mod 2^32), so the pairing changes no
/// bit of the result.
#[inline(never)]
fn dot_i8_row(w: &[u8], x: &[u8], offset: i32) -> i32 {
    let n = x.len();
    if w.len() < n {
        return 0;
    }
    let off = simd::pack2(offset);
    let body = n & !3;
    let mut a = 0i32;
    for (c, b) in x[..body].chunks_exact(4).zip(w[..body].chunks_exact(4)) {
        let xv = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        let wv = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        a = simd::smlad(simd::ext_even(wv), simd::ext_even_add(off, xv), a);
        a = simd::smlad(simd::ext_odd(wv), simd::ext_odd_add(off, xv), a);
    }
    w[body..n].iter().zip(&x[body..]).fold(a, |s, (&w, &v)| {
        s.wrapping_add(i32::from(w as i8) * (i32::from(v as i8) + offset))
    })
}

/// The row sums `Σ_d W[row, d] · (x[d] + offset)` of the `[rows, x.len()]` int8 matrix
/// `w`, pass by pass.
///
/// Four-row passes ([`simd::Dot4Rows`]: each input word loaded once for four rows), the
/// last `n mod 4` columns as one more word: the last four weights of each row against the
/// input bytes they meet, the ones already counted neutralized ([`simd::tail_word`]), so no
/// byte outside a row is read. When `rows` is not a multiple of 4 the last pass overlaps
/// the one before (at `rows − 4`; the rows already done are skipped). Fewer than four inputs
/// or rows, or an offset whose negation is no int8: one row per pass ([`dot_i8_row`]).
enum Rows<'a> {
    Four(simd::Dot4Rows<'a>),
    One {
        w: &'a [u8],
        x: &'a [u8],
        offset: i32,
    },
}

impl<'a> Rows<'a> {
    /// `w` must hold `rows · x.len()` bytes (else every sum is 0).
    #[inline(always)]
    fn new(w: &'a [u8], rows: usize, x: &'a [u8], offset: i32) -> Self {
        match simd::tail_word(x, offset)
            .and_then(|t| simd::Dot4Rows::new(w, rows, x, simd::pack2(offset), t))
        {
            Some(d) => Rows::Four(d),
            None => Rows::One { w, x, offset },
        }
    }

    /// The pass that holds row `c`: `(c0, k, acc)` with `acc[r]` the sum of row `c0 + r`
    /// for r < k and `c0 ≤ c < c0 + k`; the caller takes rows `c .. c0 + k`.
    #[inline(always)]
    fn pass(&mut self, c: usize) -> (usize, usize, [i32; ROWS]) {
        match self {
            Rows::Four(d) => {
                let (c0, acc) = d.pass(c);
                (c0, ROWS, acc)
            }
            Rows::One { w, x, offset } => {
                let n = x.len();
                let a = w.get(c * n..).map_or(0, |r| dot_i8_row(r, x, *offset));
                (c, 1, [a, 0, 0, 0])
            }
        }
    }
}

/// IEEE float16 bits to f32, exactly (normals, subnormals, infinities, NaN payloads).
///
/// Branch-light so that float16 weights can be widened inside the dot product: the
/// magnitude bits are placed in an f32 and rescaled by 2^112 (exact, subnormals included);
/// only infinities and NaN take the other arm.
#[inline]
pub fn f16_bits_to_f32(h: u16) -> f32 {
    let h = u32::from(h);
    let mag = (h & 0x7fff) << 13;
    let v = if h & 0x7c00 == 0x7c00 {
        f32::from_bits(mag | 0x7f80_0000)
    } else {
        f32::from_bits(mag) * f32::from_bits(0x7780_0000)
    };
    f32::from_bits(v.to_bits() | ((h & 0x8000) << 16))
}

/// Float values read from wherever a tensor lives: the arena (native f32), the model bytes
/// (little-endian f32, any alignment) or float16 constants (exact widening to f32).
#[derive(Clone, Copy, Debug)]
pub enum FloatData<'a> {
    /// Native f32 slice (arena tensors).
    Native(&'a [f32]),
    /// Little-endian f32 bytes, read in place from the model.
    LittleEndian(&'a [u8]),
    /// Little-endian IEEE float16 bytes, widened on the fly.
    Half(&'a [u8]),
}

impl FloatData<'_> {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            FloatData::Native(s) => s.len(),
            FloatData::LittleEndian(b) => b.len() / 4,
            FloatData::Half(b) => b.len() / 2,
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` (0.0 past the end; callers validate lengths at load time).
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match self {
            FloatData::Native(s) => s.get(i).copied().unwrap_or(0.0),
            FloatData::LittleEndian(b) => match b.get(4 * i..4 * i + 4) {
                Some(c) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                None => 0.0,
            },
            FloatData::Half(b) => match b.get(2 * i..2 * i + 2) {
                Some(c) => f16_bits_to_f32(u16::from_le_bytes([c[0], c[1]])),
                None => 0.0,
            },
        }
    }

    /// `Σ_d self[start + d] · x[d]`, summed in ascending `d` from 0.0 (no fused multiply-add).
    fn dot(&self, start: usize, x: &[f32]) -> f32 {
        let n = x.len();
        let mut total = 0.0f32;
        match self {
            FloatData::Native(s) => {
                for (w, v) in s[start..start + n].iter().zip(x) {
                    total += v * w;
                }
            }
            FloatData::LittleEndian(b) => {
                for (c, v) in b[4 * start..4 * (start + n)].chunks_exact(4).zip(x) {
                    total += v * f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                }
            }
            FloatData::Half(b) => {
                for (c, v) in b[2 * start..2 * (start + n)].chunks_exact(2).zip(x) {
                    total += v * f16_bits_to_f32(u16::from_le_bytes([c[0], c[1]]));
                }
            }
        }
        total
    }
}

/// A fused or standalone clamp-style activation, applied to floats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloatActivation {
    /// No activation.
    None,
    /// max(0, x).
    Relu,
    /// clamp(x, -1, 1).
    ReluN1To1,
    /// clamp(x, 0, 6).
    Relu6,
}

impl FloatActivation {
    /// The clamp as `(flags, lo, hi)`: bit 0 of `flags` when there is a lower bound, bit 1
    /// for an upper one; absent bounds are ∓∞ (no value compares past them).
    #[inline]
    pub(crate) fn clamp(self) -> (u32, f32, f32) {
        match self {
            FloatActivation::None => (0, f32::NEG_INFINITY, f32::INFINITY),
            FloatActivation::Relu => (1, 0.0, f32::INFINITY),
            FloatActivation::ReluN1To1 => (3, -1.0, 1.0),
            FloatActivation::Relu6 => (3, 0.0, 6.0),
        }
    }

    /// Applies the activation; NaN passes through, as in TFLite's min/max clamp.
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        let (lo, hi) = match self {
            FloatActivation::None => return x,
            FloatActivation::Relu => (0.0, f32::INFINITY),
            FloatActivation::ReluN1To1 => (-1.0, 1.0),
            FloatActivation::Relu6 => (0.0, 6.0),
        };
        clamp_between(x, lo, hi)
    }

    /// The bounds TFLite's `CalculateActivationRange` gives this activation where it is fused
    /// into a float FULLY_CONNECTED, ADD, SUB or MUL: ±`FLT_MAX` where it has none.
    #[inline(always)]
    fn bounds(self) -> (f32, f32) {
        match self {
            FloatActivation::None => (f32::MIN, f32::MAX),
            FloatActivation::Relu => (0.0, f32::MAX),
            FloatActivation::ReluN1To1 => (-1.0, 1.0),
            FloatActivation::Relu6 => (0.0, 6.0),
        }
    }

    /// The float FULLY_CONNECTED's clamp, both bounds always ([`bounds`](Self::bounds)): an
    /// overflow to ±∞ becomes ±`FLT_MAX` there, as in TFLite's reference kernel. (The
    /// hybrid kernel applies [`clamp`](Self::clamp), as TFLite's `ApplyActivationToVector`
    /// does: no bound where the activation has none.)
    ///
    /// Flags as [`clamp`](Self::clamp)'s, but where `hi` is `FLT_MAX` (NONE, RELU) bit 3
    /// instead of bit 1: the assembly then tests a group of four results for finiteness
    /// instead of comparing each with `FLT_MAX` (only an overflow or NaN can pass it); the
    /// Rust loop compares with both bounds always.
    #[inline]
    pub(crate) fn fc_clamp(self) -> (u32, f32, f32) {
        let (lo, hi) = self.bounds();
        let flags = match self {
            FloatActivation::None => 8,
            FloatActivation::Relu => 1 | 8,
            FloatActivation::ReluN1To1 | FloatActivation::Relu6 => 3,
        };
        (flags, lo, hi)
    }

    /// TFLite's `ActivationFunctionWithMinMax`, `min(max(x, lo), hi)`, with the bounds of
    /// `CalculateActivationRange` ([`bounds`](Self::bounds)), so an infinity becomes the
    /// largest finite value; NaN passes through.
    #[inline]
    pub fn apply_bounded(self, x: f32) -> f32 {
        let (lo, hi) = self.bounds();
        clamp_between(x, lo, hi)
    }
}

/// `x < lo → lo`, then `x > hi → hi`: compares, so a NaN passes (TFLite's min/max clamp).
#[inline(always)]
fn clamp_between(x: f32, lo: f32, hi: f32) -> f32 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// The batch rows of a layer: `(x, y)` for each of the `min(input / in_dim, output /
/// out_dim)` rows, by index. (A zip of two chunk iterators, the obvious loop, keeps both
/// iterators' state on the kernel's frame, under everything the kernel calls.)
#[inline(always)]
fn for_each_batch<X, Y>(
    input: &[X],
    output: &mut [Y],
    in_dim: usize,
    out_dim: usize,
    mut each: impl FnMut(&[X], &mut [Y]),
) {
    if in_dim == 0 || out_dim == 0 {
        return;
    }
    let batches = (input.len() / in_dim).min(output.len() / out_dim);
    for r in 0..batches {
        each(
            &input[r * in_dim..(r + 1) * in_dim],
            &mut output[r * out_dim..(r + 1) * out_dim],
        );
    }
}

/// Float FULLY_CONNECTED: `out[b, c] = act(Σ_d in[b, d] · W[c, d] + bias[c])`, W row-major
/// `[out_dim, in_dim]`. `input.len()` must be `batches · in_dim`, `output.len()` `batches · out_dim`.
/// The same kernel as [`fully_connected_f32_layer`], the layer built on the caller's frame.
#[inline]
pub fn fully_connected_f32(
    input: &[f32],
    weights: FloatData<'_>,
    bias: Option<FloatData<'_>>,
    output: &mut [f32],
    in_dim: usize,
    out_dim: usize,
    activation: FloatActivation,
) {
    let layer = FloatLayer {
        weights,
        bias,
        in_dim,
        out_dim,
        activation,
    };
    fully_connected_f32_layer(input, output, &layer);
}

/// A float FULLY_CONNECTED layer: its weights, bias, shape and activation. A compiled plan
/// makes each of its layers a `static` of this, so a call passes one pointer for all of them
/// (the enums and sizes are not copied onto the caller's frame for every call).
#[derive(Debug, Clone, Copy)]
pub struct FloatLayer<'w> {
    /// `[out_dim, in_dim]`, row-major.
    pub weights: FloatData<'w>,
    /// `out_dim` values, or none.
    pub bias: Option<FloatData<'w>>,
    /// Inputs per batch row.
    pub in_dim: usize,
    /// Outputs per batch row.
    pub out_dim: usize,
    /// The fused activation.
    pub activation: FloatActivation,
}

/// [`fully_connected_f32`] on a [`FloatLayer`].
#[inline(never)]
pub fn fully_connected_f32_layer(input: &[f32], output: &mut [f32], layer: &FloatLayer<'_>) {
    let FloatLayer {
        weights,
        bias,
        in_dim,
        out_dim,
        activation,
    } = *layer;
    if in_dim == 0 || out_dim == 0 {
        return;
    }
    let clamp = activation.fc_clamp();
    // Weights and bias in place in the model are aligned there (16-byte buffers, aligned
    // model): the assembly kernel on the Cortex-M4F. Any other placement takes the
    // byte-wise path, with the same sums.
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    {
        let b = match bias {
            None => Some(simd::Bias::None),
            Some(FloatData::Half(h)) => Some(simd::Bias::F16(h)),
            Some(d) => native_f32(d).map(simd::Bias::F32),
        };
        let w = match weights {
            FloatData::Half(h) => Some(simd::Weights::F16(h)),
            d => native_f32(d).map(simd::Weights::F32),
        };
        let fc = match (w, b) {
            (Some(w), Some(b)) => simd::Fc::new(w, b, in_dim, out_dim, clamp),
            _ => None,
        };
        if let Some(mut fc) = fc {
            for_each_batch(input, output, in_dim, out_dim, |x, y| fc.run(x, y));
            return;
        }
    }
    fully_connected_f32_rows(input, weights, bias, output, in_dim, out_dim, clamp);
}

/// [`fully_connected_f32`] in Rust: the host's kernel, and on the Cortex-M4F the one for
/// what the assembly does not take.
#[inline(never)]
fn fully_connected_f32_rows(
    input: &[f32],
    weights: FloatData<'_>,
    bias: Option<FloatData<'_>>,
    output: &mut [f32],
    in_dim: usize,
    out_dim: usize,
    clamp: (u32, f32, f32),
) {
    let (lo, hi) = (clamp.1, clamp.2);
    for_each_batch(input, output, in_dim, out_dim, |x, y| {
        let mut store = |c: usize, total: f32| {
            let v = total + bias.map_or(0.0, |b| b.get(c));
            y[c] = if v < lo {
                lo
            } else if v > hi {
                hi
            } else {
                v
            };
        };
        #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
        match weights {
            FloatData::Native(w) => for_each_dot_f32(w, out_dim, x, |v| v, &mut store),
            FloatData::LittleEndian(b) => match aligned::<f32>(b) {
                Some(w) => for_each_dot_f32(w, out_dim, x, |v| v, &mut store),
                None => (0..out_dim).for_each(|c| store(c, weights.dot(c * in_dim, x))),
            },
            FloatData::Half(b) => match aligned::<u16>(b) {
                Some(w) => for_each_dot_f32(w, out_dim, x, f16_bits_to_f32, &mut store),
                None => (0..out_dim).for_each(|c| store(c, weights.dot(c * in_dim, x))),
            },
        }
        // On the Cortex-M4F whatever the assembly does not take runs the plain loop (small
        // code; only other converters' unaligned files and tiny layers get here).
        #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
        (0..out_dim).for_each(|c| store(c, weights.dot(c * in_dim, x)));
    });
}

/// The values as a native f32 slice, when they are f32 aligned for it.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(always)]
fn native_f32<'b>(d: FloatData<'b>) -> Option<&'b [f32]> {
    match d {
        FloatData::Native(s) => Some(s),
        FloatData::LittleEndian(b) => aligned::<f32>(b),
        FloatData::Half(_) => None,
    }
}

/// `b` as native values when it is aligned for them and the target is little-endian (the
/// model's byte order).
fn aligned<T: bytemuck::Pod>(b: &[u8]) -> Option<&[T]> {
    if cfg!(target_endian = "little") {
        bytemuck::try_cast_slice(b).ok()
    } else {
        None
    }
}

/// `[Σ_d x[d] · widen(W[r, d])]` for `R` rows of `w` at `stride`, each summed from 0.0 in
/// ascending `d` with a separate rounding after every multiply and add, exactly as the
/// reference loop.
#[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
#[inline(always)]
fn dot_f32<T: Copy, const R: usize>(
    w: &[T],
    stride: usize,
    x: &[f32],
    widen: impl Fn(T) -> f32,
) -> [f32; R] {
    let n = x.len();
    let mut acc = [0.0f32; R];
    if R == 0 || w.len() < (R - 1) * stride + n {
        return acc;
    }
    let mut rows = [&w[..0]; R];
    for (r, row) in rows.iter_mut().enumerate() {
        *row = &w[r * stride..r * stride + n];
    }
    for (d, &v) in x.iter().enumerate() {
        for (a, row) in acc.iter_mut().zip(rows.iter()) {
            *a += v * widen(row[d]);
        }
    }
    acc
}

/// Calls `each(row, Σ_d x[d] · widen(W[row, d]))` for every row of the `[rows, x.len()]`
/// matrix `w`, [`ROWS`] rows per pass.
#[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
#[inline(always)]
fn for_each_dot_f32<T: Copy>(
    w: &[T],
    rows: usize,
    x: &[f32],
    widen: impl Fn(T) -> f32 + Copy,
    mut each: impl FnMut(usize, f32),
) {
    let n = x.len();
    if w.len() < rows * n {
        return;
    }
    let mut c = 0;
    while c < rows {
        let (acc, k) = if c + ROWS <= rows {
            (dot_f32::<T, ROWS>(&w[c * n..], n, x, widen), ROWS)
        } else {
            let [a] = dot_f32::<T, 1>(&w[c * n..], n, x, widen);
            ([a, 0.0, 0.0, 0.0], 1)
        };
        for (r, &a) in acc[..k].iter().enumerate() {
            each(c + r, a);
        }
        c += k;
    }
}

/// How the hybrid kernel quantizes each input row (`FullyConnectedOptions.asymmetric_quantize_inputs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputQuantization {
    /// Symmetric: scale = max|x| / 127, values in [-127, 127], no zero point.
    Symmetric,
    /// Asymmetric: the range [min(0, min x), max(0, max x)] onto [-128, 127] with a zero point.
    Asymmetric,
}

/// Quantizes one float row into `q` as TFLite's `SymmetricQuantizeFloats` /
/// `AsymmetricQuantizeFloats`; returns (scaling factor, zero point).
///
/// A row quantized to zero (all ±0, empty, or no range) fills all of `q` with 0 and returns
/// (1.0, 0); otherwise the first `min(x.len(), q.len())` values are written.
pub fn quantize_row(x: &[f32], q: &mut [i8], mode: InputQuantization) -> (f32, i32) {
    RowQuant::new(x, mode).write(x, q)
}

/// [`quantize_row`] with the zero point taken off: `q[i]` is `quantize_row`'s value minus
/// the zero point (in [-255, 255]), as i16; returns the same scaling factor.
pub fn quantize_row_offset(x: &[f32], q: &mut [i16], mode: InputQuantization) -> f32 {
    RowQuant::new(x, mode).write(x, q).0
}

/// [`quantize_row_offset_nonzero`] for a row whose values are all +0.0 or more (no NaN, no
/// −0.0) with `max_bits` the largest one's bits: such a row's range needs no pass over it
/// (the hybrid stream kernel tells it from the previous layer's RELU). A `max_bits` past
/// +∞ takes the pass.
#[inline(never)]
pub fn quantize_row_offset_nonnegative(
    x: &[f32],
    q: &mut [i16],
    mode: InputQuantization,
    max_bits: u32,
) -> Option<f32> {
    let p = if max_bits <= INF_BITS {
        // Signed and unsigned maxima of non-negative bits are the same.
        RowQuant::from_maxima(x, mode, max_bits as i32, max_bits)
    } else {
        RowQuant::new(x, mode)
    };
    if p.all_zero {
        return None;
    }
    Some(p.write(x, q).0)
}

/// [`quantize_row_offset`], or `None` (nothing written) when every value is ±0 (or `x` is
/// empty): the hybrid kernels' all-zero shortcut, told by the same pass over the row.
pub fn quantize_row_offset_nonzero(
    x: &[f32],
    q: &mut [i16],
    mode: InputQuantization,
) -> Option<f32> {
    let p = RowQuant::new(x, mode);
    if p.all_zero {
        return None;
    }
    Some(p.write(x, q).0)
}

/// What a quantized row is stored as: [`quantize_row`]'s int8 value, or (for
/// [`quantize_row_offset`]) that value minus the zero point in an i16.
trait Quantized: Copy {
    const ZERO: Self;
    /// `q` (already clamped) stored with the zero point `zp`.
    fn from_q(q: i32, zp: i32) -> Self;
    /// `from_q(clamp(zp + round_half_away(v · inv), -128, 127), zp)` for each pair of
    /// `x` and `q`, for a row whose every `|v · inv|` (NaN aside) is below 2^30 (below
    /// 16,000 when `small`).
    fn bounded(x: &[f32], q: &mut [Self], inv: f32, zp: i32, small: bool);
}

impl Quantized for i8 {
    const ZERO: Self = 0;
    #[inline(always)]
    fn from_q(q: i32, _zp: i32) -> Self {
        q as i8
    }
    #[inline(always)]
    fn bounded(x: &[f32], q: &mut [Self], inv: f32, zp: i32, _small: bool) {
        quant_asm::quantize_i8(x, q, inv, zp);
    }
}

impl Quantized for i16 {
    const ZERO: Self = 0;
    #[inline(always)]
    fn from_q(q: i32, zp: i32) -> Self {
        (q - zp) as i16
    }
    #[inline(always)]
    fn bounded(x: &[f32], q: &mut [Self], inv: f32, zp: i32, small: bool) {
        quant_asm::quantize_i16(x, q, inv, zp, small);
    }
}

/// The minimum and maximum of a row as `std::minmax_element` finds them (comparisons with
/// NaN are false, so NaN is skipped; `(+∞, −∞)` when nothing else is there; (0, 0) for an
/// empty row): the float compares, for rows with NaN.
#[inline(never)]
fn min_max_exact(x: &[f32]) -> (f32, f32) {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &v in x {
        if v < lo {
            lo = v;
        }
        if v > hi {
            hi = v;
        }
    }
    if x.is_empty() {
        (0.0, 0.0)
    } else {
        (lo, hi)
    }
}

/// Largest bit pattern of an f32 that is no NaN (+∞).
const INF_BITS: u32 = 0x7f80_0000;

/// One row's quantization, from its range: scaling factor, zero point, `inv` (what each
/// value is multiplied by before rounding) and how the values are rounded.
///
/// The range comes from the bit patterns, in integers: for floats that are no NaN, the
/// positives (sign bit clear) are ordered as their bits as i32, the negatives by magnitude
/// as their bits as u32. So the largest positive is the signed maximum of the bits, the
/// most negative the unsigned maximum (when it has the sign bit), and `max|x|` the larger of
/// their magnitudes. A NaN shows as a maximum past ±∞; such a row takes the float compares
/// ([`min_max_exact`]). Which zero (+0 or −0) the range ends on changes nothing downstream
/// (`|·|`, differences with a non-zero value, `a == 0`).
struct RowQuant {
    sf: f32,
    zp: i32,
    inv: f32,
    /// Lower clamp of the exact path: −127 symmetric, −128 asymmetric.
    qmin: i32,
    /// No range: every value quantizes to 0 with scaling factor 1.
    zero: bool,
    /// Every `|v · inv|` (NaN aside) is below 2^30 (symmetric: below 127.5), so the values
    /// take [`Quantized::bounded`].
    bounded: bool,
    /// Every `|v · inv|` (NaN aside) is below 16,000: twice it fits a 16-bit lane.
    small: bool,
    /// Every value is ±0 (the hybrid kernel's all-zero shortcut).
    all_zero: bool,
}

impl RowQuant {
    #[inline(always)]
    fn zero(all_zero: bool) -> Self {
        RowQuant {
            sf: 1.0,
            zp: 0,
            inv: 0.0,
            qmin: 0,
            zero: true,
            bounded: false,
            small: false,
            all_zero,
        }
    }

    #[inline(never)]
    fn new(x: &[f32], mode: InputQuantization) -> Self {
        let (smax, umax) = quant_asm::signed_unsigned_max(x);
        Self::from_maxima(x, mode, smax, umax)
    }

    /// The rest of [`Self::new`], from the row's signed and unsigned maxima of the bits.
    #[inline(always)]
    fn from_maxima(x: &[f32], mode: InputQuantization, smax: i32, umax: u32) -> Self {
        // Without NaN, (rmin, rmax) straight from the bits: the most negative value and the
        // largest positive one, 0 where there is none; with NaN, the float compares.
        let (lo, hi) = if smax <= INF_BITS as i32 && umax <= INF_BITS | 1 << 31 {
            (
                if umax > 1 << 31 {
                    f32::from_bits(umax)
                } else {
                    0.0
                },
                if smax > 0 {
                    f32::from_bits(smax as u32)
                } else {
                    0.0
                },
            )
        } else {
            min_max_exact(x)
        };
        // Bits in {0, 0x8000_0000} only (no NaN): all ±0.
        let all_zero = smax <= 0 && umax <= 1 << 31;
        // Neither `lo` nor `hi` is NaN: compares, not `f32::min`/`max` (libm calls on the
        // Cortex-M4F), which may differ only in the sign of a zero.
        match mode {
            InputQuantization::Symmetric => {
                let (a, b) = (libm::fabsf(lo), libm::fabsf(hi));
                let range = if a > b { a } else { b };
                if range == 0.0 {
                    return Self::zero(all_zero);
                }
                let inv = 127.0f32 / range;
                // |v| ≤ range for every v that is no NaN, and rounding is monotonic: |fl(v ·
                // inv)| ≤ fl(range · inv). Below 127.5 every rounded value is in [-127, 127]
                // (no clamp to tell apart from the asymmetric one). NaN fails.
                RowQuant {
                    sf: range / 127.0,
                    zp: 0,
                    inv,
                    qmin: -127,
                    zero: false,
                    bounded: range * inv < 127.5,
                    small: range * inv < 127.5,
                    all_zero: false,
                }
            }
            InputQuantization::Asymmetric => {
                let rmin = if lo < 0.0 { lo } else { 0.0 };
                let rmax = if hi > 0.0 { hi } else { 0.0 };
                if rmin == rmax {
                    return Self::zero(all_zero);
                }
                // Checked against LiteRT 2.3 (its hybrid kernel's quantized input tensors,
                // over thousands of random rows): the scaling factor is computed in f32, the
                // zero point from the range in f64 (the one of `−128 − rmin/s`, `127 −
                // rmax/s` with the smaller error, rounded half away), and each value is `zp +
                // round(x / s)`.
                let sf = (rmax - rmin) / 255.0f32;
                let zp = asymmetric_zero_point(rmin, rmax);
                let inv = 1.0f32 / sf;
                // rmin ≤ v ≤ rmax for every v that is no NaN (see the symmetric case).
                let m = if rmax > -rmin { rmax } else { -rmin };
                RowQuant {
                    sf,
                    zp,
                    inv,
                    qmin: -128,
                    zero: false,
                    bounded: m * inv < 1_073_741_824.0,
                    small: m * inv < 16_000.0,
                    all_zero: false,
                }
            }
        }
    }

    /// Writes the row into `q`; returns (scaling factor, zero point).
    #[inline(always)]
    fn write<T: Quantized>(&self, x: &[f32], q: &mut [T]) -> (f32, i32) {
        if self.zero {
            q.iter_mut().for_each(|v| *v = T::ZERO);
            return (1.0, 0);
        }
        let (inv, zp) = (self.inv, self.zp);
        if self.bounded {
            T::bounded(x, q, inv, zp, self.small);
        } else {
            // Wrapping, as the release build always did: a saturated ±2^31 from an infinite
            // `inv` can wrap past the clamp (in C++ the conversion itself is undefined).
            // `max` then `min`, not `clamp`: no panic path for the runtime lower bound.
            for (v, o) in x.iter().zip(q.iter_mut()) {
                let r = zp.wrapping_add(round_half_away_to_i32(v * inv));
                *o = T::from_q(r.max(self.qmin).min(127), zp);
            }
        }
        (self.sf, zp)
    }
}

/// TFLite's asymmetric zero point (`double::asymmetric_zero_point`) without its exact
/// `double` arithmetic on all but a few ranges.
///
/// With a = −rmin, b = rmax, both candidates are exactly −128 + V, V = 255·a / (a + b) ∈
/// [0, 255] (127 − 255·b/(a+b) = −128 + 255·a/(a+b)); TFLite's f64 value is within 2e-13 of
/// it. Here v = fl(fl(255·a) / fl(a + b)) in f32: for a ∈ [2^-100, 2^100], b ∈ [0, 2^100]
/// each operand is a finite normal, so |v − V| ≤ 255·(3·2^-24 + O(2^-48)) + 2^-150 <
/// 4.6e-5. Where v's fraction is more than 2^-13 (1.2e-4) away from 1/2, V and TFLite's
/// value lie strictly on the same side of the same half-integer, so both round to −128 +
/// nearest(v), which lies in [−128, 127] (TFLite's clamp then changes nothing). a = 0
/// gives −128 in both (V = 0 exactly; TFLite picks the candidate from rmin, error 128).
/// Any other range (near ties, infinities, extreme exponents) takes the `double` formula,
/// computed exactly from the bits (`double::asymmetric_zero_point`).
/// `zero_point_fast_path_equals_f64` checks this over millions of ranges, ties included.
#[inline]
fn asymmetric_zero_point(rmin: f32, rmax: f32) -> i32 {
    const BIG: f32 = 1.267_650_6e30; // 2^100
    const SMALL: f32 = 7.888_609e-31; // 2^-100
    const NEAR: f32 = 1.0 / 8192.0; // 2^-13
    let (a, b) = (-rmin, rmax);
    // NaN fails every comparison and falls through.
    if a <= BIG && (0.0..=BIG).contains(&b) {
        if a == 0.0 {
            return -128;
        }
        if a >= SMALL {
            let v = (255.0 * a) / (a + b);
            let t = v as i32; // v ∈ [0, 256): truncation is the floor
            let f = v - t as f32; // exact
            if f < 0.5 - NEAR {
                return t - 128;
            }
            if f > 0.5 + NEAR {
                return t - 127;
            }
        }
    }
    super::double::asymmetric_zero_point(rmin, rmax)
}

/// Weight scales of an int8 weight tensor: one for the tensor or one per output channel.
#[derive(Clone, Copy, Debug)]
pub enum WeightScales<'a> {
    /// One scale.
    PerTensor(f32),
    /// One scale per output row, little-endian f32 bytes read in place from the model.
    PerChannel(&'a [u8]),
}

/// Hybrid FULLY_CONNECTED (float activations, int8 weights), TFLite's `EvalHybridDense`:
/// each input row is quantized to int8 (`scratch`, `in_dim` bytes), multiplied in integers
/// by the weights, and scaled back: `out = bias + (f32)(Σ W·q − rowsum·zp) · (sf · s_w)`,
/// then the activation. An input that is zero everywhere gives `act(bias)`.
/// The layer is built on the caller's frame and passed by one pointer (see [`HybridFc`]).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn fully_connected_hybrid<'a>(
    input: &[f32],
    weights: &'a [i8],
    scales: WeightScales<'a>,
    bias: Option<FloatData<'a>>,
    output: &mut [f32],
    scratch: &mut [i8],
    in_dim: usize,
    out_dim: usize,
    mode: InputQuantization,
    activation: FloatActivation,
) {
    let layer = HybridFc {
        weights,
        scales,
        bias,
        in_dim,
        out_dim,
        mode,
        activation,
    };
    fully_connected_hybrid_layer(input, output, scratch, &layer);
}

/// A hybrid FULLY_CONNECTED layer (int8 weights, float activations) as
/// [`fully_connected_hybrid_layer`] takes it.
#[derive(Clone, Copy, Debug)]
pub struct HybridFc<'a> {
    /// `[out_dim, in_dim]`, row-major.
    pub weights: &'a [i8],
    /// The weights' scales.
    pub scales: WeightScales<'a>,
    /// `out_dim` float values, or none.
    pub bias: Option<FloatData<'a>>,
    /// Inputs per batch row.
    pub in_dim: usize,
    /// Outputs per batch row.
    pub out_dim: usize,
    /// How each input row is quantized.
    pub mode: InputQuantization,
    /// The fused activation.
    pub activation: FloatActivation,
}

/// [`fully_connected_hybrid`] on a [`HybridFc`]; `scratch` holds one quantized input row.
/// The usual layer on the Cortex-M4F takes [`hybrid_fused`], any other [`hybrid_general`]:
/// two out-of-line functions under a small one, so that the usual path's stack is not under
/// the general one's frame.
#[inline(never)]
pub fn fully_connected_hybrid_layer(
    input: &[f32],
    output: &mut [f32],
    scratch: &mut [i8],
    layer: &HybridFc<'_>,
) {
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    if hybrid_fused(input, output, scratch, layer) {
        return;
    }
    hybrid_general(input, output, scratch, layer);
}

/// The usual hybrid layer on the Cortex-M4F: one input row, an f32 bias and per-channel
/// scales (both native f32, or little-endian f32 aligned in place, as an aligned model's
/// are), at least 4 × 4, an input that is not all zero: the row's quantization, then one
/// assembly call, the four-row dot products with the float epilogue fused after each pass,
/// the bias read where it is. `false` (the output untouched) for any other layer.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(never)]
fn hybrid_fused(
    input: &[f32],
    output: &mut [f32],
    scratch: &mut [i8],
    layer: &HybridFc<'_>,
) -> bool {
    let (in_dim, out_dim) = (layer.in_dim, layer.out_dim);
    let (b, s) = match (layer.bias, layer.scales) {
        (Some(FloatData::Native(b)), WeightScales::PerChannel(s)) => (b, s),
        (Some(FloatData::LittleEndian(b)), WeightScales::PerChannel(s)) => {
            match aligned::<f32>(b) {
                Some(b) => (b, s),
                None => return false,
            }
        }
        _ => return false,
    };
    let (Some(s), Some(q)) = (aligned::<f32>(s), scratch.get_mut(..in_dim)) else {
        return false;
    };
    if input.len() != in_dim || output.len() != out_dim {
        return false;
    }
    let (flags, lo, hi) = layer.activation.clamp();
    let w: &[u8] = bytemuck::cast_slice(layer.weights);
    let bounds = (lo, hi, flags & 2 != 0);
    let Some(mut rows) = quant_asm::FcHybridRows::new((w, in_dim, out_dim), (b, s), bounds) else {
        return false;
    };
    let p = RowQuant::new(input, layer.mode);
    if p.all_zero {
        return false;
    }
    let (sf, zp) = p.write(input, q);
    rows.run(bytemuck::cast_slice(&*q), output, sf, zp)
}

#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
pub use quant_asm::fully_connected_hybrid_at;

/// Every hybrid layer: any batch, bias and scale kind, TFLite's all-zero shortcut
/// ([`fully_connected_hybrid_layer`] without its fused path: the interpreter's fallback after
/// `fully_connected_hybrid_at` declined the layer, on the Cortex-M4F).
#[inline(never)]
pub(crate) fn hybrid_general(
    input: &[f32],
    output: &mut [f32],
    scratch: &mut [i8],
    layer: &HybridFc<'_>,
) {
    let HybridFc {
        weights,
        scales,
        bias,
        in_dim,
        out_dim,
        mode,
        activation,
    } = *layer;
    if in_dim == 0 || out_dim == 0 || scratch.len() < in_dim {
        return;
    }
    // One row (the usual case): its range pass also tells whether it is all zero.
    let mut first = (input.len() == in_dim).then(|| RowQuant::new(input, mode));
    let all_zero = match &first {
        Some(p) => p.all_zero,
        None => input.iter().all(|&v| v == 0.0),
    };
    if all_zero {
        for (c, out) in output.iter_mut().enumerate() {
            *out = activation.apply(bias.map_or(0.0, |b| b.get(c % out_dim)));
        }
        return;
    }
    let q = &mut scratch[..in_dim];
    let (channel, per_channel) = match scales {
        WeightScales::PerChannel(b) => (b, true),
        WeightScales::PerTensor(_) => (&[][..], false),
    };
    let (_, lo, hi) = activation.clamp();
    let w: &[u8] = bytemuck::cast_slice(weights);
    if w.len() < out_dim * in_dim {
        return;
    }
    for_each_batch(input, output, in_dim, out_dim, |x, y| {
        let (sf, zp) = first
            .take()
            .unwrap_or_else(|| RowQuant::new(x, mode))
            .write(x, q);
        // Σ W·q − rowsum·zp = Σ W·(q − zp) in wrapping i32: the zero point rides along as
        // the input offset.
        let qb: &[u8] = bytemuck::cast_slice(&*q);
        let scale = match scales {
            WeightScales::PerTensor(s) => sf * s,
            WeightScales::PerChannel(_) => sf,
        };
        // The output starts at the bias, as TFLite's (0.0 without one).
        match bias {
            Some(FloatData::LittleEndian(b)) => {
                for (o, b) in y.iter_mut().zip(b.chunks_exact(4)) {
                    *o = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            Some(b) => {
                for (c, o) in y.iter_mut().enumerate() {
                    *o = b.get(c);
                }
            }
            None => y.iter_mut().for_each(|o| *o = 0.0),
        }
        let mut rows = Rows::new(w, out_dim, qb, zp.wrapping_neg());
        let mut c = 0;
        while c < out_dim {
            let (c0, k, acc) = rows.pass(c);
            let end = c0 + k;
            let rows = (&acc[c - c0..k], &mut y[c..end], c);
            hybrid_store(rows, scale, channel, per_channel, lo, hi);
            c = end;
        }
    });
}

/// `y[r] = act(y[r] + acc[r] · (scale · s_w[c + r]))`, `y` holding the bias (per tensor:
/// `scale` already holds s_w; per channel `s_w` little-endian f32 bytes, 0 past the end)
/// for a few rows of the hybrid kernel, the activation as `lo`/`hi`
/// bounds (NaN passes). The same f32 operations as TFLite's: the output starts at the bias
/// (0.0 without one, which turns a −0.0 product into +0.0, as there), the scaled sum is
/// added once.
#[inline(never)]
fn hybrid_store(
    (acc, y, c): (&[i32], &mut [f32], usize),
    scale: f32,
    channel: &[u8],
    per_channel: bool,
    lo: f32,
    hi: f32,
) {
    for (r, (y, &a)) in y.iter_mut().zip(acc).enumerate() {
        let i = c + r;
        let s = if per_channel {
            scale
                * channel
                    .get(4 * i..4 * i + 4)
                    .map_or(0.0, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        } else {
            scale
        };
        let v = *y + a as f32 * s;
        *y = if v < lo {
            lo
        } else if v > hi {
            hi
        } else {
            v
        };
    }
}

/// Requantization of an int8 FULLY_CONNECTED accumulator.
#[derive(Clone, Copy, Debug)]
pub enum Requantize<'a> {
    /// One multiplier and shift for all channels.
    PerTensor {
        /// Q31 multiplier.
        multiplier: i32,
        /// Power-of-two exponent (positive = left).
        shift: i32,
    },
    /// One multiplier and shift per output channel (precomputed in the arena).
    PerChannel {
        /// Q31 multipliers.
        multipliers: &'a [i32],
        /// Exponents.
        shifts: &'a [i8],
    },
}

/// Zero points and output clamp of an int8 FULLY_CONNECTED.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Int8FcParams {
    /// `-zp_input`.
    pub input_offset: i32,
    /// `zp_output`.
    pub output_offset: i32,
    /// Lower clamp (fused activation folded in).
    pub act_min: i32,
    /// Upper clamp.
    pub act_max: i32,
}

/// Bias `c` from little-endian i32 bytes (0 past the end: no bias).
#[inline(never)]
fn bias_i32(bias: &[u8], c: usize) -> i32 {
    bias.get(4 * c..4 * c + 4)
        .map_or(0, |b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Int8 FULLY_CONNECTED, TFLite's reference integer kernel:
/// `acc = Σ_d W[c, d] · (x[b, d] + input_offset) + bias[c]`,
/// `y = clamp(MBQM(acc, M_c, shift_c) + output_offset, act_min, act_max)`.
/// `bias` is little-endian i32 bytes (or empty for none).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub fn fully_connected_i8(
    input: &[i8],
    weights: &[i8],
    bias: &[u8],
    output: &mut [i8],
    in_dim: usize,
    out_dim: usize,
    params: Int8FcParams,
    requantize: Requantize<'_>,
) {
    if in_dim == 0 || out_dim == 0 {
        return;
    }
    let w: &[u8] = bytemuck::cast_slice(weights);
    if w.len() < out_dim * in_dim {
        return;
    }
    // The bias as native i32 where it is aligned (it is, in place in an aligned model);
    // otherwise (or absent) the byte-wise read.
    let bias_words: Option<&[i32]> = aligned(bias);
    // The usual case (aligned bias, per-channel multipliers, all of them long enough): the
    // epilogue inline after each pass, over pre-sliced rows (no per-row call or lookup).
    // Not on the Cortex-M4F, where the interpreter's usual layers take
    // [`fully_connected_i8_in_range`] and this copy would only cost flash.
    #[cfg(tflite_arm_dsp)]
    let fast: Option<(&[i32], &[i32], &[i8])> = None;
    #[cfg(not(tflite_arm_dsp))]
    let fast = match (bias_words, requantize) {
        (
            Some(b),
            Requantize::PerChannel {
                multipliers,
                shifts,
            },
        ) => match (
            b.get(..out_dim),
            multipliers.get(..out_dim),
            shifts.get(..out_dim),
        ) {
            (Some(b), Some(m), Some(s)) => Some((b, m, s)),
            _ => None,
        },
        _ => None,
    };
    for_each_batch(input, output, in_dim, out_dim, |x, y| {
        let x: &[u8] = bytemuck::cast_slice(x);
        let mut rows = Rows::new(w, out_dim, x, params.input_offset);
        let mut c = 0;
        while c < out_dim {
            let (c0, k, acc) = rows.pass(c);
            let end = c0 + k;
            if let Some((b, m, s)) = fast {
                if let (Some(acc), Some(y), Some(b), Some(m), Some(s)) = (
                    acc.get(c - c0..k),
                    y.get_mut(c..end),
                    b.get(c..end),
                    m.get(c..end),
                    s.get(c..end),
                ) {
                    for ((((y, &a), &b), &m), &s) in y.iter_mut().zip(acc).zip(b).zip(m).zip(s) {
                        *y = requantize_one(a, b, m, i32::from(s), &params);
                    }
                }
                c = end;
                continue;
            }
            requantize_store(
                &acc[c - c0..k],
                &mut y[c..end],
                c,
                bias,
                bias_words,
                requantize,
                &params,
            );
            c = end;
        }
    });
}

/// [`fully_connected_i8`] with per-channel requantization whose every (multiplier, shift)
/// the caller has checked with [`single_word_range`] (the interpreter does, once, when it
/// computes them), where a faster path exists: on the Cortex-M4F, with a native i32 bias
/// and shapes of at least 4 × 4, each input row is one assembly call, the four-row dot
/// products with the requantization fused after each pass (no per-pass return to Rust, no
/// accumulators through memory). `true`: done, the same bits as [`fully_connected_i8`];
/// `false` (always on other targets): the caller runs [`fully_connected_i8`].
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub fn fully_connected_i8_in_range(
    input: &[i8],
    weights: &[i8],
    bias: &[u8],
    output: &mut [i8],
    in_dim: usize,
    out_dim: usize,
    params: Int8FcParams,
    (multipliers, shifts): (&[i32], &[i8]),
) -> bool {
    debug_assert!(multipliers
        .iter()
        .zip(shifts)
        .all(|(&m, &s)| single_word_range(m, i32::from(s))));
    #[cfg(tflite_arm_dsp)]
    {
        let Some(b) = aligned::<i32>(bias) else {
            return false;
        };
        let Some(mut rows) = simd::FcI8Rows::new(
            (bytemuck::cast_slice(weights), in_dim, out_dim),
            params.input_offset,
            (b, multipliers, shifts),
            (params.output_offset, params.act_min, params.act_max),
        ) else {
            return false;
        };
        let mut done = true;
        for_each_batch(input, output, in_dim, out_dim, |x, y| {
            done &= rows.run(bytemuck::cast_slice(x), y);
        });
        done
    }
    #[cfg(not(tflite_arm_dsp))]
    {
        let _ = (input, weights, bias, output, in_dim, out_dim, params);
        false
    }
}

/// `y = clamp(MBQM(acc + bias, M, shift) + output_offset, act_min, act_max)` for a few rows.
/// Saturating: a requantization that already saturated at i32::MIN must not wrap to a large
/// positive value when the zero point is added. `max` then `min` (not `clamp`): no panic
/// path for a malformed range, the same value whenever act_min <= act_max.
#[inline(always)]
fn requantize_one(acc: i32, bias: i32, m: i32, s: i32, p: &Int8FcParams) -> i8 {
    let v = multiply_by_quantized_multiplier(acc.wrapping_add(bias), m, s)
        .saturating_add(p.output_offset);
    v.max(p.act_min).min(p.act_max) as i8
}

/// [`requantize_one`] over a few rows (`acc[r]` is row `c + r`; out of line: a tight loop
/// with every register free, after the dot products). Multipliers past the end give 0, as
/// a missing bias does.
#[inline(never)]
fn requantize_store(
    acc: &[i32],
    y: &mut [i8],
    c: usize,
    bias: &[u8],
    bias_words: Option<&[i32]>,
    requantize: Requantize<'_>,
    p: &Int8FcParams,
) {
    for (r, (y, &a)) in y.iter_mut().zip(acc).enumerate() {
        let row = c + r;
        let b = match bias_words {
            Some(b) => b.get(row).copied().unwrap_or(0),
            None => bias_i32(bias, row),
        };
        let (m, s) = match requantize {
            Requantize::PerTensor { multiplier, shift } => (multiplier, shift),
            Requantize::PerChannel {
                multipliers,
                shifts,
            } => (
                multipliers.get(row).copied().unwrap_or(0),
                i32::from(shifts.get(row).copied().unwrap_or(0)),
            ),
        };
        *y = requantize_one(a, b, m, s, p);
    }
}

/// Standalone float activations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloatUnary {
    /// A clamp activation (RELU, RELU6, RELU_N1_TO_1).
    Clamp(FloatActivation),
    /// LOGISTIC, 1 / (1 + e^-x).
    Logistic,
    /// TANH.
    Tanh,
    /// LEAKY_RELU, `x > 0 ? x : x · alpha`, with the bits of `alpha` (so the enum stays `Eq`).
    #[cfg(feature = "elementwise")]
    LeakyRelu(u32),
    /// GELU ([`gelu`]), the tanh approximation when `true`.
    #[cfg(feature = "elementwise")]
    Gelu(bool),
    /// EXP, e^x ([`exp_f32`], correctly rounded).
    #[cfg(feature = "elementwise")]
    Exp,
    /// LOG, the natural logarithm ([`log_f32`], correctly rounded).
    #[cfg(feature = "elementwise")]
    Log,
    /// ELU, `x < 0 ? e^x − 1 : x` ([`elu_f32`]).
    #[cfg(feature = "elementwise")]
    Elu,
    /// HARD_SWISH, `x · relu6(x + 3) / 6` ([`hard_swish_f32`]).
    #[cfg(feature = "elementwise")]
    HardSwish,
    /// NEG, `−x`.
    #[cfg(feature = "elementwise")]
    Neg,
    /// ABS, `|x|`.
    #[cfg(feature = "elementwise")]
    Abs,
    /// SQUARE, `x · x`.
    #[cfg(feature = "elementwise")]
    Square,
    /// SQRT, `√x` (correctly rounded, as IEEE requires).
    #[cfg(feature = "elementwise")]
    Sqrt,
    /// RSQRT, `1 / √x` (TFLite's `1.f / std::sqrt(x)`: two correctly rounded steps).
    #[cfg(feature = "elementwise")]
    Rsqrt,
}

/// TFLite's float ELU: `x < 0 ? expm1(x) : x` (`libm::expm1f`; LiteRT calls the C library's
/// `expm1f`). NaN passes through (`NaN < 0` is false).
#[cfg(feature = "elementwise")]
pub fn elu_f32(x: f32) -> f32 {
    if x < 0.0 {
        libm::expm1f(x)
    } else {
        x
    }
}

/// The function TFLite's int8 ELU tabulates (`EluPrepare`): `x < 0 ? exp(x) − 1 : x` in
/// float, with `exp` rounded once (our correctly rounded [`exp_f32`]) and then the subtraction.
#[cfg(feature = "elementwise")]
pub fn elu_table_f32(x: f32) -> f32 {
    if x < 0.0 {
        exp_f32(x) - 1.0
    } else {
        x
    }
}

/// The float activations the `elementwise` feature adds, out of line: their libm functions'
/// frames stay off the path of RELU, TANH and LOGISTIC.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn elementwise_unary(x: f32, func: FloatUnary) -> f32 {
    match func {
        FloatUnary::Gelu(approximate) => gelu(x, approximate),
        FloatUnary::Exp => exp_f32(x),
        FloatUnary::Log => log_f32(x),
        FloatUnary::Elu => elu_f32(x),
        FloatUnary::HardSwish => hard_swish_f32(x),
        FloatUnary::Neg => -x,
        FloatUnary::Abs => x.abs(),
        FloatUnary::Square => x * x,
        FloatUnary::Sqrt => libm::sqrtf(x),
        FloatUnary::Rsqrt => 1.0 / libm::sqrtf(x),
        // `activation_f32` computes the others itself.
        FloatUnary::Clamp(_)
        | FloatUnary::Logistic
        | FloatUnary::Tanh
        | FloatUnary::LeakyRelu(_) => x,
    }
}

/// GELU as TFLite's reference `GeluTransform` writes it in float: `0.5 · x · erfc(−x/√2)`
/// (erfc, not 1 + erf, so large negative inputs do not cancel), or with `approximate`
/// `GeluTransformApproximate`: `0.5 · x · (1 + tanh(√(2/π) · (x + 0.044715 · x³)))`.
#[cfg(feature = "elementwise")]
pub fn gelu(x: f32, approximate: bool) -> f32 {
    // static_cast<float>(-M_SQRT1_2) and (float)(M_2_SQRTPI · M_SQRT1_2).
    const MINUS_SQRT1_2: f32 = -core::f32::consts::FRAC_1_SQRT_2;
    const SQRT_2_OVER_PI: f32 = 0.797_884_6;
    if approximate {
        0.5 * x * (1.0 + tanh_f32(SQRT_2_OVER_PI * (x + 0.044715 * x * x * x)))
    } else {
        0.5 * x * libm::erfcf(x * MINUS_SQRT1_2)
    }
}

/// Applies a standalone float activation element-wise.
pub fn activation_f32(input: &[f32], output: &mut [f32], func: FloatUnary) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = match func {
            FloatUnary::Clamp(a) => a.apply(*x),
            FloatUnary::Logistic => logistic(*x),
            FloatUnary::Tanh => tanh_f32(*x),
            #[cfg(feature = "elementwise")]
            FloatUnary::LeakyRelu(alpha) => {
                if *x > 0.0 {
                    *x
                } else {
                    *x * f32::from_bits(alpha)
                }
            }
            #[cfg(feature = "elementwise")]
            other => elementwise_unary(*x, other),
        };
    }
}

/// Parameters of a QUANTIZE between 8-bit types (TFLite's `Requantize`: int8 or uint8 in,
/// int8 or uint8 out): zero points, and the input's scale over the output's as a Q31
/// multiplier and exponent, computed in double as TFLite's `Prepare` does.
#[cfg(feature = "elementwise")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RequantizeParams {
    /// Input zero point.
    pub input_zero_point: i32,
    /// Output zero point.
    pub output_zero_point: i32,
    /// Q31 multiplier of `s_in / s_out`.
    pub multiplier: i32,
    /// Its exponent.
    pub shift: i32,
    /// The input is int8 (else uint8).
    pub input_signed: bool,
    /// The output is int8 (else uint8).
    pub output_signed: bool,
}

#[cfg(feature = "elementwise")]
impl RequantizeParams {
    /// `zp_out + MBQM(x − zp_in, M, shift)`, before the output type's saturation.
    #[inline(always)]
    fn value(&self, x: i32) -> i32 {
        self.output_zero_point.saturating_add(requantize_twice(
            x - self.input_zero_point,
            self.multiplier,
            self.shift,
        ))
    }
}

/// QUANTIZE int8/uint8 → int8/uint8 on raw bytes: `clamp(zp_out + MBQM(x − zp_in, M, shift))`
/// to the output type, `MBQM` in its double-rounding form (SRDHM then RDBPOT) as LiteRT
/// computes its `Requantize`: measured, `tests/activations_litert.rs` (for a ratio of 1/3 the
/// single rounding of its FULLY_CONNECTED differs on a third of the inputs, 1 · ⅓ giving 0
/// there and 1 here). Its shortcut for a pure shift by 128 between int8 and uint8 gives the
/// same bytes.
#[cfg(feature = "elementwise")]
pub fn requantize_8bit(input: &[u8], output: &mut [u8], p: &RequantizeParams) {
    let (lo, hi) = if p.output_signed {
        (-128, 127)
    } else {
        (0, 255)
    };
    for (x, y) in input.iter().zip(output.iter_mut()) {
        let v = if p.input_signed {
            i32::from(*x as i8)
        } else {
            i32::from(*x)
        };
        *y = p.value(v).clamp(lo, hi) as u8;
    }
}

/// QUANTIZE int16 → int16 (zero points 0; the official converter's 16x8 files rescale a
/// CONCATENATION's inputs with it): [`requantize_8bit`]'s arithmetic, saturated to int16.
#[cfg(all(feature = "elementwise", feature = "int16"))]
pub fn requantize_i16(input: &[i16], output: &mut [i16], p: &RequantizeParams) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = p.value(i32::from(*x)).clamp(-32768, 32767) as i16;
    }
}

/// Parameters of an int8 or int16 LEAKY_RELU, as TFLite's `Prepare` computes them: the input's
/// scale over the output's (`identity`) and the same times alpha (`alpha`), each a Q31
/// multiplier and exponent (int16 zero points are 0).
#[cfg(feature = "elementwise")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LeakyReluParams {
    /// Input zero point.
    pub input_zero_point: i32,
    /// Output zero point.
    pub output_zero_point: i32,
    /// `s_in / s_out` for inputs at or above the zero point.
    pub identity: (i32, i32),
    /// `s_in · alpha / s_out` for inputs below it.
    pub alpha: (i32, i32),
}

/// int8 LEAKY_RELU, TFLite's `QuantizeLeakyRelu`: `x − zp_in` rescaled by the identity
/// multiplier where it is ≥ 0 and by alpha's where it is negative, plus `zp_out`, saturated to
/// int8. The multipliers round twice, as LiteRT's do (`tests/activations_litert.rs`).
#[cfg(feature = "elementwise")]
pub fn leaky_relu_i8(input: &[i8], output: &mut [i8], p: &LeakyReluParams) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = leaky_value(i32::from(*x), p).clamp(-128, 127) as i8;
    }
}

/// int16 LEAKY_RELU: [`leaky_relu_i8`]'s arithmetic on int16 (zero points 0).
#[cfg(all(feature = "elementwise", feature = "int16"))]
pub fn leaky_relu_i16(input: &[i16], output: &mut [i16], p: &LeakyReluParams) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = leaky_value(i32::from(*x), p).clamp(-32768, 32767) as i16;
    }
}

/// One LEAKY_RELU value before the type's saturation.
#[cfg(feature = "elementwise")]
#[inline(always)]
fn leaky_value(x: i32, p: &LeakyReluParams) -> i32 {
    let v = x - p.input_zero_point;
    let (m, s) = if v >= 0 { p.identity } else { p.alpha };
    p.output_zero_point
        .saturating_add(requantize_twice(v, m, s))
}

/// TFLite's float logistic: saturates beyond the points where f32 can no longer tell; `exp`
/// correctly rounded ([`exp_f32`], what glibc's and newlib's `expf` give all but very rarely).
fn logistic(x: f32) -> f32 {
    const CUTOFF_UPPER: f32 = 16.619_047;
    const CUTOFF_LOWER: f32 = -9.0;
    if x > CUTOFF_UPPER {
        1.0
    } else if x < CUTOFF_LOWER {
        exp_f32(x)
    } else {
        1.0 / (1.0 + exp_f32(-x))
    }
}

/// Parameters of an int8 clamp activation (RELU family) with requantization; the int16 RELU
/// and RELU6 take the same (zero points 0, int16 bounds).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Int8ClampParams {
    /// Input zero point.
    pub input_zero_point: i32,
    /// Output zero point.
    pub output_zero_point: i32,
    /// Q31 multiplier of s_in / s_out.
    pub multiplier: i32,
    /// Its exponent.
    pub shift: i32,
    /// Lower clamp.
    pub min: i32,
    /// Upper clamp.
    pub max: i32,
}

/// Int8 RELU / RELU6 / RELU_N1_TO_1: `clamp(zp_out + MBQM(x − zp_in, M, shift), min, max)`,
/// `MBQM` in its double-rounding form (SRDHM then RDBPOT), as LiteRT's `QuantizedReluX`
/// computes it (measured: at every int8 and int16 input for 39 and 26 scale pairs,
/// `tests/activations_litert.rs`; the single rounding of its FULLY_CONNECTED differs wherever the
/// ratio is not a power of two, e.g. 1 · (1/3) gives 1 here, 0 there).
pub fn activation_i8(input: &[i8], output: &mut [i8], p: Int8ClampParams) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = clamp_value(i32::from(*x), &p) as i8;
    }
}

/// int16 RELU / RELU6 (TFLite's `QuantizedReluX` on int16, zero points 0): [`activation_i8`]'s
/// arithmetic with the int16 clamp bounds in `p`.
#[cfg(feature = "int16")]
pub fn activation_i16(input: &[i16], output: &mut [i16], p: Int8ClampParams) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = clamp_value(i32::from(*x), &p) as i16;
    }
}

/// One value of a quantized RELU: requantized, then clamped to `p.min..=p.max` (which lie in
/// the element type's range).
#[inline(always)]
fn clamp_value(x: i32, p: &Int8ClampParams) -> i32 {
    let v = p.output_zero_point.saturating_add(requantize_twice(
        x - p.input_zero_point,
        p.multiplier,
        p.shift,
    ));
    v.clamp(p.min, p.max)
}

/// The double-rounding `MultiplyByQuantizedMultiplier` of TFLite's quantized RELU and
/// LEAKY_RELU, with the left shift of a ratio of 1 or more saturating: TFLite's `x · 2^shift`
/// would wrap where the ratio is near 2^31 (valid scales, absurd ratio), so here every such
/// value clamps at the output's bounds (tests/robustness.rs). Without overflow the two are the
/// same.
#[inline(always)]
fn requantize_twice(x: i32, multiplier: i32, shift: i32) -> i32 {
    let x = if shift > 0 {
        x.saturating_mul(1i32 << shift.min(30))
    } else {
        x
    };
    multiply_by_quantized_multiplier_double_rounding(x, multiplier, shift.min(0))
}

/// The int8 → int8 table of a float function, as TFLite's int8 LOGISTIC and TANH build it:
/// `table[q + 128] = clamp(round(f(s_in · (q − zp_in)) / s_out) + zp_out)`, in f32. Where `f`
/// gives NaN (LOG below zero) the entry is −128, as LiteRT's x86 build gives it (its
/// `static_cast<int32_t>` of NaN is `INT_MIN`, then clamped); infinities saturate.
pub fn build_int8_table(
    table: &mut [u8],
    f: impl Fn(f32) -> f32,
    in_scale: f32,
    in_zero_point: i32,
    out_scale: f32,
    out_zero_point: i32,
) {
    let inverse = 1.0f32 / out_scale;
    for (k, slot) in table.iter_mut().enumerate().take(256) {
        let q = k as i32 - 128;
        let real = in_scale * (q - in_zero_point) as f32;
        let v = f(real);
        // Only LOG (behind `elementwise`) gives NaN; the board without it skips the test.
        let r = if cfg!(feature = "elementwise") && v.is_nan() {
            i32::MIN
        } else {
            round_half_away_f32(v * inverse) as i32
        };
        *slot = (r.saturating_add(out_zero_point)).clamp(-128, 127) as i8 as u8;
    }
}

/// int8 ABS as TFLite's `AbsEvalQuantized`: `|x − zp_in|`, rescaled by `s_in / s_out`
/// (`MultiplyByQuantizedMultiplier`) where the scales differ, plus `zp_out`, saturated. LiteRT
/// rounds that multiply twice, as its other element-wise kernels (not once, as its
/// FULLY_CONNECTED): with `s_in / s_out` below 1/2 (a right shift) the two differ near halves,
/// e.g. `24 · 0.10264 = 2.46` gives 3 (found by the random models of `fixtures/differential.py`).
#[cfg(feature = "elementwise")]
pub fn abs_i8(
    input: &[i8],
    output: &mut [i8],
    input_zero_point: i32,
    output_zero_point: i32,
    rescale: Option<(i32, i32)>,
) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        let v = (i32::from(*x) - input_zero_point).abs();
        let v = match rescale {
            Some((m, s)) => multiply_by_quantized_multiplier_double_rounding(v, m, s),
            None => v,
        };
        *y = v.saturating_add(output_zero_point).clamp(-128, 127) as i8;
    }
}

/// int8 element-wise lookup through a table from [`build_int8_table`].
pub fn lookup_i8(input: &[i8], output: &mut [i8], table: &[u8]) {
    if table.len() < 256 {
        return;
    }
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = table[(i32::from(*x) + 128) as usize] as i8;
    }
}

/// The logistic function as the int8 table uses it (no saturation shortcuts).
pub fn logistic_plain(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

/// QUANTIZE float → int8: `clamp(round(x / scale) + zp, -128, 127)`, division in f32.
pub fn quantize_f32_to_i8(input: &[f32], output: &mut [i8], scale: f32, zero_point: i32) {
    for (x, y) in input.iter().zip(output.iter_mut()) {
        *y = super::quant::quantize_i8(*x, scale, zero_point);
    }
}

/// DEQUANTIZE int8 → float: `scale · (q − zp)`.
pub fn dequantize_i8_to_f32(input: &[i8], output: &mut [f32], scale: f32, zero_point: i32) {
    for (q, y) in input.iter().zip(output.iter_mut()) {
        *y = super::quant::dequantize_i8(*q, scale, zero_point);
    }
}

/// Per-channel DEQUANTIZE int8 → float32: element `i` of channel `c = (i / inner) %
/// channels` becomes `scale[c] · (q − zero_point[c])`, as LiteRT's per-channel kernel
/// computes it (an f32 product, exact before its one rounding for int8 zero points).
/// `scales` holds `channels` little-endian f32 values and `zero_points` as many
/// little-endian i64 values, or nothing for zero points of 0, both read in place from the
/// model; `inner` is the number of elements one step along the quantized dimension spans.
/// Zero points must lie in the int8 range (checked at load).
#[inline(always)]
pub fn dequantize_i8_channels_to_f32(
    input: &[i8],
    output: &mut [f32],
    scales: &[u8],
    zero_points: &[u8],
    inner: usize,
) {
    let channels = scales.len() / 4;
    if inner == 0 || channels == 0 {
        return;
    }
    let mut c = 0;
    for (x, y) in input.chunks(inner).zip(output.chunks_mut(inner)) {
        let s = scales
            .get(4 * c..4 * c + 4)
            .map_or(0.0, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        // The low 32 bits of the little-endian i64: the value, for int8 zero points.
        let zp = zero_points
            .get(8 * c..8 * c + 4)
            .map_or(0, |b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        for (q, v) in x.iter().zip(y.iter_mut()) {
            *v = s * (i32::from(*q) - zp) as f32;
        }
        c = if c + 1 == channels { 0 } else { c + 1 };
    }
}

/// DEQUANTIZE float16 → float32 (exact).
pub fn dequantize_f16_to_f32(input: FloatData<'_>, output: &mut [f32]) {
    for (i, y) in output.iter_mut().enumerate() {
        *y = input.get(i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::micro::double::asymmetric_zero_point_f64;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn i8(&mut self) -> i8 {
            // Extremes often: -128, 127 and 0 make a third of the values.
            match self.next() % 9 {
                0 => -128,
                1 => 127,
                2 => 0,
                _ => self.next() as i8,
            }
        }
    }

    /// Every row's sum as the kernels drive [`Rows`].
    fn for_each_dot_i8(
        w: &[u8],
        rows: usize,
        x: &[u8],
        offset: i32,
        mut each: impl FnMut(usize, i32),
    ) {
        let mut it = Rows::new(w, rows, x, offset);
        let mut c = 0;
        while c < rows {
            let (c0, k, acc) = it.pass(c);
            assert!(c0 <= c && c < c0 + k && c0 + k <= rows);
            for (r, &a) in acc.iter().enumerate().take(k).skip(c - c0) {
                each(c0 + r, a);
            }
            c = c0 + k;
        }
    }

    /// The reference loop: one row at a time, ascending d, no packing.
    fn dot_plain(w: &[i8], x: &[i8], offset: i32) -> i32 {
        w.iter().zip(x).fold(0i32, |a, (&w, &v)| {
            a.wrapping_add(i32::from(w) * (i32::from(v) + offset))
        })
    }

    #[test]
    fn packed_int8_dot_equals_the_plain_loop_on_odd_sizes() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for in_dim in [1usize, 2, 3, 4, 5, 6, 7, 8, 13, 50, 100, 101] {
            for rows in [1usize, 2, 3, 4, 5, 7, 9] {
                for offset in [-127, -1, 0, 1, 128] {
                    let w: Vec<i8> = (0..rows * in_dim).map(|_| rng.i8()).collect();
                    let x: Vec<i8> = (0..in_dim).map(|_| rng.i8()).collect();
                    let mut got = vec![None; rows];
                    for_each_dot_i8(
                        bytemuck::cast_slice(&w),
                        rows,
                        bytemuck::cast_slice(&x),
                        offset,
                        |c, a| got[c] = Some(a),
                    );
                    for (c, g) in got.iter().enumerate() {
                        let want = dot_plain(&w[c * in_dim..(c + 1) * in_dim], &x, offset);
                        assert_eq!(*g, Some(want), "in {in_dim} rows {rows} off {offset} c {c}");
                    }
                }
            }
        }
        // All -128 weights against all 127 + 128 inputs: the largest products.
        let w = vec![-128i8; 4 * 8];
        let x = vec![127i8; 8];
        for_each_dot_i8(
            bytemuck::cast_slice(&w),
            4,
            bytemuck::cast_slice(&x),
            128,
            |_, a| assert_eq!(a, 8 * -128 * 255),
        );
    }

    #[test]
    fn blocked_float_dot_equals_the_reference_bits() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let mut f = || {
            let r = rng.next();
            (r as i32 as f32) * 2f32.powi((r >> 40) as i32 % 20 - 40)
        };
        for in_dim in [1usize, 3, 6, 50, 101] {
            for rows in [1usize, 3, 4, 5, 9] {
                let w: Vec<f32> = (0..rows * in_dim).map(|_| f()).collect();
                let x: Vec<f32> = (0..in_dim).map(|_| f()).collect();
                let mut y = vec![0.0f32; rows];
                let mut wb = vec![0u8; 4 * w.len()];
                for (c, v) in wb.chunks_exact_mut(4).zip(&w) {
                    c.copy_from_slice(&v.to_le_bytes());
                }
                for data in [FloatData::Native(&w), FloatData::LittleEndian(&wb)] {
                    fully_connected_f32(
                        &x,
                        data,
                        None,
                        &mut y,
                        in_dim,
                        rows,
                        FloatActivation::None,
                    );
                    for (c, got) in y.iter().enumerate() {
                        let mut want = 0.0f32;
                        for (d, v) in x.iter().enumerate() {
                            want += v * w[c * in_dim + d];
                        }
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "in {in_dim} rows {rows} c {c}"
                        );
                    }
                }
            }
        }
    }

    /// The reference FULLY_CONNECTED row: `acc += x[d] · w[d]` from 0.0 in ascending `d`,
    /// then `+ bias` (0.0 without one), then the activation.
    fn fc_row_plain(x: &[f32], w: &[f32], bias: f32, act: FloatActivation) -> f32 {
        let mut acc = 0.0f32;
        for (v, w) in x.iter().zip(w) {
            acc += v * w;
        }
        act.apply_bounded(acc + bias)
    }

    /// TFLite's float FC clamps every result to `CalculateActivationRange`'s bounds: an
    /// overflow is ±FLT_MAX for NONE and FLT_MAX for RELU (not ∞), a NaN passes.
    #[test]
    fn float_fc_overflow_is_clamped_to_flt_max() {
        let m = f32::MAX;
        // Rows: +∞, −∞, ∞ − ∞ = NaN, finite.
        let w = [m, m, 0.0, -m, -m, 0.0, m, -m, 0.0, 1.0, 2.0, 3.0];
        let x = [2.0f32, 2.0, 1.0];
        let cases = [
            (FloatActivation::None, [m, -m]),
            (FloatActivation::Relu, [m, 0.0]),
            (FloatActivation::Relu6, [6.0, 0.0]),
            (FloatActivation::ReluN1To1, [1.0, -1.0]),
        ];
        for (act, [pos, neg]) in cases {
            let mut y = [0f32; 4];
            fully_connected_f32(&x, FloatData::Native(&w), None, &mut y, 3, 4, act);
            assert_eq!([y[0], y[1]], [pos, neg], "{act:?}");
            assert!(y[2].is_nan(), "{act:?}: {}", y[2]);
            assert_eq!(y[3], act.apply_bounded(9.0), "{act:?}");
        }
    }

    #[test]
    fn float_fc_with_bias_activation_float16_and_odd_placements_equals_the_reference() {
        let mut rng = Rng(0x0dd_5eed_f00d_cafe);
        // Random halves of every class (subnormals, ±0, large values), never inf/NaN.
        let mut h = || loop {
            let b = rng.next() as u16;
            if b & 0x7c00 != 0x7c00 {
                return b;
            }
        };
        let acts = [
            FloatActivation::None,
            FloatActivation::Relu,
            FloatActivation::ReluN1To1,
            FloatActivation::Relu6,
        ];
        for in_dim in (1usize..=17).chain([31, 32, 49, 50, 64, 99, 100, 101]) {
            for rows in 1usize..=9 {
                let wh: Vec<u16> = (0..rows * in_dim).map(|_| h()).collect();
                let bh: Vec<u16> = (0..rows).map(|_| h()).collect();
                let xh: Vec<u16> = (0..2 * in_dim).map(|_| h()).collect();
                let w: Vec<f32> = wh.iter().map(|&b| f16_bits_to_f32(b)).collect();
                let bias: Vec<f32> = bh.iter().map(|&b| f16_bits_to_f32(b)).collect();
                // Two batch rows; the second one's inputs scaled to reach the clamps.
                let x: Vec<f32> = xh.iter().map(|&b| f16_bits_to_f32(b) * 0.25).collect();
                let act = acts[(in_dim + rows) % 4];
                // Little-endian bytes at every offset 0..4 in a larger buffer.
                for shift in 0..4 {
                    let mut wb = vec![0u8; 4 * w.len() + 4];
                    for (c, v) in wb[shift..].chunks_exact_mut(4).zip(&w) {
                        c.copy_from_slice(&v.to_le_bytes());
                    }
                    let mut hb = vec![0u8; 2 * wh.len() + 4];
                    for (c, v) in hb[shift..].chunks_exact_mut(2).zip(&wh) {
                        c.copy_from_slice(&v.to_le_bytes());
                    }
                    let mut bb = vec![0u8; 2 * bh.len() + 4];
                    for (c, v) in bb[shift..].chunks_exact_mut(2).zip(&bh) {
                        c.copy_from_slice(&v.to_le_bytes());
                    }
                    let weights = [
                        FloatData::Native(&w),
                        FloatData::LittleEndian(&wb[shift..shift + 4 * w.len()]),
                        FloatData::Half(&hb[shift..shift + 2 * wh.len()]),
                    ];
                    let biases = [
                        None,
                        Some(FloatData::Native(&bias)),
                        Some(FloatData::Half(&bb[shift..shift + 2 * bh.len()])),
                    ];
                    for data in weights {
                        for (k, b) in biases.iter().enumerate() {
                            let mut y = vec![f32::NAN; 2 * rows];
                            fully_connected_f32(&x, data, *b, &mut y, in_dim, rows, act);
                            for (i, got) in y.iter().enumerate() {
                                let (batch, c) = (i / rows, i % rows);
                                let want = fc_row_plain(
                                    &x[batch * in_dim..(batch + 1) * in_dim],
                                    &w[c * in_dim..(c + 1) * in_dim],
                                    if k == 0 { 0.0 } else { bias[c] },
                                    act,
                                );
                                assert_eq!(
                                    got.to_bits(),
                                    want.to_bits(),
                                    "in {in_dim} rows {rows} shift {shift} bias {k} {act:?} y[{i}]"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn float_fc_by_hand() {
        // W = [[1, 2, 3], [-1, 0, 1]], x = [1, 1, 2], bias = [0.5, -4].
        // y0 = 1 + 2 + 6 + 0.5 = 9.5; y1 = -1 + 0 + 2 - 4 = -3 → ReLU 0.
        let w = [1.0f32, 2.0, 3.0, -1.0, 0.0, 1.0];
        let b = [0.5f32, -4.0];
        let mut y = [0.0f32; 2];
        fully_connected_f32(
            &[1.0, 1.0, 2.0],
            FloatData::Native(&w),
            Some(FloatData::Native(&b)),
            &mut y,
            3,
            2,
            FloatActivation::Relu,
        );
        assert_eq!(y, [9.5, 0.0]);
        // Same weights as little-endian bytes and as float16 give the same result.
        let mut wb = [0u8; 24];
        for (c, v) in wb.chunks_exact_mut(4).zip(w) {
            c.copy_from_slice(&v.to_le_bytes());
        }
        let mut hb = [0u8; 12];
        for (c, v) in hb.chunks_exact_mut(2).zip(w) {
            c.copy_from_slice(&half::f16::from_f32(v).to_le_bytes());
        }
        for data in [FloatData::LittleEndian(&wb), FloatData::Half(&hb)] {
            let mut y2 = [0.0f32; 2];
            let x = [1.0, 1.0, 2.0];
            fully_connected_f32(&x, data, None, &mut y2, 3, 2, FloatActivation::None);
            assert_eq!(y2, [9.0, 1.0]);
        }
    }

    #[test]
    fn f16_widening_matches_the_half_crate_for_every_bit_pattern() {
        for bits in 0..=u16::MAX {
            let want = half::f16::from_bits(bits).to_f32();
            let got = f16_bits_to_f32(bits);
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{bits:#06x}: {got} vs {want}"
            );
        }
        assert_eq!(f16_bits_to_f32(0x3c00), 1.0);
        assert_eq!(f16_bits_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(f16_bits_to_f32(0xfc00), f32::NEG_INFINITY);
    }

    #[test]
    fn symmetric_row_quantization_by_hand() {
        // max |x| = 2 → inv = 63.5; 1.0 → 63.5 → 64; -2 → -127; 0.3 → 19.05 → 19.
        let mut q = [0i8; 3];
        let (sf, zp) = quantize_row(&[1.0, -2.0, 0.3], &mut q, InputQuantization::Symmetric);
        assert_eq!(q, [64, -127, 19]);
        assert_eq!((sf, zp), (2.0 / 127.0, 0));
        let (sf, _) = quantize_row(&[0.0, 0.0], &mut q[..2], InputQuantization::Symmetric);
        assert_eq!(sf, 1.0);
    }

    #[test]
    fn asymmetric_row_quantization_by_hand() {
        // x = [0, 2.55]: rmin 0, rmax 2.55, scale 0.01; zp from min = -128 (error 128),
        // from max = 127 - 255 = -128 (error 127 + 255) → -128. q = -128 + round(x·100).
        let mut q = [0i8; 2];
        let (sf, zp) = quantize_row(&[0.0, 2.55], &mut q, InputQuantization::Asymmetric);
        assert_eq!(zp, -128);
        assert!((sf - 0.01).abs() < 1e-9);
        assert_eq!(q, [-128, 127]);
        // x = [-1, 1]: scale = 2/255, zp_min = -128 + 127.5 = -0.5, error 128 + 127.5;
        // zp_max = 127 - 127.5 = -0.5, error 127 + 127.5 (smaller) → round(-0.5) = -1.
        // In f32, 1 / (2/255) is 127.49999, so 1.0 maps to -1 + round(127.49999) = 126 and
        // -1.0 to -1 - 127 = -128.
        let (_, zp) = quantize_row(&[-1.0, 1.0], &mut q, InputQuantization::Asymmetric);
        assert_eq!(zp, -1);
        assert_eq!(1.0f32 / (2.0f32 / 255.0), 127.499_99);
        assert_eq!(q, [-128, 126]);
        // The zero point is added after rounding: x = [1, 3, 6] → s = 6/255, 1/s = 42.5;
        // 1 → -128 + round(42.5) = -85 (not round(-85.5) = -86), 3 → -128 + 128 = 0.
        let mut q = [0i8; 3];
        quantize_row(&[1.0, 3.0, 6.0], &mut q, InputQuantization::Asymmetric);
        assert_eq!(q, [-85, 0, 127]);
    }

    #[test]
    fn zero_point_fast_path_equals_f64() {
        let check = |rmin: f32, rmax: f32| {
            if rmin <= 0.0 && rmax >= 0.0 && rmin != rmax {
                assert_eq!(
                    asymmetric_zero_point(rmin, rmax),
                    asymmetric_zero_point_f64(rmin, rmax),
                    "rmin {rmin:e} ({:#x}) rmax {rmax:e} ({:#x})",
                    rmin.to_bits(),
                    rmax.to_bits()
                );
            }
        };
        // Small integers and their ratios: exact ties (a = b, 255·a = (k + 1/2)·(a + b)).
        for a in 0..=300 {
            for b in 0..=300 {
                check(-(a as f32), b as f32);
                check(-(a as f32) / 7.0, b as f32 / 7.0);
                check(-(a as f32) * 1e-30, b as f32 * 1e-30);
            }
        }
        // Ranges at and around every half-integer V = k + 1/2: b = 1, a = (k + ½)/(254.5 − k),
        // and a few thousand ulps either side, at several magnitudes.
        for k in 0..255 {
            let v = k as f64 + 0.5;
            let a0 = (v / (255.0 - v)) as f32;
            for scale in [1.0f32, 3.0, 1e-20, 1e20, 2f32.powi(-100), 2f32.powi(99)] {
                for d in -3000i32..=3000 {
                    let a = f32::from_bits((a0.to_bits() as i32 + d) as u32);
                    check(-a * scale, scale);
                    check(-scale, scale / a);
                }
            }
        }
        // Random bit patterns over the whole range, extremes and specials included.
        let mut rng = Rng(0x0123_4567_89ab_cdef);
        let f = |rng: &mut Rng| {
            let r = rng.next();
            match r % 8 {
                0 => 0.0,
                1 => f32::INFINITY,
                2 => f32::from_bits((r >> 8) as u32 & 0x7f7f_ffff),
                _ => f32::from_bits(0x3f80_0000 + ((r >> 8) as u32 % (60 << 23)) - (30 << 23)),
            }
        };
        for _ in 0..2_000_000 {
            let (a, b) = (f(&mut rng), f(&mut rng));
            check(-a, b);
        }
        check(-f32::MAX, f32::MAX);
        check(-f32::from_bits(1), f32::MAX);
        check(-f32::MAX, f32::from_bits(1));
    }

    #[test]
    fn hybrid_fc_equals_the_plain_loop_on_odd_sizes() {
        let mut rng = Rng(0x5555_aaaa_1234_4321);
        for in_dim in [1usize, 3, 4, 5, 6, 7, 50, 101] {
            for rows in [1usize, 3, 4, 5, 9, 50] {
                for mode in [InputQuantization::Symmetric, InputQuantization::Asymmetric] {
                    let w: Vec<i8> = (0..rows * in_dim).map(|_| rng.i8()).collect();
                    let x: Vec<f32> = (0..in_dim)
                        .map(|_| (rng.next() % 2001) as f32 / 100.0 - 8.0)
                        .collect();
                    let bias: Vec<f32> = (0..rows).map(|_| rng.i8() as f32 / 16.0).collect();
                    let cs: Vec<f32> = (0..rows)
                        .map(|_| (1 + rng.next() % 99) as f32 / 997.0)
                        .collect();
                    let mut csb = vec![0u8; 4 * rows];
                    for (c, v) in csb.chunks_exact_mut(4).zip(&cs) {
                        c.copy_from_slice(&v.to_le_bytes());
                    }
                    let act = [
                        FloatActivation::None,
                        FloatActivation::Relu,
                        FloatActivation::Relu6,
                    ][(rng.next() % 3) as usize];
                    for (scales, per_channel) in [
                        (WeightScales::PerTensor(0.013), false),
                        (WeightScales::PerChannel(&csb), true),
                    ] {
                        for b in [Some(FloatData::Native(&bias)), None] {
                            let mut y = vec![0.0f32; rows];
                            let mut scratch = vec![0i8; in_dim];
                            fully_connected_hybrid(
                                &x,
                                &w,
                                scales,
                                b,
                                &mut y,
                                &mut scratch,
                                in_dim,
                                rows,
                                mode,
                                act,
                            );
                            let mut q = vec![0i8; in_dim];
                            let (sf, zp) = quantize_row(&x, &mut q, mode);
                            for c in 0..rows {
                                let dot = (0..in_dim).fold(0i32, |a, d| {
                                    a + i32::from(w[c * in_dim + d]) * (i32::from(q[d]) - zp)
                                });
                                let s = if per_channel { sf * cs[c] } else { sf * 0.013 };
                                let mut want = b.map_or(0.0, |_| bias[c]);
                                want += dot as f32 * s;
                                let want = act.apply(want);
                                assert_eq!(
                                    y[c].to_bits(),
                                    want.to_bits(),
                                    "in {in_dim} rows {rows} {mode:?} c {c}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn hybrid_fc_by_hand() {
        // x = [1, -2] → symmetric: sf = 2/127, q = [64, -127] (63.5 rounds away to 64).
        // W = [[1, 2], [3, -1]] s_w = 0.5: dot0 = 64 - 254 = -190, dot1 = 192 + 127 = 319.
        // y = bias + dot · sf · s_w.
        let w = [1i8, 2, 3, -1];
        let bias = [1.0f32, 0.0];
        let mut y = [0.0f32; 2];
        let mut scratch = [0i8; 2];
        fully_connected_hybrid(
            &[1.0, -2.0],
            &w,
            WeightScales::PerTensor(0.5),
            Some(FloatData::Native(&bias)),
            &mut y,
            &mut scratch,
            2,
            2,
            InputQuantization::Symmetric,
            FloatActivation::None,
        );
        let s = (2.0f32 / 127.0) * 0.5;
        assert_eq!(y, [1.0 + (-190.0f32) * s, 319.0 * s]);
        // All-zero input gives the bias through the activation.
        fully_connected_hybrid(
            &[0.0, 0.0],
            &w,
            WeightScales::PerTensor(0.5),
            Some(FloatData::Native(&[-1.0, 2.0])),
            &mut y,
            &mut scratch,
            2,
            2,
            InputQuantization::Symmetric,
            FloatActivation::Relu,
        );
        assert_eq!(y, [0.0, 2.0]);
    }

    #[test]
    fn int8_fc_equals_the_plain_loop_on_odd_sizes() {
        use crate::micro::fixed_point::quantize_multiplier;
        let mut rng = Rng(0x7777_1111_2222_9999);
        for in_dim in [1usize, 2, 3, 4, 5, 6, 7, 50, 100, 101] {
            for rows in [1usize, 2, 3, 4, 5, 6, 9, 50] {
                let w: Vec<i8> = (0..rows * in_dim).map(|_| rng.i8()).collect();
                let x: Vec<i8> = (0..in_dim).map(|_| rng.i8()).collect();
                let mut bias = vec![0u8; 4 * rows];
                for c in bias.chunks_exact_mut(4) {
                    c.copy_from_slice(&((rng.next() as i32) >> 14).to_le_bytes());
                }
                let reals: Vec<f64> = (0..rows)
                    .map(|_| (1 + rng.next() % 5000) as f64 * 1e-5)
                    .collect();
                let (ms, ss): (Vec<i32>, Vec<i8>) = reals
                    .iter()
                    .map(|&r| {
                        let (m, s) = quantize_multiplier(r);
                        (m, s as i8)
                    })
                    .unzip();
                let p = Int8FcParams {
                    input_offset: i32::from(rng.i8()).clamp(-127, 127),
                    output_offset: i32::from(rng.i8()),
                    act_min: if rng.next().is_multiple_of(2) {
                        -128
                    } else {
                        -3
                    },
                    act_max: 127,
                };
                for per_channel in [false, true] {
                    for b in [&bias[..], &[][..]] {
                        let rq = if per_channel {
                            Requantize::PerChannel {
                                multipliers: &ms,
                                shifts: &ss,
                            }
                        } else {
                            Requantize::PerTensor {
                                multiplier: ms[0],
                                shift: i32::from(ss[0]),
                            }
                        };
                        let mut y = vec![0i8; rows];
                        fully_connected_i8(&x, &w, b, &mut y, in_dim, rows, p, rq);
                        for c in 0..rows {
                            let mut acc =
                                dot_plain(&w[c * in_dim..(c + 1) * in_dim], &x, p.input_offset);
                            if !b.is_empty() {
                                acc += i32::from_le_bytes([
                                    b[4 * c],
                                    b[4 * c + 1],
                                    b[4 * c + 2],
                                    b[4 * c + 3],
                                ]);
                            }
                            let k = if per_channel { c } else { 0 };
                            let v = multiply_by_quantized_multiplier(acc, ms[k], i32::from(ss[k]))
                                + p.output_offset;
                            let want = v.clamp(p.act_min, p.act_max) as i8;
                            assert_eq!(
                                y[c], want,
                                "in {in_dim} rows {rows} pc {per_channel} c {c}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn int8_fc_by_hand() {
        // x = [10, -5] zp_x = -3 → offset 3: (13, -2). W = [[2, 1], [-1, 4]].
        // acc0 = 26 - 2 + 100 = 124, acc1 = -13 - 8 + 0 = -21.
        // M = 0.25 → y0 = 31 + 5 = 36; y1 = round(-5.25) = -5 + 5 = 0.
        let (m, s) = crate::micro::fixed_point::quantize_multiplier(0.25);
        let mut bias = [0u8; 8];
        bias[..4].copy_from_slice(&100i32.to_le_bytes());
        let mut y = [0i8; 2];
        let p = Int8FcParams {
            input_offset: 3,
            output_offset: 5,
            act_min: -128,
            act_max: 127,
        };
        fully_connected_i8(
            &[10, -5],
            &[2, 1, -1, 4],
            &bias,
            &mut y,
            2,
            2,
            p,
            Requantize::PerTensor {
                multiplier: m,
                shift: s,
            },
        );
        assert_eq!(y, [36, 0]);
        // Per channel: M = [0.5, 1.0]: y0 = 62 + 5 = 67, y1 = -21 + 5 = -16; then ReLU at zp 5.
        let (m0, s0) = crate::micro::fixed_point::quantize_multiplier(0.5);
        let (m1, s1) = crate::micro::fixed_point::quantize_multiplier(1.0);
        fully_connected_i8(
            &[10, -5],
            &[2, 1, -1, 4],
            &bias,
            &mut y,
            2,
            2,
            Int8FcParams { act_min: 5, ..p },
            Requantize::PerChannel {
                multipliers: &[m0, m1],
                shifts: &[s0 as i8, s1 as i8],
            },
        );
        assert_eq!(y, [67, 5]);
    }

    #[test]
    fn float_activations_by_hand() {
        let x = [-7.0f32, -0.5, 0.0, 0.5, 7.0, 20.0];
        let mut y = [0.0f32; 6];
        activation_f32(&x, &mut y, FloatUnary::Clamp(FloatActivation::Relu6));
        assert_eq!(y, [0.0, 0.0, 0.0, 0.5, 6.0, 6.0]);
        activation_f32(&x, &mut y, FloatUnary::Clamp(FloatActivation::ReluN1To1));
        assert_eq!(y, [-1.0, -0.5, 0.0, 0.5, 1.0, 1.0]);
        activation_f32(&x, &mut y, FloatUnary::Logistic);
        assert_eq!(y[2], 0.5);
        assert_eq!(y[5], 1.0);
        assert!((y[3] - 0.622_459_3).abs() < 1e-6);
        activation_f32(&x, &mut y, FloatUnary::Tanh);
        assert!((y[3] - 0.462_117_16).abs() < 1e-6);
    }

    #[test]
    fn int8_table_by_hand() {
        // s_in = 0.5, zp_in = 0: q = 2 → x = 1; tanh(1) = 0.7616 / (1/128) = 97.48 → 97.
        // q = -128 → tanh(-64) = -1 → -128; q = 0 → 0 (+ zp_out 0).
        let mut table = [0u8; 256];
        build_int8_table(&mut table, tanh_f32, 0.5, 0, 1.0 / 128.0, 0);
        let mut y = [0i8; 3];
        lookup_i8(&[2, -128, 0], &mut y, &table);
        assert_eq!(y, [97, -128, 0]);
        // Logistic onto [0, 1) with s_out = 1/256, zp_out = -128: x = 0 → 0.5 · 256 − 128 = 0.
        build_int8_table(&mut table, logistic_plain, 0.1, 10, 1.0 / 256.0, -128);
        lookup_i8(&[10, 127, -128], &mut y, &table);
        // 127 → x = 11.7 → 0.99999 · 256 = 255.998 → 256 − 128 = 128 → clamped 127.
        assert_eq!(y, [0, 127, -128]);
    }

    #[test]
    fn int8_relu_by_hand() {
        // Same scale in and out (M = 1), zp_in = zp_out = -10: ReLU clamps below -10.
        let (m, s) = crate::micro::fixed_point::quantize_multiplier(1.0);
        let mut y = [0i8; 3];
        let p = Int8ClampParams {
            input_zero_point: -10,
            output_zero_point: -10,
            multiplier: m,
            shift: s,
            min: -10,
            max: 127,
        };
        activation_i8(&[-128, -10, 50], &mut y, p);
        assert_eq!(y, [-10, -10, 50]);
    }

    /// `quantize_row` as it was before the integer range pass and the bounded rounding (the
    /// LiteRT-checked semantics), kept as the reference (verbatim but for the explicit
    /// wrapping add, what the release build did).
    fn quantize_row_reference(x: &[f32], q: &mut [i8], mode: InputQuantization) -> (f32, i32) {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &v in x {
            if v < lo {
                lo = v;
            }
            if v > hi {
                hi = v;
            }
        }
        if x.is_empty() {
            lo = 0.0;
            hi = 0.0;
        }
        match mode {
            InputQuantization::Symmetric => {
                let range = libm::fabsf(lo).max(libm::fabsf(hi));
                if range == 0.0 {
                    q.iter_mut().for_each(|v| *v = 0);
                    return (1.0, 0);
                }
                let inv = 127.0f32 / range;
                for (v, o) in x.iter().zip(q.iter_mut()) {
                    let r = round_half_away_to_i32(v * inv);
                    *o = r.clamp(-127, 127) as i8;
                }
                (range / 127.0, 0)
            }
            InputQuantization::Asymmetric => {
                let (rmin, rmax) = (lo.min(0.0), hi.max(0.0));
                if rmin == rmax {
                    q.iter_mut().for_each(|v| *v = 0);
                    return (1.0, 0);
                }
                let sf = (rmax - rmin) / 255.0f32;
                let zp = asymmetric_zero_point(rmin, rmax);
                let inv = 1.0f32 / sf;
                for (v, o) in x.iter().zip(q.iter_mut()) {
                    // `+` in the original, wrapping in its release build.
                    let r = zp.wrapping_add(round_half_away_to_i32(v * inv));
                    *o = r.clamp(-128, 127) as i8;
                }
                (sf, zp)
            }
        }
    }

    /// An adversarial float: specials (NaN of both signs and several payloads, ±∞, ±0),
    /// subnormals, the extremes of f32, huge and tiny normals, values near half-integers
    /// and ordinary ones.
    fn nasty(rng: &mut Rng) -> f32 {
        let r = rng.next();
        let sign = (r as u32) & 0x8000_0000;
        let m = (r >> 32) as u32 & 0x007f_ffff;
        let bits = match (r >> 56) % 16 {
            0 => 0x7fc0_0000 | (m & 0x3f_ffff),
            1 => 0x7f80_0000 | (m | 1),
            2 => 0x7f80_0000,
            3 => 0,
            4 => m | 1,
            5 => [1, 0x007f_ffff, 0x0080_0000, 0x7f7f_ffff][(m & 3) as usize],
            6 => (((r >> 8) as u32 % 254 + 1) << 23) | m,
            7 => (((r >> 8) as u32 % 30 + 200) << 23) | m,
            8 => (((r >> 8) as u32 % 30 + 1) << 23) | m,
            9 => {
                (0.5f32 + (m % 300) as f32)
                    .to_bits()
                    .wrapping_add((r >> 20) as u32 % 5)
                    - 2
            }
            _ => (((r >> 8) as u32 % 12 + 121) << 23) | m,
        };
        f32::from_bits(sign | bits)
    }

    /// A row of `n` values in one of several styles: all alike, all ±0, ordinary values with
    /// a few nasty ones, a shared magnitude with random signs, or all nasty.
    fn nasty_row(rng: &mut Rng, n: usize) -> Vec<f32> {
        let style = rng.next() % 7;
        let one = nasty(rng);
        (0..n)
            .map(|_| match style {
                0 => one,
                1 => [0.0, -0.0][(rng.next() & 1) as usize],
                2 | 3 => {
                    if rng.next().is_multiple_of(16) {
                        nasty(rng)
                    } else {
                        (rng.next() % 20001) as f32 / 1000.0 - 10.0
                    }
                }
                4 => f32::from_bits(one.to_bits() ^ ((rng.next() as u32) & 0x8000_0000)),
                5 => {
                    if rng.next().is_multiple_of(4) {
                        one
                    } else {
                        (rng.next() % 255) as f32 * 0.25 - 31.0
                    }
                }
                _ => nasty(rng),
            })
            .collect()
    }

    #[test]
    fn bounded_rounding_equals_round_half_away() {
        let check = |y: f32| {
            assert_eq!(
                quant_asm::round_bounded(y),
                round_half_away_to_i32(y),
                "{y:e} ({:#x})",
                y.to_bits()
            );
        };
        // Every half-integer up to 2^12 and 2^22..2^23, a few ulps either side, both signs;
        // the integers and their neighbours around 2^23, 2^24 and just below 2^30.
        for k in (0..4096).chain((1 << 22) - 64..1 << 22) {
            let h = k as f32 + 0.5;
            for d in -3i32..=3 {
                let y = f32::from_bits((h.to_bits() as i32 + d) as u32);
                check(y);
                check(-y);
            }
        }
        for base in [8_388_608.0f32, 16_777_216.0, 1_073_741_824.0] {
            for d in -300i32..=300 {
                let y = f32::from_bits((base.to_bits() as i32 + d) as u32);
                if y.abs() < 1_073_741_824.0 {
                    check(y);
                    check(-y);
                }
            }
        }
        for y in [0.0f32, -0.0, f32::from_bits(1), 0.499_999_97, 0.5, f32::NAN] {
            check(y);
            check(-y);
        }
        let mut rng = Rng(0x2468_ace0_1357_9bdf);
        for _ in 0..3_000_000 {
            let y = f32::from_bits(rng.next() as u32);
            if y.is_nan() || y.abs() < 1_073_741_824.0 {
                check(y);
            }
        }
    }

    #[test]
    fn quantize_row_equals_the_reference() {
        let mut rng = Rng(0x1357_2468_9bdf_ace0);
        for round in 0..400 {
            for n in 0..=130usize {
                let x = nasty_row(&mut rng, n);
                for mode in [InputQuantization::Symmetric, InputQuantization::Asymmetric] {
                    // `q` longer than the row (by round % 3): what is written past it is
                    // compared too.
                    let len = n + round % 3;
                    let (mut got, mut want) = (vec![0x5ai8; len], vec![0x5ai8; len]);
                    let a = quantize_row(&x, &mut got, mode);
                    let b = quantize_row_reference(&x, &mut want, mode);
                    let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        (a.0.to_bits(), a.1, &got),
                        (b.0.to_bits(), b.1, &want),
                        "{mode:?} n {n} x {:x?}",
                        bits(&x)
                    );
                    // The offset form: the same values less the zero point, the same factor.
                    let mut off = vec![0x5a5ai16; len];
                    let sf = quantize_row_offset(&x, &mut off, mode);
                    assert_eq!(sf.to_bits(), b.0.to_bits());
                    for (i, (&o, &w)) in off.iter().zip(&want).enumerate() {
                        // Past the row: 0 where it quantized to zero, else untouched.
                        let expect = if i < n {
                            i16::from(w) - b.1 as i16
                        } else if w == 0 {
                            0
                        } else {
                            0x5a5a
                        };
                        assert_eq!(o, expect, "{mode:?} n {n} i {i} x {:x?}", bits(&x));
                    }
                }
            }
        }
        // Shorter `q` than the row, and the hand-picked rows.
        let rows: [&[f32]; 9] = [
            &[-f32::from_bits(1), f32::from_bits(2)],
            &[f32::NAN, 1.0, -2.0],
            &[f32::NAN, f32::NAN],
            &[-0.0, 0.0, -0.0],
            &[f32::INFINITY, 1.0],
            &[f32::NEG_INFINITY, f32::INFINITY, 0.0],
            &[f32::from_bits(1), -f32::from_bits(1)],
            &[f32::MAX, -f32::MAX, 1.0],
            &[3.0; 7],
        ];
        for x in rows {
            for mode in [InputQuantization::Symmetric, InputQuantization::Asymmetric] {
                for len in [0, 1, x.len(), x.len() + 2] {
                    let (mut got, mut want) = (vec![7i8; len], vec![7i8; len]);
                    let a = quantize_row(x, &mut got, mode);
                    let b = quantize_row_reference(x, &mut want, mode);
                    assert_eq!((a.0.to_bits(), a.1, got), (b.0.to_bits(), b.1, want));
                }
            }
        }
    }

    /// The hybrid kernel as a plain loop with the semantics it has always had (the
    /// reference `quantize_row`, the output starting at the bias, `+ (f32)acc · s`, the
    /// clamp with NaN passing; an input zero everywhere gives act(bias)).
    #[allow(clippy::too_many_arguments)]
    fn fully_connected_hybrid_reference(
        input: &[f32],
        weights: &[i8],
        scales: WeightScales<'_>,
        bias: Option<FloatData<'_>>,
        output: &mut [f32],
        in_dim: usize,
        out_dim: usize,
        mode: InputQuantization,
        activation: FloatActivation,
    ) {
        if input.iter().all(|&v| v == 0.0) {
            for (c, out) in output.iter_mut().enumerate() {
                *out = activation.apply(bias.map_or(0.0, |b| b.get(c % out_dim)));
            }
            return;
        }
        let mut q = vec![0i8; in_dim];
        for (x, y) in input
            .chunks_exact(in_dim)
            .zip(output.chunks_exact_mut(out_dim))
        {
            let (sf, zp) = quantize_row_reference(x, &mut q, mode);
            for (c, y) in y.iter_mut().enumerate() {
                let mut acc = 0i32;
                for d in 0..in_dim {
                    let w = i32::from(weights[c * in_dim + d]);
                    acc = acc.wrapping_add(w.wrapping_mul(i32::from(q[d]) - zp));
                }
                let s = match scales {
                    WeightScales::PerTensor(s) => sf * s,
                    WeightScales::PerChannel(b) => {
                        let v = f32::from_le_bytes([
                            b[4 * c],
                            b[4 * c + 1],
                            b[4 * c + 2],
                            b[4 * c + 3],
                        ]);
                        sf * v
                    }
                };
                let mut v = bias.map_or(0.0, |b| b.get(c));
                v += acc as f32 * s;
                *y = activation.apply(v);
            }
        }
    }

    const ACTS: [FloatActivation; 4] = [
        FloatActivation::None,
        FloatActivation::Relu,
        FloatActivation::ReluN1To1,
        FloatActivation::Relu6,
    ];

    #[test]
    fn hybrid_fc_equals_the_reference_on_nasty_data() {
        let mut rng = Rng(0x0f0f_1e1e_2d2d_3c3c);
        // Room for byte offsets 0..=3 of little-endian f32 (and 16-bit) bias and scales.
        let mut bias_bytes = vec![0u8; 4 * 64 + 8];
        let mut scale_bytes = vec![0u8; 4 * 64 + 8];
        for case in 0..6000 {
            let in_dim = [1usize, 2, 3, 4, 5, 7, 8, 16, 33, 100][case % 10];
            let out_dim = [1usize, 2, 3, 4, 5, 6, 9, 50][(case / 10) % 8];
            let batches = 1 + (case / 80) % 3;
            let mode = [InputQuantization::Symmetric, InputQuantization::Asymmetric][case % 2];
            let act = ACTS[(case / 2) % 4];
            let style = rng.next() % 8;
            let mut x: Vec<f32> = Vec::new();
            for _ in 0..batches {
                x.extend(match style {
                    // All zero (±0), the kernel's shortcut; one row zero; NaN and the rest.
                    0 => (0..in_dim)
                        .map(|_| [0.0, -0.0][(rng.next() & 1) as usize])
                        .collect(),
                    1 if rng.next() & 1 == 0 => vec![0.0; in_dim],
                    2 | 3 => nasty_row(&mut rng, in_dim),
                    _ => (0..in_dim)
                        .map(|_| (rng.next() % 2001) as f32 / 100.0 - 10.0)
                        .collect::<Vec<_>>(),
                });
            }
            let w: Vec<i8> = (0..in_dim * out_dim).map(|_| rng.i8()).collect();
            let value = |rng: &mut Rng| match rng.next() % 6 {
                0 => nasty(rng),
                1 => [0.0, -0.0][(rng.next() & 1) as usize],
                _ => (rng.next() % 2001) as f32 / 500.0 - 2.0,
            };
            let bias_f32: Vec<f32> = (0..out_dim).map(|_| value(&mut rng)).collect();
            let scales_f32: Vec<f32> = (0..out_dim)
                .map(|_| {
                    if rng.next().is_multiple_of(10) {
                        value(&mut rng)
                    } else {
                        (1 + rng.next() % 999) as f32 / 7919.0
                    }
                })
                .collect();
            let (bo, so) = ((rng.next() % 4) as usize, (rng.next() % 4) as usize);
            for (c, v) in bias_f32.iter().enumerate() {
                bias_bytes[bo + 4 * c..bo + 4 * c + 4].copy_from_slice(&v.to_le_bytes());
            }
            for (c, v) in scales_f32.iter().enumerate() {
                scale_bytes[so + 4 * c..so + 4 * c + 4].copy_from_slice(&v.to_le_bytes());
            }
            let half: Vec<u8> = bias_f32
                .iter()
                .flat_map(|v| {
                    let h = half::f16::from_f32(*v).to_bits();
                    h.to_le_bytes()
                })
                .collect();
            let bias = match rng.next() % 4 {
                0 => None,
                1 => Some(FloatData::Native(&bias_f32)),
                2 => Some(FloatData::LittleEndian(&bias_bytes[bo..bo + 4 * out_dim])),
                _ => Some(FloatData::Half(&half)),
            };
            let scales = if rng.next().is_multiple_of(3) {
                WeightScales::PerTensor(scales_f32[0])
            } else {
                WeightScales::PerChannel(&scale_bytes[so..so + 4 * out_dim])
            };
            let total = batches * out_dim;
            let (mut got, mut want) = (vec![7.0f32; total + 2], vec![7.0f32; total + 2]);
            let mut scratch = vec![0i8; in_dim];
            fully_connected_hybrid(
                &x,
                &w,
                scales,
                bias,
                &mut got[..total],
                &mut scratch,
                in_dim,
                out_dim,
                mode,
                act,
            );
            fully_connected_hybrid_reference(
                &x,
                &w,
                scales,
                bias,
                &mut want[..total],
                in_dim,
                out_dim,
                mode,
                act,
            );
            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got),
                bits(&want),
                "case {case}: in {in_dim} out {out_dim} batches {batches} {mode:?} {act:?} \
                 bias {bias:?} scales {scales:?} x {:x?}",
                bits(&x)
            );
        }
    }
}
