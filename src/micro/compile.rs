//! Ahead-of-time compilation of a validated [`Model`] to Rust source: for a board that knows
//! its model at build time (the firmware's `compiled` feature).
//!
//! [`emit_rust`] runs on the host (in a build script). It reads the model with this crate's
//! own reader and planner, builds the same [`Interpreter`] the board would (so the int8
//! tables and per-channel multipliers come from the very code that computes them at run time),
//! and writes a Rust module that calls the public [`kernels`](super::kernels) in operator order
//! on static buffers:
//!
//! - each constant tensor an operator reads becomes a typed `static` (`[i8; N]`, `[f32; N]`
//!   or 4-aligned bytes), so only the constant data is embedded, not the flatbuffer;
//! - each activation tensor a field of `Buffers`, and one scratch row for the hybrid kernels;
//! - `run(&mut Buffers, &[f32; 6]) -> [f32; 4]`, the protocol's solve: quantize or copy the
//!   input as [`MicroSolver`](crate::protocol::MicroSolver) does, the kernels, dequantize or
//!   copy the output.
//!
//! Every kernel receives the values the interpreter would hand it (weights as the same
//! numbers, the same parameters, the same float data variant or one that reads the same
//! values), so the answers are bit-identical to the interpreter's. Anything the compiled path
//! does not handle is refused with [`CompileError::Unsupported`], naming the operator; such a
//! model still runs on the generic interpreter.
//!
//! - each hybrid FULLY_CONNECTED with batch 1 and constant weights and bias runs on
//!   [`fully_connected_hybrid_stream`](super::kernels::fully_connected_hybrid_stream), its
//!   weights as 16-bit lanes with the scales and biases ([`stream_words_hybrid`]), its
//!   input quantized into one shared row of 16-bit lanes;
//! - each int8 FULLY_CONNECTED that [`stream_words`] accepts, with batch 1, runs on
//!   [`fully_connected_i8_stream`](super::kernels::fully_connected_i8_stream): its weights,
//!   bias and requantization laid out once as the words that kernel reads, and its input and
//!   output activations held as 16-bit lanes (only where every reader of the activation is
//!   such a layer, or the protocol's own quantize and dequantize).
//!
//! The generated module expects `tflite_rs` as a dependency and nothing else.

use core::fmt::{self, Write};

use super::interpreter::Interpreter;
use super::kernels::{
    f16_bits_to_f32, relu_bits_bound, row_requantization, stream_words, stream_words_hybrid,
    FloatActivation, FloatUnary, InputQuantization, Int8FcParams, Requantize, StreamRefusal,
    StreamShape,
};
use super::model::{Fc, Kernel, Location, Model, Requant, TensorMeta};
use super::types::{builtin_name, ElementType, InterpreterError};

/// Why a model cannot be compiled.
#[derive(Debug, Clone, PartialEq)]
pub enum CompileError {
    /// Operator `op` (its builtin `name`) uses something the compiled path does not support.
    Unsupported {
        /// 0-based operator index.
        op: usize,
        /// The operator's schema name.
        name: &'static str,
        /// What is not supported.
        why: &'static str,
    },
    /// The graph's input or output is not what the protocol needs (one FLOAT32 or quantized
    /// INT8 tensor of 6 and of 4 values).
    Io(&'static str),
    /// The interpreter refused the model (the arena given to [`emit_rust`] is too small).
    Interpreter(InterpreterError),
    /// Writing the source failed.
    Write,
}

impl fmt::Display for CompileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CompileError::Unsupported { op, name, why } => write!(
                f,
                "operator {op} ({name}): {why} is not supported by the compiled firmware; \
                 build the generic firmware (without feature `compiled`) for this model"
            ),
            CompileError::Io(why) => write!(f, "graph input/output: {why}"),
            CompileError::Interpreter(e) => write!(f, "interpreter: {e}"),
            CompileError::Write => f.write_str("writing the generated source failed"),
        }
    }
}

impl From<fmt::Error> for CompileError {
    fn from(_: fmt::Error) -> Self {
        CompileError::Write
    }
}

/// What [`emit_rust`] generated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Bytes of `Buffers` (activations and scratch; the compiled arena).
    pub buffer_bytes: usize,
    /// Bytes of constant data (weights, biases, scales, tables, multipliers) emitted.
    pub constant_bytes: usize,
    /// Kernel calls in `run`.
    pub kernel_calls: usize,
}

/// Writes the Rust module for `model` to `out` (see the module documentation).
///
/// `arena` must have at least [`Model::arena_size`] bytes: the interpreter is built in it on
/// the host to obtain the tables and multipliers it computes at start-up.
pub fn emit_rust<const T: usize, const O: usize>(
    model: &Model<'_, T, O>,
    arena: &mut [u8],
    out: &mut dyn Write,
) -> Result<Summary, CompileError> {
    let interpreter = Interpreter::new(model, arena).map_err(CompileError::Interpreter)?;
    let mut e = Emitter {
        model,
        arena: &*interpreter.arena,
        out,
        emitted: [false; T],
        stream: [None; O],
        hybrid: [None; O],
        wide: [0; T],
        padded: [0; T],
        max_of: [None; T],
        summary: Summary {
            buffer_bytes: 0,
            constant_bytes: 0,
            kernel_calls: 0,
        },
    };
    e.emit()?;
    Ok(e.summary)
}

struct Emitter<'x, 'm, const T: usize, const O: usize> {
    model: &'x Model<'m, T, O>,
    /// The host interpreter's arena after `Interpreter::new` (tables, multipliers).
    arena: &'x [u8],
    out: &'x mut dyn Write,
    /// Constant tensors already written as statics.
    emitted: [bool; T],
    /// The int8 FC operators that run on the stream layout (see [`Emitter::plan_stream`]).
    stream: [Option<StreamShape>; O],
    /// The hybrid FC operators that run on the hybrid stream layout (batch 1, constant
    /// weights and bias).
    hybrid: [Option<StreamShape>; O],
    /// For each float activation a hybrid stream layer writes and only hybrid stream layers
    /// read, its length rounded up to the layer's groups (the kernel stores whole groups);
    /// 0 for the others.
    padded: [usize; T],
    /// For each float activation a hybrid stream layer has written, that operator: its call
    /// returned the activation's maximum (`_m{op}`) for the next layer's quantizer.
    max_of: [Option<usize>; T],
    /// For each activation held as 16-bit lanes (the stream layers' inputs and outputs), its
    /// lane count; 0 for the others.
    wide: [usize; T],
    summary: Summary,
}

/// Writes a stream layout's words through its argument (`stream_words` or
/// `stream_words_hybrid` with the layer's constants bound).
type LayoutBuilder<'a> = dyn FnMut(&mut dyn FnMut(i32)) -> Result<StreamShape, StreamRefusal> + 'a;

/// How an operator's input reaches the kernel.
enum Operand {
    /// A field of `Buffers`.
    Field(usize),
    /// A `static` of constant data.
    Static(usize),
}

fn activation(a: FloatActivation) -> &'static str {
    match a {
        FloatActivation::None => "FloatActivation::None",
        FloatActivation::Relu => "FloatActivation::Relu",
        FloatActivation::ReluN1To1 => "FloatActivation::ReluN1To1",
        FloatActivation::Relu6 => "FloatActivation::Relu6",
    }
}

fn mode(m: InputQuantization) -> &'static str {
    match m {
        InputQuantization::Symmetric => "InputQuantization::Symmetric",
        InputQuantization::Asymmetric => "InputQuantization::Asymmetric",
    }
}

/// A static's name: a letter and an index.
struct Name(char, usize);

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.0, self.1)
    }
}

/// Float data as the interpreter would hand it to a kernel.
#[derive(Clone, Copy)]
enum FloatExpr {
    /// An activation (`FloatData::Native`).
    Field(usize),
    /// A FLOAT32 constant, as native values (the interpreter's little-endian bytes, read
    /// aligned, are the same values).
    Static(usize),
    /// FLOAT16 bytes of a constant.
    Half(usize),
}

impl FloatExpr {
    /// Weights and bias both constant: the layer can be a static `kernels::FloatLayer`.
    fn all_constant(weights: FloatExpr, bias: Option<FloatExpr>) -> bool {
        let constant = |e: FloatExpr| !matches!(e, FloatExpr::Field(_));
        constant(weights) && bias.is_none_or(constant)
    }
}

impl fmt::Display for FloatExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FloatExpr::Field(t) => write!(f, "FloatData::Native(&b.t{t})"),
            FloatExpr::Static(t) => write!(f, "FloatData::Native(&T{t})"),
            FloatExpr::Half(t) => write!(f, "FloatData::Half(&T{t}.0)"),
        }
    }
}

struct OptionExpr(Option<FloatExpr>);

impl fmt::Display for OptionExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(e) => write!(f, "Some({e})"),
            None => f.write_str("None"),
        }
    }
}

enum ScalesExpr {
    PerTensor(f32),
    PerChannel(usize),
}

impl fmt::Display for ScalesExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ScalesExpr::PerTensor(s) => write!(f, "WeightScales::PerTensor({})", Bits(s)),
            ScalesExpr::PerChannel(i) => write!(f, "WeightScales::PerChannel(&S{i}.0)"),
        }
    }
}

/// A slice argument.
enum SliceExpr {
    Field(usize),
    /// A typed (`[i8; N]` / `[f32; N]`) constant.
    Static(usize),
    /// A constant as bytes.
    Bytes(usize),
    Empty,
}

impl fmt::Display for SliceExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SliceExpr::Field(t) => write!(f, "&b.t{t}"),
            SliceExpr::Static(t) => write!(f, "&T{t}"),
            SliceExpr::Bytes(t) => write!(f, "&T{t}.0"),
            SliceExpr::Empty => f.write_str("&[]"),
        }
    }
}

struct UnaryExpr(FloatUnary);

impl fmt::Display for UnaryExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            FloatUnary::Clamp(a) => write!(f, "FloatUnary::Clamp({})", activation(a)),
            FloatUnary::Logistic => f.write_str("FloatUnary::Logistic"),
            FloatUnary::Tanh => f.write_str("FloatUnary::Tanh"),
            #[cfg(feature = "elementwise")]
            FloatUnary::LeakyRelu(alpha) => write!(f, "FloatUnary::LeakyRelu({alpha:#010x})"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Gelu(approximate) => write!(f, "FloatUnary::Gelu({approximate})"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Exp => f.write_str("FloatUnary::Exp"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Log => f.write_str("FloatUnary::Log"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Elu => f.write_str("FloatUnary::Elu"),
            #[cfg(feature = "elementwise")]
            FloatUnary::HardSwish => f.write_str("FloatUnary::HardSwish"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Neg => f.write_str("FloatUnary::Neg"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Abs => f.write_str("FloatUnary::Abs"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Square => f.write_str("FloatUnary::Square"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Sqrt => f.write_str("FloatUnary::Sqrt"),
            #[cfg(feature = "elementwise")]
            FloatUnary::Rsqrt => f.write_str("FloatUnary::Rsqrt"),
        }
    }
}

/// Why the compiled path refuses `kernel` (one of those both passes leave to their last arm):
/// the words for `operator N (NAME): … is not supported by the compiled firmware`.
fn refusal(kernel: &Kernel) -> &'static str {
    match *kernel {
        #[cfg(feature = "elementwise")]
        Kernel::LeakyI8 { .. } => "a quantized LEAKY_RELU",
        #[cfg(feature = "elementwise")]
        Kernel::Concatenation { .. } => "a CONCATENATION",
        #[cfg(feature = "elementwise")]
        Kernel::PreluF32 { .. } | Kernel::PreluI8 { .. } => "a PRELU",
        #[cfg(feature = "elementwise")]
        Kernel::SoftmaxF32 { .. } | Kernel::SoftmaxI8 { .. } | Kernel::LogSoftmaxI8 { .. } => {
            "a SOFTMAX or LOG_SOFTMAX"
        }
        #[cfg(all(feature = "elementwise", feature = "int16"))]
        Kernel::SoftmaxI16 { .. } => "an int16 activation (16x8 quantization)",
        #[cfg(feature = "elementwise")]
        Kernel::HardSwishI8 { .. } => "a quantized HARD_SWISH",
        #[cfg(feature = "elementwise")]
        Kernel::MinMax { .. } => "a MAXIMUM or MINIMUM",
        #[cfg(feature = "elementwise")]
        Kernel::Compare { .. } => "a comparison (a bool tensor)",
        #[cfg(feature = "elementwise")]
        Kernel::MeanF32 { .. } | Kernel::MeanI8 { .. } => "a MEAN",
        #[cfg(feature = "elementwise")]
        Kernel::ReduceF32 { .. } | Kernel::ReduceI8 { .. } | Kernel::SumI8 { .. } => {
            "a SUM, REDUCE_MAX or REDUCE_MIN"
        }
        #[cfg(feature = "elementwise")]
        Kernel::Slice { .. } => "a SLICE",
        #[cfg(feature = "elementwise")]
        Kernel::RootI8 { .. } => "a quantized RSQRT or SQRT",
        #[cfg(feature = "elementwise")]
        Kernel::SquaredDifferenceF32 { .. } => "a SQUARED_DIFFERENCE",
        #[cfg(feature = "elementwise")]
        Kernel::Select { .. } => "a SELECT_V2",
        #[cfg(feature = "elementwise")]
        Kernel::ZerosLike { .. } => "a ZEROS_LIKE",
        #[cfg(feature = "elementwise")]
        Kernel::Cast { .. } => "a CAST",
        #[cfg(feature = "elementwise")]
        Kernel::AbsI8 { .. } => "a quantized ABS",
        #[cfg(all(feature = "elementwise", feature = "int16"))]
        Kernel::RequantizeI16 { .. } => "an int16 activation (16x8 quantization)",
        #[cfg(feature = "elementwise")]
        Kernel::Requantize { .. } => "a QUANTIZE between int8 and uint8 (a requantization)",
        #[cfg(feature = "elementwise")]
        Kernel::BinaryI8 { params, .. }
            if params.op == super::kernels::BinaryOp::SquaredDifference =>
        {
            "a SQUARED_DIFFERENCE"
        }
        #[cfg(feature = "elementwise")]
        Kernel::BinaryF32 { .. } | Kernel::BinaryI8 { .. } => {
            "an element-wise ADD, SUB, MUL or DIV"
        }
        #[cfg(all(feature = "elementwise", feature = "int16"))]
        Kernel::BinaryI16 { .. } => "an element-wise ADD, SUB or MUL",
        #[cfg(feature = "int16")]
        Kernel::FcI16 { .. }
        | Kernel::ClampI16 { .. }
        | Kernel::SigmoidI16 { .. }
        | Kernel::QuantizeI16 { .. }
        | Kernel::DequantizeI16 { .. } => "an int16 activation (16x8 quantization)",
        #[cfg(all(feature = "elementwise", feature = "int16"))]
        Kernel::LeakyI16 { .. } => "an int16 activation (16x8 quantization)",
        #[allow(unreachable_patterns)]
        _ => "a kernel the compiled path does not implement",
    }
}

/// A stream layer's clamp: `None` for the full int8 range.
struct ClampExpr(Int8FcParams);

impl fmt::Display for ClampExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0.act_min, self.0.act_max) {
            (-128, 127) => f.write_str("None"),
            (lo, hi) => write!(f, "Some(({lo}, {hi}))"),
        }
    }
}

/// Float constants a hybrid stream layer folds: little-endian f32 or f16 bytes, or one
/// value for every row.
#[derive(Clone, Copy)]
enum Floats<'m> {
    F32(&'m [u8]),
    F16(&'m [u8]),
    One(f32),
}

impl Floats<'_> {
    fn covers(&self, n: usize) -> bool {
        match self {
            Floats::F32(b) => b.len() >= 4 * n,
            Floats::F16(b) => b.len() >= 2 * n,
            Floats::One(_) => true,
        }
    }

    /// Value `r` (in range: see [`Self::covers`]).
    fn get(&self, r: usize) -> f32 {
        match *self {
            Floats::F32(b) => {
                f32::from_le_bytes([b[4 * r], b[4 * r + 1], b[4 * r + 2], b[4 * r + 3]])
            }
            Floats::F16(b) => f16_bits_to_f32(u16::from_le_bytes([b[2 * r], b[2 * r + 1]])),
            Floats::One(v) => v,
        }
    }
}

/// An `f32` as an exact Rust expression.
struct Bits(f32);

impl fmt::Display for Bits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "f32::from_bits({:#010x})", self.0.to_bits())
    }
}

impl<'x, 'm, const T: usize, const O: usize> Emitter<'x, 'm, T, O> {
    fn meta(&self, t: usize) -> &TensorMeta<'m> {
        &self.model.tensors[t]
    }

    fn constant(&self, t: usize) -> Option<&'m [u8]> {
        match self.meta(t).location {
            Location::Constant { start, len } => self
                .model
                .bytes()
                .get(start as usize..(start + len) as usize),
            _ => None,
        }
    }

    /// The int8 FC's weights (row-major int8) and bias (little-endian i32 bytes, or empty).
    fn int8_constants(&self, op: usize, fc: Fc) -> Result<(&'m [i8], &'m [u8]), CompileError> {
        let weights = self
            .constant(fc.weights.into())
            .filter(|_| self.meta(fc.weights.into()).ty == ElementType::I8)
            .ok_or_else(|| self.unsupported(op, "int8 weights that are not constant INT8"))?;
        let bias = match fc.bias {
            None => &[][..],
            Some(b) => self
                .constant(b.into())
                .filter(|_| self.meta(b.into()).ty == ElementType::I32)
                .ok_or_else(|| self.unsupported(op, "an int8 bias that is not constant INT32"))?,
        };
        Ok((bytemuck::cast_slice(weights), bias))
    }

    /// The int8 FC's requantization as the interpreter hands it to the kernel.
    fn requantize(
        &self,
        op: usize,
        fc: Fc,
        requant: Requant,
    ) -> Result<Requantize<'x>, CompileError> {
        Ok(match requant {
            Requant::PerTensor { multiplier, shift } => Requantize::PerTensor { multiplier, shift },
            Requant::PerChannel {
                multipliers_at,
                shifts_at,
            } => {
                let n = fc.out_dim as usize;
                let (m, s) = (multipliers_at as usize, shifts_at as usize);
                let arena: &'x [u8] = self.arena;
                let (Some(m), Some(s)) = (arena.get(m..m + 4 * n), arena.get(s..s + n)) else {
                    return Err(self.unsupported(op, "multipliers outside the arena"));
                };
                Requantize::PerChannel {
                    multipliers: bytemuck::try_cast_slice(m)
                        .map_err(|_| self.unsupported(op, "unaligned multipliers"))?,
                    shifts: bytemuck::cast_slice(s),
                }
            }
        })
    }

    /// Whether int8 FC operator `op` can run on the stream layout (batch 1, constant weights
    /// and bias, a requantization [`stream_words`] folds exactly): its shape.
    fn stream_shape(&self, op: usize) -> Option<StreamShape> {
        let Kernel::FcI8 {
            fc,
            params,
            requant,
        } = self.model.ops[op].kernel
        else {
            return None;
        };
        let (in_dim, out_dim) = (fc.in_dim as usize, fc.out_dim as usize);
        let batch_one = self.meta(fc.input.into()).elements as usize == in_dim
            && self.meta(fc.output.into()).elements as usize == out_dim;
        let arena = |t: u16| matches!(self.meta(t.into()).location, Location::Arena { .. });
        if !batch_one || !arena(fc.input) || !arena(fc.output) {
            return None;
        }
        let requant = self.requantize(op, fc, requant).ok()?;
        let (weights, bias) = self.int8_constants(op, fc).ok()?;
        let per_row = |r| row_requantization(requant, r);
        let shape: Result<StreamShape, StreamRefusal> = stream_words(
            weights,
            bias,
            in_dim,
            out_dim,
            params,
            &per_row,
            &mut |_| {},
        );
        shape.ok()
    }

    /// `static W{op}: [i32; words] = [...];` from the words `build` emits (a stream layout)
    /// through its argument; its shape, or its refusal naming the operator.
    fn words_static(
        &mut self,
        op: usize,
        words: usize,
        build: &mut LayoutBuilder<'_>,
    ) -> Result<StreamShape, CompileError> {
        write!(self.out, "static W{op}: [i32; {words}] = [")?;
        let mut failed = false;
        let out = &mut *self.out;
        let built = build(&mut |w| failed |= write!(out, "{w},").is_err());
        let shape = built.map_err(|e| self.unsupported(op, e.as_str()))?;
        if failed {
            return Err(CompileError::Write);
        }
        writeln!(self.out, "];")?;
        Ok(shape)
    }

    /// The float values of a constant tensor (f32 or f16 data, or a folded float16 tensor).
    fn float_values(&self, t: usize) -> Option<Floats<'m>> {
        match self.meta(t).location {
            Location::Constant { .. } => match self.meta(t).ty {
                ElementType::F32 => self.constant(t).map(Floats::F32),
                ElementType::F16 => self.constant(t).map(Floats::F16),
                _ => None,
            },
            Location::FoldedHalf { source } => self.constant(source.into()).map(Floats::F16),
            _ => None,
        }
    }

    /// A hybrid FC's weights, per-row weight scales and biases, when it can take the hybrid
    /// stream layout (batch 1, constant INT8 weights, constant float bias or none).
    fn hybrid_parts(&self, op: usize) -> Option<(Fc, &'m [i8], Floats<'m>, Option<Floats<'m>>)> {
        let Kernel::FcHybrid {
            fc, per_channel, ..
        } = self.model.ops[op].kernel
        else {
            return None;
        };
        let (in_dim, out_dim) = (fc.in_dim as usize, fc.out_dim as usize);
        let (wm, xm, ym) = (
            self.meta(fc.weights.into()),
            self.meta(fc.input.into()),
            self.meta(fc.output.into()),
        );
        if xm.elements as usize != in_dim
            || ym.elements as usize != out_dim
            || wm.ty != ElementType::I8
            || !matches!(ym.location, Location::Arena { .. })
            || !matches!(xm.location, Location::Arena { .. })
        {
            return None;
        }
        let weights: &'m [i8] = bytemuck::cast_slice(self.constant(fc.weights.into())?);
        let scales = if per_channel {
            let at = wm.quant.scales_at as usize;
            let bytes = self.model.bytes().get(at..at + 4 * out_dim)?;
            Floats::F32(bytes)
        } else {
            Floats::One(wm.quant.scale)
        };
        let bias = match fc.bias {
            None => None,
            Some(b) => Some(self.float_values(b.into())?),
        };
        if weights.len() < in_dim * out_dim
            || !scales.covers(out_dim)
            || bias.is_some_and(|b| !b.covers(out_dim))
        {
            return None;
        }
        Some((fc, weights, scales, bias))
    }

    /// Chooses the stream layers and the activations held as 16-bit lanes: a layer runs on
    /// the stream layout when [`Self::stream_shape`] takes it and its input and output are
    /// wide; an int8 activation is wide when it comes from a stream layer or a QUANTIZE (or
    /// is the graph's `input`) and every operator reading it is a stream layer reading it as
    /// its input or a DEQUANTIZE (those two write and read the lanes in an inline loop).
    /// Dropping a layer can make a tensor narrow, so this runs until nothing changes.
    fn plan_stream(&mut self, input: usize) {
        let model = self.model;
        for i in 0..model.ops.len() {
            self.stream[i] = self.stream_shape(i);
            self.hybrid[i] = self
                .hybrid_parts(i)
                .map(|(fc, ..)| StreamShape::new(fc.in_dim as usize, fc.out_dim as usize));
        }
        for (i, op) in model.ops.iter().enumerate() {
            let (Some(s), Kernel::FcHybrid { fc, .. }) = (self.hybrid[i], op.kernel) else {
                continue;
            };
            let t = usize::from(fc.output);
            let only_hybrid_inputs = model.ops.iter().enumerate().all(|(j, r)| {
                let reads = r.inputs[..usize::from(r.input_count)].contains(&(t as i32));
                let as_input = match r.kernel {
                    Kernel::FcHybrid { fc, .. } => {
                        usize::from(fc.input) == t
                            && usize::from(fc.weights) != t
                            && fc.bias.map(usize::from) != Some(t)
                    }
                    _ => false,
                };
                !reads || (self.hybrid[j].is_some() && as_input)
            });
            if only_hybrid_inputs {
                self.padded[t] = s.output_len();
            }
        }
        loop {
            let mut wide = [0usize; T];
            for (t, m) in model.tensors.iter().enumerate() {
                if m.ty != ElementType::I8 || !matches!(m.location, Location::Arena { .. }) {
                    continue;
                }
                let mut lanes = (m.elements as usize).next_multiple_of(4);
                // Produced by stream layers only (or the graph's input, which the protocol
                // writes).
                let (mut produced, mut ok) = (t == input, true);
                for (i, op) in model.ops.iter().enumerate() {
                    if op.output == t as i32 {
                        match (self.stream[i], op.kernel) {
                            (Some(s), _) => {
                                produced = true;
                                lanes = lanes.max(s.output_len());
                            }
                            (None, Kernel::Quantize { .. }) => produced = true,
                            _ => ok = false,
                        }
                    }
                }
                ok &= produced;
                for (i, op) in model.ops.iter().enumerate() {
                    if !op.inputs[..usize::from(op.input_count)].contains(&(t as i32)) {
                        continue;
                    }
                    match (self.stream[i], op.kernel) {
                        (Some(s), Kernel::FcI8 { fc, .. })
                            if usize::from(fc.input) == t
                                && usize::from(fc.weights) != t
                                && fc.bias.map(usize::from) != Some(t) =>
                        {
                            lanes = lanes.max(s.input_len())
                        }
                        (None, Kernel::DequantizeI8 { input, .. }) if usize::from(input) == t => {}
                        _ => ok = false,
                    }
                }
                if ok {
                    wide[t] = lanes;
                }
            }
            let mut changed = false;
            for (i, op) in model.ops.iter().enumerate() {
                if let (Some(_), Kernel::FcI8 { fc, .. }) = (self.stream[i], op.kernel) {
                    if wide[usize::from(fc.input)] == 0 || wide[usize::from(fc.output)] == 0 {
                        self.stream[i] = None;
                        changed = true;
                    }
                }
            }
            if !changed {
                self.wide = wide;
                return;
            }
        }
    }

    fn emit(&mut self) -> Result<(), CompileError> {
        let model = self.model;
        writeln!(
            self.out,
            "// Generated by tflite_rs::micro::compile::emit_rust; do not edit.\n\
             #[allow(unused_imports)]\n\
             use tflite_rs::micro::kernels::{{self, FloatActivation, FloatData, FloatUnary, \
             InputQuantization, Int8ClampParams, Int8FcParams, Requantize, WeightScales}};\n\
             #[allow(unused_imports)]\n\
             use tflite_rs::micro::quant;\n\
             /// 4-byte aligned bytes (float data read in place, int32 biases).\n\
             #[repr(C, align(4))]\n\
             pub struct A4<T>(pub T);\n"
        )?;
        // The graph's one input and one output, as the protocol's MicroSolver takes them.
        let (Some(&input), Some(&output), 1, 1) = (
            model.inputs.first(),
            model.outputs.first(),
            model.inputs.len(),
            model.outputs.len(),
        ) else {
            return Err(CompileError::Io("the protocol needs 1 input and 1 output"));
        };
        let (input, output) = (usize::from(input), usize::from(output));
        for (t, n, which) in [(input, 6, "the input"), (output, 4, "the output")] {
            let m = self.meta(t);
            if m.elements != n || !matches!(m.location, Location::Arena { .. }) {
                return Err(CompileError::Io(if which == "the input" {
                    "the input must be an activation of 6 values"
                } else {
                    "the output must be an activation of 4 values"
                }));
            }
            match (m.ty, m.quant.channels) {
                (ElementType::F32, _) | (ElementType::I8, 1) => {}
                _ => return Err(CompileError::Io("FLOAT32 or per-tensor INT8 only")),
            }
        }

        self.plan_stream(input);
        // The body of `run`, written after the statics it names: kernel calls first into a
        // buffer would need allocation, so the operators are walked twice.
        for (i, op) in model.ops.iter().enumerate() {
            self.statics(i, &op.kernel)?;
        }
        self.buffers()?;

        writeln!(
            self.out,
            "/// One inference: the six features in, the four rotations out.\n\
             #[inline(never)]\n\
             pub fn run(b: &mut Buffers, features: &[f32; 6]) -> [f32; 4] {{"
        )?;
        let mi = *self.meta(input);
        match mi.ty {
            ElementType::F32 => writeln!(self.out, "    b.t{input} = *features;")?,
            _ if self.wide[input] > 0 => writeln!(
                self.out,
                "    for (q, &x) in b.t{input}.0.iter_mut().zip(features) {{\n        \
                 *q = i16::from(quant::quantize_i8(x, {}, {}));\n    }}",
                Bits(mi.quant.scale),
                mi.quant.zero_point
            )?,
            _ => writeln!(
                self.out,
                "    for (q, &x) in b.t{input}.iter_mut().zip(features) {{\n        \
                 *q = quant::quantize_i8(x, {}, {});\n    }}",
                Bits(mi.quant.scale),
                mi.quant.zero_point
            )?,
        }
        for (i, op) in model.ops.iter().enumerate() {
            self.call(i, &op.kernel)?;
        }
        let mo = *self.meta(output);
        match mo.ty {
            ElementType::F32 => writeln!(self.out, "    b.t{output}")?,
            // The lanes hold int8 values (the kernel's clamp).
            _ if self.wide[output] > 0 => writeln!(
                self.out,
                "    let mut y = [0f32; 4];\n    for (y, &q) in y.iter_mut().zip(&b.t{output}.0) {{\n        \
                 *y = quant::dequantize_i8(q as i8, {}, {});\n    }}\n    y",
                Bits(mo.quant.scale),
                mo.quant.zero_point
            )?,
            _ => writeln!(
                self.out,
                "    let mut y = [0f32; 4];\n    for (y, &q) in y.iter_mut().zip(&b.t{output}) {{\n        \
                 *y = quant::dequantize_i8(q, {}, {});\n    }}\n    y",
                Bits(mo.quant.scale),
                mo.quant.zero_point
            )?,
        }
        writeln!(self.out, "}}")?;
        writeln!(
            self.out,
            "/// Bytes of constant data in this module.\npub const CONSTANT_BYTES: usize = {};\n\
             /// Bytes of `Buffers`.\npub const BUFFER_BYTES: usize = {};",
            self.summary.constant_bytes, self.summary.buffer_bytes
        )?;
        Ok(())
    }

    fn unsupported(&self, op: usize, why: &'static str) -> CompileError {
        CompileError::Unsupported {
            op,
            name: builtin_name(self.model.ops[op].code),
            why,
        }
    }

    /// The tensors of `Buffers`: every tensor placed in the arena, typed.
    fn buffers(&mut self) -> Result<(), CompileError> {
        let model = self.model;
        writeln!(
            self.out,
            "/// The activations and scratch rows (the compiled arena).\npub struct Buffers {{"
        )?;
        let mut bytes = 0usize;
        for (t, m) in model.tensors.iter().enumerate() {
            if let Location::Arena { .. } = m.location {
                if self.wide[t] > 0 {
                    writeln!(self.out, "    t{t}: A4<[i16; {}]>,", self.wide[t])?;
                    bytes += 2 * self.wide[t];
                    continue;
                }
                if self.padded[t] > 0 {
                    writeln!(self.out, "    t{t}: [f32; {}],", self.padded[t])?;
                    bytes += 4 * self.padded[t];
                    continue;
                }
                let ty = match m.ty {
                    ElementType::F32 => "f32",
                    ElementType::I8 => "i8",
                    _ => {
                        return Err(CompileError::Io(
                            "an activation that is neither FLOAT32 nor INT8",
                        ))
                    }
                };
                writeln!(self.out, "    t{t}: [{ty}; {}],", m.elements)?;
                bytes += m.bytes as usize;
            }
        }
        // One scratch row, shared: the operators run one after the other.
        let scratch = self.scratch_len();
        if scratch > 0 {
            writeln!(self.out, "    s: [i8; {scratch}],")?;
            bytes += scratch;
        }
        let lanes = self.lanes_len();
        if lanes > 0 {
            writeln!(self.out, "    l: A4<[i16; {lanes}]>,")?;
            bytes += 2 * lanes;
        }
        writeln!(self.out, "}}\nimpl Buffers {{\n    /// All zero.\n    pub const fn new() -> Self {{\n        Buffers {{")?;
        for (t, m) in model.tensors.iter().enumerate() {
            if let Location::Arena { .. } = m.location {
                if self.wide[t] > 0 {
                    writeln!(self.out, "            t{t}: A4([0; {}]),", self.wide[t])?;
                    continue;
                }
                if self.padded[t] > 0 {
                    writeln!(self.out, "            t{t}: [0.0; {}],", self.padded[t])?;
                    continue;
                }
                let zero = if m.ty == ElementType::F32 { "0.0" } else { "0" };
                writeln!(self.out, "            t{t}: [{zero}; {}],", m.elements)?;
            }
        }
        if scratch > 0 {
            writeln!(self.out, "            s: [0; {scratch}],")?;
        }
        if lanes > 0 {
            writeln!(self.out, "            l: A4([0; {lanes}]),")?;
        }
        writeln!(self.out, "        }}\n    }}\n}}")?;
        self.summary.buffer_bytes = bytes;
        Ok(())
    }

    /// Bytes of the hybrid kernels' scratch row: the longest input row.
    fn scratch_len(&self) -> usize {
        let rows = self
            .model
            .ops
            .iter()
            .enumerate()
            .map(|(i, op)| match op.kernel {
                Kernel::FcHybrid { fc, .. } if self.hybrid[i].is_none() => fc.in_dim as usize,
                _ => 0,
            });
        rows.max().unwrap_or(0)
    }

    /// 16-bit lanes of the hybrid stream layers' shared quantized input row.
    fn lanes_len(&self) -> usize {
        let lanes = self.hybrid.iter().flatten().map(|s| s.input_len());
        lanes.max().unwrap_or(0)
    }

    /// Writes constant tensor `t` as a static, once: `[i8; N]` for INT8, `[f32; N]` for
    /// FLOAT32, 4-aligned bytes for anything else (float16, int32 biases).
    fn constant_static(&mut self, op: usize, t: usize) -> Result<(), CompileError> {
        if self.emitted[t] {
            return Ok(());
        }
        let data = self
            .constant(t)
            .ok_or_else(|| self.unsupported(op, "a constant outside the model's buffers"))?;
        let ty = self.meta(t).ty;
        match ty {
            ElementType::I8 => {
                write!(self.out, "static T{t}: [i8; {}] = [", data.len())?;
                for &b in data {
                    write!(self.out, "{},", b as i8)?;
                }
            }
            ElementType::F32 => {
                write!(self.out, "static T{t}: [f32; {}] = [", data.len() / 4)?;
                for c in data.chunks_exact(4) {
                    let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                    write!(self.out, "{},", Bits(v))?;
                }
            }
            _ => self.bytes_static(&Name('T', t), data)?,
        }
        if matches!(ty, ElementType::I8 | ElementType::F32) {
            writeln!(self.out, "];")?;
        }
        self.summary.constant_bytes += data.len();
        self.emitted[t] = true;
        Ok(())
    }

    /// `static NAME: A4<[u8; N]> = A4([…]);`
    fn bytes_static(&mut self, name: &dyn fmt::Display, data: &[u8]) -> Result<(), CompileError> {
        write!(self.out, "static {name}: A4<[u8; {}]> = A4([", data.len())?;
        for &b in data {
            write!(self.out, "{b},")?;
        }
        writeln!(self.out, "]);")?;
        Ok(())
    }

    /// The float data a kernel reads for tensor `t` (bias or weights), as the interpreter
    /// resolves it.
    fn float_data(&mut self, op: usize, t: usize) -> Result<FloatExpr, CompileError> {
        Ok(match self.meta(t).location {
            Location::Arena { .. } => FloatExpr::Field(t),
            Location::Constant { .. } => {
                self.constant_static(op, t)?;
                match self.meta(t).ty {
                    ElementType::F16 => FloatExpr::Half(t),
                    ElementType::F32 => FloatExpr::Static(t),
                    _ => return Err(self.unsupported(op, "float data that is not FLOAT32/16")),
                }
            }
            Location::FoldedHalf { source } => {
                let s = usize::from(source);
                if self.constant(s).is_none() {
                    return Err(self.unsupported(op, "a folded float16 tensor without data"));
                }
                self.constant_static(op, s)?;
                FloatExpr::Half(s)
            }
            Location::Unused => return Err(self.unsupported(op, "an unused tensor as input")),
        })
    }

    fn operand(&mut self, op: usize, t: usize, constant_ok: bool) -> Result<Operand, CompileError> {
        match self.meta(t).location {
            Location::Arena { .. } => Ok(Operand::Field(t)),
            Location::Constant { .. } if constant_ok => {
                self.constant_static(op, t)?;
                Ok(Operand::Static(t))
            }
            _ => Err(self.unsupported(op, "a constant or folded tensor as this input")),
        }
    }

    fn field(&self, op: usize, t: usize) -> Result<usize, CompileError> {
        match self.meta(t).location {
            Location::Arena { .. } => Ok(t),
            _ => Err(self.unsupported(op, "an output outside the arena")),
        }
    }

    /// First pass: the statics operator `i` needs.
    fn statics(&mut self, i: usize, kernel: &Kernel) -> Result<(), CompileError> {
        match *kernel {
            Kernel::FcF32 { fc, activation: a } => {
                self.operand(i, fc.input.into(), false)?;
                let weights = self.float_data(i, fc.weights.into())?;
                let bias = match fc.bias {
                    Some(b) => Some(self.float_data(i, b.into())?),
                    None => None,
                };
                if FloatExpr::all_constant(weights, bias) {
                    // Constant weights and bias: the layer is a static, passed by one pointer.
                    writeln!(
                        self.out,
                        "static F{i}: kernels::FloatLayer<'static> = kernels::FloatLayer {{ \
                         weights: {weights}, bias: {}, in_dim: {}, out_dim: {}, activation: {} }};",
                        OptionExpr(bias),
                        fc.in_dim,
                        fc.out_dim,
                        activation(a),
                    )?;
                }
            }
            Kernel::FcHybrid {
                activation: a,
                mode: m,
                ..
            } if self.hybrid[i].is_some() => {
                let Some((fc, weights, scales, bias)) = self.hybrid_parts(i) else {
                    return Err(self.unsupported(i, "a hybrid layer that changed"));
                };
                self.operand(i, fc.input.into(), false)?;
                let (in_dim, out_dim) = (fc.in_dim as usize, fc.out_dim as usize);
                let words = StreamShape::new(in_dim, out_dim).hybrid_words();
                let scale = |r| scales.get(r);
                let bias = |r| bias.map_or(0.0, |b: Floats<'_>| b.get(r));
                let shape = self.words_static(i, words, &mut |emit| {
                    stream_words_hybrid(weights, &scale, &bias, in_dim, out_dim, emit)
                })?;
                let relu = relu_bits_bound(a, out_dim, &scale, &bias);
                writeln!(
                    self.out,
                    "static F{i}: kernels::HybridLayer<'static> = kernels::HybridLayer {{ \
                     words: &W{i}, shape: kernels::StreamShape {{ groups: {}, chunks: {} }}, \
                     in_dim: {in_dim}, out_dim: {out_dim}, mode: {}, activation: {}, \
                     relu_bits_below: {} }};",
                    shape.groups,
                    shape.chunks,
                    mode(m),
                    activation(a),
                    Bits(relu)
                )?;
                self.summary.constant_bytes += 4 * shape.hybrid_words();
            }
            Kernel::FcHybrid {
                fc, per_channel, ..
            } => {
                self.operand(i, fc.input.into(), false)?;
                if self.meta(fc.weights.into()).ty != ElementType::I8 {
                    return Err(self.unsupported(i, "hybrid weights that are not INT8"));
                }
                if let Operand::Field(_) = self.operand(i, fc.weights.into(), true)? {
                    return Err(self.unsupported(i, "weights computed at run time"));
                }
                if let Some(b) = fc.bias {
                    self.float_data(i, b.into())?;
                }
                if per_channel {
                    let q = self.meta(fc.weights.into()).quant;
                    let at = q.scales_at as usize;
                    let scales = self
                        .model
                        .bytes()
                        .get(at..at + 4 * q.channels as usize)
                        .ok_or_else(|| self.unsupported(i, "weight scales outside the model"))?;
                    self.bytes_static(&Name('S', i), scales)?;
                    self.summary.constant_bytes += scales.len();
                }
            }
            Kernel::FcI8 {
                fc,
                params,
                requant,
            } if self.stream[i].is_some() => {
                let requant = self.requantize(i, fc, requant)?;
                let (weights, bias) = self.int8_constants(i, fc)?;
                let words = self.stream[i].map_or(0, |s| s.words());
                let (n, rows) = (fc.in_dim as usize, fc.out_dim as usize);
                let per_row = |r| row_requantization(requant, r);
                let shape = self.words_static(i, words, &mut |emit| {
                    stream_words(weights, bias, n, rows, params, &per_row, emit)
                })?;
                let clamp = ClampExpr(params);
                writeln!(
                    self.out,
                    "static F{i}: kernels::StreamLayer<'static> = kernels::StreamLayer {{ \
                     words: &W{i}, shape: kernels::StreamShape {{ groups: {}, chunks: {} }}, clamp: {clamp} }};",
                    shape.groups, shape.chunks
                )?;
                self.summary.constant_bytes += 4 * shape.words();
            }
            Kernel::FcI8 { fc, requant, .. } => {
                self.operand(i, fc.input.into(), false)?;
                if self.meta(fc.weights.into()).ty != ElementType::I8 {
                    return Err(self.unsupported(i, "int8 weights that are not INT8"));
                }
                if let Operand::Field(_) = self.operand(i, fc.weights.into(), true)? {
                    return Err(self.unsupported(i, "weights computed at run time"));
                }
                if let Some(b) = fc.bias {
                    if self.meta(b.into()).ty != ElementType::I32 {
                        return Err(self.unsupported(i, "an int8 bias that is not INT32"));
                    }
                    if let Operand::Field(_) = self.operand(i, b.into(), true)? {
                        return Err(self.unsupported(i, "a bias computed at run time"));
                    }
                }
                if let Requant::PerChannel {
                    multipliers_at,
                    shifts_at,
                } = requant
                {
                    let n = fc.out_dim as usize;
                    let (m, s) = (multipliers_at as usize, shifts_at as usize);
                    let (Some(m), Some(s)) =
                        (self.arena.get(m..m + 4 * n), self.arena.get(s..s + n))
                    else {
                        return Err(self.unsupported(i, "multipliers outside the arena"));
                    };
                    write!(self.out, "static M{i}: [i32; {n}] = [")?;
                    for c in m.chunks_exact(4) {
                        write!(
                            self.out,
                            "{},",
                            i32::from_ne_bytes([c[0], c[1], c[2], c[3]])
                        )?;
                    }
                    write!(self.out, "];\nstatic H{i}: [i8; {n}] = [")?;
                    for &b in s {
                        write!(self.out, "{},", b as i8)?;
                    }
                    writeln!(self.out, "];")?;
                    self.summary.constant_bytes += 5 * n;
                }
            }
            Kernel::LutI8 {
                input, table_at, ..
            } => {
                self.operand(i, input.into(), false)?;
                let at = table_at as usize;
                let table = self
                    .arena
                    .get(at..at + 256)
                    .ok_or_else(|| self.unsupported(i, "a table outside the arena"))?;
                write!(self.out, "static L{i}: [u8; 256] = [")?;
                for &b in table {
                    write!(self.out, "{b},")?;
                }
                writeln!(self.out, "];")?;
                self.summary.constant_bytes += 256;
            }
            Kernel::UnaryF32 { input, .. }
            | Kernel::ClampI8 { input, .. }
            | Kernel::Quantize { input, .. } => {
                self.operand(i, input.into(), false)?;
            }
            Kernel::DequantizeI8 { input, .. } | Kernel::Reshape { input, .. } => {
                self.operand(i, input.into(), true)?;
            }
            Kernel::DequantizeI8Channels { input, .. } => {
                self.operand(i, input.into(), true)?;
                let q = self.meta(input.into()).quant;
                let bytes = self.model.bytes();
                let (at, zat) = (q.scales_at as usize, q.zero_points_at as usize);
                let scales = bytes.get(at..at + 4 * q.channels as usize);
                let zero_points = bytes.get(zat..zat + 8 * q.zero_points as usize);
                let (Some(scales), Some(zero_points)) = (scales, zero_points) else {
                    return Err(self.unsupported(i, "quantization outside the model"));
                };
                self.bytes_static(&Name('S', i), scales)?;
                self.bytes_static(&Name('Z', i), zero_points)?;
                self.summary.constant_bytes += scales.len() + zero_points.len();
            }
            Kernel::DequantizeF16 { input, .. } => {
                if let Operand::Field(_) = self.operand(i, input.into(), true)? {
                    return Err(self.unsupported(i, "a float16 activation"));
                }
            }
            Kernel::Folded => {}
            // Every kernel the compiled path does not take (`refusal` names it); a build without
            // `elementwise` and `int16` has none.
            #[allow(unreachable_patterns)]
            _ => return Err(self.unsupported(i, refusal(kernel))),
        }
        Ok(())
    }

    fn slice(&self, operand: &Operand) -> SliceExpr {
        match *operand {
            Operand::Field(t) => SliceExpr::Field(t),
            Operand::Static(t) => match self.meta(t).ty {
                ElementType::I8 | ElementType::F32 => SliceExpr::Static(t),
                _ => SliceExpr::Bytes(t),
            },
        }
    }

    /// Second pass: the kernel call of operator `i`.
    fn call(&mut self, i: usize, kernel: &Kernel) -> Result<(), CompileError> {
        let out_of = |t: u16| usize::from(t);
        match *kernel {
            Kernel::FcF32 { fc, activation: a } => {
                let weights = self.float_data(i, fc.weights.into())?;
                let bias = match fc.bias {
                    Some(b) => Some(self.float_data(i, b.into())?),
                    None => None,
                };
                let y = self.field(i, out_of(fc.output))?;
                if !FloatExpr::all_constant(weights, bias) {
                    writeln!(
                        self.out,
                        "    kernels::fully_connected_f32(&b.t{}, {weights}, {}, &mut b.t{y}, {}, {}, {});",
                        fc.input,
                        OptionExpr(bias),
                        fc.in_dim,
                        fc.out_dim,
                        activation(a)
                    )?;
                } else {
                    writeln!(
                        self.out,
                        "    kernels::fully_connected_f32_layer(&b.t{}, &mut b.t{y}, &F{i});",
                        fc.input,
                    )?;
                }
            }
            Kernel::FcHybrid { fc, .. } if self.hybrid[i].is_some() => {
                let y = self.field(i, out_of(fc.output))?;
                let x = usize::from(fc.input);
                write!(
                    self.out,
                    "    let _m{i} = kernels::fully_connected_hybrid_stream_ranged(&b.t{x}, &mut b.l.0, &mut b.t{y}, &F{i}, "
                )?;
                match self.max_of[x] {
                    Some(j) => writeln!(self.out, "_m{j});")?,
                    None => writeln!(self.out, "None);")?,
                }
                self.max_of[y] = Some(i);
            }
            Kernel::FcHybrid {
                fc,
                activation: a,
                mode: m,
                per_channel,
                ..
            } => {
                let bias = match fc.bias {
                    Some(b) => Some(self.float_data(i, b.into())?),
                    None => None,
                };
                let y = self.field(i, out_of(fc.output))?;
                let scales = if per_channel {
                    ScalesExpr::PerChannel(i)
                } else {
                    ScalesExpr::PerTensor(self.meta(fc.weights.into()).quant.scale)
                };
                writeln!(
                    self.out,
                    "    kernels::fully_connected_hybrid(&b.t{}, &T{}, {}, {}, &mut b.t{y}, &mut b.s, {}, {}, {}, {});",
                    fc.input,
                    fc.weights,
                    scales,
                    OptionExpr(bias),
                    fc.in_dim,
                    fc.out_dim,
                    mode(m),
                    activation(a)
                )?;
            }
            Kernel::FcI8 { fc, .. } if self.stream[i].is_some() => {
                writeln!(
                    self.out,
                    "    kernels::fully_connected_i8_stream(&b.t{}.0, &mut b.t{}.0, &F{i});",
                    fc.input, fc.output
                )?;
            }
            Kernel::FcI8 {
                fc,
                params,
                requant,
            } => {
                let y = self.field(i, out_of(fc.output))?;
                let bias = match fc.bias {
                    Some(b) => SliceExpr::Bytes(b.into()),
                    None => SliceExpr::Empty,
                };
                write!(
                    self.out,
                    "    kernels::fully_connected_i8(&b.t{}, &T{}, {bias}, &mut b.t{y}, {}, {}, \
                     Int8FcParams {{ input_offset: {}, output_offset: {}, act_min: {}, act_max: {} }}, ",
                    fc.input,
                    fc.weights,
                    fc.in_dim,
                    fc.out_dim,
                    params.input_offset,
                    params.output_offset,
                    params.act_min,
                    params.act_max
                )?;
                match requant {
                    Requant::PerTensor { multiplier, shift } => writeln!(
                        self.out,
                        "Requantize::PerTensor {{ multiplier: {multiplier}, shift: {shift} }});"
                    )?,
                    Requant::PerChannel { .. } => writeln!(
                        self.out,
                        "Requantize::PerChannel {{ multipliers: &M{i}, shifts: &H{i} }});"
                    )?,
                }
            }
            Kernel::UnaryF32 {
                input,
                output,
                func,
            } => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    kernels::activation_f32(&b.t{input}, &mut b.t{y}, {});",
                    UnaryExpr(func)
                )?;
            }
            Kernel::ClampI8 {
                input,
                output,
                params: p,
            } => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    kernels::activation_i8(&b.t{input}, &mut b.t{y}, Int8ClampParams {{ \
                     input_zero_point: {}, output_zero_point: {}, multiplier: {}, shift: {}, min: {}, max: {} }});",
                    p.input_zero_point, p.output_zero_point, p.multiplier, p.shift, p.min, p.max
                )?;
            }
            Kernel::LutI8 { input, output, .. } => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    kernels::lookup_i8(&b.t{input}, &mut b.t{y}, &L{i});"
                )?;
            }
            Kernel::Quantize {
                input,
                output,
                scale,
                zero_point,
            } if self.wide[usize::from(output)] > 0 => {
                writeln!(
                    self.out,
                    "    for (q, &x) in b.t{output}.0.iter_mut().zip(&b.t{input}) {{\n        \
                     *q = i16::from(quant::quantize_i8(x, {}, {zero_point}));\n    }}",
                    Bits(scale)
                )?;
            }
            Kernel::DequantizeI8 {
                input,
                output,
                scale,
                zero_point,
            } if self.wide[usize::from(input)] > 0 => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    for (y, &q) in b.t{y}.iter_mut().zip(&b.t{input}.0) {{\n        \
                     *y = quant::dequantize_i8(q as i8, {}, {zero_point});\n    }}",
                    Bits(scale)
                )?;
            }
            Kernel::Quantize {
                input,
                output,
                scale,
                zero_point,
            } => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    kernels::quantize_f32_to_i8(&b.t{input}, &mut b.t{y}, {}, {zero_point});",
                    Bits(scale)
                )?;
            }
            Kernel::DequantizeI8 {
                input,
                output,
                scale,
                zero_point,
            } => {
                let y = self.field(i, out_of(output))?;
                let x = self.operand(i, input.into(), true)?;
                let x = self.slice(&x);
                writeln!(
                    self.out,
                    "    kernels::dequantize_i8_to_f32({x}, &mut b.t{y}, {}, {zero_point});",
                    Bits(scale)
                )?;
            }
            Kernel::DequantizeI8Channels {
                input,
                output,
                inner,
            } => {
                let y = self.field(i, out_of(output))?;
                let x = self.operand(i, input.into(), true)?;
                let x = self.slice(&x);
                writeln!(
                    self.out,
                    "    kernels::dequantize_i8_channels_to_f32({x}, &mut b.t{y}, &S{i}.0, \
                     &Z{i}.0, {inner});"
                )?;
            }
            Kernel::DequantizeF16 { input, output } => {
                let y = self.field(i, out_of(output))?;
                writeln!(
                    self.out,
                    "    kernels::dequantize_f16_to_f32(FloatData::Half(&T{input}.0), &mut b.t{y});"
                )?;
            }
            Kernel::Reshape { input, output } => {
                let y = self.field(i, out_of(output))?;
                let (mi, mo) = (*self.meta(input.into()), *self.meta(y));
                if mi.ty != mo.ty || mi.elements != mo.elements {
                    return Err(self.unsupported(i, "a reshape that changes type or size"));
                }
                match self.operand(i, input.into(), true)? {
                    Operand::Field(x) => writeln!(self.out, "    b.t{y} = b.t{x};")?,
                    Operand::Static(x) => match mi.ty {
                        ElementType::F32 | ElementType::I8 => {
                            writeln!(self.out, "    b.t{y} = T{x};")?
                        }
                        _ => return Err(self.unsupported(i, "a reshape of this type")),
                    },
                }
            }
            Kernel::Folded => return Ok(()),
            // Every kernel the compiled path does not take (`refusal` names it); a build without
            // `elementwise` and `int16` has none.
            #[allow(unreachable_patterns)]
            _ => return Err(self.unsupported(i, refusal(kernel))),
        }
        self.summary.kernel_calls += 1;
        Ok(())
    }
}
