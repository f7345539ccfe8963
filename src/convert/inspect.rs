//! A description of any .tflite file, for `tflite-rs inspect`: header, operators with their
//! options, tensors with shape, type, quantization and size, where the bytes go, and the
//! arena our interpreter needs.
//!
//! Reading goes through the planus-generated schema code, whose accessors are all checked;
//! on top of that every cross-reference (opcode, tensor and buffer indices, data sizes
//! against shapes) is checked here. Any byte slice gives a report or an [`InspectError`]
//! that says what is wrong and where, never a panic.

use std::fmt::{self, Write as _};

use planus::ReadAsRoot;
use serde::Serialize;

use crate::schema::{self, BuiltinOptionsRef, TensorType};

/// Why a file could not be described.
#[derive(Debug, Clone, PartialEq)]
pub enum InspectError {
    /// Shorter than the 8-byte header.
    Truncated {
        /// The file's length.
        len: usize,
    },
    /// Bytes 4..8 are not "TFL3".
    BadIdentifier {
        /// The four bytes found.
        found: [u8; 4],
    },
    /// The FlatBuffer structure is invalid (offset out of range, vector too long...).
    Malformed {
        /// Which field of which table (a path like `subgraphs[0].tensors[3].shape`).
        field: String,
        /// The reader's message, including the byte offset.
        message: String,
    },
    /// A reference to something that does not exist, or data of the wrong size.
    Invalid {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl fmt::Display for InspectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InspectError::Truncated { len } => write!(
                f,
                "truncated: {len} bytes, a TFLite file has at least an 8-byte header"
            ),
            InspectError::BadIdentifier { found } => write!(
                f,
                "bytes 4..8: file identifier {:?} is not \"TFL3\" (not a TFLite file)",
                String::from_utf8_lossy(found)
            ),
            InspectError::Malformed { field, message } => write!(f, "{field}: {message}"),
            InspectError::Invalid { field, message } => write!(f, "{field}: {message}"),
        }
    }
}

impl std::error::Error for InspectError {}

/// The whole description.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// File size in bytes.
    pub file_bytes: usize,
    /// `Model.version` (3 for every current file).
    pub version: u32,
    /// `Model.description`.
    pub description: Option<String>,
    /// The `min_runtime_version` metadata, when present.
    pub min_runtime_version: Option<String>,
    /// Every metadata entry.
    pub metadata: Vec<MetadataInfo>,
    /// Number of subgraphs (only the first is described).
    pub subgraphs: usize,
    /// Whether the file has signature definitions.
    pub signature_defs: usize,
    /// Subgraph input tensor indices.
    pub inputs: Vec<i32>,
    /// Subgraph output tensor indices.
    pub outputs: Vec<i32>,
    /// Operators in execution order.
    pub operators: Vec<OperatorDesc>,
    /// Tensors of the first subgraph.
    pub tensors: Vec<TensorDesc>,
    /// Where the bytes go.
    pub sizes: Sizes,
    /// The arena `tflite_rs::micro` needs, or why it cannot run the file.
    pub arena: Arena,
}

/// One metadata entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetadataInfo {
    /// Its name.
    pub name: String,
    /// Buffer index.
    pub buffer: u32,
    /// Payload size.
    pub bytes: usize,
    /// The payload as text, when it is printable UTF-8 (NUL padding removed).
    pub text: Option<String>,
}

/// One operator.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OperatorDesc {
    /// The operator's name (`FULLY_CONNECTED`, ...), or `BUILTIN_<code>` for codes this
    /// subset does not name, or `CUSTOM:<name>`.
    pub op: String,
    /// The builtin code (max of builtin_code and deprecated_builtin_code).
    pub builtin_code: i32,
    /// Operator version.
    pub version: i32,
    /// Input tensor indices (−1 = absent).
    pub inputs: Vec<i32>,
    /// Output tensor indices.
    pub outputs: Vec<i32>,
    /// Builtin options, as `name=value` pairs.
    pub options: Vec<(String, String)>,
}

/// Quantization of a tensor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantDesc {
    /// Scales (one, or one per channel).
    pub scale: Vec<f32>,
    /// Zero points.
    pub zero_point: Vec<i64>,
    /// The channel dimension for per-channel scales.
    pub quantized_dimension: i32,
    /// Recorded calibration minimum, when present.
    pub min: Option<f32>,
    /// Recorded calibration maximum, when present.
    pub max: Option<f32>,
}

/// One tensor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TensorDesc {
    /// Index in the subgraph.
    pub index: usize,
    /// Name.
    pub name: String,
    /// Element type (`FLOAT32`, `INT8`...).
    pub dtype: String,
    /// Shape.
    pub shape: Vec<i32>,
    /// Buffer index (0 = none).
    pub buffer: u32,
    /// Bytes of constant data in the file (0 for activations).
    pub data_bytes: usize,
    /// Bytes the tensor occupies (elements × element size).
    pub bytes: usize,
    /// Quantization, when present.
    pub quantization: Option<QuantDesc>,
}

/// Where the bytes of the file go.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sizes {
    /// Constant tensor data (weights and biases).
    pub weight_bytes: usize,
    /// Metadata payloads.
    pub metadata_bytes: usize,
    /// Everything else: tables, vtables, names, quantization vectors, padding.
    pub overhead_bytes: usize,
}

/// The interpreter's arena requirement.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Arena {
    /// `tflite_rs::micro::Model::arena_size`.
    Bytes(usize),
    /// The interpreter rejects the file; the reason.
    Unsupported(String),
}

fn type_name(t: TensorType) -> &'static str {
    match t {
        TensorType::Float32 => "FLOAT32",
        TensorType::Float16 => "FLOAT16",
        TensorType::Int32 => "INT32",
        TensorType::Uint8 => "UINT8",
        TensorType::Int64 => "INT64",
        TensorType::String => "STRING",
        TensorType::Bool => "BOOL",
        TensorType::Int16 => "INT16",
        TensorType::Complex64 => "COMPLEX64",
        TensorType::Int8 => "INT8",
        TensorType::Float64 => "FLOAT64",
        TensorType::Complex128 => "COMPLEX128",
        TensorType::Uint64 => "UINT64",
        TensorType::Resource => "RESOURCE",
        TensorType::Variant => "VARIANT",
        TensorType::Uint32 => "UINT32",
        TensorType::Uint16 => "UINT16",
        TensorType::Int4 => "INT4",
        TensorType::Bfloat16 => "BFLOAT16",
        TensorType::Int2 => "INT2",
        TensorType::Uint4 => "UINT4",
        TensorType::Float8E4m3fn => "FLOAT8_E4M3FN",
        TensorType::Float8E5m2 => "FLOAT8_E5M2",
    }
}

/// Bits per element, for the types whose size is fixed.
fn element_bits(t: TensorType) -> Option<usize> {
    Some(match t {
        TensorType::Float32 | TensorType::Int32 | TensorType::Uint32 => 32,
        TensorType::Float16 | TensorType::Int16 | TensorType::Uint16 | TensorType::Bfloat16 => 16,
        TensorType::Int64 | TensorType::Uint64 | TensorType::Float64 | TensorType::Complex64 => 64,
        TensorType::Complex128 => 128,
        TensorType::Int8
        | TensorType::Uint8
        | TensorType::Bool
        | TensorType::Float8E4m3fn
        | TensorType::Float8E5m2 => 8,
        TensorType::Int4 | TensorType::Uint4 => 4,
        TensorType::Int2 => 2,
        TensorType::String | TensorType::Resource | TensorType::Variant => return None,
    })
}

/// The name of a builtin operator code (the schema's spelling), or `BUILTIN_<code>` for a code
/// beyond the schema's (209 in TF 2.21).
pub fn op_name(code: i32) -> String {
    match crate::micro::builtin_name(code) {
        "UNKNOWN" => format!("BUILTIN_{code}"),
        name => name.to_string(),
    }
}

/// The `fused_activation` option of operator path `p` (ADD, SUB, MUL).
fn fused_activation(
    p: &str,
    a: Result<schema::ActivationFunctionType, planus::Error>,
) -> Result<(String, String), InspectError> {
    let a = Ctx::get(format!("{p}.builtin_options.fused_activation_function"), a)?;
    Ok(("fused_activation".into(), activation_name(a).into()))
}

/// The `pot_scale_int16` option of an ADD or SUB at path `p`, shown only where it is `false`
/// (its default is `true`; TFLite takes the general int16 rescaling when it is `false`).
fn pot_scale_int16(
    p: &str,
    v: Result<bool, planus::Error>,
) -> Result<Option<(String, String)>, InspectError> {
    let v = Ctx::get(format!("{p}.builtin_options.pot_scale_int16"), v)?;
    Ok((!v).then(|| ("pot_scale_int16".into(), "false".into())))
}

fn activation_name(a: schema::ActivationFunctionType) -> &'static str {
    match a {
        schema::ActivationFunctionType::None => "NONE",
        schema::ActivationFunctionType::Relu => "RELU",
        schema::ActivationFunctionType::ReluN1To1 => "RELU_N1_TO_1",
        schema::ActivationFunctionType::Relu6 => "RELU6",
        schema::ActivationFunctionType::Tanh => "TANH",
        schema::ActivationFunctionType::SignBit => "SIGN_BIT",
    }
}

struct Ctx;

impl Ctx {
    fn get<T>(field: impl Into<String>, r: Result<T, planus::Error>) -> Result<T, InspectError> {
        r.map_err(|e| InspectError::Malformed {
            field: field.into(),
            message: malformed_message(&e),
        })
    }

    fn invalid(field: impl Into<String>, message: impl Into<String>) -> InspectError {
        InspectError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// The reader's error in the file's terms: the byte offset in decimal (planus prints it in
/// hex, unmarked, after its own type and method names) and what is wrong there.
fn malformed_message(e: &planus::Error) -> String {
    use planus::errors::ErrorKind;
    let what = match e.error_kind {
        ErrorKind::InvalidOffset => "an offset points outside the file".to_string(),
        ErrorKind::InvalidLength => "a length runs past the end of the file".to_string(),
        ErrorKind::MissingRequired => "a required field is missing".to_string(),
        other => other.to_string(),
    };
    match e.source_location.byte_offset {
        usize::MAX => format!("malformed FlatBuffer: {what}"),
        at => format!("malformed FlatBuffer at byte {at}: {what}"),
    }
}

fn int_vec(field: &str, v: Option<planus::Vector<'_, i32>>) -> Vec<i32> {
    let _ = field;
    v.map(|v| v.iter().collect()).unwrap_or_default()
}

/// Describes a .tflite file.
pub fn inspect(bytes: &[u8]) -> Result<Report, InspectError> {
    if bytes.len() < 8 {
        return Err(InspectError::Truncated { len: bytes.len() });
    }
    let ident = [bytes[4], bytes[5], bytes[6], bytes[7]];
    if ident != schema::FILE_IDENTIFIER {
        return Err(InspectError::BadIdentifier { found: ident });
    }
    let model = Ctx::get("Model (root)", schema::ModelRef::read_as_root(bytes))?;
    let version = Ctx::get("version", model.version())?;
    let description = Ctx::get("description", model.description())?.map(str::to_string);

    let buffers = Ctx::get("buffers", model.buffers())?;
    // Each buffer's bytes: its `data` vector, or, where that is empty, the file-relative
    // `offset`/`size` range (TF's layout for models over 2 GB; "valid only if > 1").
    let mut buffer_bytes: Vec<&[u8]> = Vec::new();
    if let Some(bufs) = buffers {
        for (i, b) in bufs.iter().enumerate() {
            let b = Ctx::get(format!("buffers[{i}]"), b)?;
            let data = Ctx::get(format!("buffers[{i}].data"), b.data())?.unwrap_or(&[]);
            let offset = Ctx::get(format!("buffers[{i}].offset"), b.offset())?;
            let size = Ctx::get(format!("buffers[{i}].size"), b.size())?;
            let data = if data.is_empty() && offset > 1 && size > 0 {
                let range = usize::try_from(offset)
                    .ok()
                    .zip(usize::try_from(size).ok())
                    .and_then(|(o, n)| bytes.get(o..o.checked_add(n)?));
                range.ok_or_else(|| {
                    Ctx::invalid(
                        format!("buffers[{i}]"),
                        format!(
                            "data outside the FlatBuffer (offset {offset}, size {size}) lies past the end of the file ({} bytes)",
                            bytes.len()
                        ),
                    )
                })?
            } else {
                data
            };
            buffer_bytes.push(data);
        }
    }
    let buffer_sizes: Vec<usize> = buffer_bytes.iter().map(|d| d.len()).collect();
    let buffer_data = |i: usize| -> Option<&[u8]> { buffer_bytes.get(i).copied() };

    let mut metadata = Vec::new();
    let mut min_runtime_version = None;
    if let Some(md) = Ctx::get("metadata", model.metadata())? {
        for (i, m) in md.iter().enumerate() {
            let m = Ctx::get(format!("metadata[{i}]"), m)?;
            let name = Ctx::get(format!("metadata[{i}].name"), m.name())?
                .unwrap_or("")
                .to_string();
            let buffer = Ctx::get(format!("metadata[{i}].buffer"), m.buffer())?;
            if buffer as usize >= buffer_sizes.len() {
                return Err(Ctx::invalid(
                    format!("metadata[{i}].buffer"),
                    format!("{buffer} out of range ({} buffers)", buffer_sizes.len()),
                ));
            }
            let data = buffer_data(buffer as usize).unwrap_or(&[]);
            let trimmed: &[u8] = {
                let end = data.iter().rposition(|&b| b != 0).map_or(0, |p| p + 1);
                &data[..end]
            };
            let text = std::str::from_utf8(trimmed)
                .ok()
                .filter(|s| s.chars().all(|c| !c.is_control()))
                .map(str::to_string);
            // onnx2tf's files carry the entry twice, the second one all zeros: the first
            // non-empty one is the version.
            if name == "min_runtime_version" && min_runtime_version.is_none() {
                min_runtime_version = text.clone().filter(|t| !t.is_empty());
            }
            metadata.push(MetadataInfo {
                name,
                buffer,
                bytes: data.len(),
                text,
            });
        }
    }
    let signature_defs = Ctx::get("signature_defs", model.signature_defs())?.map_or(0, |v| v.len());

    // Operator codes.
    let mut codes: Vec<(String, i32, i32)> = Vec::new();
    if let Some(oc) = Ctx::get("operator_codes", model.operator_codes())? {
        for (i, c) in oc.iter().enumerate() {
            let f = |s: &str| format!("operator_codes[{i}].{s}");
            let c = Ctx::get(format!("operator_codes[{i}]"), c)?;
            let dep = Ctx::get(f("deprecated_builtin_code"), c.deprecated_builtin_code())?;
            let code = Ctx::get(f("builtin_code"), c.builtin_code())?;
            let version = Ctx::get(f("version"), c.version())?;
            let builtin = code.max(i32::from(dep));
            let name = if builtin == schema::BuiltinOperator::Custom as i32 {
                let custom = Ctx::get(f("custom_code"), c.custom_code())?.unwrap_or("?");
                format!("CUSTOM:{custom}")
            } else {
                op_name(builtin)
            };
            codes.push((name, builtin, version));
        }
    }

    let subgraphs = Ctx::get("subgraphs", model.subgraphs())?
        .ok_or_else(|| Ctx::invalid("subgraphs", "missing: a model needs one subgraph"))?;
    if subgraphs.is_empty() {
        return Err(Ctx::invalid(
            "subgraphs",
            "empty: a model needs one subgraph",
        ));
    }
    let sg = match subgraphs.get(0) {
        Some(sg) => Ctx::get("subgraphs[0]", sg)?,
        None => {
            return Err(Ctx::invalid(
                "subgraphs",
                "empty: a model needs one subgraph",
            ))
        }
    };

    let mut tensors = Vec::new();
    if let Some(ts) = Ctx::get("subgraphs[0].tensors", sg.tensors())? {
        for (i, t) in ts.iter().enumerate() {
            let p = format!("subgraphs[0].tensors[{i}]");
            let f = |s: &str| format!("{p}.{s}");
            let t = Ctx::get(p.clone(), t)?;
            let shape = int_vec(&f("shape"), Ctx::get(f("shape"), t.shape())?);
            let ty = Ctx::get(f("type"), t.type_())?;
            let buffer = Ctx::get(f("buffer"), t.buffer())?;
            let name = Ctx::get(f("name"), t.name())?.unwrap_or("").to_string();
            if buffer as usize >= buffer_sizes.len().max(1) {
                return Err(Ctx::invalid(
                    f("buffer"),
                    format!("{buffer} out of range ({} buffers)", buffer_sizes.len()),
                ));
            }
            if let Some(d) = shape.iter().find(|&&d| d < 0) {
                return Err(Ctx::invalid(f("shape"), format!("negative dimension {d}")));
            }
            let elements = shape
                .iter()
                .try_fold(1usize, |acc, &d| acc.checked_mul(d as usize))
                .ok_or_else(|| Ctx::invalid(f("shape"), "element count overflows"))?;
            let bytes_needed = element_bits(ty)
                .map(|b| elements.checked_mul(b).map(|bits| bits.div_ceil(8)))
                .unwrap_or(Some(0))
                .ok_or_else(|| Ctx::invalid(f("shape"), "byte size overflows"))?;
            let data_bytes = buffer_sizes.get(buffer as usize).copied().unwrap_or(0);
            if data_bytes != 0 && element_bits(ty).is_some() && data_bytes != bytes_needed {
                return Err(Ctx::invalid(
                    f("buffer"),
                    format!(
                        "buffer {buffer} holds {data_bytes} bytes, but shape {shape:?} of {} needs {bytes_needed}",
                        type_name(ty)
                    ),
                ));
            }
            let quantization = match Ctx::get(f("quantization"), t.quantization())? {
                None => None,
                Some(q) => {
                    let g = |s: &str| format!("{p}.quantization.{s}");
                    let scale: Vec<f32> = Ctx::get(g("scale"), q.scale())?
                        .map(|v| v.iter().collect())
                        .unwrap_or_default();
                    let zero_point: Vec<i64> = Ctx::get(g("zero_point"), q.zero_point())?
                        .map(|v| v.iter().collect())
                        .unwrap_or_default();
                    let first =
                        |v: Option<planus::Vector<'_, f32>>| v.and_then(|v| v.iter().next());
                    let min = first(Ctx::get(g("min"), q.min())?);
                    let max = first(Ctx::get(g("max"), q.max())?);
                    let quantized_dimension =
                        Ctx::get(g("quantized_dimension"), q.quantized_dimension())?;
                    if scale.is_empty() && zero_point.is_empty() && min.is_none() {
                        None
                    } else {
                        if !zero_point.is_empty() && zero_point.len() != scale.len() {
                            return Err(Ctx::invalid(
                                g("zero_point"),
                                format!(
                                    "{} zero points for {} scales",
                                    zero_point.len(),
                                    scale.len()
                                ),
                            ));
                        }
                        Some(QuantDesc {
                            scale,
                            zero_point,
                            quantized_dimension,
                            min,
                            max,
                        })
                    }
                }
            };
            tensors.push(TensorDesc {
                index: i,
                name,
                dtype: type_name(ty).to_string(),
                shape,
                buffer,
                data_bytes,
                bytes: bytes_needed,
                quantization,
            });
        }
    }
    let n_tensors = tensors.len() as i32;
    let check_indices =
        |field: String, v: &[i32], allow_absent: bool| -> Result<(), InspectError> {
            for (k, &t) in v.iter().enumerate() {
                if (t == -1 && allow_absent) || (0..n_tensors).contains(&t) {
                    continue;
                }
                return Err(Ctx::invalid(
                    format!("{field}[{k}]"),
                    format!("tensor {t} out of range ({n_tensors} tensors)"),
                ));
            }
            Ok(())
        };
    let inputs = int_vec("inputs", Ctx::get("subgraphs[0].inputs", sg.inputs())?);
    let outputs = int_vec("outputs", Ctx::get("subgraphs[0].outputs", sg.outputs())?);
    check_indices("subgraphs[0].inputs".into(), &inputs, false)?;
    check_indices("subgraphs[0].outputs".into(), &outputs, false)?;

    let mut operators = Vec::new();
    if let Some(ops) = Ctx::get("subgraphs[0].operators", sg.operators())? {
        for (i, op) in ops.iter().enumerate() {
            let p = format!("subgraphs[0].operators[{i}]");
            let f = |s: &str| format!("{p}.{s}");
            let op = Ctx::get(p.clone(), op)?;
            let idx = Ctx::get(f("opcode_index"), op.opcode_index())? as usize;
            let (name, code, version) = codes.get(idx).cloned().ok_or_else(|| {
                Ctx::invalid(
                    f("opcode_index"),
                    format!("{idx} out of range ({} operator codes)", codes.len()),
                )
            })?;
            let ins = int_vec(&f("inputs"), Ctx::get(f("inputs"), op.inputs())?);
            let outs = int_vec(&f("outputs"), Ctx::get(f("outputs"), op.outputs())?);
            check_indices(f("inputs"), &ins, true)?;
            check_indices(f("outputs"), &outs, false)?;
            let mut options = Vec::new();
            match Ctx::get(f("builtin_options"), op.builtin_options())? {
                None => {}
                Some(BuiltinOptionsRef::FullyConnectedOptions(o)) => {
                    let g = |s: &str| format!("{p}.builtin_options.{s}");
                    let act = Ctx::get(
                        g("fused_activation_function"),
                        o.fused_activation_function(),
                    )?;
                    options.push(("fused_activation".into(), activation_name(act).into()));
                    let wf = Ctx::get(g("weights_format"), o.weights_format())?;
                    if wf != schema::FullyConnectedOptionsWeightsFormat::Default {
                        options.push(("weights_format".into(), format!("{wf:?}")));
                    }
                    if Ctx::get(g("keep_num_dims"), o.keep_num_dims())? {
                        options.push(("keep_num_dims".into(), "true".into()));
                    }
                    let asym = Ctx::get(
                        g("asymmetric_quantize_inputs"),
                        o.asymmetric_quantize_inputs(),
                    )?;
                    options.push(("asymmetric_quantize_inputs".into(), asym.to_string()));
                }
                Some(BuiltinOptionsRef::SoftmaxOptions(o)) => {
                    let beta = Ctx::get(format!("{p}.builtin_options.beta"), o.beta())?;
                    options.push(("beta".into(), format!("{beta:?}")));
                }
                Some(BuiltinOptionsRef::AddOptions(o)) => {
                    options.push(fused_activation(&p, o.fused_activation_function())?);
                    options.extend(pot_scale_int16(&p, o.pot_scale_int16())?);
                }
                Some(BuiltinOptionsRef::SubOptions(o)) => {
                    options.push(fused_activation(&p, o.fused_activation_function())?);
                    options.extend(pot_scale_int16(&p, o.pot_scale_int16())?);
                }
                Some(BuiltinOptionsRef::MulOptions(o)) => {
                    options.push(fused_activation(&p, o.fused_activation_function())?)
                }
                Some(BuiltinOptionsRef::DivOptions(o)) => {
                    options.push(fused_activation(&p, o.fused_activation_function())?)
                }
                Some(BuiltinOptionsRef::ConcatenationOptions(o)) => {
                    let axis = Ctx::get(format!("{p}.builtin_options.axis"), o.axis())?;
                    options.push(("axis".into(), axis.to_string()));
                    options.push(fused_activation(&p, o.fused_activation_function())?)
                }
                Some(BuiltinOptionsRef::GeluOptions(o)) => {
                    let approximate =
                        Ctx::get(format!("{p}.builtin_options.approximate"), o.approximate())?;
                    options.push(("approximate".into(), approximate.to_string()));
                }
                Some(BuiltinOptionsRef::ReducerOptions(o)) => {
                    let keep = Ctx::get(format!("{p}.builtin_options.keep_dims"), o.keep_dims())?;
                    options.push(("keep_dims".into(), keep.to_string()));
                }
                Some(BuiltinOptionsRef::LeakyReluOptions(o)) => {
                    let alpha = Ctx::get(format!("{p}.builtin_options.alpha"), o.alpha())?;
                    options.push(("alpha".into(), format!("{alpha:?}")));
                }
                Some(BuiltinOptionsRef::ReshapeOptions(o)) => {
                    let shape = int_vec(
                        "",
                        Ctx::get(format!("{p}.builtin_options.new_shape"), o.new_shape())?,
                    );
                    options.push(("new_shape".into(), format!("{shape:?}")));
                }
                Some(BuiltinOptionsRef::QuantizeOptions(_))
                | Some(BuiltinOptionsRef::DequantizeOptions(_))
                | Some(BuiltinOptionsRef::ExpOptions(_)) => {}
                // TFLite's LogSoftmaxOptions, ZerosLikeOptions and SelectV2Options tables have
                // no fields.
                Some(BuiltinOptionsRef::LogSoftmaxOptions(_))
                | Some(BuiltinOptionsRef::ZerosLikeOptions(_))
                | Some(BuiltinOptionsRef::SelectV2Options(_)) => {}
                Some(_) => options.push(("options".into(), "(not decoded)".into())),
            }
            operators.push(OperatorDesc {
                op: name,
                builtin_code: code,
                version,
                inputs: ins,
                outputs: outs,
                options,
            });
        }
    }

    let metadata_buffers: Vec<u32> = metadata.iter().map(|m| m.buffer).collect();
    let weight_bytes: usize = buffer_sizes
        .iter()
        .enumerate()
        .filter(|(i, _)| !metadata_buffers.contains(&(*i as u32)))
        .map(|(_, n)| n)
        .sum();
    let metadata_bytes: usize = metadata_buffers
        .iter()
        .map(|&b| buffer_sizes.get(b as usize).copied().unwrap_or(0))
        .sum();
    let overhead_bytes = bytes.len().saturating_sub(weight_bytes + metadata_bytes);

    let arena = match crate::micro::Model::from_bytes(bytes) {
        Ok(m) => Arena::Bytes(m.arena_size()),
        Err(e) => Arena::Unsupported(e.to_string()),
    };

    Ok(Report {
        file_bytes: bytes.len(),
        version,
        description,
        min_runtime_version,
        metadata,
        subgraphs: subgraphs.len(),
        signature_defs,
        inputs,
        outputs,
        operators,
        tensors,
        sizes: Sizes {
            weight_bytes,
            metadata_bytes,
            overhead_bytes,
        },
        arena,
    })
}

fn fmt_f32s(v: &[f32], limit: usize) -> String {
    let mut s: Vec<String> = v.iter().take(limit).map(|x| format!("{x:e}")).collect();
    if v.len() > limit {
        s.push(format!("… ({} in all)", v.len()));
    }
    s.join(", ")
}

fn fmt_i64s(v: &[i64], limit: usize) -> String {
    if !v.is_empty() && v.iter().all(|&z| z == v[0]) && v.len() > 1 {
        return format!("{} (all {})", v[0], v.len());
    }
    let mut s: Vec<String> = v.iter().take(limit).map(|x| x.to_string()).collect();
    if v.len() > limit {
        s.push(format!("… ({} in all)", v.len()));
    }
    s.join(", ")
}

impl Report {
    /// The report as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let pct = |n: usize| 100.0 * n as f64 / self.file_bytes.max(1) as f64;
        let _ = writeln!(
            s,
            "TFLite schema version {}, {} bytes",
            self.version, self.file_bytes
        );
        let _ = writeln!(
            s,
            "description: {}",
            self.description.as_deref().unwrap_or("(none)")
        );
        if let Some(v) = &self.min_runtime_version {
            let _ = writeln!(s, "min runtime version: {v}");
        }
        let _ = writeln!(
            s,
            "subgraphs: {}, signature defs: {}",
            self.subgraphs, self.signature_defs
        );
        if !self.metadata.is_empty() {
            let _ = writeln!(s, "metadata:");
            for m in &self.metadata {
                let _ = writeln!(
                    s,
                    "  {} (buffer {}, {} bytes){}",
                    m.name,
                    m.buffer,
                    m.bytes,
                    m.text
                        .as_ref()
                        .map(|t| format!(": {t}"))
                        .unwrap_or_default()
                );
            }
        }
        let _ = writeln!(s, "inputs: {:?}  outputs: {:?}", self.inputs, self.outputs);
        let _ = writeln!(s, "operators ({}):", self.operators.len());
        for (i, op) in self.operators.iter().enumerate() {
            let opts: Vec<String> = op.options.iter().map(|(k, v)| format!("{k}={v}")).collect();
            let _ = writeln!(
                s,
                "  {i:>3} {} v{}  {:?} -> {:?}{}",
                op.op,
                op.version,
                op.inputs,
                op.outputs,
                if opts.is_empty() {
                    String::new()
                } else {
                    format!("  {}", opts.join(" "))
                }
            );
        }
        let _ = writeln!(s, "tensors ({}):", self.tensors.len());
        for t in &self.tensors {
            let _ = writeln!(
                s,
                "  {:>3} {} {:?} {} bytes{}  {}",
                t.index,
                t.dtype,
                t.shape,
                t.bytes,
                if t.data_bytes > 0 {
                    format!(" (constant, buffer {})", t.buffer)
                } else {
                    String::new()
                },
                t.name
            );
            if let Some(q) = &t.quantization {
                let per = if q.scale.len() > 1 {
                    format!(" per-channel (dim {})", q.quantized_dimension)
                } else {
                    String::new()
                };
                let range = match (q.min, q.max) {
                    (Some(a), Some(b)) => format!(" range [{a:e}, {b:e}]"),
                    _ => String::new(),
                };
                if q.scale.is_empty() {
                    let _ = writeln!(s, "        quant: no scale{range}");
                } else {
                    let _ = writeln!(
                        s,
                        "        quant{per}: scale {} zero_point {}{range}",
                        fmt_f32s(&q.scale, 3),
                        fmt_i64s(&q.zero_point, 3)
                    );
                }
            }
        }
        let z = &self.sizes;
        let _ = writeln!(
            s,
            "bytes: weights {} ({:.1}%), metadata {} ({:.1}%), overhead {} ({:.1}%)",
            z.weight_bytes,
            pct(z.weight_bytes),
            z.metadata_bytes,
            pct(z.metadata_bytes),
            z.overhead_bytes,
            pct(z.overhead_bytes)
        );
        match &self.arena {
            Arena::Bytes(n) => {
                let _ = writeln!(s, "arena (tflite_rs::micro): {n} bytes");
            }
            Arena::Unsupported(why) => {
                let _ = writeln!(s, "arena (tflite_rs::micro): not runnable: {why}");
            }
        }
        s
    }
}
