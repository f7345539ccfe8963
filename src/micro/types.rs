//! Element types, tensor descriptions and the errors of loading a model.

use core::fmt;

/// Most tensors a model may have (a resource limit: the model view has fixed capacity).
pub const MAX_TENSORS: usize = 128;
/// Most operators a model may have.
pub const MAX_OPERATORS: usize = 64;
/// Most graph inputs, and separately most graph outputs.
pub const MAX_GRAPH_IO: usize = 8;
/// Highest tensor rank accepted.
pub const MAX_RANK: usize = 6;
/// Largest tensor accepted, in bytes.
pub const MAX_TENSOR_BYTES: usize = 1 << 24;

/// A tensor element type (the schema's `TensorType`, those the interpreter can size).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementType {
    /// 32-bit IEEE float (`FLOAT32` = 0).
    F32,
    /// 16-bit IEEE float (`FLOAT16` = 1).
    F16,
    /// 32-bit signed integer (`INT32` = 2).
    I32,
    /// 8-bit unsigned integer (`UINT8` = 3).
    U8,
    /// 64-bit signed integer (`INT64` = 4).
    I64,
    /// Boolean, one byte (`BOOL` = 6).
    Bool,
    /// 16-bit signed integer (`INT16` = 7).
    I16,
    /// 8-bit signed integer (`INT8` = 9).
    I8,
    /// 64-bit IEEE float (`FLOAT64` = 10).
    F64,
}

impl ElementType {
    /// The type for a schema `TensorType` code, if it has a fixed element size.
    pub fn from_code(code: i8) -> Option<ElementType> {
        Some(match code {
            0 => ElementType::F32,
            1 => ElementType::F16,
            2 => ElementType::I32,
            3 => ElementType::U8,
            4 => ElementType::I64,
            6 => ElementType::Bool,
            7 => ElementType::I16,
            9 => ElementType::I8,
            10 => ElementType::F64,
            _ => return None,
        })
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            ElementType::U8 | ElementType::I8 | ElementType::Bool => 1,
            ElementType::F16 | ElementType::I16 => 2,
            ElementType::F32 | ElementType::I32 => 4,
            ElementType::I64 | ElementType::F64 => 8,
        }
    }

    /// The schema's name (`FLOAT32`, `INT8`, ...).
    pub fn name(self) -> &'static str {
        match self {
            ElementType::F32 => "FLOAT32",
            ElementType::F16 => "FLOAT16",
            ElementType::I32 => "INT32",
            ElementType::U8 => "UINT8",
            ElementType::I64 => "INT64",
            ElementType::Bool => "BOOL",
            ElementType::I16 => "INT16",
            ElementType::I8 => "INT8",
            ElementType::F64 => "FLOAT64",
        }
    }
}

impl fmt::Display for ElementType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Every builtin operator of the TFLite schema (codes 0–209, TF 2.21), in code order, separated
/// by single spaces: messages name an operator the interpreter refuses (`LSTM = 16`) instead of
/// calling it unknown. Behind the `op-names` feature (the host's `std` turns it on, and so does
/// the firmware's build script): the 2.4 KB of text stay out of a board's image, whose messages
/// name the operators it runs.
#[cfg(feature = "op-names")]
const ALL_BUILTIN_NAMES: &str =
    "ADD AVERAGE_POOL_2D CONCATENATION CONV_2D DEPTHWISE_CONV_2D DEPTH_TO_SPACE \
    DEQUANTIZE EMBEDDING_LOOKUP FLOOR FULLY_CONNECTED HASHTABLE_LOOKUP L2_NORMALIZATION \
    L2_POOL_2D LOCAL_RESPONSE_NORMALIZATION LOGISTIC LSH_PROJECTION LSTM MAX_POOL_2D \
    MUL RELU RELU_N1_TO_1 RELU6 RESHAPE RESIZE_BILINEAR RNN SOFTMAX SPACE_TO_DEPTH SVDF \
    TANH CONCAT_EMBEDDINGS SKIP_GRAM CALL CUSTOM EMBEDDING_LOOKUP_SPARSE PAD \
    UNIDIRECTIONAL_SEQUENCE_RNN GATHER BATCH_TO_SPACE_ND SPACE_TO_BATCH_ND TRANSPOSE \
    MEAN SUB DIV SQUEEZE UNIDIRECTIONAL_SEQUENCE_LSTM STRIDED_SLICE \
    BIDIRECTIONAL_SEQUENCE_RNN EXP TOPK_V2 SPLIT LOG_SOFTMAX DELEGATE \
    BIDIRECTIONAL_SEQUENCE_LSTM CAST PRELU MAXIMUM ARG_MAX MINIMUM LESS NEG PADV2 \
    GREATER GREATER_EQUAL LESS_EQUAL SELECT SLICE SIN TRANSPOSE_CONV SPARSE_TO_DENSE \
    TILE EXPAND_DIMS EQUAL NOT_EQUAL LOG SUM SQRT RSQRT SHAPE POW ARG_MIN FAKE_QUANT \
    REDUCE_PROD REDUCE_MAX PACK LOGICAL_OR ONE_HOT LOGICAL_AND LOGICAL_NOT UNPACK \
    REDUCE_MIN FLOOR_DIV REDUCE_ANY SQUARE ZEROS_LIKE FILL FLOOR_MOD RANGE \
    RESIZE_NEAREST_NEIGHBOR LEAKY_RELU SQUARED_DIFFERENCE MIRROR_PAD ABS SPLIT_V UNIQUE \
    CEIL REVERSE_V2 ADD_N GATHER_ND COS WHERE RANK ELU REVERSE_SEQUENCE MATRIX_DIAG \
    QUANTIZE MATRIX_SET_DIAG ROUND HARD_SWISH IF WHILE NON_MAX_SUPPRESSION_V4 \
    NON_MAX_SUPPRESSION_V5 SCATTER_ND SELECT_V2 DENSIFY SEGMENT_SUM BATCH_MATMUL \
    PLACEHOLDER_FOR_GREATER_OP_CODES CUMSUM CALL_ONCE BROADCAST_TO RFFT2D CONV_3D IMAG \
    REAL COMPLEX_ABS HASHTABLE HASHTABLE_FIND HASHTABLE_IMPORT HASHTABLE_SIZE \
    REDUCE_ALL CONV_3D_TRANSPOSE VAR_HANDLE READ_VARIABLE ASSIGN_VARIABLE \
    BROADCAST_ARGS RANDOM_STANDARD_NORMAL BUCKETIZE RANDOM_UNIFORM MULTINOMIAL GELU \
    DYNAMIC_UPDATE_SLICE RELU_0_TO_1 UNSORTED_SEGMENT_PROD UNSORTED_SEGMENT_MAX \
    UNSORTED_SEGMENT_SUM ATAN2 UNSORTED_SEGMENT_MIN SIGN BITCAST BITWISE_XOR \
    RIGHT_SHIFT STABLEHLO_LOGISTIC STABLEHLO_ADD STABLEHLO_DIVIDE STABLEHLO_MULTIPLY \
    STABLEHLO_MAXIMUM STABLEHLO_RESHAPE STABLEHLO_CLAMP STABLEHLO_CONCATENATE \
    STABLEHLO_BROADCAST_IN_DIM STABLEHLO_CONVOLUTION STABLEHLO_SLICE \
    STABLEHLO_CUSTOM_CALL STABLEHLO_REDUCE STABLEHLO_ABS STABLEHLO_AND STABLEHLO_COSINE \
    STABLEHLO_EXPONENTIAL STABLEHLO_FLOOR STABLEHLO_LOG STABLEHLO_MINIMUM \
    STABLEHLO_NEGATE STABLEHLO_OR STABLEHLO_POWER STABLEHLO_REMAINDER STABLEHLO_RSQRT \
    STABLEHLO_SELECT STABLEHLO_SUBTRACT STABLEHLO_TANH STABLEHLO_SCATTER \
    STABLEHLO_COMPARE STABLEHLO_CONVERT STABLEHLO_DYNAMIC_SLICE \
    STABLEHLO_DYNAMIC_UPDATE_SLICE STABLEHLO_PAD STABLEHLO_IOTA STABLEHLO_DOT_GENERAL \
    STABLEHLO_REDUCE_WINDOW STABLEHLO_SORT STABLEHLO_WHILE STABLEHLO_GATHER \
    STABLEHLO_TRANSPOSE DILATE STABLEHLO_RNG_BIT_GENERATOR REDUCE_WINDOW \
    STABLEHLO_COMPOSITE STABLEHLO_SHIFT_LEFT STABLEHLO_CBRT STABLEHLO_CASE";

/// The schema name of a builtin operator code, for messages and `inspect`; `UNKNOWN` for a
/// code this build does not name (all of them with the `op-names` feature, else the operators
/// the interpreter runs and the common ones it refuses).
pub fn builtin_name(code: i32) -> &'static str {
    #[cfg(feature = "op-names")]
    if let Some(name) = usize::try_from(code)
        .ok()
        .and_then(|i| ALL_BUILTIN_NAMES.split(' ').nth(i))
    {
        return name;
    }
    match code {
        0 => "ADD",
        1 => "AVERAGE_POOL_2D",
        2 => "CONCATENATION",
        3 => "CONV_2D",
        4 => "DEPTHWISE_CONV_2D",
        6 => "DEQUANTIZE",
        9 => "FULLY_CONNECTED",
        14 => "LOGISTIC",
        18 => "MUL",
        19 => "RELU",
        20 => "RELU_N1_TO_1",
        21 => "RELU6",
        22 => "RESHAPE",
        25 => "SOFTMAX",
        28 => "TANH",
        32 => "CUSTOM",
        41 => "SUB",
        98 => "LEAKY_RELU",
        114 => "QUANTIZE",
        #[cfg(feature = "elementwise")]
        47 => "EXP",
        #[cfg(feature = "elementwise")]
        54 => "PRELU",
        #[cfg(feature = "elementwise")]
        73 => "LOG",
        #[cfg(feature = "elementwise")]
        111 => "ELU",
        #[cfg(feature = "elementwise")]
        42 => "DIV",
        #[cfg(feature = "elementwise")]
        50 => "LOG_SOFTMAX",
        #[cfg(feature = "elementwise")]
        55 => "MAXIMUM",
        #[cfg(feature = "elementwise")]
        57 => "MINIMUM",
        #[cfg(feature = "elementwise")]
        59 => "NEG",
        #[cfg(feature = "elementwise")]
        75 => "SQRT",
        #[cfg(feature = "elementwise")]
        92 => "SQUARE",
        #[cfg(feature = "elementwise")]
        101 => "ABS",
        #[cfg(feature = "elementwise")]
        117 => "HARD_SWISH",
        #[cfg(feature = "elementwise")]
        150 => "GELU",
        #[cfg(feature = "elementwise")]
        53 => "CAST",
        #[cfg(feature = "elementwise")]
        58 => "LESS",
        #[cfg(feature = "elementwise")]
        61 => "GREATER",
        #[cfg(feature = "elementwise")]
        62 => "GREATER_EQUAL",
        #[cfg(feature = "elementwise")]
        63 => "LESS_EQUAL",
        #[cfg(feature = "elementwise")]
        71 => "EQUAL",
        #[cfg(feature = "elementwise")]
        72 => "NOT_EQUAL",
        #[cfg(feature = "elementwise")]
        93 => "ZEROS_LIKE",
        #[cfg(feature = "elementwise")]
        123 => "SELECT_V2",
        #[cfg(feature = "elementwise")]
        40 => "MEAN",
        #[cfg(feature = "elementwise")]
        76 => "RSQRT",
        #[cfg(feature = "elementwise")]
        99 => "SQUARED_DIFFERENCE",
        _ => "UNKNOWN",
    }
}

/// Builtin codes the interpreter runs.
pub(crate) mod op {
    pub const ADD: i32 = 0;
    #[cfg(feature = "elementwise")]
    pub const CONCATENATION: i32 = 2;
    #[cfg(feature = "elementwise")]
    pub const PRELU: i32 = 54;
    #[cfg(feature = "elementwise")]
    pub const SOFTMAX: i32 = 25;
    #[cfg(feature = "elementwise")]
    pub const GELU: i32 = 150;
    #[cfg(feature = "elementwise")]
    pub const EXP: i32 = 47;
    #[cfg(feature = "elementwise")]
    pub const LOG: i32 = 73;
    #[cfg(feature = "elementwise")]
    pub const ELU: i32 = 111;
    #[cfg(feature = "elementwise")]
    pub const DIV: i32 = 42;
    #[cfg(feature = "elementwise")]
    pub const LOG_SOFTMAX: i32 = 50;
    #[cfg(feature = "elementwise")]
    pub const HARD_SWISH: i32 = 117;
    #[cfg(feature = "elementwise")]
    pub const MAXIMUM: i32 = 55;
    #[cfg(feature = "elementwise")]
    pub const MINIMUM: i32 = 57;
    #[cfg(feature = "elementwise")]
    pub const NEG: i32 = 59;
    #[cfg(feature = "elementwise")]
    pub const SQRT: i32 = 75;
    #[cfg(feature = "elementwise")]
    pub const SQUARE: i32 = 92;
    #[cfg(feature = "elementwise")]
    pub const ABS: i32 = 101;
    #[cfg(feature = "elementwise")]
    pub const CAST: i32 = 53;
    #[cfg(feature = "elementwise")]
    pub const LESS: i32 = 58;
    #[cfg(feature = "elementwise")]
    pub const GREATER: i32 = 61;
    #[cfg(feature = "elementwise")]
    pub const GREATER_EQUAL: i32 = 62;
    #[cfg(feature = "elementwise")]
    pub const LESS_EQUAL: i32 = 63;
    #[cfg(feature = "elementwise")]
    pub const EQUAL: i32 = 71;
    #[cfg(feature = "elementwise")]
    pub const NOT_EQUAL: i32 = 72;
    #[cfg(feature = "elementwise")]
    pub const ZEROS_LIKE: i32 = 93;
    #[cfg(feature = "elementwise")]
    pub const SQUEEZE: i32 = 43;
    #[cfg(feature = "elementwise")]
    pub const EXPAND_DIMS: i32 = 70;
    #[cfg(feature = "elementwise")]
    pub const SELECT: i32 = 64;
    #[cfg(feature = "elementwise")]
    pub const SLICE: i32 = 65;
    #[cfg(feature = "elementwise")]
    pub const SELECT_V2: i32 = 123;
    #[cfg(feature = "elementwise")]
    pub const MEAN: i32 = 40;
    #[cfg(feature = "elementwise")]
    pub const SUM: i32 = 74;
    #[cfg(feature = "elementwise")]
    pub const REDUCE_MAX: i32 = 82;
    #[cfg(feature = "elementwise")]
    pub const REDUCE_MIN: i32 = 89;
    #[cfg(feature = "elementwise")]
    pub const RSQRT: i32 = 76;
    #[cfg(feature = "elementwise")]
    pub const SQUARED_DIFFERENCE: i32 = 99;
    pub const DEQUANTIZE: i32 = 6;
    pub const FULLY_CONNECTED: i32 = 9;
    pub const LOGISTIC: i32 = 14;
    pub const MUL: i32 = 18;
    pub const RELU: i32 = 19;
    pub const RELU_N1_TO_1: i32 = 20;
    pub const RELU6: i32 = 21;
    pub const RESHAPE: i32 = 22;
    pub const TANH: i32 = 28;
    pub const CUSTOM: i32 = 32;
    pub const SUB: i32 = 41;
    #[cfg(feature = "elementwise")]
    pub const LEAKY_RELU: i32 = 98;
    pub const QUANTIZE: i32 = 114;
}

/// Why a model was rejected by [`Model::from_bytes`](super::Model::from_bytes).
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    /// The file is shorter than a FlatBuffer header.
    TooShort {
        /// Its length in bytes.
        len: usize,
    },
    /// Bytes 4..8 are not the TFLite file identifier `TFL3`.
    BadIdentifier {
        /// The four bytes found.
        found: [u8; 4],
    },
    /// `Model.version` is not the schema version 3.
    UnsupportedVersion {
        /// The version found.
        found: u32,
    },
    /// A FlatBuffer structure is broken (an offset or length points outside the file).
    Malformed {
        /// Byte offset of the bad value.
        offset: usize,
        /// What was wrong.
        what: &'static str,
        /// The schema field being read.
        field: &'static str,
    },
    /// A field the interpreter needs is absent.
    Missing {
        /// The schema field.
        field: &'static str,
    },
    /// More of something than the fixed-capacity model view holds.
    TooMany {
        /// What was counted.
        what: &'static str,
        /// How many the model has.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// An index in the model points past the end of the vector it indexes.
    IndexOutOfRange {
        /// The field holding the index.
        field: &'static str,
        /// Index of the table (operator, tensor) that holds the field.
        owner: usize,
        /// The index found.
        index: i64,
        /// Length of the vector it indexes.
        len: usize,
    },
    /// A tensor's element type is not one the interpreter can size.
    UnsupportedTensorType {
        /// Tensor index.
        tensor: usize,
        /// The schema `TensorType` code.
        type_code: i8,
    },
    /// A tensor's shape is unusable.
    BadShape {
        /// Tensor index.
        tensor: usize,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A tensor uses a feature the interpreter does not implement (variable, sparse, ...).
    UnsupportedTensor {
        /// Tensor index.
        tensor: usize,
        /// The feature.
        reason: &'static str,
    },
    /// A tensor is bigger than [`MAX_TENSOR_BYTES`].
    TensorTooLarge {
        /// Tensor index.
        tensor: usize,
        /// Its size in bytes (saturated).
        bytes: u64,
        /// The limit.
        max: usize,
    },
    /// A constant tensor's buffer does not hold exactly shape × element size bytes.
    BufferSize {
        /// Tensor index.
        tensor: usize,
        /// Buffer index.
        buffer: usize,
        /// Bytes the shape and type need.
        expected: usize,
        /// Bytes the buffer has.
        found: usize,
    },
    /// A buffer's data outside the FlatBuffer (`Buffer.offset/size`, file-relative, as TF
    /// writes models over 2 GB) does not lie inside the file (or its first 4 GiB).
    ExternalBuffer {
        /// Buffer index.
        buffer: usize,
        /// `Buffer.offset`.
        offset: u64,
        /// `Buffer.size`.
        size: u64,
    },
    /// A tensor's quantization parameters are unusable.
    BadQuantization {
        /// Tensor index.
        tensor: usize,
        /// What is wrong with them.
        reason: &'static str,
    },
    /// An operator the interpreter does not implement.
    UnsupportedOperator {
        /// Operator index in the subgraph.
        op: usize,
        /// Its builtin code, `max(deprecated_builtin_code, builtin_code)`.
        code: i32,
    },
    /// A supported operator with a combination of tensor types it does not implement.
    UnsupportedTypes {
        /// Operator index.
        op: usize,
        /// Builtin code.
        code: i32,
        /// Types of inputs 0, 1, 2 (`None` when absent).
        inputs: [Option<ElementType>; 3],
        /// Type of output 0.
        output: Option<ElementType>,
    },
    /// An operator whose inputs, outputs, shapes or options do not fit together.
    BadOperator {
        /// Operator index.
        op: usize,
        /// Builtin code.
        code: i32,
        /// What does not fit.
        reason: &'static str,
    },
    /// The data flow is broken: a tensor read before it is written, written twice, ...
    Dataflow {
        /// Operator index (the operator count for graph outputs).
        op: usize,
        /// Tensor index.
        tensor: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

/// A model [`Model::load_unexplained`](super::Model::load_unexplained) refused;
/// [`Model::load`](super::Model::load) on the same bytes says why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refused;

impl From<ModelError> for Refused {
    #[inline(always)]
    fn from(_: ModelError) -> Self {
        Refused
    }
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("the model is refused (`Model::load` says why)")
    }
}

/// The TFLite schema's name of a `TensorType` code (schema/tflite.fbs's enum), for error
/// messages.
fn tensor_type_name(code: i32) -> Option<&'static str> {
    const NAMES: [&str; 23] = [
        "FLOAT32",
        "FLOAT16",
        "INT32",
        "UINT8",
        "INT64",
        "STRING",
        "BOOL",
        "INT16",
        "COMPLEX64",
        "INT8",
        "FLOAT64",
        "COMPLEX128",
        "UINT64",
        "RESOURCE",
        "VARIANT",
        "UINT32",
        "UINT16",
        "INT4",
        "BFLOAT16",
        "INT2",
        "UINT4",
        "FLOAT8_E4M3FN",
        "FLOAT8_E5M2",
    ];
    usize::try_from(code)
        .ok()
        .and_then(|c| NAMES.get(c).copied())
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::TooShort { len } => {
                write!(f, "file is {len} bytes, too short for a TFLite FlatBuffer")
            }
            ModelError::BadIdentifier { found } => write!(
                f,
                "file identifier at bytes 4..8 is {:?}, expected \"TFL3\" (not a .tflite file)",
                EscapedBytes(found)
            ),
            ModelError::UnsupportedVersion { found } => {
                write!(f, "Model.version is {found}, expected schema version 3")
            }
            ModelError::Malformed {
                offset,
                what,
                field,
            } => write!(f, "malformed FlatBuffer at byte {offset} ({field}): {what}"),
            ModelError::Missing { field } => write!(f, "required field {field} is missing"),
            ModelError::TooMany { what, count, max } => write!(
                f,
                "model has {count} {what}, the interpreter's limit is {max}"
            ),
            ModelError::IndexOutOfRange {
                field,
                owner,
                index,
                len,
            } => write!(
                f,
                "{field} of entry {owner} is {index}, out of range (0..{len})"
            ),
            ModelError::UnsupportedTensorType { tensor, type_code } => {
                match tensor_type_name(i32::from(*type_code)) {
                    Some(name) => write!(
                        f,
                        "tensor {tensor}: TensorType {name} ({type_code}) is not supported"
                    ),
                    None => write!(
                        f,
                        "tensor {tensor}: TensorType code {type_code} is not supported \
                         (not a type of the TFLite schema)"
                    ),
                }
            }
            ModelError::BadShape { tensor, reason } => write!(f, "tensor {tensor}: {reason}"),
            ModelError::UnsupportedTensor { tensor, reason } => {
                write!(f, "tensor {tensor}: {reason} not supported")
            }
            ModelError::TensorTooLarge { tensor, bytes, max } => write!(
                f,
                "tensor {tensor}: {bytes} bytes exceeds the limit of {max} bytes"
            ),
            ModelError::BufferSize {
                tensor,
                buffer,
                expected,
                found,
            } => write!(
                f,
                "tensor {tensor}: buffer {buffer} holds {found} bytes, shape and type need {expected}"
            ),
            ModelError::ExternalBuffer {
                buffer,
                offset,
                size,
            } => write!(
                f,
                "buffer {buffer}: its data (Buffer.offset {offset}, Buffer.size {size}) lies past the end of the file (or past 4 GiB)"
            ),
            ModelError::BadQuantization { tensor, reason } => {
                write!(f, "tensor {tensor}: quantization {reason}")
            }
            ModelError::UnsupportedOperator { op, code } => write!(
                f,
                "op {op} ({} = {code}): operator not supported",
                builtin_name(*code)
            ),
            ModelError::UnsupportedTypes {
                op,
                code,
                inputs,
                output,
            } => {
                write!(f, "op {op} ({} = {code}): type combination inputs (", builtin_name(*code))?;
                for (i, t) in inputs.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    match t {
                        Some(t) => write!(f, "{t}")?,
                        None => f.write_str("-")?,
                    }
                }
                f.write_str(") → ")?;
                match output {
                    Some(t) => write!(f, "{t}")?,
                    None => f.write_str("-")?,
                }
                f.write_str(" not supported")
            }
            ModelError::BadOperator { op, code, reason } => {
                write!(f, "op {op} ({} = {code}): {reason}", builtin_name(*code))
            }
            ModelError::Dataflow { op, tensor, reason } => {
                write!(f, "op {op}, tensor {tensor}: {reason}")
            }
        }
    }
}

struct EscapedBytes<'a>(&'a [u8; 4]);

impl fmt::Debug for EscapedBytes<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("\"")?;
        for &b in self.0 {
            for c in core::ascii::escape_default(b) {
                write!(f, "{}", c as char)?;
            }
        }
        f.write_str("\"")
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ModelError {}

/// Why an [`Interpreter`](super::Interpreter) call failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InterpreterError {
    /// The arena is smaller than the plan needs (after aligning its start).
    ArenaTooSmall {
        /// Bytes needed for this slice (plan plus the padding its address requires).
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// No graph input with that index.
    NoSuchInput {
        /// Index asked for.
        index: usize,
        /// Number of inputs.
        count: usize,
    },
    /// No graph output with that index.
    NoSuchOutput {
        /// Index asked for.
        index: usize,
        /// Number of outputs.
        count: usize,
    },
    /// The tensor has another element type than the accessor's.
    WrongType {
        /// Tensor index.
        tensor: usize,
        /// Type of the accessor.
        expected: ElementType,
        /// Type of the tensor.
        found: ElementType,
    },
    /// A quantized DIV met a divisor equal to its zero point (a real 0), which TFLite's
    /// kernel refuses at invoke too; nothing of the operator's output is written.
    DivisionByZero {
        /// Operator index.
        op: usize,
    },
    /// An int8 RSQRT or SQRT met an input below its zero point (a negative real), which
    /// TFLite's kernel refuses at invoke too; nothing of the operator's output is written.
    NegativeRoot {
        /// Operator index.
        op: usize,
        /// RSQRT (else SQRT).
        rsqrt: bool,
    },
    /// The arena plan is inconsistent (a bug: a validated model never gives it).
    Internal {
        /// Operator index.
        op: usize,
    },
}

impl fmt::Display for InterpreterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InterpreterError::ArenaTooSmall { needed, given } => write!(
                f,
                "arena too small: the model needs {needed} bytes, {given} given"
            ),
            InterpreterError::NoSuchInput { index, count } => {
                write!(f, "input {index} does not exist (the model has {count})")
            }
            InterpreterError::NoSuchOutput { index, count } => {
                write!(f, "output {index} does not exist (the model has {count})")
            }
            InterpreterError::WrongType {
                tensor,
                expected,
                found,
            } => write!(f, "tensor {tensor} is {found}, not {expected}"),
            InterpreterError::DivisionByZero { op } => write!(
                f,
                "op {op} (DIV): a divisor equals its zero point (a division by zero)"
            ),
            InterpreterError::NegativeRoot { op, rsqrt } => write!(
                f,
                "op {op} ({}): an input below its zero point (a negative value, where the root \
                 is not defined)",
                if *rsqrt { "RSQRT" } else { "SQRT" }
            ),
            InterpreterError::Internal { op } => {
                write!(f, "op {op}: arena plan inconsistent (interpreter bug)")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for InterpreterError {}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::tensor_type_name;

    /// The names in errors are the schema's (schema/tflite.fbs, as planus generated it), code
    /// for code, and nothing past its last code has one.
    #[test]
    fn tensor_type_names_follow_the_schema() {
        use crate::schema::TensorType;
        let plain = |s: &str| s.replace('_', "").to_uppercase();
        for t in TensorType::ENUM_VALUES {
            let name = tensor_type_name(t as i32).unwrap();
            assert_eq!(plain(name), plain(&format!("{t:?}")), "code {}", t as i32);
        }
        assert_eq!(tensor_type_name(TensorType::ENUM_VALUES.len() as i32), None);
        assert_eq!(tensor_type_name(-1), None);
    }

    /// Every builtin operator has its schema name: the codes our schema subset declares agree
    /// with the full table, the table has 210 names (TF 2.21's last code is 209), and codes
    /// outside it are `UNKNOWN`.
    #[test]
    fn builtin_names_cover_the_schema() {
        use super::{builtin_name, ALL_BUILTIN_NAMES};
        use crate::schema::BuiltinOperator;
        let plain = |s: &str| s.replace('_', "").to_uppercase();
        for b in BuiltinOperator::ENUM_VALUES {
            assert_eq!(
                plain(builtin_name(b as i32)),
                plain(&format!("{b:?}")),
                "code {}",
                b as i32
            );
        }
        assert_eq!(ALL_BUILTIN_NAMES.split(' ').count(), 210);
        assert!(ALL_BUILTIN_NAMES.split(' ').all(|n| !n.is_empty()));
        assert_eq!(builtin_name(54), "PRELU");
        assert_eq!(builtin_name(77), "SHAPE");
        assert_eq!(builtin_name(150), "GELU");
        assert_eq!(builtin_name(209), "STABLEHLO_CASE");
        assert_eq!(builtin_name(210), "UNKNOWN");
        assert_eq!(builtin_name(-1), "UNKNOWN");
    }
}
