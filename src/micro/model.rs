//! The validated model view: `bytes → Model`, with every index, range, shape and type
//! checked once, a kernel chosen for every operator and the arena planned.

use heapless::Vec;

#[cfg(all(feature = "elementwise", feature = "int16"))]
use super::double::product_over_f64;
use super::double::{bias_scale_within, product_ratio, widen_f32};
#[cfg(feature = "elementwise")]
use super::double::{pow2_over, scaled_product};
use super::fixed_point::{quantize_multiplier, round_half_away_f32};
use super::flatbuf::{FbError, Table, Vector};
#[cfg(all(feature = "elementwise", feature = "int16"))]
use super::kernels::INT16_ADD_LEFT_SHIFT;
#[cfg(all(feature = "elementwise", feature = "int16"))]
use super::kernels::SOFTMAX_I16_MAX_DEPTH;
#[cfg(feature = "elementwise")]
use super::kernels::{
    cast_supported, CompareI8Params, CompareOp, MeanI8, ReduceOp, ReduceRows, RootI8, SelectShapes,
    SumI8,
};
#[cfg(feature = "int16")]
use super::kernels::{sigmoid_input_scaling, SigmoidFunction};
#[cfg(feature = "elementwise")]
use super::kernels::{BinaryOp, Broadcast, QuantBinaryParams, INT8_ADD_LEFT_SHIFT};
use super::kernels::{
    FloatActivation, FloatUnary, InputQuantization, Int8ClampParams, Int8FcParams,
};
#[cfg(feature = "elementwise")]
use super::kernels::{
    HardSwishParams, LeakyReluParams, LogSoftmaxParams, PreluParams, RequantizeParams,
    SoftmaxParams, SOFTMAX_I8_MAX_DEPTH,
};
use super::planner::{self, Request};
use super::types::*;

/// Alignment the interpreter gives the start of its arena (f32 and i32 tensors live there).
pub const ARENA_ALIGN: usize = 4;

// Vtable slots (declaration order in schema.fbs; a union takes two).
const MODEL_VERSION: usize = 0;
const MODEL_OPERATOR_CODES: usize = 1;
const MODEL_SUBGRAPHS: usize = 2;
const MODEL_DESCRIPTION: usize = 3;
const MODEL_BUFFERS: usize = 4;
const SUBGRAPH_TENSORS: usize = 0;
const SUBGRAPH_INPUTS: usize = 1;
const SUBGRAPH_OUTPUTS: usize = 2;
const SUBGRAPH_OPERATORS: usize = 3;
const TENSOR_SHAPE: usize = 0;
const TENSOR_TYPE: usize = 1;
const TENSOR_BUFFER: usize = 2;
const TENSOR_NAME: usize = 3;
const TENSOR_QUANTIZATION: usize = 4;
const TENSOR_IS_VARIABLE: usize = 5;
const TENSOR_SPARSITY: usize = 6;
const QUANT_SCALE: usize = 2;
const QUANT_ZERO_POINT: usize = 3;
const QUANT_DETAILS_TYPE: usize = 4;
const QUANT_DIMENSION: usize = 6;
const BUFFER_DATA: usize = 0;
const BUFFER_OFFSET: usize = 1;
const BUFFER_SIZE: usize = 2;
const OPCODE_DEPRECATED_BUILTIN: usize = 0;
const OPCODE_CUSTOM_CODE: usize = 1;
const OPCODE_VERSION: usize = 2;
const OPCODE_BUILTIN: usize = 3;
const OPERATOR_OPCODE_INDEX: usize = 0;
const OPERATOR_INPUTS: usize = 1;
const OPERATOR_OUTPUTS: usize = 2;
const OPERATOR_OPTIONS_TYPE: usize = 3;
const OPERATOR_OPTIONS: usize = 4;
const FC_OPTIONS_TAG: u8 = 8;
const FC_FUSED_ACTIVATION: usize = 0;
const FC_WEIGHTS_FORMAT: usize = 1;
const FC_ASYMMETRIC_INPUTS: usize = 3;

/// Most inputs an operator may list.
pub const MAX_OP_INPUTS: usize = 4;

/// Where a tensor's data lives at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Location {
    /// In the model bytes, read in place: byte range of its buffer.
    Constant { start: u32, len: u32 },
    /// In the arena at this offset.
    Arena { offset: u32 },
    /// The float32 output of a DEQUANTIZE of a float16 constant, which consumers read
    /// straight from that constant (the DEQUANTIZE does not run).
    FoldedHalf { source: u16 },
    /// Nothing reads or writes it.
    Unused,
}

/// Quantization parameters as stored (first scale and zero point plus where the vectors are).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct QuantMeta {
    pub scale: f32,
    pub zero_point: i32,
    /// Number of scales (0: not quantized).
    pub channels: u32,
    pub scales_at: u32,
    pub zero_points: u32,
    pub zero_points_at: u32,
    pub dimension: u32,
    pub has_details: bool,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct TensorMeta<'a> {
    pub name: &'a str,
    pub ty: ElementType,
    pub rank: u8,
    pub dims: [u32; MAX_RANK],
    pub elements: u32,
    pub bytes: u32,
    pub buffer: u32,
    pub quant: QuantMeta,
    pub location: Location,
}

/// A fully connected operator's tensors and sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Fc {
    pub input: u16,
    pub weights: u16,
    pub bias: Option<u16>,
    pub output: u16,
    pub in_dim: u32,
    pub out_dim: u32,
}

/// How an int8 FC requantizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Requant {
    PerTensor {
        multiplier: i32,
        shift: i32,
    },
    /// Per-channel multipliers (i32) and shifts (i8) at these arena offsets.
    PerChannel {
        multipliers_at: u32,
        shifts_at: u32,
    },
}

/// The function an int8 lookup table holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LutFunction {
    Logistic,
    Tanh,
    /// GELU, the tanh approximation when `true`.
    #[cfg(feature = "elementwise")]
    Gelu(bool),
    #[cfg(feature = "elementwise")]
    Exp,
    #[cfg(feature = "elementwise")]
    Log,
    #[cfg(feature = "elementwise")]
    Elu,
}

/// The kernel chosen for an operator at load time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Kernel {
    FcF32 {
        fc: Fc,
        activation: FloatActivation,
    },
    FcHybrid {
        fc: Fc,
        activation: FloatActivation,
        mode: InputQuantization,
        per_channel: bool,
        scratch: u32,
    },
    FcI8 {
        fc: Fc,
        params: Int8FcParams,
        requant: Requant,
    },
    UnaryF32 {
        input: u16,
        output: u16,
        func: FloatUnary,
    },
    ClampI8 {
        input: u16,
        output: u16,
        params: Int8ClampParams,
    },
    /// int8 LEAKY_RELU with its two multipliers.
    #[cfg(feature = "elementwise")]
    LeakyI8 {
        input: u16,
        output: u16,
        params: LeakyReluParams,
    },
    /// int16 LEAKY_RELU (zero points 0).
    #[cfg(all(feature = "elementwise", feature = "int16"))]
    LeakyI16 {
        input: u16,
        output: u16,
        params: LeakyReluParams,
    },
    /// int16 RELU / RELU6 (zero points 0): [`ClampI8`](Kernel::ClampI8)'s arithmetic.
    #[cfg(feature = "int16")]
    ClampI16 {
        input: u16,
        output: u16,
        params: Int8ClampParams,
    },
    Quantize {
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    },
    /// QUANTIZE from int8 or uint8 to int8 or uint8 (TFLite's `Requantize`): what the official
    /// converter writes for uint8 model inputs and outputs and to align scales.
    #[cfg(feature = "elementwise")]
    Requantize {
        input: u16,
        output: u16,
        params: RequantizeParams,
    },
    /// float32 PRELU, alpha broadcast onto the input.
    #[cfg(feature = "elementwise")]
    PreluF32 {
        input: u16,
        alpha: u16,
        output: u16,
    },
    /// int8 PRELU with TFLite's two multipliers, computed at load.
    #[cfg(feature = "elementwise")]
    PreluI8 {
        input: u16,
        alpha: u16,
        output: u16,
        params: PreluParams,
    },
    /// float32 SOFTMAX over rows of `depth` values (`beta` as bits); LOG_SOFTMAX when `log`.
    #[cfg(feature = "elementwise")]
    SoftmaxF32 {
        input: u16,
        output: u16,
        depth: u32,
        beta: u32,
        log: bool,
    },
    /// int8 SOFTMAX over rows of `depth` values, TFLite's fixed point.
    #[cfg(feature = "elementwise")]
    SoftmaxI8 {
        input: u16,
        output: u16,
        depth: u32,
        params: SoftmaxParams,
    },
    /// int8 LOG_SOFTMAX over rows of `depth` values, TFLite's fixed point.
    #[cfg(feature = "elementwise")]
    LogSoftmaxI8 {
        input: u16,
        output: u16,
        depth: u32,
        params: LogSoftmaxParams,
    },
    /// int16 SOFTMAX over rows of `depth` values, TFLite's two tables; the input rescaled by
    /// the quantized multiplier of `s_in · β / (10 / 65535)`.
    #[cfg(all(feature = "elementwise", feature = "int16"))]
    SoftmaxI16 {
        input: u16,
        output: u16,
        depth: u32,
        multiplier: i32,
        shift: i32,
    },
    /// MAXIMUM (`max`) or MINIMUM, float32 (`width` 4), int8 (1) or int16 (2) on the raw
    /// values, broadcasting.
    #[cfg(feature = "elementwise")]
    MinMax {
        a: u16,
        b: u16,
        output: u16,
        max: bool,
        width: u8,
    },
    /// A comparison of two broadcast operands into a bool tensor: float32, or int8 on
    /// TFLite's rescaled values (`int8`).
    #[cfg(feature = "elementwise")]
    Compare {
        a: u16,
        b: u16,
        output: u16,
        op: CompareOp,
        int8: Option<CompareI8Params>,
    },
    /// SELECT_V2: `condition ? x : y` per element, the three broadcast, values copied as
    /// stored (`width` bytes each).
    #[cfg(feature = "elementwise")]
    Select {
        condition: u16,
        x: u16,
        y: u16,
        output: u16,
        width: u8,
    },
    /// float32 MEAN over each row's last `depth` elements (the reduced axes are the input's
    /// innermost): TFLite's reference sum in order, then one division.
    #[cfg(feature = "elementwise")]
    MeanF32 {
        input: u16,
        output: u16,
        rows: ReduceRows,
    },
    /// int8 MEAN over each row's last `depth` elements: the row's sum of stored values, then
    /// TFLite's integer division or its float rescale ([`MeanI8`]).
    #[cfg(feature = "elementwise")]
    MeanI8 {
        input: u16,
        output: u16,
        rows: ReduceRows,
        params: MeanI8,
    },
    /// SLICE: the box starting at `begin` (one index a dimension, read from the constant at
    /// load) of the output's shape, values copied as stored (`width` bytes each).
    #[cfg(feature = "elementwise")]
    Slice {
        input: u16,
        output: u16,
        begin: [u32; MAX_RANK],
        width: u8,
    },
    /// float32 SUM, REDUCE_MAX or REDUCE_MIN over each row's last `depth` elements, as
    /// TFLite's generic reducer ([`ReduceOp`]).
    #[cfg(feature = "elementwise")]
    ReduceF32 {
        input: u16,
        output: u16,
        rows: ReduceRows,
        op: ReduceOp,
    },
    /// int8 SUM into another quantization: TFLite's float rescale of each row's sum
    /// ([`SumI8`]).
    #[cfg(feature = "elementwise")]
    SumI8 {
        input: u16,
        output: u16,
        rows: ReduceRows,
        params: SumI8,
    },
    /// int8 SUM, REDUCE_MAX or REDUCE_MIN of stored values, the output of the input's
    /// quantization (an int8 SUM between two quantizations is a [`Kernel::SumI8`]).
    #[cfg(feature = "elementwise")]
    ReduceI8 {
        input: u16,
        output: u16,
        rows: ReduceRows,
        op: ReduceOp,
    },
    /// int8 RSQRT or SQRT ([`RootI8`]); an input below its zero point fails the invoke.
    #[cfg(feature = "elementwise")]
    RootI8 {
        input: u16,
        output: u16,
        params: RootI8,
    },
    /// float32 SQUARED_DIFFERENCE, `(a − b)²`, broadcasting.
    #[cfg(feature = "elementwise")]
    SquaredDifferenceF32 {
        a: u16,
        b: u16,
        output: u16,
    },
    /// ZEROS_LIKE (float32 or int32): every byte of the output 0.
    #[cfg(feature = "elementwise")]
    ZerosLike {
        output: u16,
    },
    /// CAST between the types [`cast_supported`] takes.
    #[cfg(feature = "elementwise")]
    Cast {
        input: u16,
        output: u16,
        from: ElementType,
        to: ElementType,
    },
    /// int8 ABS: `|x − zp_in|` rescaled by `s_in / s_out` (when they differ) plus `zp_out`.
    #[cfg(feature = "elementwise")]
    AbsI8 {
        input: u16,
        output: u16,
        input_zero_point: i32,
        output_zero_point: i32,
        /// The multiplier and shift of `s_in / s_out`, `None` where the scales are equal.
        rescale: Option<(i32, i32)>,
    },
    /// int8 HARD_SWISH, TFLite's 16-bit fixed point.
    #[cfg(feature = "elementwise")]
    HardSwishI8 {
        input: u16,
        output: u16,
        params: HardSwishParams,
    },
    /// QUANTIZE int16 → int16 (zero points 0).
    #[cfg(all(feature = "elementwise", feature = "int16"))]
    RequantizeI16 {
        input: u16,
        output: u16,
        params: RequantizeParams,
    },
    DequantizeI8 {
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    },
    /// DEQUANTIZE with one scale and zero point per channel, read in place from the
    /// input's quantization; `inner` elements share a channel in turn.
    DequantizeI8Channels {
        input: u16,
        output: u16,
        inner: u32,
    },
    DequantizeF16 {
        input: u16,
        output: u16,
    },
    Reshape {
        input: u16,
        output: u16,
    },
    /// int8 LOGISTIC / TANH through a 256-entry table built at `Interpreter::new`.
    LutI8 {
        input: u16,
        output: u16,
        func: LutFunction,
        table_at: u32,
    },
    /// int16 EXP, LOG and GELU through TFLite's 513-entry table of the float function over
    /// the input's range (built at `Interpreter::new`), interpolated between entries.
    #[cfg(all(feature = "elementwise", feature = "int16"))]
    LutI16 {
        input: u16,
        output: u16,
        func: LutFunction,
        table_at: u32,
    },
    /// float32 ADD, SUB or MUL, broadcasting by the operands' shapes.
    #[cfg(feature = "elementwise")]
    BinaryF32 {
        a: u16,
        b: u16,
        output: u16,
        op: BinaryOp,
        activation: FloatActivation,
    },
    /// int8 ADD, SUB or MUL with TFLite's multipliers, computed at load.
    #[cfg(feature = "elementwise")]
    BinaryI8 {
        a: u16,
        b: u16,
        output: u16,
        params: QuantBinaryParams,
        activation: FloatActivation,
    },
    /// int16 ADD, SUB or MUL (zero points 0), with TFLite's general int16 rescaling computed
    /// at load, or (`pot`) an ADD or SUB on its power-of-two path. [`select_binary`] sets
    /// `pot` to the operator's `pot_scale_int16` (the schema's default `true` where the field
    /// is absent, `false` where the whole options table is, as in TFLite); the load keeps it only
    /// where every scale is a power of two, as TFLite's `Prepare` does.
    #[cfg(all(feature = "elementwise", feature = "int16"))]
    BinaryI16 {
        a: u16,
        b: u16,
        output: u16,
        params: QuantBinaryParams,
        activation: FloatActivation,
        pot: bool,
    },
    /// int16 × int8 FULLY_CONNECTED (int64 or no bias), requantized with the whole Q31
    /// multiplier in one rounding (as LiteRT builds it); the clamp folds the fused activation
    /// in.
    #[cfg(feature = "int16")]
    FcI16 {
        fc: Fc,
        act_min: i32,
        act_max: i32,
        requant: Requant,
    },
    /// int16 TANH or LOGISTIC: TFLite's table interpolation, the input rescaling computed
    /// at load.
    #[cfg(feature = "int16")]
    SigmoidI16 {
        input: u16,
        output: u16,
        func: SigmoidFunction,
        multiplier: i32,
        shift: u8,
    },
    /// QUANTIZE float32 → int16.
    #[cfg(feature = "int16")]
    QuantizeI16 {
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    },
    /// DEQUANTIZE int16 → float32.
    #[cfg(feature = "int16")]
    DequantizeI16 {
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    },
    /// CONCATENATION: the inputs' blocks side by side along the axis, `outer` times (the
    /// product of the dimensions before it); float32, or int8/int16 with every input's scale
    /// and zero point the output's (TFLite's requirement), so a byte copy.
    #[cfg(feature = "elementwise")]
    Concatenation {
        inputs: [u16; MAX_OP_INPUTS],
        count: u8,
        output: u16,
        outer: u32,
    },
    /// A DEQUANTIZE of a float16 constant folded into its consumers.
    Folded,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct OpPlan {
    pub code: i32,
    pub version: i32,
    pub inputs: [i32; MAX_OP_INPUTS],
    pub input_count: u8,
    /// `builtin_options_type`, and where the options table is in the file (0: none), so that
    /// the kernel selection reads the options without walking the operator vector again.
    pub options_type: u8,
    pub options_at: usize,
    pub output: i32,
    pub kernel: Kernel,
}

impl OpPlan {
    fn inputs(&self) -> &[i32] {
        &self.inputs[..self.input_count as usize]
    }
}

/// A validated, zero-copy view of a `.tflite` model with its arena plan.
///
/// ```no_run
/// use tflite_rs::micro::{Interpreter, Model};
/// # fn demo(bytes: &[u8]) -> Result<(), Box<dyn std::error::Error>> {
/// let model = Model::from_bytes(bytes)?;
/// let mut arena = [0u8; 4096];
/// let mut interp = Interpreter::new(&model, &mut arena)?;
/// interp.input_f32_mut(0)?.copy_from_slice(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
/// interp.invoke()?;
/// let theta = interp.output_f32(0)?;
/// # let _ = theta; Ok(()) }
/// ```
///
/// `T` and `O` are its capacity: the most tensors and operators it holds (by default
/// [`MAX_TENSORS`] and [`MAX_OPERATORS`]). Firmware sizes them to its embedded model.
#[derive(Debug)]
pub struct Model<'a, const T: usize = MAX_TENSORS, const O: usize = MAX_OPERATORS> {
    bytes: &'a [u8],
    description: Option<&'a str>,
    pub(crate) tensors: Vec<TensorMeta<'a>, T>,
    pub(crate) ops: Vec<OpPlan, O>,
    pub(crate) inputs: Vec<u16, MAX_GRAPH_IO>,
    pub(crate) outputs: Vec<u16, MAX_GRAPH_IO>,
    planned_bytes: usize,
    pub(crate) plan_bytes: usize,
}

/// How the arena of a model divides up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArenaLayout {
    /// Bytes of the planned region: activations and scratch, reused as tensors die.
    pub planned: usize,
    /// Bytes of per-operator data kept for the interpreter's lifetime (per-channel
    /// multipliers), with the padding that aligns them.
    pub persistent: usize,
    /// Worst-case padding to align an arbitrary arena slice.
    pub alignment_slack: usize,
}

fn fb(field: &'static str) -> impl Fn(FbError) -> ModelError {
    move |e| ModelError::Malformed {
        offset: e.offset,
        what: e.what,
        field,
    }
}

/// The element type of a tensor, and its quantization, as seen by `inspect` and callers.
#[derive(Debug, Clone, Copy)]
pub struct TensorInfo<'a> {
    index: usize,
    meta: TensorMeta<'a>,
    bytes: &'a [u8],
}

impl<'a> TensorInfo<'a> {
    /// Index of the tensor in the subgraph.
    pub fn index(&self) -> usize {
        self.index
    }
    /// The tensor's name ("" when it has none).
    pub fn name(&self) -> &'a str {
        self.meta.name
    }
    /// Its shape.
    pub fn shape(&self) -> &[u32] {
        &self.meta.dims[..self.meta.rank as usize]
    }
    /// Its element type.
    pub fn element_type(&self) -> ElementType {
        self.meta.ty
    }
    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.meta.elements as usize
    }
    /// Size in bytes.
    pub fn byte_size(&self) -> usize {
        self.meta.bytes as usize
    }
    /// Index of its buffer.
    pub fn buffer(&self) -> usize {
        self.meta.buffer as usize
    }
    /// True when the tensor's data is in the model (weights, biases).
    pub fn is_constant(&self) -> bool {
        matches!(self.meta.location, Location::Constant { .. })
    }
    /// The constant data, read in place from the model bytes.
    pub fn constant_data(&self) -> Option<&'a [u8]> {
        match self.meta.location {
            Location::Constant { start, len } => self
                .bytes
                .get(start as usize..start as usize + len as usize),
            _ => None,
        }
    }
    /// Offset of the tensor in the arena, for tensors the planner placed.
    pub fn arena_offset(&self) -> Option<usize> {
        match self.meta.location {
            Location::Arena { offset } => Some(offset as usize),
            _ => None,
        }
    }
    /// Quantization parameters, when the tensor has a scale.
    pub fn quantization(&self) -> Option<Quantization<'a>> {
        if self.meta.quant.channels == 0 {
            return None;
        }
        Some(Quantization {
            meta: self.meta.quant,
            bytes: self.bytes,
        })
    }
}

/// A tensor's affine quantization: `real = scale · (q − zero_point)`, per tensor or per channel.
#[derive(Debug, Clone, Copy)]
pub struct Quantization<'a> {
    meta: QuantMeta,
    bytes: &'a [u8],
}

impl Quantization<'_> {
    /// The (first) scale.
    pub fn scale(&self) -> f32 {
        self.meta.scale
    }
    /// The (first) zero point (0 when the file lists none).
    pub fn zero_point(&self) -> i32 {
        self.meta.zero_point
    }
    /// Number of scales: 1 for per-tensor, the channel count for per-channel.
    pub fn channel_count(&self) -> usize {
        self.meta.channels as usize
    }
    /// The dimension the channels run along.
    pub fn quantized_dimension(&self) -> usize {
        self.meta.dimension as usize
    }
    /// Scale of channel `c`.
    pub fn channel_scale(&self, c: usize) -> Option<f32> {
        if c >= self.meta.channels as usize {
            return None;
        }
        let at = self.meta.scales_at as usize + 4 * c;
        let b = self.bytes.get(at..at + 4)?;
        Some(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// Zero point of channel `c`.
    pub fn channel_zero_point(&self, c: usize) -> Option<i64> {
        if c >= self.meta.zero_points as usize {
            return None;
        }
        let at = self.meta.zero_points_at as usize + 8 * c;
        let b = self.bytes.get(at..at + 8)?;
        Some(i64::from_le_bytes([
            b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7],
        ]))
    }
}

/// One operator as loaded: its code, tensors and the kernel chosen for it.
#[derive(Debug, Clone, Copy)]
pub struct OperatorInfo {
    plan: OpPlan,
}

impl OperatorInfo {
    /// Builtin code, `max(deprecated_builtin_code, builtin_code)`.
    pub fn builtin_code(&self) -> i32 {
        self.plan.code
    }
    /// The builtin operator's schema name (`FULLY_CONNECTED`, ...).
    pub fn name(&self) -> &'static str {
        builtin_name(self.plan.code)
    }
    /// The operator code's version field.
    pub fn version(&self) -> i32 {
        self.plan.version
    }
    /// Input tensor indices (-1 for an absent optional input).
    pub fn inputs(&self) -> &[i32] {
        &self.plan.inputs[..self.plan.input_count as usize]
    }
    /// Output tensor index.
    pub fn output(&self) -> usize {
        self.plan.output as usize
    }
    /// The kernel chosen at load time (`FcF32`, `FcF32/f16 weights`, `FcHybridI8`, `FcI8`, ...).
    pub fn kernel(&self) -> &'static str {
        match self.plan.kernel {
            Kernel::FcF32 { .. } => "FcF32",
            Kernel::FcHybrid {
                per_channel: false,
                mode: InputQuantization::Symmetric,
                ..
            } => "FcHybridI8 (per-tensor, symmetric inputs)",
            Kernel::FcHybrid {
                per_channel: false, ..
            } => "FcHybridI8 (per-tensor, asymmetric inputs)",
            Kernel::FcHybrid {
                mode: InputQuantization::Symmetric,
                ..
            } => "FcHybridI8 (per-channel, symmetric inputs)",
            Kernel::FcHybrid { .. } => "FcHybridI8 (per-channel, asymmetric inputs)",
            Kernel::FcI8 {
                requant: Requant::PerTensor { .. },
                ..
            } => "FcI8 (per-tensor)",
            Kernel::FcI8 { .. } => "FcI8 (per-channel)",
            Kernel::UnaryF32 { .. } => "UnaryF32",
            Kernel::ClampI8 { .. } => "ClampI8",
            #[cfg(feature = "elementwise")]
            Kernel::LeakyI8 { .. } => "LeakyReluI8",
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::LeakyI16 { .. } => "LeakyReluI16",
            #[cfg(feature = "int16")]
            Kernel::ClampI16 { .. } => "ClampI16",
            Kernel::LutI8 { .. } => "LutI8 (256-entry table)",
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::LutI16 { .. } => "LutI16 (513-entry table)",
            Kernel::Quantize { .. } => "QuantizeF32ToI8",
            #[cfg(feature = "elementwise")]
            Kernel::Concatenation { .. } => "Concatenation",
            #[cfg(feature = "elementwise")]
            Kernel::PreluF32 { .. } => "PreluF32",
            #[cfg(feature = "elementwise")]
            Kernel::PreluI8 { .. } => "PreluI8",
            #[cfg(feature = "elementwise")]
            Kernel::SoftmaxF32 { log: false, .. } => "SoftmaxF32",
            #[cfg(feature = "elementwise")]
            Kernel::SoftmaxF32 { log: true, .. } => "LogSoftmaxF32",
            #[cfg(feature = "elementwise")]
            Kernel::SoftmaxI8 { .. } => "SoftmaxI8 (fixed point)",
            #[cfg(feature = "elementwise")]
            Kernel::LogSoftmaxI8 { .. } => "LogSoftmaxI8 (fixed point)",
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::SoftmaxI16 { .. } => "SoftmaxI16 (tables)",
            #[cfg(feature = "elementwise")]
            Kernel::HardSwishI8 { .. } => "HardSwishI8 (fixed point)",
            #[cfg(feature = "elementwise")]
            Kernel::MinMax { max, width, .. } => match (max, width) {
                (true, 4) => "MaximumF32",
                (false, 4) => "MinimumF32",
                (true, 2) => "MaximumI16",
                (false, 2) => "MinimumI16",
                (true, _) => "MaximumI8",
                (false, _) => "MinimumI8",
            },
            #[cfg(feature = "elementwise")]
            Kernel::Compare { op, int8, .. } => match (op, int8.is_some()) {
                (CompareOp::Less, false) => "LessF32",
                (CompareOp::LessEqual, false) => "LessEqualF32",
                (CompareOp::Greater, false) => "GreaterF32",
                (CompareOp::GreaterEqual, false) => "GreaterEqualF32",
                (CompareOp::Equal, false) => "EqualF32",
                (CompareOp::NotEqual, false) => "NotEqualF32",
                (CompareOp::Less, true) => "LessI8 (rescaled)",
                (CompareOp::LessEqual, true) => "LessEqualI8 (rescaled)",
                (CompareOp::Greater, true) => "GreaterI8 (rescaled)",
                (CompareOp::GreaterEqual, true) => "GreaterEqualI8 (rescaled)",
                (CompareOp::Equal, true) => "EqualI8 (rescaled)",
                (CompareOp::NotEqual, true) => "NotEqualI8 (rescaled)",
            },
            #[cfg(feature = "elementwise")]
            Kernel::Select { .. } => "SelectV2 (copy)",
            #[cfg(feature = "elementwise")]
            Kernel::ZerosLike { .. } => "ZerosLike",
            #[cfg(feature = "elementwise")]
            Kernel::MeanF32 { .. } => "MeanF32",
            #[cfg(feature = "elementwise")]
            Kernel::SquaredDifferenceF32 { .. } => "SquaredDifferenceF32",
            #[cfg(feature = "elementwise")]
            Kernel::Cast { .. } => "Cast",
            #[cfg(feature = "elementwise")]
            Kernel::AbsI8 { .. } => "AbsI8",
            #[cfg(feature = "elementwise")]
            Kernel::MeanI8 { .. } => "MeanI8",
            #[cfg(feature = "elementwise")]
            Kernel::Slice { .. } => "Slice (copy)",
            #[cfg(feature = "elementwise")]
            Kernel::SumI8 { .. } => "SumI8 (rescaled)",
            #[cfg(feature = "elementwise")]
            Kernel::ReduceF32 { op, .. } => match op {
                ReduceOp::Sum => "SumF32",
                ReduceOp::Max => "ReduceMaxF32",
                ReduceOp::Min => "ReduceMinF32",
            },
            #[cfg(feature = "elementwise")]
            Kernel::ReduceI8 { op, .. } => match op {
                ReduceOp::Sum => "SumI8 (wrapping)",
                ReduceOp::Max => "ReduceMaxI8",
                ReduceOp::Min => "ReduceMinI8",
            },
            #[cfg(feature = "elementwise")]
            Kernel::RootI8 { params, .. } => match params {
                RootI8::Rsqrt { .. } => "RsqrtI8",
                RootI8::Sqrt { .. } => "SqrtI8",
            },
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::RequantizeI16 { .. } => "RequantizeI16ToI16",
            #[cfg(feature = "elementwise")]
            Kernel::Requantize { params, .. } => {
                match (params.input_signed, params.output_signed) {
                    (true, true) => "RequantizeI8ToI8",
                    (true, false) => "RequantizeI8ToU8",
                    (false, true) => "RequantizeU8ToI8",
                    (false, false) => "RequantizeU8ToU8",
                }
            }
            Kernel::DequantizeI8 { .. } => "DequantizeI8ToF32",
            Kernel::DequantizeI8Channels { .. } => "DequantizeI8ToF32 (per-channel)",
            Kernel::DequantizeF16 { .. } => "DequantizeF16ToF32",
            Kernel::Reshape { .. } => "Reshape (copy)",
            #[cfg(feature = "elementwise")]
            Kernel::BinaryF32 { op, .. } => match op {
                BinaryOp::Add => "AddF32",
                BinaryOp::Sub => "SubF32",
                BinaryOp::Mul => "MulF32",
                BinaryOp::Div => "DivF32",
                BinaryOp::SquaredDifference => "SquaredDifferenceF32",
            },
            #[cfg(feature = "elementwise")]
            Kernel::BinaryI8 { params, .. } => match params.op {
                BinaryOp::Add => "AddI8",
                BinaryOp::Sub => "SubI8",
                BinaryOp::Mul => "MulI8",
                BinaryOp::Div => "DivI8",
                BinaryOp::SquaredDifference => "SquaredDifferenceI8",
            },
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::BinaryI16 { params, pot, .. } => match (params.op, pot) {
                (BinaryOp::Add, false) => "AddI16",
                (BinaryOp::Sub, false) => "SubI16",
                (BinaryOp::Add, true) => "AddI16 (power of two)",
                (BinaryOp::Sub, true) => "SubI16 (power of two)",
                (BinaryOp::Mul, _) => "MulI16",
                (BinaryOp::Div, _) => "DivI16",
                (BinaryOp::SquaredDifference, _) => "SquaredDifferenceI16",
            },
            #[cfg(feature = "int16")]
            Kernel::FcI16 {
                requant: Requant::PerTensor { .. },
                ..
            } => "FcI16 (per-tensor, int16 × int8)",
            #[cfg(feature = "int16")]
            Kernel::FcI16 { .. } => "FcI16 (per-channel, int16 × int8)",
            #[cfg(feature = "int16")]
            Kernel::SigmoidI16 {
                func: SigmoidFunction::Tanh,
                ..
            } => "TanhI16 (table)",
            #[cfg(feature = "int16")]
            Kernel::SigmoidI16 { .. } => "LogisticI16 (table)",
            #[cfg(feature = "int16")]
            Kernel::QuantizeI16 { .. } => "QuantizeF32ToI16",
            #[cfg(feature = "int16")]
            Kernel::DequantizeI16 { .. } => "DequantizeI16ToF32",
            Kernel::Folded => "folded (consumers read the float16 constant)",
        }
    }
}

/// What kernel selection reads: the model bytes and the tensors parsed so far.
struct Parsed<'a> {
    bytes: &'a [u8],
    tensors: &'a [TensorMeta<'a>],
}

impl<'a> Model<'a> {
    /// Validates `bytes` as a TFLite model and plans it. Nothing is copied: tensors and
    /// weights are read in place later. Any problem is an error naming where it is.
    ///
    /// The view has the default capacity ([`MAX_TENSORS`], [`MAX_OPERATORS`]); a board that
    /// knows its model at build time uses [`Model::empty`] with smaller capacities and
    /// [`Model::load`] into a static instead, so the view is neither large nor copied.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Model<'a>, ModelError> {
        let mut model = Model::empty();
        model.load(bytes)?;
        Ok(model)
    }
}

/// Where the planner reads the lifetimes of a model's arena buffers and writes their offsets:
/// tensors `0..tensors.len()` first, then one scratch buffer per operator.
struct ArenaBuffers<'x, 'a> {
    tensors: &'x mut [TensorMeta<'a>],
    inputs: &'x [u16],
    outputs: &'x [u16],
    producer: &'x [u16],
    last_use: &'x [u16],
    /// The operators: a hybrid FC's scratch row (its input length) is a buffer, placed into
    /// the kernel's `scratch` (UNPLACED until then).
    ops: &'x mut [OpPlan],
}

/// Marks a buffer the planner has not placed yet.
const UNPLACED: u32 = u32::MAX;

/// No operator (no producer, no reader) in the loader's per-tensor operator indices.
const NO_OP: u16 = u16::MAX;

/// The operator index `i`, `None` for [`NO_OP`].
fn op_index(i: u16) -> Option<usize> {
    (i != NO_OP).then_some(usize::from(i))
}

impl planner::Buffers for ArenaBuffers<'_, '_> {
    fn count(&self) -> usize {
        self.tensors.len() + self.ops.len()
    }

    fn request(&self, k: usize) -> Option<Request> {
        if let Some(meta) = self.tensors.get(k) {
            if !matches!(meta.location, Location::Arena { .. }) {
                return None;
            }
            let t = k as u16;
            let is_io = self.inputs.contains(&t) || self.outputs.contains(&t);
            let first = op_index(self.producer[k]).unwrap_or(0);
            let last = if is_io {
                self.ops.len()
            } else {
                op_index(self.last_use[k]).unwrap_or(first).max(first)
            };
            return Some(Request {
                size: meta.bytes as usize,
                first,
                last,
            });
        }
        let i = k - self.tensors.len();
        match self.ops.get(i)?.kernel {
            Kernel::FcHybrid { fc, .. } if fc.in_dim > 0 => Some(Request {
                size: fc.in_dim as usize,
                first: i,
                last: i,
            }),
            _ => None,
        }
    }

    fn offset(&self, k: usize) -> Option<usize> {
        let at = match self.tensors.get(k) {
            Some(meta) => match meta.location {
                Location::Arena { offset } => offset,
                _ => UNPLACED,
            },
            None => match self.ops.get(k - self.tensors.len()).map(|op| op.kernel) {
                Some(Kernel::FcHybrid { scratch, .. }) => scratch,
                _ => UNPLACED,
            },
        };
        (at != UNPLACED).then_some(at as usize)
    }

    fn set_offset(&mut self, k: usize, offset: usize) {
        let n = self.tensors.len();
        match self.tensors.get_mut(k) {
            Some(meta) => {
                meta.location = Location::Arena {
                    offset: offset as u32,
                }
            }
            None => {
                if let Some(Kernel::FcHybrid { scratch, .. }) =
                    self.ops.get_mut(k - n).map(|op| &mut op.kernel)
                {
                    *scratch = offset as u32;
                }
            }
        }
    }
}

impl<'a, const T: usize, const O: usize> Model<'a, T, O> {
    /// A view holding no model (no tensors, no operators), for a `static` that
    /// [`load`](Self::load) fills in place. `T` and `O` are the most tensors and operators the
    /// view can hold; a model with more is refused with [`ModelError::TooMany`].
    pub const fn empty() -> Self {
        Model {
            bytes: &[],
            description: None,
            tensors: Vec::new(),
            ops: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            planned_bytes: 0,
            plan_bytes: 0,
        }
    }

    /// Validates `bytes` as a TFLite model and plans it into this view, in place (the view is
    /// never built on the stack and copied). On an error the view is left empty.
    pub fn load(&mut self, bytes: &'a [u8]) -> Result<(), ModelError> {
        self.load_as(bytes)
    }

    /// [`load`](Self::load) without the reason of a refusal: for a board that validated the
    /// same bytes at build time (with `load`, printing any error) and has no use for the
    /// message. It refuses exactly what `load` refuses, but every error value inside the
    /// loader's phases is zero-sized, so neither its construction nor its texts are linked
    /// (4.6 KB of the int8-weights firmware).
    pub fn load_unexplained(&mut self, bytes: &'a [u8]) -> Result<(), Refused> {
        self.load_as(bytes)
    }

    fn load_as<E: From<ModelError>>(&mut self, bytes: &'a [u8]) -> Result<(), E> {
        let result = self.load_checked::<E>(bytes);
        if result.is_err() {
            *self = Model::empty();
        }
        result
    }

    /// The loader in phases, each out of line under this thin driver: a phase's locals live
    /// only in its own frame, so the deepest one (kernel selection) does not sit under the
    /// others' (this is the board's start-up stack). Each phase finds what it needs again
    /// from `bytes` or from the view filled so far; the first error, in this order, wins.
    /// The phases return `E` itself (named: `?` would otherwise infer `ModelError` for them
    /// and convert only here), so that with [`Refused`] no error value survives inside them.
    fn load_checked<E: From<ModelError>>(&mut self, bytes: &'a [u8]) -> Result<(), E> {
        *self = Model::empty();
        let sg = self.load_header::<E>(bytes)?;
        self.load_tensors::<E>(bytes, &sg)?;
        self.load_graph_io::<E>(&sg)?;
        self.load_operators::<E>(bytes, &sg)?;
        self.check_dataflow::<E>()?;
        self.fold_half_dequantize();
        self.mark_arena_tensors();
        self.select_kernels::<E>(bytes)?;
        self.plan();
        Ok(())
    }

    /// Identifier, version, description, the root's vectors, subgraph 0, every buffer's
    /// range (also those no tensor uses, such as metadata: a truncated or damaged file is
    /// refused as a whole, as a FlatBuffers verifier would). Returns subgraph 0.
    #[inline(never)]
    fn load_header<E: From<ModelError>>(&mut self, bytes: &'a [u8]) -> Result<Table<'a>, E> {
        if bytes.len() < 8 {
            return Err(ModelError::TooShort { len: bytes.len() }.into());
        }
        if &bytes[4..8] != b"TFL3" {
            return Err(ModelError::BadIdentifier {
                found: [bytes[4], bytes[5], bytes[6], bytes[7]],
            }
            .into());
        }
        let root = Table::root(bytes).map_err(fb("Model"))?;
        let version = root.u32(MODEL_VERSION, 0).map_err(fb("Model.version"))?;
        if version != 3 {
            return Err(ModelError::UnsupportedVersion { found: version }.into());
        }
        self.bytes = bytes;
        self.description = root
            .str(MODEL_DESCRIPTION)
            .map_err(fb("Model.description"))?;
        root.vector(MODEL_OPERATOR_CODES, 4)
            .map_err(fb("Model.operator_codes"))?;
        let sg = subgraph0(bytes)?;
        if let Some(bv) = root.vector(MODEL_BUFFERS, 4).map_err(fb("Model.buffers"))? {
            for i in 0..bv.len() {
                let b = bv.table(i).map_err(fb("Model.buffers[]"))?;
                let data = b.vector(BUFFER_DATA, 1).map_err(fb("Buffer.data"))?;
                if data.is_none_or(|d| d.len() == 0) {
                    external_range(&b, i)?;
                }
            }
        }
        Ok(sg)
    }

    /// Every tensor of subgraph 0 ([`parse_tensor`]).
    #[inline(never)]
    fn load_tensors<E: From<ModelError>>(
        &mut self,
        bytes: &'a [u8],
        sg: &Table<'a>,
    ) -> Result<(), E> {
        if let Some(tv) = sg
            .vector(SUBGRAPH_TENSORS, 4)
            .map_err(fb("SubGraph.tensors"))?
        {
            if tv.len() > T {
                return Err(ModelError::TooMany {
                    what: "tensors",
                    count: tv.len(),
                    max: T,
                }
                .into());
            }
            let buffers = root_vector(bytes, MODEL_BUFFERS, "Model.buffers")?;
            for i in 0..tv.len() {
                let t = tv.table(i).map_err(fb("SubGraph.tensors[]"))?;
                let meta = parse_tensor(i, &t, buffers.as_ref())?;
                let _ = self.tensors.push(meta);
            }
        }
        Ok(())
    }

    /// The graph's inputs and outputs; no input may be a constant.
    #[inline(never)]
    fn load_graph_io<E: From<ModelError>>(&mut self, sg: &Table<'a>) -> Result<(), E> {
        let n_tensors = self.tensors.len();
        graph_io(
            sg,
            SUBGRAPH_INPUTS,
            "SubGraph.inputs",
            n_tensors,
            &mut self.inputs,
        )?;
        graph_io(
            sg,
            SUBGRAPH_OUTPUTS,
            "SubGraph.outputs",
            n_tensors,
            &mut self.outputs,
        )?;
        for &t in self.inputs.iter() {
            if is_constant(&self.tensors, t as usize) {
                return Err(ModelError::Dataflow {
                    op: 0,
                    tensor: t as usize,
                    reason: "a graph input is a constant tensor",
                }
                .into());
            }
        }
        Ok(())
    }

    /// Every operator's code and tensor lists into the view (its kernel chosen later, by
    /// [`Self::select_kernels`], which reads the options again rather than keep every parse
    /// on the stack).
    #[inline(never)]
    fn load_operators<E: From<ModelError>>(
        &mut self,
        bytes: &'a [u8],
        sg: &Table<'a>,
    ) -> Result<(), E> {
        let ops_v = sg
            .vector(SUBGRAPH_OPERATORS, 4)
            .map_err(fb("SubGraph.operators"))?;
        let n_ops = ops_v.map_or(0, |v| v.len());
        // Operator indices are u16 below NO_OP.
        let max_ops = O.min(usize::from(NO_OP));
        if n_ops > max_ops {
            return Err(ModelError::TooMany {
                what: "operators",
                count: n_ops,
                max: max_ops,
            }
            .into());
        }
        if let Some(ops_v) = ops_v {
            let codes = root_vector(bytes, MODEL_OPERATOR_CODES, "Model.operator_codes")?;
            let n_tensors = self.tensors.len();
            for i in 0..n_ops {
                let t = ops_v.table(i).map_err(fb("SubGraph.operators[]"))?;
                let op = parse_operator(i, &t, codes.as_ref(), n_tensors)?;
                let _ = self.ops.push(OpPlan {
                    code: op.code,
                    version: op.version,
                    inputs: op.inputs,
                    input_count: op.input_count,
                    options_type: op.options_type,
                    options_at: op.options.map_or(0, |o| o.position()),
                    output: op.output,
                    kernel: Kernel::Folded,
                });
            }
        }
        Ok(())
    }

    /// Data flow: every read after its write, one write per tensor, every graph output
    /// written.
    #[inline(never)]
    fn check_dataflow<E: From<ModelError>>(&self) -> Result<(), E> {
        let inputs = &self.inputs;
        // Operator indices, NO_OP for none.
        let mut producer = [NO_OP; T];
        for (i, op) in self.ops.iter().enumerate() {
            for &t in op.inputs() {
                if t < 0 {
                    continue;
                }
                let t = t as usize;
                let ok = is_constant(&self.tensors, t)
                    || inputs.contains(&(t as u16))
                    || producer[t] != NO_OP;
                if !ok {
                    return Err(ModelError::Dataflow {
                        op: i,
                        tensor: t,
                        reason: "read before any operator writes it",
                    }
                    .into());
                }
            }
            let t = op.output as usize;
            let reason = if is_constant(&self.tensors, t) {
                Some("an operator writes a constant tensor")
            } else if inputs.contains(&(t as u16)) {
                Some("an operator writes a graph input")
            } else if producer[t] != NO_OP {
                Some("written by two operators")
            } else if op.inputs().contains(&(t as i32)) {
                Some("an operator reads its own output")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(ModelError::Dataflow {
                    op: i,
                    tensor: t,
                    reason,
                }
                .into());
            }
            producer[t] = i as u16;
        }
        for &t in self.outputs.iter() {
            let t = t as usize;
            if producer[t] == NO_OP && !inputs.contains(&(t as u16)) {
                return Err(ModelError::Dataflow {
                    op: self.ops.len(),
                    tensor: t,
                    reason: "a graph output is never written",
                }
                .into());
            }
        }
        Ok(())
    }

    /// DEQUANTIZE of a float16 constant whose every reader is a float FC's weights or bias:
    /// the FC reads the float16 data directly and the float32 copy never exists. The
    /// DEQUANTIZE's output becomes [`Location::FoldedHalf`], which marks the operator as
    /// folded (no other operator writes that tensor).
    #[inline(never)]
    fn fold_half_dequantize(&mut self) {
        for d in 0..self.ops.len() {
            let op = self.ops[d];
            if op.code != op::DEQUANTIZE || op.inputs().len() != 1 || op.inputs()[0] < 0 {
                continue;
            }
            let (src, dst) = (op.inputs()[0] as usize, op.output as usize);
            let tensors = &self.tensors;
            if !is_constant(tensors, src)
                || tensors[src].ty != ElementType::F16
                || tensors[dst].ty != ElementType::F32
                || self.outputs.contains(&(dst as u16))
                || tensors[src].elements != tensors[dst].elements
            {
                continue;
            }
            let mut readers = 0;
            let mut foldable = true;
            for c in self.ops.iter() {
                for (slot, &t) in c.inputs().iter().enumerate() {
                    if t as usize != dst || t < 0 {
                        continue;
                    }
                    readers += 1;
                    let x = c.inputs()[0];
                    let fc_float = c.code == op::FULLY_CONNECTED
                        && (slot == 1 || slot == 2)
                        && x >= 0
                        && x as usize != dst
                        && tensors[x as usize].ty == ElementType::F32;
                    foldable &= fc_float;
                }
            }
            if foldable && readers > 0 {
                self.tensors[dst].location = Location::FoldedHalf { source: src as u16 };
            }
        }
    }

    /// Whether operator `i` is a DEQUANTIZE that [`Self::fold_half_dequantize`] folded.
    fn is_folded(&self, i: usize) -> bool {
        self.ops.get(i).is_some_and(|op| {
            op.code == op::DEQUANTIZE
                && matches!(
                    self.tensors[op.output as usize].location,
                    Location::FoldedHalf { .. }
                )
        })
    }

    /// Arena tensors: graph inputs and everything an operator writes; not placed yet.
    #[inline(never)]
    fn mark_arena_tensors(&mut self) {
        for t in 0..self.tensors.len() {
            let used = self.inputs.contains(&(t as u16))
                || self.ops.iter().any(|op| op.output as usize == t);
            let meta = &mut self.tensors[t];
            if matches!(meta.location, Location::Unused) && used {
                meta.location = Location::Arena { offset: UNPLACED };
            }
        }
    }

    /// Each operator's kernel ([`select_kernel`]), the operator's options read again from
    /// `bytes` (read before without error: the same bytes give the same result).
    #[inline(never)]
    fn select_kernels<E: From<ModelError>>(&mut self, bytes: &'a [u8]) -> Result<(), E> {
        for i in 0..self.ops.len() {
            if self.is_folded(i) {
                continue; // stays Kernel::Folded
            }
            let p = Parsed {
                bytes,
                tensors: &self.tensors,
            };
            self.ops[i].kernel = select_kernel(&p, i, &self.ops[i])?;
            #[cfg(feature = "elementwise")]
            quant_binary_params(&p, i, &mut self.ops[i].kernel)?;
            #[cfg(feature = "elementwise")]
            {
                let code = self.ops[i].code;
                compare_i8_params(&p, i, code, &mut self.ops[i].kernel)?;
                mean_i8_params(&p, i, code, &mut self.ops[i].kernel)?;
                root_i8_params(&p, i, code, &mut self.ops[i].kernel)?;
            }
        }
        Ok(())
    }

    /// Lifetimes and the plan (a hybrid FC's scratch row placed into its kernel), then the
    /// persistent data after the planned region.
    #[inline(never)]
    fn plan(&mut self) {
        // Operator indices, NO_OP for none: the writer and the last reader of each tensor.
        let mut producer = [NO_OP; T];
        let mut last_use = [NO_OP; T];
        for (i, op) in self.ops.iter().enumerate() {
            for &t in op.inputs() {
                if t >= 0 {
                    last_use[t as usize] = i as u16;
                }
            }
            producer[op.output as usize] = i as u16;
        }
        let planned = planner::plan_buffers(&mut ArenaBuffers {
            tensors: &mut self.tensors,
            inputs: &self.inputs,
            outputs: &self.outputs,
            producer: &producer,
            last_use: &last_use,
            ops: &mut self.ops,
        });
        // Persistent data after the planned region.
        let mut cursor = planned.div_ceil(ARENA_ALIGN) * ARENA_ALIGN;
        for op in self.ops.iter_mut() {
            if let Kernel::LutI8 { table_at, .. } = &mut op.kernel {
                *table_at = cursor as u32;
                cursor += 256;
            }
        }
        #[cfg(all(feature = "elementwise", feature = "int16"))]
        for op in self.ops.iter_mut() {
            if let Kernel::LutI16 { table_at, .. } = &mut op.kernel {
                *table_at = cursor as u32;
                cursor += (2 * super::kernels::LUT_I16_LEN).div_ceil(ARENA_ALIGN) * ARENA_ALIGN;
            }
        }
        for op in self.ops.iter_mut() {
            let (fc, requant) = match &mut op.kernel {
                Kernel::FcI8 {
                    fc,
                    requant: requant @ Requant::PerChannel { .. },
                    ..
                } => (fc, requant),
                #[cfg(feature = "int16")]
                Kernel::FcI16 {
                    fc,
                    requant: requant @ Requant::PerChannel { .. },
                    ..
                } => (fc, requant),
                _ => continue,
            };
            let n = fc.out_dim as usize;
            if n > 0 {
                let multipliers_at = cursor as u32;
                let shifts_at = (cursor + 4 * n) as u32;
                *requant = Requant::PerChannel {
                    multipliers_at,
                    shifts_at,
                };
                cursor = (cursor + 5 * n).div_ceil(ARENA_ALIGN) * ARENA_ALIGN;
            }
        }
        self.planned_bytes = planned;
        self.plan_bytes = cursor;
    }
}

impl<'a, const T: usize, const O: usize> Model<'a, T, O> {
    /// Bytes an arena must have for [`Interpreter::new`](super::Interpreter::new), including
    /// the worst-case padding for a slice that does not start aligned.
    pub fn arena_size(&self) -> usize {
        self.plan_bytes + ARENA_ALIGN - 1
    }

    /// How [`arena_size`](Self::arena_size) divides into planned, persistent and slack bytes.
    pub fn arena_layout(&self) -> ArenaLayout {
        ArenaLayout {
            planned: self.planned_bytes,
            persistent: self.plan_bytes - self.planned_bytes,
            alignment_slack: ARENA_ALIGN - 1,
        }
    }

    /// The model bytes this view borrows.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// `Model.description`, if the file has one.
    pub fn description(&self) -> Option<&'a str> {
        self.description
    }

    /// Number of graph inputs.
    pub fn input_count(&self) -> usize {
        self.inputs.len()
    }

    /// Number of graph outputs.
    pub fn output_count(&self) -> usize {
        self.outputs.len()
    }

    /// Graph input `i`.
    pub fn input(&self, i: usize) -> Option<TensorInfo<'a>> {
        self.inputs.get(i).and_then(|&t| self.tensor(t as usize))
    }

    /// Graph output `i`.
    pub fn output(&self, i: usize) -> Option<TensorInfo<'a>> {
        self.outputs.get(i).and_then(|&t| self.tensor(t as usize))
    }

    /// Number of tensors in the subgraph.
    pub fn tensor_count(&self) -> usize {
        self.tensors.len()
    }

    /// Tensor `i` of the subgraph.
    pub fn tensor(&self, i: usize) -> Option<TensorInfo<'a>> {
        self.tensors.get(i).map(|&meta| TensorInfo {
            index: i,
            meta,
            bytes: self.bytes,
        })
    }

    /// Number of operators.
    pub fn operator_count(&self) -> usize {
        self.ops.len()
    }

    /// Operator `i`, with the kernel chosen for it.
    pub fn operator(&self, i: usize) -> Option<OperatorInfo> {
        self.ops.get(i).map(|&plan| OperatorInfo { plan })
    }
}

impl Parsed<'_> {
    fn is_constant(&self, t: usize) -> bool {
        matches!(self.tensors[t].location, Location::Constant { .. })
    }
}

/// Subgraph 0 of the model in `bytes` (the only one that runs).
#[inline(always)]
fn subgraph0(bytes: &[u8]) -> Result<Table<'_>, ModelError> {
    let subgraphs =
        root_vector(bytes, MODEL_SUBGRAPHS, "Model.subgraphs")?.ok_or(ModelError::Missing {
            field: "Model.subgraphs",
        })?;
    if subgraphs.len() == 0 {
        return Err(ModelError::Missing {
            field: "Model.subgraphs[0]",
        });
    }
    subgraphs.table(0).map_err(fb("Model.subgraphs[0]"))
}

/// Whether tensor `t` holds constant data.
fn is_constant(tensors: &[TensorMeta<'_>], t: usize) -> bool {
    matches!(tensors[t].location, Location::Constant { .. })
}

/// A vector field of the model's root table (already read once without error).
#[inline(always)]
fn root_vector<'a>(
    bytes: &'a [u8],
    slot: usize,
    field: &'static str,
) -> Result<Option<Vector<'a>>, ModelError> {
    Table::root(bytes)
        .map_err(fb("Model"))?
        .vector(slot, 4)
        .map_err(fb(field))
}

/// Where buffer `index`'s data lies when its `data` vector is absent or empty: `(start,
/// len)`, `len` 0 for none. As TFLite reads models over 2 GB, `offset` and `size` place the
/// data after the FlatBuffer, file-relative, "valid only if > 1" (`offset` 0 or 1, or `size`
/// 0: no data). That range must lie inside the file (and its first 4 GiB). Out of line, with
/// a small result: the loader's frame holds it.
#[inline(never)]
fn external_range(b: &Table<'_>, index: usize) -> Result<(u32, u32), ModelError> {
    let offset = b.u64(BUFFER_OFFSET, 0).map_err(fb("Buffer.offset"))?;
    let size = b.u64(BUFFER_SIZE, 0).map_err(fb("Buffer.size"))?;
    if offset <= 1 || size == 0 {
        return Ok((0, 0));
    }
    match offset.checked_add(size) {
        // Positions are kept as u32 (a 4 GiB file is far beyond any microcontroller).
        Some(end) if end <= b.file_len() as u64 && end <= u64::from(u32::MAX) => {
            Ok((offset as u32, size as u32))
        }
        _ => Err(ModelError::ExternalBuffer {
            buffer: index,
            offset,
            size,
        }),
    }
}

#[inline(always)]
fn parse_tensor<'a>(
    index: usize,
    t: &Table<'a>,
    buffers: Option<&Vector<'a>>,
) -> Result<TensorMeta<'a>, ModelError> {
    let code = t.i8(TENSOR_TYPE, 0).map_err(fb("Tensor.type"))?;
    let ty = ElementType::from_code(code).ok_or(ModelError::UnsupportedTensorType {
        tensor: index,
        type_code: code,
    })?;
    if t.bool(TENSOR_IS_VARIABLE)
        .map_err(fb("Tensor.is_variable"))?
    {
        return Err(ModelError::UnsupportedTensor {
            tensor: index,
            reason: "variable tensors are",
        });
    }
    if t.table(TENSOR_SPARSITY)
        .map_err(fb("Tensor.sparsity"))?
        .is_some()
    {
        return Err(ModelError::UnsupportedTensor {
            tensor: index,
            reason: "sparse tensors are",
        });
    }
    let mut dims = [0u32; MAX_RANK];
    let mut rank = 0;
    let mut elements: u64 = 1;
    if let Some(shape) = t.vector(TENSOR_SHAPE, 4).map_err(fb("Tensor.shape"))? {
        if shape.len() > MAX_RANK {
            return Err(ModelError::BadShape {
                tensor: index,
                reason: "rank is above the limit of 6",
            });
        }
        rank = shape.len();
        for (d, dim) in dims.iter_mut().enumerate().take(rank) {
            let v = shape.i32(d).map_err(fb("Tensor.shape"))?;
            if v < 1 {
                return Err(ModelError::BadShape {
                    tensor: index,
                    reason: "a dimension is zero or negative (dynamic shapes are not supported)",
                });
            }
            *dim = v as u32;
            elements = elements.saturating_mul(v as u64);
        }
    }
    let size = elements.saturating_mul(ty.size() as u64);
    if size > MAX_TENSOR_BYTES as u64 {
        return Err(ModelError::TensorTooLarge {
            tensor: index,
            bytes: size,
            max: MAX_TENSOR_BYTES,
        });
    }
    let buffer = t.u32(TENSOR_BUFFER, 0).map_err(fb("Tensor.buffer"))?;
    let n_buffers = buffers.map_or(0, |b| b.len());
    let mut location = Location::Unused;
    if (buffer as usize) < n_buffers {
        if let Some(bv) = buffers {
            let b = bv.table(buffer as usize).map_err(fb("Model.buffers[]"))?;
            let (start, len) = match b.vector(BUFFER_DATA, 1).map_err(fb("Buffer.data"))? {
                Some(data) if data.len() > 0 => (data.start() as u32, data.len() as u32),
                _ => external_range(&b, buffer as usize)?,
            };
            if len > 0 {
                if u64::from(len) != size {
                    return Err(ModelError::BufferSize {
                        tensor: index,
                        buffer: buffer as usize,
                        expected: size as usize,
                        found: len as usize,
                    });
                }
                location = Location::Constant { start, len };
            }
        }
    } else if buffer != 0 {
        return Err(ModelError::IndexOutOfRange {
            field: "Tensor.buffer",
            owner: index,
            index: buffer as i64,
            len: n_buffers,
        });
    }
    let name = t.str(TENSOR_NAME).map_err(fb("Tensor.name"))?.unwrap_or("");
    let mut quant = QuantMeta::default();
    if let Some(q) = t
        .table(TENSOR_QUANTIZATION)
        .map_err(fb("Tensor.quantization"))?
    {
        let scales = q
            .vector(QUANT_SCALE, 4)
            .map_err(fb("QuantizationParameters.scale"))?;
        let zps = q
            .vector(QUANT_ZERO_POINT, 8)
            .map_err(fb("QuantizationParameters.zero_point"))?;
        quant.has_details = q
            .u8(QUANT_DETAILS_TYPE, 0)
            .map_err(fb("QuantizationParameters.details_type"))?
            != 0;
        let dimension = q
            .i32(QUANT_DIMENSION, 0)
            .map_err(fb("QuantizationParameters.quantized_dimension"))?;
        if let Some(s) = scales.filter(|s| s.len() > 0) {
            let n = s.len();
            let nz = zps.map_or(0, |z| z.len());
            // LiteRT refuses these files at load, an absent zero point vector included.
            if nz != n {
                return Err(ModelError::BadQuantization {
                    tensor: index,
                    reason: "lists a different number of zero points than scales",
                });
            }
            if dimension < 0 || (n > 1 && (dimension as usize >= rank)) {
                return Err(ModelError::BadQuantization {
                    tensor: index,
                    reason: "quantized_dimension is outside the shape",
                });
            }
            if n > 1 && dims[dimension as usize] as usize != n {
                return Err(ModelError::BadQuantization {
                    tensor: index,
                    reason: "scale count differs from the size of the quantized dimension",
                });
            }
            quant.channels = n as u32;
            quant.scale = s.f32(0).map_err(fb("QuantizationParameters.scale"))?;
            quant.scales_at = s.start() as u32;
            quant.dimension = dimension as u32;
            if let Some(z) = zps.filter(|z| z.len() > 0) {
                quant.zero_point =
                    z.i64(0)
                        .map_err(fb("QuantizationParameters.zero_point"))?
                        .clamp(i32::MIN.into(), i32::MAX.into()) as i32;
                quant.zero_points = z.len() as u32;
                quant.zero_points_at = z.start() as u32;
            }
        }
    }
    Ok(TensorMeta {
        name,
        ty,
        rank: rank as u8,
        dims,
        elements: elements as u32,
        bytes: size as u32,
        buffer,
        quant,
        location,
    })
}

#[inline(always)]
fn graph_io(
    sg: &Table<'_>,
    slot: usize,
    field: &'static str,
    n_tensors: usize,
    out: &mut Vec<u16, MAX_GRAPH_IO>,
) -> Result<(), ModelError> {
    if let Some(v) = sg.vector(slot, 4).map_err(fb(field))? {
        if v.len() > MAX_GRAPH_IO {
            return Err(ModelError::TooMany {
                what: field,
                count: v.len(),
                max: MAX_GRAPH_IO,
            });
        }
        for i in 0..v.len() {
            let t = v.i32(i).map_err(fb(field))?;
            if t < 0 || t as usize >= n_tensors {
                return Err(ModelError::IndexOutOfRange {
                    field,
                    owner: i,
                    index: t as i64,
                    len: n_tensors,
                });
            }
            let _ = out.push(t as u16);
        }
    }
    Ok(())
}

struct RawOp<'a> {
    code: i32,
    version: i32,
    inputs: [i32; MAX_OP_INPUTS],
    input_count: u8,
    output: i32,
    options_type: u8,
    options: Option<Table<'a>>,
}

#[inline(always)]
fn parse_operator<'a>(
    i: usize,
    t: &Table<'a>,
    codes: Option<&Vector<'a>>,
    n_tensors: usize,
) -> Result<RawOp<'a>, ModelError> {
    let idx = t
        .u32(OPERATOR_OPCODE_INDEX, 0)
        .map_err(fb("Operator.opcode_index"))? as usize;
    let n_codes = codes.map_or(0, |c| c.len());
    let code_table = match codes {
        Some(c) if idx < n_codes => c.table(idx).map_err(fb("Model.operator_codes[]"))?,
        _ => {
            return Err(ModelError::IndexOutOfRange {
                field: "Operator.opcode_index",
                owner: i,
                index: idx as i64,
                len: n_codes,
            })
        }
    };
    let deprecated = code_table
        .i8(OPCODE_DEPRECATED_BUILTIN, 0)
        .map_err(fb("OperatorCode.deprecated_builtin_code"))? as i32;
    let builtin = code_table
        .i32(OPCODE_BUILTIN, 0)
        .map_err(fb("OperatorCode.builtin_code"))?;
    let code = deprecated.max(builtin);
    let version = code_table
        .i32(OPCODE_VERSION, 1)
        .map_err(fb("OperatorCode.version"))?;
    let custom = code_table
        .str(OPCODE_CUSTOM_CODE)
        .map_err(fb("OperatorCode.custom_code"))?;
    if code == op::CUSTOM || custom.is_some() {
        return Err(ModelError::UnsupportedOperator { op: i, code });
    }
    let mut inputs = [-1i32; MAX_OP_INPUTS];
    let mut input_count = 0;
    if let Some(v) = t
        .vector(OPERATOR_INPUTS, 4)
        .map_err(fb("Operator.inputs"))?
    {
        if v.len() > MAX_OP_INPUTS {
            return Err(ModelError::BadOperator {
                op: i,
                code,
                reason: "lists more than 4 inputs",
            });
        }
        for (k, slot) in inputs.iter_mut().enumerate().take(v.len()) {
            let x = v.i32(k).map_err(fb("Operator.inputs"))?;
            if x < -1 || x >= n_tensors as i32 {
                return Err(ModelError::IndexOutOfRange {
                    field: "Operator.inputs",
                    owner: i,
                    index: x as i64,
                    len: n_tensors,
                });
            }
            *slot = x;
        }
        input_count = v.len() as u8;
    }
    let outs = t
        .vector(OPERATOR_OUTPUTS, 4)
        .map_err(fb("Operator.outputs"))?;
    let output = match outs {
        Some(v) if v.len() == 1 => v.i32(0).map_err(fb("Operator.outputs"))?,
        _ => {
            return Err(ModelError::BadOperator {
                op: i,
                code,
                reason: "must have exactly one output",
            })
        }
    };
    if output < 0 || output as usize >= n_tensors {
        return Err(ModelError::IndexOutOfRange {
            field: "Operator.outputs",
            owner: i,
            index: output as i64,
            len: n_tensors,
        });
    }
    let options_type = t
        .u8(OPERATOR_OPTIONS_TYPE, 0)
        .map_err(fb("Operator.builtin_options_type"))?;
    let options = t
        .table(OPERATOR_OPTIONS)
        .map_err(fb("Operator.builtin_options"))?;
    Ok(RawOp {
        code,
        version,
        inputs,
        input_count,
        output,
        options_type,
        options,
    })
}

/// The kernel of operator `i`, or why there is none. Each family is chosen out of line, so the
/// loader's stack holds one family's frame (a fully connected operator's, usually).
fn select_kernel(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    match op.code {
        op::FULLY_CONNECTED => select_fc(p, i, op),
        op::ADD | op::SUB | op::MUL => select_binary(p, i, op),
        #[cfg(feature = "elementwise")]
        op::DIV => select_binary(p, i, op),
        #[cfg(feature = "elementwise")]
        op::CONCATENATION => select_concatenation(p, i, op),
        #[cfg(feature = "elementwise")]
        op::PRELU => select_prelu(p, i, op),
        #[cfg(feature = "elementwise")]
        op::SOFTMAX | op::LOG_SOFTMAX => select_softmax(p, i, op),
        #[cfg(feature = "elementwise")]
        op::MAXIMUM | op::MINIMUM => select_min_max(p, i, op),
        #[cfg(feature = "elementwise")]
        op::LESS | op::LESS_EQUAL | op::GREATER | op::GREATER_EQUAL | op::EQUAL | op::NOT_EQUAL => {
            select_compare(p, i, op)
        }
        #[cfg(feature = "elementwise")]
        op::SELECT | op::SELECT_V2 => select_select(p, i, op),
        #[cfg(feature = "elementwise")]
        op::SLICE => select_slice(p, i, op),
        #[cfg(feature = "elementwise")]
        op::SQUEEZE | op::EXPAND_DIMS => select_squeeze_expand(p, i, op),
        #[cfg(feature = "elementwise")]
        op::ZEROS_LIKE | op::CAST => select_zeros_like_cast(p, i, op),
        #[cfg(feature = "elementwise")]
        op::MEAN | op::SUM | op::REDUCE_MAX | op::REDUCE_MIN => select_mean(p, i, op),
        #[cfg(feature = "elementwise")]
        op::SQUARED_DIFFERENCE => select_squared_difference(p, i, op),
        #[cfg(feature = "elementwise")]
        op::NEG
        | op::ABS
        | op::SQUARE
        | op::SQRT
        | op::RSQRT
        | op::HARD_SWISH
        | op::EXP
        | op::LOG
        | op::ELU
        | op::GELU => select_activation_extra(p, i, op),
        _ => select_other(p, i, op),
    }
}

/// The operators the `elementwise` feature adds besides ADD, SUB and MUL: CONCATENATION,
/// SOFTMAX, MEAN, LOG_SOFTMAX, DIV, EXP, CAST, PRELU, MAXIMUM, MINIMUM, LESS, NEG, GREATER,
/// GREATER_EQUAL, LESS_EQUAL, EQUAL, NOT_EQUAL, LOG, SQRT, RSQRT, SQUARE, ZEROS_LIKE,
/// LEAKY_RELU, SQUARED_DIFFERENCE, ABS, ELU, HARD_SWISH, SELECT, SELECT_V2, GELU, SUM,
/// REDUCE_MAX, REDUCE_MIN, SLICE, SQUEEZE, EXPAND_DIMS.
#[cfg(not(feature = "elementwise"))]
const ELEMENTWISE_OPERATORS: [i32; 36] = [
    2, 25, 40, 42, 43, 47, 50, 53, 54, 55, 57, 58, 59, 61, 62, 63, 64, 65, 70, 71, 72, 73, 74, 75,
    76, 82, 89, 92, 93, 98, 99, 101, 111, 117, 123, 150,
];

/// A one-input operator's (input, output): exactly one input, not a constant, with the
/// output's element count.
#[cfg(feature = "elementwise")]
fn unary_operands(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<(usize, usize), ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let x = match *op.inputs() {
        [x] if x >= 0 => x as usize,
        [_] => return Err(bad("input 0 is missing")),
        _ => return Err(bad("must have exactly one input")),
    };
    let out = op.output as usize;
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    if p.tensors[x].elements != p.tensors[out].elements {
        return Err(bad("input and output have different element counts"));
    }
    Ok((x, out))
}

/// The operator's types as an unsupported combination (its first three inputs and output).
#[cfg(feature = "elementwise")]
fn unsupported_types(p: &Parsed<'_>, i: usize, op: &OpPlan) -> ModelError {
    let ty = |t: Option<&i32>| match t {
        Some(&t) if t >= 0 => Some(p.tensors[t as usize].ty),
        _ => None,
    };
    let ins = op.inputs();
    ModelError::UnsupportedTypes {
        op: i,
        code: op.code,
        inputs: [ty(ins.first()), ty(ins.get(1)), ty(ins.get(2))],
        output: ty(Some(&op.output)),
    }
}

/// The kernel of the activation-like operators the `elementwise` feature adds (NEG, ABS,
/// SQUARE, SQRT, HARD_SWISH, EXP, LOG, ELU, GELU), out of line: the loader's frame for the common
/// operators stays as small as before they came.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_activation_extra(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let types_err = || unsupported_types(p, i, op);
    let (x, out) = unary_operands(p, i, op)?;
    match code {
        // NEG, ABS, SQUARE, SQRT (what Keras' log_sigmoid, softsign, squareplus become).
        op::NEG | op::ABS | op::SQUARE | op::SQRT | op::RSQRT => {
            let (input, output) = (x as u16, out as u16);
            match (p.tensors[x].ty, p.tensors[out].ty, code) {
                (ElementType::F32, ElementType::F32, _) => Ok(Kernel::UnaryF32 {
                    input,
                    output,
                    func: match code {
                        op::NEG => FloatUnary::Neg,
                        op::ABS => FloatUnary::Abs,
                        op::SQUARE => FloatUnary::Square,
                        op::RSQRT => FloatUnary::Rsqrt,
                        _ => FloatUnary::Sqrt,
                    },
                }),
                // The parameters come after, from `select_kernels` ([`root_i8_params`]).
                (ElementType::I8, ElementType::I8, op::RSQRT | op::SQRT) => Ok(Kernel::RootI8 {
                    input,
                    output,
                    params: RootI8::placeholder(code == op::RSQRT),
                }),
                (ElementType::I8, ElementType::I8, op::ABS) => {
                    let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
                    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                    let rescale = if s_in == s_out {
                        None
                    } else {
                        let ratio = s_in / s_out;
                        if !ratio.is_finite() {
                            return Err(bad("the scale ratio s_in / s_out overflows float"));
                        }
                        Some(quantize_multiplier(widen_f32(ratio)))
                    };
                    Ok(Kernel::AbsI8 {
                        input,
                        output,
                        input_zero_point: zp_in,
                        output_zero_point: zp_out,
                        rescale,
                    })
                }
                _ => Err(types_err()),
            }
        }
        // HARD_SWISH (Keras hard_silu / hard_swish).
        op::HARD_SWISH => {
            let (input, output) = (x as u16, out as u16);
            match (p.tensors[x].ty, p.tensors[out].ty) {
                (ElementType::F32, ElementType::F32) => Ok(Kernel::UnaryF32 {
                    input,
                    output,
                    func: FloatUnary::HardSwish,
                }),
                (ElementType::I8, ElementType::I8) => {
                    let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
                    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                    let params = HardSwishParams::new(s_in, zp_in, s_out, zp_out).ok_or(bad(
                        "the output scale is below s_in / 256 or above 2^15 times the input's \
                         hires scale (TFLite's Prepare and its int16 shifts)",
                    ))?;
                    Ok(Kernel::HardSwishI8 {
                        input,
                        output,
                        params,
                    })
                }
                _ => Err(types_err()),
            }
        }
        // EXP and LOG (softplus is EXP, ADD 1, LOG), ELU (Keras' elu; TFLite's has no alpha)
        // and GELU: float32, and int8 through TFLite's 256-entry table of the float function.
        // Only GELU's options table has a field.
        op::EXP | op::LOG | op::ELU | op::GELU => {
            let (float, table) = match code {
                op::EXP => (FloatUnary::Exp, LutFunction::Exp),
                op::LOG => (FloatUnary::Log, LutFunction::Log),
                op::ELU => (FloatUnary::Elu, LutFunction::Elu),
                _ => {
                    let approximate = gelu_approximate(p, i, op)?;
                    (
                        FloatUnary::Gelu(approximate),
                        LutFunction::Gelu(approximate),
                    )
                }
            };
            let (input, output) = (x as u16, out as u16);
            match (p.tensors[x].ty, p.tensors[out].ty) {
                (ElementType::F32, ElementType::F32) => Ok(Kernel::UnaryF32 {
                    input,
                    output,
                    func: float,
                }),
                (ElementType::I8, ElementType::I8) => {
                    per_tensor_int8(p, i, code, x)?;
                    per_tensor_int8(p, i, code, out)?;
                    Ok(Kernel::LutI8 {
                        input,
                        output,
                        func: table,
                        table_at: 0,
                    })
                }
                // LiteRT's int16 EXP, LOG and GELU (what its 16x8 softplus, mish and gelu
                // become); it has no int16 ELU.
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::I16) if code != op::ELU => {
                    per_tensor_int16(p, x)?;
                    per_tensor_int16(p, out)?;
                    Ok(Kernel::LutI16 {
                        input,
                        output,
                        func: table,
                        table_at: 0,
                    })
                }
                _ => Err(types_err()),
            }
        }
        _ => Err(ModelError::UnsupportedOperator { op: i, code }),
    }
}

/// The kernel of an operator other than FULLY_CONNECTED.
#[inline(never)]
fn select_other(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let ty = |t: i32| -> Option<ElementType> {
        if t < 0 {
            None
        } else {
            Some(p.tensors[t as usize].ty)
        }
    };
    let types_err = || {
        let ins = op.inputs();
        ModelError::UnsupportedTypes {
            op: i,
            code,
            inputs: [
                ins.first().and_then(|&t| ty(t)),
                ins.get(1).and_then(|&t| ty(t)),
                ins.get(2).and_then(|&t| ty(t)),
            ],
            output: ty(op.output),
        }
    };
    let out = op.output as usize;
    let ins = op.inputs();
    let first_input = || -> Result<usize, ModelError> {
        match ins.first() {
            Some(&t) if t >= 0 => Ok(t as usize),
            _ => Err(bad("input 0 is missing")),
        }
    };
    let activation_input = |t: usize| -> Result<(), ModelError> {
        if p.is_constant(t) {
            Err(bad(
                "input 0 is a constant tensor; constant folding is not supported",
            ))
        } else {
            Ok(())
        }
    };
    let same_count = |a: usize, b: usize| -> Result<(), ModelError> {
        if p.tensors[a].elements != p.tensors[b].elements {
            Err(bad("input and output have different element counts"))
        } else {
            Ok(())
        }
    };
    match code {
        #[cfg(feature = "elementwise")]
        op::LEAKY_RELU => {
            if ins.len() != 1 {
                return Err(bad("must have exactly one input"));
            }
            let x = first_input()?;
            activation_input(x)?;
            same_count(x, out)?;
            let alpha = leaky_relu_alpha(p, i, op)?;
            let (input, output) = (x as u16, out as u16);
            match (p.tensors[x].ty, p.tensors[out].ty) {
                (ElementType::F32, ElementType::F32) => Ok(Kernel::UnaryF32 {
                    input,
                    output,
                    func: FloatUnary::LeakyRelu(alpha.to_bits()),
                }),
                (ElementType::I8, ElementType::I8) => {
                    let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
                    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                    let params = leaky_relu_params(s_in, s_out, alpha, (zp_in, zp_out))
                        .ok_or(bad(LEAKY_RATIO_REASON))?;
                    Ok(Kernel::LeakyI8 {
                        input,
                        output,
                        params,
                    })
                }
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::I16) => {
                    let (s_in, s_out) = (per_tensor_int16(p, x)?, per_tensor_int16(p, out)?);
                    let params = leaky_relu_params(s_in, s_out, alpha, (0, 0))
                        .ok_or(bad(LEAKY_RATIO_REASON))?;
                    Ok(Kernel::LeakyI16 {
                        input,
                        output,
                        params,
                    })
                }
                #[cfg(not(feature = "int16"))]
                (ElementType::I16, ElementType::I16) => Err(bad(INT16_NOT_BUILT)),
                _ => Err(types_err()),
            }
        }
        op::RELU | op::RELU6 | op::RELU_N1_TO_1 | op::LOGISTIC | op::TANH => {
            if ins.len() != 1 {
                return Err(bad("must have exactly one input"));
            }
            let x = first_input()?;
            activation_input(x)?;
            same_count(x, out)?;
            let clamp = match code {
                op::RELU => Some(FloatActivation::Relu),
                op::RELU6 => Some(FloatActivation::Relu6),
                op::RELU_N1_TO_1 => Some(FloatActivation::ReluN1To1),
                _ => None,
            };
            match (p.tensors[x].ty, p.tensors[out].ty, clamp) {
                (ElementType::F32, ElementType::F32, _) => Ok(Kernel::UnaryF32 {
                    input: x as u16,
                    output: out as u16,
                    func: match (code, clamp) {
                        (_, Some(a)) => FloatUnary::Clamp(a),
                        (op::LOGISTIC, _) => FloatUnary::Logistic,
                        _ => FloatUnary::Tanh,
                    },
                }),
                (ElementType::I8, ElementType::I8, None) => {
                    per_tensor_int8(p, i, code, x)?;
                    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                    // TFLite's `SigmoidPrepare` (TF_LITE_ENSURE): exactly 1/256 and −128.
                    if code == op::LOGISTIC && (s_out != 1.0 / 256.0 || zp_out != -128) {
                        return Err(ModelError::BadQuantization {
                            tensor: out,
                            reason: "is not scale 1/256 and zero point -128, which TFLite's \
                                     int8 LOGISTIC requires of its output",
                        });
                    }
                    Ok(Kernel::LutI8 {
                        input: x as u16,
                        output: out as u16,
                        func: if code == op::LOGISTIC {
                            LutFunction::Logistic
                        } else {
                            LutFunction::Tanh
                        },
                        table_at: 0,
                    })
                }
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::I16, None) => {
                    let s_in = per_tensor_int16(p, x)?;
                    if per_tensor_int16(p, out)? != 1.0 / 32768.0 {
                        return Err(ModelError::BadQuantization {
                            tensor: out,
                            reason: "scale is not 2^-15 (1/32768), which TFLite's int16 TANH \
                                     and LOGISTIC require of their output",
                        });
                    }
                    let (multiplier, shift) =
                        sigmoid_input_scaling(s_in).ok_or(ModelError::BadQuantization {
                            tensor: x,
                            reason: "scale is outside what TFLite's int16 TANH and LOGISTIC \
                                     rescale (their multiplier, scale · 3 · 4096 doubled \
                                     to 2^14 or more, must fit in 1..2^31)",
                        })?;
                    Ok(Kernel::SigmoidI16 {
                        input: x as u16,
                        output: out as u16,
                        func: if code == op::LOGISTIC {
                            SigmoidFunction::Logistic
                        } else {
                            SigmoidFunction::Tanh
                        },
                        multiplier,
                        shift: shift as u8,
                    })
                }
                // LiteRT's int16 RELU and RELU6 (QuantizedReluX); it has no int16
                // RELU_N1_TO_1.
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::I16, Some(a)) if code != op::RELU_N1_TO_1 => {
                    let (s_in, s_out) = (per_tensor_int16(p, x)?, per_tensor_int16(p, out)?);
                    let (multiplier, shift) = clamp_multiplier(s_in, s_out);
                    let (min, max) = int16_activation_range(a, s_out);
                    Ok(Kernel::ClampI16 {
                        input: x as u16,
                        output: out as u16,
                        params: Int8ClampParams {
                            input_zero_point: 0,
                            output_zero_point: 0,
                            multiplier,
                            shift,
                            min,
                            max,
                        },
                    })
                }
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::I16, Some(_)) => Err(bad(
                    "int16 RELU_N1_TO_1 is not a TFLite kernel (its int16 RELU and RELU6 are)",
                )),
                #[cfg(not(feature = "int16"))]
                (ElementType::I16, ElementType::I16, _) => Err(bad(INT16_NOT_BUILT)),
                (ElementType::I8, ElementType::I8, Some(a)) => {
                    let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
                    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                    let (multiplier, shift) = clamp_multiplier(s_in, s_out);
                    let (min, max) = int8_activation_range(a, s_out, zp_out);
                    Ok(Kernel::ClampI8 {
                        input: x as u16,
                        output: out as u16,
                        params: Int8ClampParams {
                            input_zero_point: zp_in,
                            output_zero_point: zp_out,
                            multiplier,
                            shift,
                            min,
                            max,
                        },
                    })
                }
                _ => Err(types_err()),
            }
        }
        op::QUANTIZE => {
            if ins.len() != 1 {
                return Err(bad("must have exactly one input"));
            }
            let x = first_input()?;
            activation_input(x)?;
            same_count(x, out)?;
            match (p.tensors[x].ty, p.tensors[out].ty) {
                (ElementType::F32, ElementType::I8) => {
                    let (scale, zero_point) = per_tensor_int8(p, i, code, out)?;
                    Ok(Kernel::Quantize {
                        input: x as u16,
                        output: out as u16,
                        scale,
                        zero_point,
                    })
                }
                #[cfg(feature = "int16")]
                (ElementType::F32, ElementType::I16) => {
                    let scale = per_tensor_int16(p, out)?;
                    Ok(Kernel::QuantizeI16 {
                        input: x as u16,
                        output: out as u16,
                        scale,
                        zero_point: 0,
                    })
                }
                #[cfg(not(feature = "int16"))]
                (ElementType::F32, ElementType::I16) => Err(bad(INT16_NOT_BUILT)),
                #[cfg(all(feature = "elementwise", feature = "int16"))]
                (ElementType::I16, ElementType::I16) => {
                    let (s_in, s_out) = (per_tensor_int16(p, x)?, per_tensor_int16(p, out)?);
                    let (multiplier, shift) = quantize_multiplier(product_ratio(s_in, 1.0, s_out));
                    Ok(Kernel::RequantizeI16 {
                        input: x as u16,
                        output: out as u16,
                        params: RequantizeParams {
                            input_zero_point: 0,
                            output_zero_point: 0,
                            multiplier,
                            shift,
                            input_signed: true,
                            output_signed: true,
                        },
                    })
                }
                #[cfg(feature = "elementwise")]
                (ElementType::I8 | ElementType::U8, ElementType::I8 | ElementType::U8) => {
                    let input_signed = p.tensors[x].ty == ElementType::I8;
                    let output_signed = p.tensors[out].ty == ElementType::I8;
                    let (s_in, input_zero_point) = per_tensor_8bit(p, i, code, x, input_signed)?;
                    let (s_out, output_zero_point) =
                        per_tensor_8bit(p, i, code, out, output_signed)?;
                    // TFLite's Prepare: (double)s_in / (double)s_out, then QuantizeMultiplier.
                    let (multiplier, shift) = quantize_multiplier(product_ratio(s_in, 1.0, s_out));
                    Ok(Kernel::Requantize {
                        input: x as u16,
                        output: out as u16,
                        params: RequantizeParams {
                            input_zero_point,
                            output_zero_point,
                            multiplier,
                            shift,
                            input_signed,
                            output_signed,
                        },
                    })
                }
                _ => Err(types_err()),
            }
        }
        op::DEQUANTIZE => {
            if ins.len() != 1 {
                return Err(bad("must have exactly one input"));
            }
            let x = first_input()?;
            same_count(x, out)?;
            match (p.tensors[x].ty, p.tensors[out].ty) {
                (ElementType::I8, ElementType::F32) if p.tensors[x].quant.channels > 1 => {
                    let inner = channel_stride(p, x)?;
                    Ok(Kernel::DequantizeI8Channels {
                        input: x as u16,
                        output: out as u16,
                        inner,
                    })
                }
                (ElementType::I8, ElementType::F32) => {
                    let (scale, zero_point) = per_tensor_int8(p, i, code, x)?;
                    Ok(Kernel::DequantizeI8 {
                        input: x as u16,
                        output: out as u16,
                        scale,
                        zero_point,
                    })
                }
                (ElementType::F16, ElementType::F32) => Ok(Kernel::DequantizeF16 {
                    input: x as u16,
                    output: out as u16,
                }),
                #[cfg(feature = "int16")]
                (ElementType::I16, ElementType::F32) => {
                    let scale = per_tensor_int16(p, x)?;
                    Ok(Kernel::DequantizeI16 {
                        input: x as u16,
                        output: out as u16,
                        scale,
                        zero_point: 0,
                    })
                }
                #[cfg(not(feature = "int16"))]
                (ElementType::I16, ElementType::F32) => Err(bad(INT16_NOT_BUILT)),
                _ => Err(types_err()),
            }
        }
        op::RESHAPE => {
            if ins.is_empty() || ins.len() > 2 {
                return Err(bad("must have one or two inputs"));
            }
            let x = first_input()?;
            same_count(x, out)?;
            if p.tensors[x].ty != p.tensors[out].ty {
                return Err(types_err());
            }
            if let Location::FoldedHalf { .. } = p.tensors[x].location {
                return Err(bad("input 0 is folded"));
            }
            Ok(Kernel::Reshape {
                input: x as u16,
                output: out as u16,
            })
        }
        // The operators behind the `elementwise` feature: a board without it names the
        // feature that runs them.
        #[cfg(not(feature = "elementwise"))]
        _ if ELEMENTWISE_OPERATORS.contains(&code) => {
            Err(bad("not built in (tflite-rs feature `elementwise`)"))
        }
        _ => Err(ModelError::UnsupportedOperator { op: i, code }),
    }
}

/// The kernel of a CONCATENATION, as TFLite's `Prepare` accepts it: 1 to [`MAX_OP_INPUTS`]
/// inputs (constants allowed) of the output's rank and type whose dimensions are the
/// output's except along `axis` (negative counts from the end), where they add up to it; no
/// fused activation; for int8 and int16 every input's scale and zero point the output's.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_concatenation(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    const CONCATENATION_OPTIONS_TAG: u8 = 10;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let (axis, activation) = match (op.options_type, op.options_at) {
        (0, _) | (CONCATENATION_OPTIONS_TAG, 0) => (0, 0),
        (CONCATENATION_OPTIONS_TAG, at) => {
            let t = Table::at(p.bytes, at).map_err(fb("Operator.builtin_options"))?;
            (
                t.i32(0, 0).map_err(fb("ConcatenationOptions.axis"))?,
                t.i8(1, 0)
                    .map_err(fb("ConcatenationOptions.fused_activation_function"))?,
            )
        }
        _ => return Err(bad("builtin_options is not ConcatenationOptions")),
    };
    if activation != 0 {
        return Err(bad(
            "a fused activation on CONCATENATION (TFLite's kernel takes none)",
        ));
    }
    let ins = op.inputs();
    if ins.is_empty() || ins.iter().any(|&t| t < 0) {
        return Err(bad("needs one or more inputs, none of them absent"));
    }
    let out = op.output as usize;
    let o = &p.tensors[out];
    let rank = i32::from(o.rank);
    let axis = if axis < 0 { axis + rank } else { axis };
    if !(0..rank).contains(&axis) {
        return Err(bad("axis is outside the output's rank"));
    }
    let axis = axis as usize;
    match o.ty {
        ElementType::F32 | ElementType::I8 => {}
        #[cfg(feature = "int16")]
        ElementType::I16 => {}
        _ => {
            return Err(bad(
                "only float32, int8 and int16 (feature `int16`) are concatenated",
            ))
        }
    }
    let mut inputs = [0u16; MAX_OP_INPUTS];
    let mut along = 0u32;
    for (k, &t) in ins.iter().enumerate() {
        let x = &p.tensors[t as usize];
        if x.ty != o.ty {
            return Err(bad("an input's type is not the output's"));
        }
        if x.rank != o.rank || (0..o.rank as usize).any(|d| d != axis && x.dims[d] != o.dims[d]) {
            return Err(bad(
                "an input's shape differs from the output's other than along the axis",
            ));
        }
        if let Location::FoldedHalf { .. } = x.location {
            return Err(bad("an input is folded"));
        }
        if o.ty != ElementType::F32
            && (x.quant.channels != 1
                || o.quant.channels != 1
                || x.quant.scale.to_bits() != o.quant.scale.to_bits()
                || x.quant.zero_point != o.quant.zero_point)
        {
            return Err(bad(
                "an input's scale or zero point is not the output's (TFLite's int8 and int16 \
                 CONCATENATION rescale nothing)",
            ));
        }
        along = along.saturating_add(x.dims[axis]);
        inputs[k] = t as u16;
    }
    if along != o.dims[axis] {
        return Err(bad(
            "the inputs' sizes along the axis do not add up to the output's",
        ));
    }
    let outer = o.dims[..axis].iter().product::<u32>();
    Ok(Kernel::Concatenation {
        inputs,
        count: ins.len() as u8,
        output: out as u16,
        outer,
    })
}

/// The kernel of a PRELU: the input and alpha (constant or not; not both constant), alpha
/// broadcasting onto the input's shape, which is the output's; float32, or int8 with one
/// scale and zero point per tensor.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_prelu(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (x, alpha, out) = match *op.inputs() {
        [x, a] if x >= 0 && a >= 0 => (x as usize, a as usize, op.output as usize),
        _ => return Err(bad("needs exactly two inputs, the input and alpha")),
    };
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    if let Location::FoldedHalf { .. } = p.tensors[alpha].location {
        return Err(bad("alpha is folded"));
    }
    let shape = |t: usize| &p.tensors[t].dims[..p.tensors[t].rank as usize];
    if shape(x) != shape(out) || Broadcast::new(shape(x), shape(alpha), shape(out)).is_none() {
        return Err(bad(
            "alpha does not broadcast onto the input's shape, or the output's differs",
        ));
    }
    let (input, alpha16, output) = (x as u16, alpha as u16, out as u16);
    match (p.tensors[x].ty, p.tensors[alpha].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::F32, ElementType::F32) => Ok(Kernel::PreluF32 {
            input,
            alpha: alpha16,
            output,
        }),
        (ElementType::I8, ElementType::I8, ElementType::I8) => {
            let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
            let (s_alpha, zp_alpha) = per_tensor_int8(p, i, code, alpha)?;
            let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
            // TFLite's Prepare computes LEAKY_RELU's two ratios with alpha's scale for alpha.
            let leaky = leaky_relu_params(s_in, s_out, s_alpha, (zp_in, zp_out)).ok_or(bad(
                "a scale ratio (s_in / s_out or s_in · s_alpha / s_out) overflows float",
            ))?;
            Ok(Kernel::PreluI8 {
                input,
                alpha: alpha16,
                output,
                params: PreluParams {
                    input_zero_point: zp_in,
                    alpha_zero_point: zp_alpha,
                    output_zero_point: zp_out,
                    identity: leaky.identity,
                    alpha: leaky.alpha,
                },
            })
        }
        (ta, tb, to) => Err(ModelError::UnsupportedTypes {
            op: i,
            code,
            inputs: [Some(ta), Some(tb), None],
            output: Some(to),
        }),
    }
}

/// The kernel of a SOFTMAX over the last dimension, as TFLite's `Prepare` accepts it: one
/// activation input of rank 1 or more, the output of its shape; float32 (any `beta`), or int8
/// with the output quantized at 1/256 (within 0.1 %) and −128, `β · s_in · 2^26` above 1 and
/// rows of at most [`SOFTMAX_I8_MAX_DEPTH`] values.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_softmax(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    const SOFTMAX_OPTIONS_TAG: u8 = 9;
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (x, out) = match *op.inputs() {
        [x] if x >= 0 => (x as usize, op.output as usize),
        _ => return Err(bad("needs exactly one input")),
    };
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    let shape = |t: usize| &p.tensors[t].dims[..p.tensors[t].rank as usize];
    if shape(x) != shape(out) {
        return Err(bad("the output's shape is not the input's"));
    }
    let depth = match shape(x).last() {
        Some(&d) => d,
        None => return Err(bad("the input is a scalar; SOFTMAX needs rank 1 or more")),
    };
    if code == op::LOG_SOFTMAX {
        // Its options table has no fields; TFLite reads none.
        return match (p.tensors[x].ty, p.tensors[out].ty) {
            (ElementType::F32, ElementType::F32) => Ok(Kernel::SoftmaxF32 {
                input: x as u16,
                output: out as u16,
                depth,
                beta: 1.0f32.to_bits(),
                log: true,
            }),
            (ElementType::I8, ElementType::I8) => {
                let (s_in, _) = per_tensor_int8(p, i, code, x)?;
                let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
                // TF_LITE_ENSURE_EQ: exactly 16/256 and 127.
                if zp_out != 127 || s_out != 16.0 / 256.0 {
                    return Err(bad(
                        "an int8 LOG_SOFTMAX output must be quantized with scale 16/256 and zero \
                         point 127",
                    ));
                }
                if depth as usize > SOFTMAX_I8_MAX_DEPTH {
                    return Err(bad(
                        "an int8 LOG_SOFTMAX row is longer than 511 values, where TFLite's \
                         fixed-point sum of exponentials can overflow",
                    ));
                }
                log_softmax_params(s_in)
                    .map(|params| Kernel::LogSoftmaxI8 {
                        input: x as u16,
                        output: out as u16,
                        depth,
                        params,
                    })
                    .ok_or(bad(
                        "input scale · 2^26 is not above 1 (TFLite's Prepare refuses it)",
                    ))
            }
            (ti, to) => Err(ModelError::UnsupportedTypes {
                op: i,
                code,
                inputs: [Some(ti), None, None],
                output: Some(to),
            }),
        };
    }
    let beta = match (op.options_type, op.options_at) {
        (0, _) | (SOFTMAX_OPTIONS_TAG, 0) => 0.0,
        (SOFTMAX_OPTIONS_TAG, at) => f32::from_bits(
            Table::at(p.bytes, at)
                .map_err(fb("Operator.builtin_options"))?
                .u32(0, 0)
                .map_err(fb("SoftmaxOptions.beta"))?,
        ),
        _ => return Err(bad("builtin_options is not SoftmaxOptions")),
    };
    let (input, output) = (x as u16, out as u16);
    match (p.tensors[x].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::F32) => Ok(Kernel::SoftmaxF32 {
            input,
            output,
            depth,
            beta: beta.to_bits(),
            log: false,
        }),
        (ElementType::I8, ElementType::I8) => {
            let (s_in, _) = per_tensor_int8(p, i, code, x)?;
            let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
            if zp_out != -128 || !within_a_thousandth(s_out, 1.0 / 256.0) {
                return Err(bad(
                    "an int8 SOFTMAX output must be quantized with scale 1/256 and zero point -128",
                ));
            }
            if depth as usize > SOFTMAX_I8_MAX_DEPTH {
                return Err(bad(
                    "an int8 SOFTMAX row is longer than 511 values, where TFLite's fixed-point \
                     sum overflows its shift",
                ));
            }
            softmax_params(beta, s_in)
                .map(|params| Kernel::SoftmaxI8 {
                    input,
                    output,
                    depth,
                    params,
                })
                .ok_or(bad(
                    "beta · input scale · 2^26 is not above 1 (TFLite's Prepare refuses it)",
                ))
        }
        #[cfg(feature = "int16")]
        (ElementType::I16, ElementType::I16) => {
            let s_in = per_tensor_int16(p, x)?;
            // The kernel's output is Q0.15 whatever the file says, so another scale would
            // misstate every output.
            if !within_a_thousandth(per_tensor_int16(p, out)?, 1.0 / 32768.0) {
                return Err(bad(
                    "an int16 SOFTMAX output must be quantized with scale 1/32768 and zero point 0",
                ));
            }
            if depth as usize > SOFTMAX_I16_MAX_DEPTH {
                return Err(bad(
                    "an int16 SOFTMAX row is longer than 65,536 values, where TFLite's int32 sum \
                     of exponentials can overflow",
                ));
            }
            if !(beta.is_finite() && beta > 0.0) {
                return Err(bad("an int16 SOFTMAX needs a positive, finite beta"));
            }
            let real = product_over_f64(s_in, beta, 10.0 / 65535.0);
            let (multiplier, shift) = quantize_multiplier(real);
            if multiplier == 0 {
                return Err(bad(
                    "input scale · beta is too small for TFLite's int16 SOFTMAX multiplier",
                ));
            }
            Ok(Kernel::SoftmaxI16 {
                input,
                output,
                depth,
                multiplier,
                shift,
            })
        }
        (ta, to) => Err(ModelError::UnsupportedTypes {
            op: i,
            code,
            inputs: [Some(ta), None, None],
            output: Some(to),
        }),
    }
}

/// A SOFTMAX output scale as `Prepare`'s `TF_LITE_ENSURE_NEAR(scale, want, 0.001 · want)`
/// checks it, in float.
#[cfg(feature = "elementwise")]
fn within_a_thousandth(scale: f32, want: f32) -> bool {
    (scale - want).abs() <= 0.001 * want
}

/// TFLite's `PreprocessSoftmaxScaling(β, s_in, 5)` and `CalculateInputRadius(5, shift)`: the
/// real multiplier `min(β · s_in · 2^26, 2^30 − 1)` in `double` (the single-rounding build's
/// cap), quantized; `None` where it is not above 1 (`QuantizeMultiplierGreaterThanOne`'s check).
#[cfg(feature = "elementwise")]
fn softmax_params(beta: f32, s_in: f32) -> Option<SoftmaxParams> {
    const CAP: f64 = 1_073_741_823.0;
    if !beta.is_finite() || beta <= 0.0 {
        return None;
    }
    // Positive doubles order as their bits (no software `double` compare on a board).
    let real = scaled_product(beta, s_in, 26);
    let real = if real.to_bits() > CAP.to_bits() {
        CAP
    } else {
        real
    };
    if real.to_bits() <= 1.0f64.to_bits() {
        return None;
    }
    let (multiplier, left_shift) = quantize_multiplier(real);
    Some(SoftmaxParams {
        multiplier,
        left_shift,
        diff_min: -((31i32 << 26) >> left_shift),
    })
}

/// TFLite's `PreprocessLogSoftmaxScalingExp(1, s_in, 5)`: SOFTMAX's input multiplier with
/// β = 1, and its reverse, `2^(31 − left_shift) / multiplier` in `double`, quantized (below 1,
/// `QuantizeMultiplierSmallerThanOneExp`'s check).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn log_softmax_params(s_in: f32) -> Option<LogSoftmaxParams> {
    let input = softmax_params(1.0, s_in)?;
    let real = pow2_over(31 - input.left_shift, input.multiplier as u32);
    if real.to_bits() >= 1.0f64.to_bits() {
        return None;
    }
    let (reverse_multiplier, reverse_shift) = quantize_multiplier(real);
    Some(LogSoftmaxParams {
        input,
        reverse_multiplier,
        reverse_shift,
    })
}

/// A two-input operator's (a, b, output): two inputs, not both constant, neither folded, whose
/// shapes broadcast onto the output's.
#[cfg(feature = "elementwise")]
fn binary_operands(
    p: &Parsed<'_>,
    i: usize,
    op: &OpPlan,
) -> Result<(usize, usize, usize), ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let (a, b, out) = match *op.inputs() {
        [a, b] if a >= 0 && b >= 0 => (a as usize, b as usize, op.output as usize),
        _ => return Err(bad("needs exactly two inputs")),
    };
    if p.is_constant(a) && p.is_constant(b) {
        return Err(bad(
            "both inputs are constant tensors; constant folding is not supported",
        ));
    }
    for t in [a, b] {
        if let Location::FoldedHalf { .. } = p.tensors[t].location {
            return Err(bad("an input is folded"));
        }
    }
    let shape = |t: usize| &p.tensors[t].dims[..p.tensors[t].rank as usize];
    if Broadcast::new(shape(a), shape(b), shape(out)).is_none() {
        return Err(bad(
            "the input shapes do not broadcast to the output's shape",
        ));
    }
    Ok((a, b, out))
}

/// The kernel of a MAXIMUM or MINIMUM: two inputs (not both constant) broadcasting onto the
/// output's shape, all float32, all int8 or all int16 (compared as stored, as TFLite does).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_min_max(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let (a, b, out) = binary_operands(p, i, op)?;
    let width = match (p.tensors[a].ty, p.tensors[b].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::F32, ElementType::F32) => 4,
        (ElementType::I8, ElementType::I8, ElementType::I8) => 1,
        // 16x8 files (a capped ReLU's MINIMUM): compared as stored too.
        #[cfg(feature = "int16")]
        (ElementType::I16, ElementType::I16, ElementType::I16) => 2,
        (ta, tb, to) => {
            return Err(ModelError::UnsupportedTypes {
                op: i,
                code,
                inputs: [Some(ta), Some(tb), None],
                output: Some(to),
            })
        }
    };
    Ok(Kernel::MinMax {
        a: a as u16,
        b: b as u16,
        output: out as u16,
        max: code == op::MAXIMUM,
        width,
    })
}

/// The kernel of a comparison (LESS, LESS_EQUAL, GREATER, GREATER_EQUAL, EQUAL, NOT_EQUAL):
/// two inputs (not both constant) broadcasting onto a bool output, both float32 or both int8
/// (per-tensor, each scale in (0, 1), as TFLite's `Prepare` requires).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_compare(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let (a, b, out) = binary_operands(p, i, op)?;
    let which = match code {
        op::LESS => CompareOp::Less,
        op::LESS_EQUAL => CompareOp::LessEqual,
        op::GREATER => CompareOp::Greater,
        op::GREATER_EQUAL => CompareOp::GreaterEqual,
        op::EQUAL => CompareOp::Equal,
        _ => CompareOp::NotEqual,
    };
    let int8 = match (p.tensors[a].ty, p.tensors[b].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::F32, ElementType::Bool) => None,
        // The parameters come after, from `select_kernels` ([`compare_i8_params`]), so that
        // their frames are not under this one.
        (ElementType::I8, ElementType::I8, ElementType::Bool) => Some(CompareI8Params::UNSET),
        _ => return Err(unsupported_types(p, i, op)),
    };
    Ok(Kernel::Compare {
        a: a as u16,
        b: b as u16,
        output: out as u16,
        op: which,
        int8,
    })
}

/// An int8 comparison's parameters from its inputs' quantization, computed by
/// `select_kernels` after the kernel is chosen, out of line (so its frame is never under the
/// kernel selection's).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn compare_i8_params(
    p: &Parsed<'_>,
    i: usize,
    code: i32,
    kernel: &mut Kernel,
) -> Result<(), ModelError> {
    let Kernel::Compare {
        a,
        b,
        int8: Some(ref mut params),
        ..
    } = *kernel
    else {
        return Ok(());
    };
    let inputs = [usize::from(a), usize::from(b)];
    let mut q = [(0.0, 0); 2];
    for (slot, t) in q.iter_mut().zip(inputs) {
        *slot = per_tensor_int8(p, i, code, t)?;
    }
    *params = CompareI8Params::new(q[0], q[1]).ok_or(ModelError::BadOperator {
        op: i,
        code,
        reason: "an int8 comparison needs each input's scale in (0, 1) (TFLite's \
                 QuantizeMultiplierSmallerThanOneExp)",
    })?;
    Ok(())
}

/// The kernel of a SELECT_V2 or a SELECT: a bool condition and two values of the output's
/// type (bool, float32, int8, uint8, int16 or int32; constants allowed, not all three), the
/// three broadcasting onto the output (SELECT_V2) or all of the output's shape (SELECT).
/// int8 and int16 values are copied as stored, as TFLite does, so the two values and the
/// output must share one quantization.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_select(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (c, x, y) = match *op.inputs() {
        [c, x, y] if c >= 0 && x >= 0 && y >= 0 => (c as usize, x as usize, y as usize),
        _ => return Err(bad("needs exactly three inputs (condition, x, y)")),
    };
    let out = op.output as usize;
    if p.is_constant(c) && p.is_constant(x) && p.is_constant(y) {
        return Err(bad(
            "all inputs are constant tensors; constant folding is not supported",
        ));
    }
    for t in [c, x, y] {
        if let Location::FoldedHalf { .. } = p.tensors[t].location {
            return Err(bad("an input is folded"));
        }
    }
    let ty = p.tensors[out].ty;
    let width = match (p.tensors[c].ty, p.tensors[x].ty, p.tensors[y].ty) {
        (ElementType::Bool, tx, ty_) if tx == ty && ty_ == ty => match ty {
            ElementType::F32 | ElementType::I32 => 4,
            ElementType::I16 => 2,
            ElementType::I8 | ElementType::U8 | ElementType::Bool => 1,
            _ => return Err(unsupported_types(p, i, op)),
        },
        _ => return Err(unsupported_types(p, i, op)),
    };
    if matches!(ty, ElementType::I8 | ElementType::U8 | ElementType::I16) {
        let q_out = per_tensor_scale(p, out)?;
        for t in [x, y] {
            if per_tensor_scale(p, t)? != q_out {
                return Err(bad(
                    "x, y and the output must share one scale and zero point (SELECT_V2 \
                     copies quantized values unchanged)",
                ));
            }
        }
    }
    let shape = |t: usize| &p.tensors[t].dims[..p.tensors[t].rank as usize];
    let shapes = SelectShapes {
        condition: shape(c),
        x: shape(x),
        y: shape(y),
        out: shape(out),
    };
    if code == op::SELECT {
        // SELECT (v1) does not broadcast: TFLite takes three inputs of the output's shape, or
        // a rank-1 condition choosing whole rows of higher-rank inputs (not supported here).
        if [shapes.condition, shapes.x, shapes.y]
            .iter()
            .any(|s| *s != shapes.out)
        {
            return Err(bad(
                "SELECT (v1) needs the condition, x, y and the output of one shape (its rank-1 \
                 condition over rows is not supported; SELECT_V2 broadcasts)",
            ));
        }
    } else if !shapes.broadcast() {
        return Err(bad(
            "the input shapes do not broadcast to the output's shape",
        ));
    }
    Ok(Kernel::Select {
        condition: c as u16,
        x: x as u16,
        y: y as u16,
        output: out as u16,
        width,
    })
}

/// An int8 MEAN's requantization from its tensors' quantization, computed by `select_kernels`
/// after the kernel is chosen, out of line (so its frame is never under the kernel
/// selection's).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn mean_i8_params(
    p: &Parsed<'_>,
    i: usize,
    code: i32,
    kernel: &mut Kernel,
) -> Result<(), ModelError> {
    let Kernel::MeanI8 {
        input,
        output,
        rows,
        ref mut params,
    } = *kernel
    else {
        return Ok(());
    };
    let (s_in, zp_in) = per_tensor_int8(p, i, code, usize::from(input))?;
    let (s_out, zp_out) = per_tensor_int8(p, i, code, usize::from(output))?;
    // TFLite's `Prepare`: the multiplier of `s_in / s_out` (a double quotient).
    let (multiplier, shift) = quantize_multiplier(product_ratio(s_in, 1.0, s_out));
    if multiplier == 0 {
        return Err(ModelError::BadOperator {
            op: i,
            code,
            reason: "the scale ratio s_in / s_out is below 2^-32",
        });
    }
    *params = MeanI8::new(multiplier, shift, rows.depth, (zp_in, zp_out));
    Ok(())
}

/// The parameters of an int8 RSQRT (`code`) or SQRT from its input's and output's
/// quantization, as TFLite's `Prepare` forms them, computed by `select_kernels` after the kernel
/// is chosen (as [`mean_i8_params`]). RSQRT: the multiplier of `1 / (√s_in · s_out)` (the root
/// and product in float, the quotient in double), which its kernel applies at a shift 20
/// lower. SQRT: the scales themselves, bounded so that `√(s_in · 255) / s_out` stays below
/// 2^30 (TFLite converts that quotient to int unchecked; beyond int range C++ leaves it
/// undefined).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn root_i8_params(
    p: &Parsed<'_>,
    i: usize,
    code: i32,
    kernel: &mut Kernel,
) -> Result<(), ModelError> {
    let Kernel::RootI8 {
        input,
        output,
        ref mut params,
    } = *kernel
    else {
        return Ok(());
    };
    let (x, out) = (usize::from(input), usize::from(output));
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (s_in, zp_in) = per_tensor_int8(p, i, code, x)?;
    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
    if code == op::SQRT {
        let largest = libm::sqrtf(s_in * 255.0) / s_out;
        if largest.is_nan() || largest >= (1u32 << 30) as f32 {
            return Err(bad(
                "√(s_in · 255) / s_out is 2^30 or more (the quotient TFLite converts to int)",
            ));
        }
        *params = RootI8::Sqrt {
            input_scale: s_in,
            input_zero_point: zp_in,
            output_scale: s_out,
            output_zero_point: zp_out,
        };
        return Ok(());
    }
    let (multiplier, shift) =
        quantize_multiplier(product_ratio(1.0, 1.0, libm::sqrtf(s_in) * s_out));
    // The kernel's second multiply shifts by `shift − 20`: a rounding right shift of at most
    // 31 bits (a multiplier of at least 2^-12).
    if multiplier == 0 || shift - 20 < -31 {
        return Err(bad(
            "the multiplier 1 / (√s_in · s_out) is below 2^-12 (beyond the rounding shift of \
             TFLite's RSQRT)",
        ));
    }
    *params = RootI8::Rsqrt {
        input_zero_point: zp_in,
        output_zero_point: zp_out,
        multiplier,
        shift,
    };
    Ok(())
}

/// The kernel of a SQUARED_DIFFERENCE: two float32 or int8 inputs (not both constant)
/// broadcasting onto the output of their type. The int8 one is a [`Kernel::BinaryI8`], whose
/// multipliers [`quant_binary_params`] computes after the selection. Out of line, so the
/// selection loop's frame stays as it was.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_squared_difference(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let (a, b, out) = binary_operands(p, i, op)?;
    match (p.tensors[a].ty, p.tensors[b].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::F32, ElementType::F32) => {
            Ok(Kernel::SquaredDifferenceF32 {
                a: a as u16,
                b: b as u16,
                output: out as u16,
            })
        }
        (ElementType::I8, ElementType::I8, ElementType::I8) => Ok(Kernel::BinaryI8 {
            a: a as u16,
            b: b as u16,
            output: out as u16,
            params: QuantBinaryParams::unset(BinaryOp::SquaredDifference),
            activation: FloatActivation::None,
        }),
        _ => Err(unsupported_types(p, i, op)),
    }
}

/// The values of a constant int32 or int64 vector (`None` if it is not one, or longer than
/// [`MAX_RANK`]), each converted to i64, into `out`; its length.
#[cfg(feature = "elementwise")]
fn constant_indices(p: &Parsed<'_>, t: usize, out: &mut [i64; MAX_RANK]) -> Option<usize> {
    let Location::Constant { start, len } = p.tensors[t].location else {
        return None;
    };
    let wide = match p.tensors[t].ty {
        ElementType::I32 => false,
        ElementType::I64 => true,
        _ => return None,
    };
    let bytes = p.bytes.get(start as usize..(start + len) as usize)?;
    let size = if wide { 8 } else { 4 };
    let n = bytes.len() / size;
    if n > MAX_RANK || n != p.tensors[t].elements as usize {
        return None;
    }
    for (v, b) in out.iter_mut().zip(bytes.chunks_exact(size)) {
        let mut w = [0u8; 8];
        w[..size].copy_from_slice(b);
        *v = if wide {
            i64::from_le_bytes(w)
        } else {
            i64::from(i32::from_le_bytes([w[0], w[1], w[2], w[3]]))
        };
    }
    Some(n)
}

/// The element type of an operator that copies its input `x` into `out` as stored (SLICE,
/// SQUEEZE, EXPAND_DIMS): `x` neither constant nor folded, `out` of its type and, for int8,
/// uint8 and int16, of its scale and zero point.
#[cfg(feature = "elementwise")]
fn copied_as_stored(
    p: &Parsed<'_>,
    i: usize,
    op: &OpPlan,
    x: usize,
    out: usize,
) -> Result<ElementType, ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    if let Location::FoldedHalf { .. } = p.tensors[x].location {
        return Err(bad("input 0 is folded"));
    }
    let ty = p.tensors[x].ty;
    if p.tensors[out].ty != ty {
        return Err(unsupported_types(p, i, op));
    }
    if matches!(ty, ElementType::I8 | ElementType::U8 | ElementType::I16)
        && per_tensor_scale(p, x)? != per_tensor_scale(p, out)?
    {
        return Err(bad(
            "the output must have the input's scale and zero point (the values are copied \
             as stored)",
        ));
    }
    Ok(ty)
}

/// The kernel of a SLICE, as TFLite's `Prepare` takes it: an input (not constant) of bool,
/// float32, int8, uint8, int16 or int32, constant `begin` and `size` vectors (int32 or int64, one
/// value a dimension; a size of −1 runs to the end) naming a box inside the input, and an output
/// of the input's type, the box's shape and (quantized) the input's scale and zero point.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_slice(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let (x, begin, size) = match *op.inputs() {
        [x, b, s] if x >= 0 && b >= 0 && s >= 0 => (x as usize, b as usize, s as usize),
        _ => {
            return Err(bad(
                "needs exactly three inputs (the tensor, begin and size)",
            ))
        }
    };
    let out = op.output as usize;
    let width = match copied_as_stored(p, i, op, x, out)? {
        ElementType::F32 | ElementType::I32 => 4,
        ElementType::I16 => 2,
        ElementType::I8 | ElementType::U8 | ElementType::Bool => 1,
        _ => return Err(unsupported_types(p, i, op)),
    };
    let rank = p.tensors[x].rank as usize;
    let dims = &p.tensors[x].dims[..rank];
    let (mut b, mut s) = ([0i64; MAX_RANK], [0i64; MAX_RANK]);
    let (Some(nb), Some(ns)) = (
        constant_indices(p, begin, &mut b),
        constant_indices(p, size, &mut s),
    ) else {
        return Err(bad(
            "begin and size (inputs 1 and 2) must be constant int32 or int64 vectors",
        ));
    };
    if nb != rank || ns != rank {
        return Err(bad(
            "begin and size must hold one value for each of the input's dimensions",
        ));
    }
    let out_rank = p.tensors[out].rank as usize;
    let out_dims = &p.tensors[out].dims[..out_rank];
    if out_rank != rank {
        return Err(bad("the output's rank is not the input's"));
    }
    for d in 0..rank {
        let dim = i64::from(dims[d]);
        // Checked in this order, nothing overflows whatever the file holds.
        let inside = (0..=dim).contains(&b[d]);
        let length = if s[d] == -1 && inside {
            dim - b[d]
        } else {
            s[d]
        };
        if !inside || length < 0 || length > dim - b[d] {
            return Err(bad("the box (begin, size) runs outside the input"));
        }
        if length != i64::from(out_dims[d]) {
            return Err(bad("the output's shape is not the box's size"));
        }
    }
    let mut start = [0u32; MAX_RANK];
    for (s, &b) in start.iter_mut().zip(&b[..rank]) {
        // Inside the input, checked above.
        *s = b as u32;
    }
    Ok(Kernel::Slice {
        input: x as u16,
        output: out as u16,
        begin: start,
        width,
    })
}

/// The kernel of a SQUEEZE or an EXPAND_DIMS: a RESHAPE whose output shape must be the one
/// TFLite computes, its input's with lengths of 1 removed (SQUEEZE: any of them, as
/// `squeeze_dims` names them or all) or with one inserted at the constant `axis` (EXPAND_DIMS;
/// negative counts from the end of the output), of the input's type and quantization.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_squeeze_expand(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let expand = op.code == op::EXPAND_DIMS;
    let x = match (op.inputs(), expand) {
        (&[x], false) | (&[x, _], true) if x >= 0 => x as usize,
        (_, false) => return Err(bad("needs exactly one input")),
        (_, true) => return Err(bad("needs exactly two inputs (the tensor and its axis)")),
    };
    let out = op.output as usize;
    copied_as_stored(p, i, op, x, out)?;
    let (tx, to) = (&p.tensors[x], &p.tensors[out]);
    let dims_in = &tx.dims[..tx.rank as usize];
    let dims_out = &to.dims[..to.rank as usize];
    let shape_ok = if expand {
        let axis_t = op.inputs()[1];
        let mut axis = [0i64; MAX_RANK];
        let Some(1) = (axis_t >= 0)
            .then(|| constant_indices(p, axis_t as usize, &mut axis))
            .flatten()
        else {
            return Err(bad(
                "the axis (input 1) must be one constant int32 or int64",
            ));
        };
        let rank = dims_out.len() as i64;
        let at = if axis[0] < 0 { axis[0] + rank } else { axis[0] };
        (0..rank).contains(&at) && {
            let at = at as usize;
            dims_out[at] == 1
                && dims_in.len() + 1 == dims_out.len()
                && dims_out[..at] == dims_in[..at]
                && dims_out[at + 1..] == dims_in[at..]
        }
    } else {
        // The output is the input with some lengths of 1 left out, in order.
        let mut rest = dims_out.iter().peekable();
        let kept = dims_in.iter().all(|&d| {
            if rest.peek() == Some(&&d) {
                rest.next();
                true
            } else {
                d == 1
            }
        });
        kept && rest.next().is_none()
    };
    if !shape_ok {
        return Err(bad(if expand {
            "the output's shape is not the input's with a 1 inserted at the axis"
        } else {
            "the output's shape is not the input's with lengths of 1 removed"
        }));
    }
    Ok(Kernel::Reshape {
        input: x as u16,
        output: out as u16,
    })
}

/// The kernel of a MEAN, SUM, REDUCE_MAX or REDUCE_MIN: a float32 or int8 input and a constant int32 axis list naming its
/// innermost axes (each once; negative counts from the end; axes of length 1 anywhere may be
/// named or left out), the output (of the input's type)
/// holding one value per row of those (`keep_dims` either way: the output's element count
/// decides).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_mean(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let (x, axes) = match *op.inputs() {
        [x, axes] if x >= 0 && axes >= 0 => (x as usize, axes as usize),
        _ => return Err(bad("needs exactly two inputs (the tensor and its axes)")),
    };
    let out = op.output as usize;
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    let int8 = match (p.tensors[x].ty, p.tensors[axes].ty, p.tensors[out].ty) {
        (ElementType::F32, ElementType::I32, ElementType::F32) => false,
        (ElementType::I8, ElementType::I32, ElementType::I8) => true,
        _ => return Err(unsupported_types(p, i, op)),
    };
    let Location::Constant { start, len } = p.tensors[axes].location else {
        return Err(bad("the axes (input 1) must be a constant tensor"));
    };
    let rank = p.tensors[x].rank as usize;
    let dims = &p.tensors[x].dims[..rank];
    // The axes as a bit set over the input's dimensions.
    let mut reduced = 0u32;
    let bytes = p
        .bytes
        .get(start as usize..(start + len) as usize)
        .unwrap_or(&[]);
    for a in bytes.chunks_exact(4) {
        let a = i32::from_le_bytes([a[0], a[1], a[2], a[3]]);
        let a = if a < 0 { a + rank as i32 } else { a };
        if !(0..rank as i32).contains(&a) {
            return Err(bad("an axis is outside the input's rank"));
        }
        if reduced & (1 << a) != 0 {
            return Err(bad("an axis is named twice"));
        }
        reduced |= 1 << a;
    }
    // The kernels reduce x[o, 0..depth, i] of the input viewed as [outer, depth, inner]
    // ([`ReduceRows`]): the reduced axes longer than 1 must be adjacent, no kept axis longer than 1
    // between them. An axis of length 1 may be named or not (litert-torch writes a
    // LayerNormalization on [1, 1, n] as a MEAN over axes [0, 2]); inner is 1 when no kept
    // axis longer than 1 follows them, more for a pooling over a middle axis.
    let long = |a: usize| dims[a] > 1;
    let is_reduced = |a: usize| reduced & (1 << a) != 0;
    let first = (0..rank).find(|&a| is_reduced(a) && long(a));
    let last = (0..rank).rev().find(|&a| is_reduced(a) && long(a));
    let adjacent = match (first, last) {
        (Some(f), Some(l)) => (f..=l).all(|a| is_reduced(a) || !long(a)),
        _ => true,
    };
    if reduced == 0 || !adjacent {
        return Err(bad(
            "only a reduction over adjacent axes is supported (a layer's units, or one \
             middle axis)",
        ));
    }
    let depth: u64 = (0..rank)
        .filter(|&a| is_reduced(a))
        .map(|a| u64::from(dims[a]))
        .product();
    let inner: u64 = last.map_or(1, |l| {
        (l + 1..rank)
            .filter(|&a| !is_reduced(a))
            .map(|a| u64::from(dims[a]))
            .product()
    });
    let elements = u64::from(p.tensors[x].elements);
    if depth == 0 || elements / depth != u64::from(p.tensors[out].elements) {
        return Err(bad("the output's element count is not one per reduced row"));
    }
    let rows = ReduceRows {
        depth: depth as u32,
        inner: inner as u32,
    };
    let reduce = match op.code {
        op::SUM => Some(ReduceOp::Sum),
        op::REDUCE_MAX => Some(ReduceOp::Max),
        op::REDUCE_MIN => Some(ReduceOp::Min),
        _ => None,
    };
    if let Some(reduce) = reduce {
        let (input, output) = (x as u16, out as u16);
        if !int8 {
            return Ok(Kernel::ReduceF32 {
                input,
                output,
                rows,
                op: reduce,
            });
        }
        // TFLite reduces stored values unless an int8 SUM's output has another quantization.
        let (q_in, q_out) = (per_tensor_scale(p, x)?, per_tensor_scale(p, out)?);
        if q_in == q_out {
            return Ok(Kernel::ReduceI8 {
                input,
                output,
                rows,
                op: reduce,
            });
        }
        if reduce != ReduceOp::Sum {
            return Err(bad(
                "an int8 REDUCE_MAX or REDUCE_MIN needs its output of the input's scale and zero \
                 point (TFLite compares stored values)",
            ));
        }
        let ((s_in, zp_in), (s_out, zp_out)) = (q_in, q_out);
        return Ok(Kernel::SumI8 {
            input,
            output,
            rows,
            params: SumI8::new(s_in, zp_in, s_out, zp_out, rows.depth),
        });
    }
    if int8 {
        // The requantization comes after, from `select_kernels` ([`mean_i8_params`]).
        let params = MeanI8::new(0, 0, 1, (0, 0));
        return Ok(Kernel::MeanI8 {
            input: x as u16,
            output: out as u16,
            rows,
            params,
        });
    }
    Ok(Kernel::MeanF32 {
        input: x as u16,
        output: out as u16,
        rows,
    })
}

/// The kernel of a ZEROS_LIKE (one float32 or int32 input, the output of its type and element
/// count) or a CAST
/// (one input of the output's element count, the types [`cast_supported`] takes).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_zeros_like_cast(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let (x, out) = unary_operands(p, i, op)?;
    let (from, to) = (p.tensors[x].ty, p.tensors[out].ty);
    if op.code == op::ZEROS_LIKE {
        // TFLite's ZEROS_LIKE takes int32, int64 and float32 only.
        if from != to || !matches!(to, ElementType::F32 | ElementType::I32) {
            return Err(unsupported_types(p, i, op));
        }
        return Ok(Kernel::ZerosLike { output: out as u16 });
    }
    if !cast_supported(from, to) {
        return Err(ModelError::BadOperator {
            op: i,
            code: op.code,
            reason: "CAST runs from bool and integers to bool, integers and float32, and from \
                     float32 to bool and float32 (float to integer is undefined out of range \
                     in TFLite's C++)",
        });
    }
    Ok(Kernel::Cast {
        input: x as u16,
        output: out as u16,
        from,
        to,
    })
}

/// Without the `elementwise` feature, ADD, SUB and MUL are refused by name.
#[cfg(not(feature = "elementwise"))]
#[inline(never)]
fn select_binary(_: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    Err(ModelError::BadOperator {
        op: i,
        code: op.code,
        reason: "element-wise ADD, SUB and MUL are not built in (tflite-rs feature `elementwise`)",
    })
}

/// The kernel of an ADD, SUB or MUL: two inputs (at most one of them constant) whose shapes
/// broadcast to the output's, float32, int8 or (feature `int16`) int16 throughout, a fused
/// clamp activation.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn select_binary(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let (a, b, out) = binary_operands(p, i, op)?;
    let (which, activation, pot_scale_int16) = binary_options(p, i, op)?;
    // Only an int16 ADD or SUB reads it.
    #[cfg(not(feature = "int16"))]
    let _ = pot_scale_int16;
    let (a16, b16, out16) = (a as u16, b as u16, out as u16);
    let types = (p.tensors[a].ty, p.tensors[b].ty, p.tensors[out].ty);
    if which == BinaryOp::Div && matches!(types.2, ElementType::I16) {
        return Err(ModelError::BadOperator {
            op: i,
            code,
            reason: "an int16 DIV is not supported (TFLite has none); float32 and int8 DIV are",
        });
    }
    match types {
        (ElementType::F32, ElementType::F32, ElementType::F32) => Ok(Kernel::BinaryF32 {
            a: a16,
            b: b16,
            output: out16,
            op: which,
            activation,
        }),
        // The multipliers come after, from `select_kernels` ([`quant_binary_params`]), so
        // that their frames are not under this one.
        (ElementType::I8, ElementType::I8, ElementType::I8) => Ok(Kernel::BinaryI8 {
            a: a16,
            b: b16,
            output: out16,
            params: QuantBinaryParams::unset(which),
            activation,
        }),
        #[cfg(feature = "int16")]
        (ElementType::I16, ElementType::I16, ElementType::I16) => Ok(Kernel::BinaryI16 {
            a: a16,
            b: b16,
            output: out16,
            params: QuantBinaryParams::unset(which),
            activation,
            pot: pot_scale_int16 && which != BinaryOp::Mul,
        }),
        #[cfg(not(feature = "int16"))]
        (ElementType::I16, _, _) | (_, ElementType::I16, _) | (_, _, ElementType::I16) => {
            Err(ModelError::BadOperator {
                op: i,
                code,
                reason: INT16_NOT_BUILT,
            })
        }
        (ta, tb, to) => Err(ModelError::UnsupportedTypes {
            op: i,
            code,
            inputs: [Some(ta), Some(tb), None],
            output: Some(to),
        }),
    }
}

/// Which element-wise operator, its fused activation and (ADD, SUB; `true` for MUL) its
/// `pot_scale_int16` from its options table (out of line: the loader's deepest frames,
/// under the int8 multipliers, do not hold these).
#[cfg(feature = "elementwise")]
#[inline(never)]
fn binary_options(
    p: &Parsed<'_>,
    i: usize,
    op: &OpPlan,
) -> Result<(BinaryOp, FloatActivation, bool), ModelError> {
    // `BuiltinOptions` tags of ADD, MUL and SUB; `fused_activation_function` is field 0 of
    // each, `pot_scale_int16` (a bool, default true) field 1 of ADD's and SUB's.
    const ADD_OPTIONS_TAG: u8 = 11;
    const MUL_OPTIONS_TAG: u8 = 21;
    const SUB_OPTIONS_TAG: u8 = 28;
    const DIV_OPTIONS_TAG: u8 = 29;
    const BINARY_FUSED_ACTIVATION: usize = 0;
    const BINARY_POT_SCALE_INT16: usize = 1;
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (tag, which, options_reason, field, pot_field) = match code {
        op::ADD => (
            ADD_OPTIONS_TAG,
            BinaryOp::Add,
            "builtin_options is not AddOptions",
            "AddOptions.fused_activation_function",
            "AddOptions.pot_scale_int16",
        ),
        op::SUB => (
            SUB_OPTIONS_TAG,
            BinaryOp::Sub,
            "builtin_options is not SubOptions",
            "SubOptions.fused_activation_function",
            "SubOptions.pot_scale_int16",
        ),
        op::DIV => (
            DIV_OPTIONS_TAG,
            BinaryOp::Div,
            "builtin_options is not DivOptions",
            "DivOptions.fused_activation_function",
            "",
        ),
        _ => (
            MUL_OPTIONS_TAG,
            BinaryOp::Mul,
            "builtin_options is not MulOptions",
            "MulOptions.fused_activation_function",
            "",
        ),
    };
    let options = match op.options_at {
        0 => None,
        at => Some(Table::at(p.bytes, at).map_err(fb("Operator.builtin_options"))?),
    };
    // Without an options table TFLite's parameters stay zero-initialised: pot_scale_int16 is
    // then false, not the schema's default (measured against LiteRT).
    let (fused, pot) = match (op.options_type, options) {
        (0, _) => (0, false),
        (t, None) if t == tag => (0, false),
        (t, Some(o)) if t == tag => {
            let fused = o.i8(BINARY_FUSED_ACTIVATION, 0).map_err(fb(field))?;
            let pot = match which {
                BinaryOp::Mul | BinaryOp::Div => true,
                _ => o.u8(BINARY_POT_SCALE_INT16, 1).map_err(fb(pot_field))? != 0,
            };
            (fused, pot)
        }
        _ => return Err(bad(options_reason)),
    };
    let Some(activation) = fused_activation(fused) else {
        return Err(bad(FUSED_ACTIVATION_REASON));
    };
    Ok((which, activation, pot))
}

/// TFLite's `Prepare` of int8 and int16 ADD and SUB (both inputs rescaled to twice the
/// larger input scale, after a left shift of 20 for int8, 15 for int16) and MUL (one
/// multiplier `s_a·s_b / s_out`), the ratios as TFLite forms them, into a
/// [`Kernel::BinaryI8`] or `BinaryI16` that [`select_binary`] chose (any other kernel is left
/// as it is). Called by `select_kernels` after the selection, so that these frames and the
/// selection's are never on the stack together.
#[cfg(feature = "elementwise")]
#[inline(never)]
fn quant_binary_params(p: &Parsed<'_>, i: usize, kernel: &mut Kernel) -> Result<(), ModelError> {
    let (a, b, out, params, activation) = match *kernel {
        Kernel::BinaryI8 {
            a,
            b,
            output,
            ref mut params,
            activation,
        } => (a, b, output, params, activation),
        #[cfg(feature = "int16")]
        Kernel::BinaryI16 {
            a,
            b,
            output,
            ref mut params,
            activation,
            ref mut pot,
        } => {
            let (a, b, out) = (usize::from(a), usize::from(b), usize::from(output));
            let code = p_code(params.op);
            let (s_a, s_b, s_out) = (
                per_tensor_int16(p, a)?,
                per_tensor_int16(p, b)?,
                per_tensor_int16(p, out)?,
            );
            let (min, max) = int16_activation_range(activation, s_out);
            *params = QuantBinaryParams {
                min: min as i16,
                max: max as i16,
                ..QuantBinaryParams::unset(params.op)
            };
            let logs = [s_a, s_b, s_out].map(checked_log2);
            if let (true, [Some(la), Some(lb), Some(lo)]) = (*pot, logs) {
                return int16_pot_shifts(p, i, code, params, (a, b, out), (la - lo, lb - lo));
            }
            *pot = false;
            return binary_multipliers(i, code, params, (s_a, s_b, s_out), INT16_ADD_LEFT_SHIFT);
        }
        _ => return Ok(()),
    };
    let (a, b, out) = (usize::from(a), usize::from(b), usize::from(out));
    let code = p_code(params.op);
    let (s_a, zp_a) = per_tensor_int8(p, i, code, a)?;
    let (s_b, zp_b) = per_tensor_int8(p, i, code, b)?;
    let (s_out, zp_out) = per_tensor_int8(p, i, code, out)?;
    let (min, max) = int8_activation_range(activation, s_out, zp_out);
    // Zero points are int8 (checked), so ±zp fits i16; the clamp bounds lie in int8.
    params.a_offset = -zp_a as i16;
    params.b_offset = -zp_b as i16;
    params.output_offset = zp_out as i16;
    params.min = min.clamp(-128, 127) as i16;
    params.max = max.clamp(-128, 127) as i16;
    binary_multipliers(i, code, params, (s_a, s_b, s_out), INT8_ADD_LEFT_SHIFT)
}

/// The multipliers and shifts of an int8 or int16 ADD, SUB or MUL from the three scales;
/// `left_shift` is the type's (ADD and SUB).
#[cfg(feature = "elementwise")]
fn binary_multipliers(
    i: usize,
    code: i32,
    params: &mut QuantBinaryParams,
    (s_a, s_b, s_out): (f32, f32, f32),
    left_shift: i32,
) -> Result<(), ModelError> {
    // quantize_multiplier's shifts lie in −31..=30 (TFLite saturates larger multipliers).
    let q = |real: f64| {
        let (m, s) = quantize_multiplier(real);
        (m, s.clamp(-31, 30) as i8)
    };
    if params.op == BinaryOp::Mul {
        // `input1->params.scale * input2->params.scale / output->params.scale`: float
        // arithmetic, widened to double only for QuantizeMultiplier.
        (params.output_multiplier, params.output_shift) = q(widen_f32(s_a * s_b / s_out));
        return Ok(());
    }
    if params.op == BinaryOp::Div {
        // `input1->params.scale / (input2->params.scale * output->params.scale)`, in float.
        let real = s_a / (s_b * s_out);
        if !(real.is_finite() && real > 0.0) {
            return Err(ModelError::BadOperator {
                op: i,
                code,
                reason: "the DIV multiplier s_a / (s_b · s_out) is not a positive finite float",
            });
        }
        (params.output_multiplier, params.output_shift) = q(widen_f32(real));
        return Ok(());
    }
    if params.op == BinaryOp::SquaredDifference {
        return squared_difference_multipliers(i, params, (s_a, s_b, s_out));
    }
    // `2 * max(s_a, s_b)` and `(1 << left_shift) * s_out` are float products in TFLite.
    let twice_max = 2.0 * s_a.max(s_b);
    let out_scaled = (1u32 << left_shift) as f32 * s_out;
    if !twice_max.is_finite() || !out_scaled.is_finite() {
        return Err(ModelError::BadOperator {
            op: i,
            code,
            reason: "a scale is too large for the rescaling (2·scale or 2^L·scale overflows float)",
        });
    }
    (params.a_multiplier, params.a_shift) = q(product_ratio(s_a, 1.0, twice_max));
    (params.b_multiplier, params.b_shift) = q(product_ratio(s_b, 1.0, twice_max));
    (params.output_multiplier, params.output_shift) = q(product_ratio(twice_max, 1.0, out_scaled));
    Ok(())
}

/// The multipliers of an int8 SQUARED_DIFFERENCE, as TFLite's `Prepare` forms them: each input's
/// `s_x / (2·max(s_a, s_b))` and the output's `(2·max)² / (2^14 · s_out)` (the doubled maximum
/// and `2^14 · s_out` float products, the ratios in double), each through
/// `QuantizeMultiplierSmallerThanOneExp`, which aborts on a multiplier of 1 or more: refused
/// here instead.
#[cfg(feature = "elementwise")]
fn squared_difference_multipliers(
    i: usize,
    params: &mut QuantBinaryParams,
    (s_a, s_b, s_out): (f32, f32, f32),
) -> Result<(), ModelError> {
    use super::kernels::SQUARED_DIFFERENCE_LEFT_SHIFT;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op::SQUARED_DIFFERENCE,
        reason,
    };
    let twice_max = 2.0 * s_a.max(s_b);
    let out_scaled = (1u32 << (2 * SQUARED_DIFFERENCE_LEFT_SHIFT)) as f32 * s_out;
    if !twice_max.is_finite() || !out_scaled.is_finite() {
        return Err(bad(
            "a scale is too large for the rescaling (2·scale or 2^14·scale overflows float)",
        ));
    }
    let below_one = |real: f64| {
        let (m, s) = quantize_multiplier(real);
        (real > 0.0 && real < 1.0 && s <= 0).then_some((m, s.max(-31) as i8))
    };
    let too_large = "the output multiplier (2·max(s_a, s_b))² / (2^14 · s_out) is not below 1 \
                     (TFLite's QuantizeMultiplierSmallerThanOneExp aborts on it)";
    // s_x / (2·max) lies in (0, 1/2] for valid scales.
    let input = "an input multiplier s_x / (2·max(s_a, s_b)) is not in (0, 1)";
    (params.a_multiplier, params.a_shift) =
        below_one(product_ratio(s_a, 1.0, twice_max)).ok_or(bad(input))?;
    (params.b_multiplier, params.b_shift) =
        below_one(product_ratio(s_b, 1.0, twice_max)).ok_or(bad(input))?;
    (params.output_multiplier, params.output_shift) =
        below_one(product_ratio(twice_max, twice_max, out_scaled)).ok_or(bad(too_large))?;
    Ok(())
}

/// TFLite's `CheckedLog2`: `round(log2(scale))` where `log2(scale)`, computed in float as
/// `logf(x) · (1 / logf(2))`, lies within 10^-3 of that integer, else `None` (the test that
/// sends an int16 ADD or SUB with `pot_scale_int16` down its power-of-two path).
#[cfg(all(feature = "elementwise", feature = "int16"))]
fn checked_log2(scale: f32) -> Option<i32> {
    let x_log2 = libm::logf(scale) * (1.0 / libm::logf(2.0));
    let rounded = libm::roundf(x_log2);
    (libm::fabsf(x_log2 - rounded) < 1e-3).then_some(rounded as i32)
}

/// The power-of-two int16 ADD or SUB: the inputs' shifts `log2(s_x) − log2(s_out)` as
/// TFLite's `Prepare` requires them (both ≤ 0, one of them 0), at most 15 (beyond it gemmlowp's
/// int16 rounding division is not a division), and for ADD operands of the output's shape
/// (TFLite's power-of-two ADD does not broadcast).
#[cfg(all(feature = "elementwise", feature = "int16"))]
fn int16_pot_shifts(
    p: &Parsed<'_>,
    i: usize,
    code: i32,
    params: &mut QuantBinaryParams,
    (a, b, out): (usize, usize, usize),
    (shift_a, shift_b): (i32, i32),
) -> Result<(), ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    if shift_a > 0 || shift_b > 0 || (shift_a != 0 && shift_b != 0) {
        return Err(bad(
            "power-of-two int16 path (pot_scale_int16 with power-of-two scales): TFLite needs \
             one input at the output's scale and the other at a smaller one",
        ));
    }
    if shift_a < -15 || shift_b < -15 {
        return Err(bad(
            "power-of-two int16 path: an input scale is more than 2^15 below the output's",
        ));
    }
    let shape = |t: usize| &p.tensors[t].dims[..p.tensors[t].rank as usize];
    if params.op == BinaryOp::Add && (shape(a) != shape(out) || shape(b) != shape(out)) {
        return Err(bad(
            "power-of-two int16 ADD (pot_scale_int16 with power-of-two scales) with operands \
             of different shapes: TFLite's does not broadcast",
        ));
    }
    params.a_shift = shift_a as i8;
    params.b_shift = shift_b as i8;
    Ok(())
}

/// The builtin code of an element-wise operator.
#[cfg(feature = "elementwise")]
fn p_code(which: BinaryOp) -> i32 {
    match which {
        BinaryOp::Add => op::ADD,
        BinaryOp::Sub => op::SUB,
        BinaryOp::Mul => op::MUL,
        BinaryOp::Div => op::DIV,
        BinaryOp::SquaredDifference => op::SQUARED_DIFFERENCE,
    }
}

/// Per-tensor scale and zero point of an int8 activation tensor, validated.
fn per_tensor_int8(
    p: &Parsed<'_>,
    op: usize,
    code: i32,
    t: usize,
) -> Result<(f32, i32), ModelError> {
    let _ = (op, code);
    let (scale, zero_point) = per_tensor_scale(p, t)?;
    if !(-128..=127).contains(&zero_point) {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: "zero point is outside the int8 range",
        });
    }
    Ok((scale, zero_point))
}

/// An 8-bit activation's one scale (valid) and zero point, the range not yet checked.
#[inline(always)]
fn per_tensor_scale(p: &Parsed<'_>, t: usize) -> Result<(f32, i32), ModelError> {
    let q = &p.tensors[t].quant;
    if q.channels != 1 {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: if q.channels == 0 {
                "is missing: an activation needs its scale"
            } else {
                "is per-channel where one scale is needed"
            },
        });
    }
    check_scale(t, q.scale)?;
    Ok((q.scale, q.zero_point))
}

/// An 8-bit activation's one scale and zero point: int8 as [`per_tensor_int8`], uint8 the
/// same with its zero point in 0..=255.
#[cfg(feature = "elementwise")]
fn per_tensor_8bit(
    p: &Parsed<'_>,
    op: usize,
    code: i32,
    t: usize,
    signed: bool,
) -> Result<(f32, i32), ModelError> {
    if signed {
        return per_tensor_int8(p, op, code, t);
    }
    let (scale, zero_point) = per_tensor_scale(p, t)?;
    if !(0..=255).contains(&zero_point) {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: "zero point is outside the uint8 range",
        });
    }
    Ok((scale, zero_point))
}

/// Why an int16 model is refused by a build without the `int16` feature.
#[cfg(not(feature = "int16"))]
const INT16_NOT_BUILT: &str =
    "int16 activations (16x8 quantization) are not built in (tflite-rs feature `int16`)";

/// An int16 activation's one scale, checked; TFLite requires its zero point to be 0.
#[cfg(feature = "int16")]
fn per_tensor_int16(p: &Parsed<'_>, t: usize) -> Result<f32, ModelError> {
    let q = &p.tensors[t].quant;
    if q.channels != 1 {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: if q.channels == 0 {
                "is missing: an int16 activation needs a scale"
            } else {
                "is per-channel where one scale is needed"
            },
        });
    }
    check_scale(t, q.scale)?;
    if q.zero_point != 0 {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: "zero point is not 0, which TFLite requires of int16 activations",
        });
    }
    Ok(q.scale)
}

/// The int16 activation clamp of a fused activation: TFLite's
/// `CalculateActivationRangeQuantized` with the int16 limits and zero point 0.
#[cfg(feature = "int16")]
fn int16_activation_range(a: FloatActivation, scale: f32) -> (i32, i32) {
    let q = |f: f32| round_half_away_f32(f / scale) as i32;
    match a {
        FloatActivation::None => (-32768, 32767),
        FloatActivation::Relu => ((-32768).max(q(0.0)), 32767),
        FloatActivation::Relu6 => ((-32768).max(q(0.0)), 32767.min(q(6.0))),
        FloatActivation::ReluN1To1 => ((-32768).max(q(-1.0)), 32767.min(q(1.0))),
    }
}

/// The int16 × int8 FULLY_CONNECTED of [`select_fc`]: int16 input and output with zero point
/// 0, constant symmetric int8 weights, a constant int64 bias or none. Per-channel multipliers
/// are computed at `Interpreter::new`; a per-tensor one here. Every ratio `s_x · s_w / s_y` must
/// be below 2^30: TFLite's `QuantizeMultiplier` gives a larger one a shift above 30, where its
/// 64-bit requantization is undefined (LiteRT's x86 build then differs from the clamped
/// multiplier of its single-rounding arithmetic: measured on a TF file whose dead ReLU output
/// was calibrated to [0, FLT_MIN], ratio 2.6·10^34). Ratios below 2^-32 flush to 0 as
/// TFLite's do.
#[cfg(feature = "int16")]
#[inline(never)]
fn select_fc_i16(
    p: &Parsed<'_>,
    i: usize,
    code: i32,
    fc: Fc,
    activation: FloatActivation,
) -> Result<Kernel, ModelError> {
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let (x, w, out) = (fc.input as usize, fc.weights as usize, fc.output as usize);
    if !p.is_constant(w) {
        return Err(bad("int8 weights must be constant"));
    }
    if let Some(b) = fc.bias {
        if !p.is_constant(b as usize) {
            return Err(bad("int64 bias must be constant"));
        }
    }
    let s_x = per_tensor_int16(p, x)?;
    let s_y = per_tensor_int16(p, out)?;
    let per_channel = weight_scales(p, w, fc.out_dim)?;
    // 2^30 exactly; `!(r < 2^30)` also refuses a NaN ratio.
    let ratio = |s_w: f32| {
        let r = product_ratio(s_x, s_w, s_y);
        if r < 1_073_741_824.0 {
            Ok(r)
        } else {
            Err(bad(INT16_SCALE_REASON))
        }
    };
    let requant = if per_channel {
        let q = &p.tensors[w].quant;
        for c in 0..fc.out_dim as usize {
            let at = q.scales_at as usize + 4 * c;
            let s_w = p
                .bytes
                .get(at..at + 4)
                .map_or(f32::NAN, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            ratio(s_w)?;
        }
        Requant::PerChannel {
            multipliers_at: 0,
            shifts_at: 0,
        }
    } else {
        let (multiplier, shift) = quantize_multiplier(ratio(p.tensors[w].quant.scale)?);
        Requant::PerTensor { multiplier, shift }
    };
    let (act_min, act_max) = int16_activation_range(activation, s_y);
    Ok(Kernel::FcI16 {
        fc,
        act_min,
        act_max,
        requant,
    })
}

/// Why an int16 layer's scales are refused.
#[cfg(feature = "int16")]
const INT16_SCALE_REASON: &str = "input scale × weight scale / output scale is 2^30 or more, \
     beyond TFLite's int16 requantization (is the output's calibrated range empty?)";

/// A per-channel int8 tensor for DEQUANTIZE: its scales and zero points checked
/// ([`channel_problem`]), the number of elements one step along its quantized dimension
/// spans (the scale count already equals that dimension's size, checked when the tensor
/// was read).
#[inline(always)]
fn channel_stride(p: &Parsed<'_>, t: usize) -> Result<u32, ModelError> {
    let meta = &p.tensors[t];
    let zp = "zero point is outside the int8 range";
    if let Some(reason) = channel_problem(p.bytes, &meta.quant, -128, 127, zp) {
        return Err(ModelError::BadQuantization { tensor: t, reason });
    }
    // Saturating: with a zero dimension before them (no elements) the others are unbounded.
    let inner = meta.dims.iter().take(meta.rank.into());
    let inner = inner.skip(meta.quant.dimension as usize + 1);
    Ok(inner.fold(1u32, |n, &d| n.saturating_mul(d)))
}

/// What is wrong with a tensor's quantization, scale by scale, if anything: custom details,
/// a scale that is not finite and positive (with `zero_ok`, +0.0 is allowed too), a zero point
/// the file lists outside `zp_min..=zp_max` (`zp_reason`). Out of line for DEQUANTIZE; inlined into
/// [`weight_scales`], which stays a leaf on the load path's deepest chain of frames.
#[inline(never)]
fn channel_problem(
    bytes: &[u8],
    q: &QuantMeta,
    zp_min: i64,
    zp_max: i64,
    zp_reason: &'static str,
) -> Option<&'static str> {
    channel_problem_inline(bytes, q, zp_min, zp_max, zp_reason, false)
}

#[inline(always)]
fn channel_problem_inline(
    bytes: &[u8],
    q: &QuantMeta,
    zp_min: i64,
    zp_max: i64,
    zp_reason: &'static str,
    zero_ok: bool,
) -> Option<&'static str> {
    if q.has_details {
        return Some("uses custom quantization details");
    }
    for c in 0..q.channels as usize {
        let at = q.scales_at as usize + 4 * c;
        let s = bytes
            .get(at..at + 4)
            .map_or(f32::NAN, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        // `zero_ok`: +0.0 is a weight channel the official converter wrote for all-zero
        // weights (16x8); TFLite's multiplier for it is 0, so the channel gives the output
        // zero point (full integer) or its bias (hybrid).
        if !(s.is_finite() && s > 0.0 || zero_ok && s.to_bits() == 0) {
            return Some(if zero_ok {
                "scale is not zero or a positive finite number"
            } else {
                "scale is not a positive finite number"
            });
        }
        if (c as u32) < q.zero_points {
            let at = q.zero_points_at as usize + 8 * c;
            let zp = bytes.get(at..at + 8).map_or(i64::MIN, |b| {
                i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
            });
            if !(zp_min..=zp_max).contains(&zp) {
                return Some(zp_reason);
            }
        }
    }
    None
}

fn check_scale(t: usize, s: f32) -> Result<(), ModelError> {
    if !(s.is_finite() && s > 0.0) {
        return Err(ModelError::BadQuantization {
            tensor: t,
            reason: "scale is not a positive finite number",
        });
    }
    Ok(())
}

/// A `fused_activation_function` the kernels take (`ActivationFunctionType` NONE, RELU,
/// RELU_N1_TO_1, RELU6), or `None` for the others.
#[inline(always)]
fn fused_activation(code: i8) -> Option<FloatActivation> {
    match code {
        0 => Some(FloatActivation::None),
        1 => Some(FloatActivation::Relu),
        2 => Some(FloatActivation::ReluN1To1),
        3 => Some(FloatActivation::Relu6),
        _ => None,
    }
}

const FUSED_ACTIVATION_REASON: &str = "fused activation is not NONE, RELU, RELU_N1_TO_1 or RELU6";

/// A LEAKY_RELU's `alpha` (`LeakyReluOptions` field 0, 0 where absent), which must be finite.
#[cfg(feature = "elementwise")]
fn leaky_relu_alpha(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<f32, ModelError> {
    const LEAKY_RELU_OPTIONS_TAG: u8 = 75;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code: op.code,
        reason,
    };
    let bits = match (op.options_type, op.options_at) {
        (0, _) | (LEAKY_RELU_OPTIONS_TAG, 0) => 0,
        (LEAKY_RELU_OPTIONS_TAG, at) => Table::at(p.bytes, at)
            .map_err(fb("Operator.builtin_options"))?
            .u32(0, 0)
            .map_err(fb("LeakyReluOptions.alpha"))?,
        _ => return Err(bad("builtin_options is not LeakyReluOptions")),
    };
    let alpha = f32::from_bits(bits);
    if !alpha.is_finite() {
        return Err(bad("LeakyReluOptions.alpha is not a finite number"));
    }
    Ok(alpha)
}

/// A GELU's `approximate` (`GeluOptions` field 0, false where absent).
#[cfg(feature = "elementwise")]
fn gelu_approximate(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<bool, ModelError> {
    const GELU_OPTIONS_TAG: u8 = 116;
    match (op.options_type, op.options_at) {
        (0, _) | (GELU_OPTIONS_TAG, 0) => Ok(false),
        (GELU_OPTIONS_TAG, at) => Ok(Table::at(p.bytes, at)
            .map_err(fb("Operator.builtin_options"))?
            .bool(0)
            .map_err(fb("GeluOptions.approximate"))?),
        _ => Err(ModelError::BadOperator {
            op: i,
            code: op.code,
            reason: "builtin_options is not GeluOptions",
        }),
    }
}

#[cfg(feature = "elementwise")]
const LEAKY_RATIO_REASON: &str =
    "the scale ratio s_in / s_out (or s_in · alpha / s_out) overflows float";

/// TFLite's `Prepare` of a quantized LEAKY_RELU: `s_in · alpha / s_out` and `s_in / s_out`
/// computed in float, widened, quantized; `None` where a ratio overflows float.
#[cfg(feature = "elementwise")]
fn leaky_relu_params(
    s_in: f32,
    s_out: f32,
    alpha: f32,
    (input_zero_point, output_zero_point): (i32, i32),
) -> Option<LeakyReluParams> {
    let (identity, scaled) = (s_in / s_out, s_in * alpha / s_out);
    if !identity.is_finite() || !scaled.is_finite() {
        return None;
    }
    Some(LeakyReluParams {
        input_zero_point,
        output_zero_point,
        identity: quantize_multiplier(widen_f32(identity)),
        alpha: quantize_multiplier(widen_f32(scaled)),
    })
}

/// The requantization of an int8 or int16 RELU/RELU6/RELU_N1_TO_1: TFLite divides the two
/// float scales in float, then widens. Where that overflows f32 (valid scales, absurd ratio)
/// it divides in f64 instead, so the multiplier saturates rather than collapsing to zero.
fn clamp_multiplier(s_in: f32, s_out: f32) -> (i32, i32) {
    let ratio = s_in / s_out;
    let ratio = if ratio.is_finite() {
        widen_f32(ratio)
    } else {
        product_ratio(s_in, 1.0, s_out)
    };
    quantize_multiplier(ratio)
}

/// Clamp bounds of a fused activation on an int8 output: `zp + round(f / scale)`.
fn int8_activation_range(a: FloatActivation, scale: f32, zp: i32) -> (i32, i32) {
    let q = |f: f32| zp.saturating_add(round_half_away_f32(f / scale) as i32);
    match a {
        FloatActivation::None => (-128, 127),
        FloatActivation::Relu => ((-128).max(q(0.0)), 127),
        FloatActivation::Relu6 => ((-128).max(q(0.0)), 127.min(q(6.0))),
        FloatActivation::ReluN1To1 => ((-128).max(q(-1.0)), 127.min(q(1.0))),
    }
}

#[inline(never)]
fn select_fc(p: &Parsed<'_>, i: usize, op: &OpPlan) -> Result<Kernel, ModelError> {
    let code = op.code;
    let bad = |reason: &'static str| ModelError::BadOperator {
        op: i,
        code,
        reason,
    };
    let ins = op.inputs();
    if ins.len() < 2 || ins.len() > 3 {
        return Err(bad("needs 2 or 3 inputs (input, weights, optional bias)"));
    }
    if ins[0] < 0 || ins[1] < 0 {
        return Err(bad("input or weights tensor is missing"));
    }
    let (x, w, out) = (ins[0] as usize, ins[1] as usize, op.output as usize);
    let bias = ins.get(2).copied().filter(|&b| b >= 0).map(|b| b as usize);
    if p.is_constant(x) {
        return Err(bad(
            "input 0 is a constant tensor; constant folding is not supported",
        ));
    }
    if x == w || Some(x) == bias || Some(w) == bias {
        return Err(bad("input, weights and bias must be distinct tensors"));
    }
    let (mut fused, mut weights_format, mut asymmetric) = (0i8, 0i8, false);
    // The loader found the options table at `options_at`; read it again from there.
    let options = match op.options_at {
        0 => None,
        at => Some(Table::at(p.bytes, at).map_err(fb("Operator.builtin_options"))?),
    };
    match (op.options_type, options) {
        (0, _) => {}
        (FC_OPTIONS_TAG, Some(o)) => {
            fused = o
                .i8(FC_FUSED_ACTIVATION, 0)
                .map_err(fb("FullyConnectedOptions.fused_activation_function"))?;
            weights_format = o
                .i8(FC_WEIGHTS_FORMAT, 0)
                .map_err(fb("FullyConnectedOptions.weights_format"))?;
            asymmetric = o
                .bool(FC_ASYMMETRIC_INPUTS)
                .map_err(fb("FullyConnectedOptions.asymmetric_quantize_inputs"))?;
        }
        (FC_OPTIONS_TAG, None) => {}
        _ => return Err(bad("builtin_options is not FullyConnectedOptions")),
    }
    if weights_format != 0 {
        return Err(bad("weights_format SHUFFLED4x16INT8 is not supported"));
    }
    let Some(activation) = fused_activation(fused) else {
        return Err(bad(FUSED_ACTIVATION_REASON));
    };
    let wt = &p.tensors[w];
    if wt.rank != 2 {
        return Err(bad("weights are not a 2-D [units, inputs] tensor"));
    }
    let (out_dim, in_dim) = (wt.dims[0], wt.dims[1]);
    let xe = p.tensors[x].elements;
    if !xe.is_multiple_of(in_dim) {
        return Err(bad(
            "input size is not a multiple of the weights' input dimension",
        ));
    }
    let batches = xe / in_dim;
    if p.tensors[out].elements as u64 != batches as u64 * out_dim as u64 {
        return Err(bad("output size is not batches × units"));
    }
    if let Some(b) = bias {
        if p.tensors[b].elements != out_dim {
            return Err(bad("bias length differs from the number of units"));
        }
    }
    let fc = Fc {
        input: x as u16,
        weights: w as u16,
        bias: bias.map(|b| b as u16),
        output: out as u16,
        in_dim,
        out_dim,
    };
    let float_data = |t: usize| match p.tensors[t].location {
        Location::FoldedHalf { .. } => Some(ElementType::F32),
        _ => Some(p.tensors[t].ty),
    };
    let bias_ty = bias.and_then(float_data);
    let types = (p.tensors[x].ty, float_data(w), bias_ty, p.tensors[out].ty);
    let types_err = ModelError::UnsupportedTypes {
        op: i,
        code,
        inputs: [Some(types.0), Some(wt.ty), bias.map(|b| p.tensors[b].ty)],
        output: Some(types.3),
    };
    use ElementType::{F32, I16, I32, I64, I8};
    match types {
        #[cfg(feature = "int16")]
        (I16, Some(I8), None | Some(I64), I16) => select_fc_i16(p, i, code, fc, activation),
        #[cfg(not(feature = "int16"))]
        (I16, Some(I8), None | Some(I64), I16) => Err(bad(INT16_NOT_BUILT)),
        (F32, Some(F32), None | Some(F32), F32) => Ok(Kernel::FcF32 { fc, activation }),
        (F32, Some(I8), None | Some(F32), F32) => {
            if !p.is_constant(w) {
                return Err(bad("int8 weights must be constant"));
            }
            let per_channel = weight_scales(p, w, out_dim)?;
            Ok(Kernel::FcHybrid {
                fc,
                activation,
                mode: if asymmetric {
                    InputQuantization::Asymmetric
                } else {
                    InputQuantization::Symmetric
                },
                per_channel,
                // Placed by the planner.
                scratch: UNPLACED,
            })
        }
        (I8, Some(I8), None | Some(I32), I8) => {
            if !p.is_constant(w) {
                return Err(bad("int8 weights must be constant"));
            }
            if let Some(b) = bias {
                if !p.is_constant(b) {
                    return Err(bad("int32 bias must be constant"));
                }
            }
            let (s_x, zp_x) = per_tensor_int8(p, i, code, x)?;
            let (s_y, zp_y) = per_tensor_int8(p, i, code, out)?;
            let per_channel = weight_scales(p, w, out_dim)?;
            let s_w = wt.quant.scale;
            let requant = if per_channel {
                // Offsets are filled in once the arena is planned.
                Requant::PerChannel {
                    multipliers_at: 0,
                    shifts_at: 0,
                }
            } else {
                if let Some(b) = bias {
                    let bq = &p.tensors[b].quant;
                    // TFLite's |s_x·s_w − s_b| / s_y ≤ 0.02, in `double` as it computes it.
                    if bq.channels >= 1 && !bias_scale_within(s_x, s_w, bq.scale, s_y) {
                        return Err(bad("bias scale differs from input scale × weight scale"));
                    }
                }
                // TFLite: `double(s_x) · double(s_w) / double(s_y)`, here from the bits.
                let (multiplier, shift) = quantize_multiplier(product_ratio(s_x, s_w, s_y));
                Requant::PerTensor { multiplier, shift }
            };
            let (act_min, act_max) = int8_activation_range(activation, s_y, zp_y);
            Ok(Kernel::FcI8 {
                fc,
                params: Int8FcParams {
                    input_offset: -zp_x,
                    output_offset: zp_y,
                    act_min,
                    act_max,
                },
                requant,
            })
        }
        _ => Err(types_err),
    }
}

/// Validates an int8 weight tensor's scales; true when they are per channel.
fn weight_scales(p: &Parsed<'_>, w: usize, out_dim: u32) -> Result<bool, ModelError> {
    let q = &p.tensors[w].quant;
    if q.channels == 0 {
        return Err(ModelError::BadQuantization {
            tensor: w,
            reason: "is missing: int8 weights need a scale",
        });
    }
    let per_channel = q.channels > 1;
    if per_channel && (q.dimension != 0 || q.channels != out_dim) {
        return Err(ModelError::BadQuantization {
            tensor: w,
            reason: "per-channel scales must run along dimension 0 (one per unit)",
        });
    }
    let zp = "int8 weights must be symmetric (zero point 0)";
    // A channel of scale 0 (a pruned unit) only among per-channel scales: a per-tensor 0 would
    // be a whole layer of zero weights, which no converter writes.
    match channel_problem_inline(p.bytes, q, 0, 0, zp, per_channel) {
        Some(reason) => Err(ModelError::BadQuantization { tensor: w, reason }),
        None => Ok(per_channel),
    }
}
