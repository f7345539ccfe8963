//! Serialises a [`Graph`] with planus, working around the two things planus 1.3 gets wrong
//! for TFLite files:
//!
//! 1. `Builder::finish(root, Some(ident))` writes the file identifier at bytes 0..4 and the
//!    root offset at 4..8 (swapped; planus-org/planus#377). We finish with the identifier and
//!    swap the two words back, adding 4 to the offset because it is now read from byte 0.
//! 2. `force_align: 16` on `Buffer.data` aligns only the table slot, not the vector payload.
//!    planus aligns every object relative to the *start* of the final file, to the largest
//!    alignment it has seen, by tracking the padding still owed at the front ("delayed
//!    bytes"). So the writer first writes one 16-aligned `WriterAlign16` struct (which no
//!    table references): from then on the file start is 16-aligned and the owed padding
//!    equals the file offset of the builder's front modulo 16. The writer mirrors that
//!    bookkeeping for its own writes (the weight payloads come first, before any table) and
//!    puts a small unreferenced `[uint]` filler before each payload whose first byte would
//!    not land on a multiple of 16. The result is verified by reading the file back; a
//!    misaligned payload is an error, never silently written.
//!
//! The output depends only on the graph: same graph, same bytes.

use planus::{Builder, Offset, ReadAsRoot};

use super::graph::{Graph, OpOptions};
use super::ConvertError;
use crate::schema::{self, BuiltinOptions, FullyConnectedOptions};

/// Alignment of every buffer payload in the file.
pub const PAYLOAD_ALIGN: usize = 16;

/// Writes the graph as a TFLite FlatBuffer.
pub(crate) fn write(graph: &Graph) -> Result<Vec<u8>, ConvertError> {
    let bytes = build(graph);
    check_alignment(&bytes)?;
    Ok(bytes)
}

/// planus's front-padding bookkeeping (`Builder::prepare_write`) once the builder's
/// alignment is 16: returns the owed padding after writing `size` bytes aligned to
/// `mask + 1`, given the owed padding before.
fn owed_after(owed: usize, size: usize, mask: usize) -> usize {
    let d = owed.wrapping_sub(size) & (PAYLOAD_ALIGN - 1);
    d - (d & mask)
}

/// A filler of `4 + 4·words` bytes: a `[uint]` vector nobody references. (Byte vectors and
/// strings are deduplicated by planus's caches, so they could silently write nothing.)
fn filler(b: &mut Builder, words: usize) {
    let zeros = vec![0u32; words];
    let _: Offset<[u32]> = b.create_vector(zeros.as_slice());
}

fn build(graph: &Graph) -> Vec<u8> {
    let mut b = Builder::new();
    let _: Offset<schema::WriterAlign16> =
        planus::WriteAsOffset::prepare(&schema::WriterAlign16::default(), &mut b);
    // Owed front padding = file offset of the builder's front, modulo 16.
    let mut owed = 0usize;
    // Payloads first, last buffer first, so that in the file they appear in index order.
    let mut data: Vec<Option<Offset<[u8]>>> = vec![None; graph.buffers.len()];
    let mut all: Vec<(usize, &[u8])> = graph
        .buffers
        .iter()
        .enumerate()
        .filter(|(_, d)| !d.is_empty())
        .map(|(i, d)| (i, d.as_slice()))
        .collect();
    let n_model_buffers = graph.buffers.len();
    let meta: Vec<(usize, &[u8])> = graph
        .metadata
        .iter()
        .enumerate()
        .map(|(k, (_, d))| (n_model_buffers + k, d.as_slice()))
        .collect();
    all.extend(meta);
    data.resize(n_model_buffers + graph.metadata.len(), None);
    for &(i, d) in all.iter().rev() {
        // A [ubyte] vector is written as [len u32][payload], 4-aligned; its payload sits
        // 4 bytes after the vector's start, whose file offset ≡ the owed padding after it.
        let vec_size = 4 + d.len();
        let words = (0..4)
            .find(|&w| {
                let o = if w == 0 {
                    owed
                } else {
                    owed_after(owed, 4 * w, 3)
                };
                (owed_after(o, vec_size, 3) + 4).is_multiple_of(PAYLOAD_ALIGN)
            })
            .unwrap_or(0);
        if words > 0 {
            // `words` 16-byte steps are 4·words bytes: a filler of 4 + 4·(words − 1).
            filler(&mut b, words - 1);
            owed = owed_after(owed, 4 * words, 3);
        }
        let before = b.len();
        data[i] = Some(b.create_vector(d));
        if b.len() != before {
            owed = owed_after(owed, vec_size, 3);
        }
    }
    let buffers: Vec<Offset<schema::Buffer>> = data
        .iter()
        .map(|d| schema::Buffer::create(&mut b, *d, 0u64, 0u64))
        .collect();

    // Operator codes in order of first use, one per (op, version).
    let mut codes: Vec<(i32, i32)> = Vec::new();
    let mut operators = Vec::with_capacity(graph.ops.len());
    for op in &graph.ops {
        let key = (op.code as i32, op.version);
        let index = match codes.iter().position(|c| *c == key) {
            Some(p) => p,
            None => {
                codes.push(key);
                codes.len() - 1
            }
        };
        let builtin_options = match &op.options {
            OpOptions::None => None,
            OpOptions::FullyConnected {
                activation,
                asymmetric_quantize_inputs,
            } => Some(BuiltinOptions::FullyConnectedOptions(Box::new(
                FullyConnectedOptions {
                    fused_activation_function: *activation,
                    asymmetric_quantize_inputs: *asymmetric_quantize_inputs,
                    ..Default::default()
                },
            ))),
            OpOptions::Quantize => Some(BuiltinOptions::QuantizeOptions(Box::new(
                schema::QuantizeOptions {},
            ))),
            OpOptions::Dequantize => Some(BuiltinOptions::DequantizeOptions(Box::new(
                schema::DequantizeOptions {},
            ))),
            OpOptions::Softmax { beta } => Some(BuiltinOptions::SoftmaxOptions(Box::new(
                schema::SoftmaxOptions { beta: *beta },
            ))),
            OpOptions::Gelu { approximate } => {
                Some(BuiltinOptions::GeluOptions(Box::new(schema::GeluOptions {
                    approximate: *approximate,
                })))
            }
            OpOptions::LeakyRelu { alpha } => Some(BuiltinOptions::LeakyReluOptions(Box::new(
                schema::LeakyReluOptions { alpha: *alpha },
            ))),
            OpOptions::Mul => Some(BuiltinOptions::MulOptions(Box::new(schema::MulOptions {
                fused_activation_function: schema::ActivationFunctionType::None,
            }))),
            OpOptions::Sub => Some(BuiltinOptions::SubOptions(Box::new(schema::SubOptions {
                fused_activation_function: schema::ActivationFunctionType::None,
                pot_scale_int16: true,
            }))),
            OpOptions::Add => Some(BuiltinOptions::AddOptions(Box::new(schema::AddOptions {
                fused_activation_function: schema::ActivationFunctionType::None,
                pot_scale_int16: true,
            }))),
            OpOptions::Reducer { keep_dims } => Some(BuiltinOptions::ReducerOptions(Box::new(
                schema::ReducerOptions {
                    keep_dims: *keep_dims,
                },
            ))),
        };
        operators.push(schema::Operator {
            opcode_index: index as u32,
            inputs: Some(op.inputs.clone()),
            outputs: Some(op.outputs.clone()),
            builtin_options,
            custom_options: None,
            custom_options_format: schema::CustomOptionsFormat::Flexbuffers,
            mutating_variable_inputs: None,
            intermediates: None,
            large_custom_options_offset: 0,
            large_custom_options_size: 0,
        });
    }
    let operator_codes: Vec<schema::OperatorCode> = codes
        .iter()
        .map(|&(code, version)| schema::OperatorCode {
            // Codes above 127 live only in builtin_code; the byte field saturates.
            deprecated_builtin_code: code.min(127) as i8,
            custom_code: None,
            version,
            builtin_code: code,
        })
        .collect();
    let tensors: Vec<schema::Tensor> = graph
        .tensors
        .iter()
        .map(|t| schema::Tensor {
            shape: Some(t.shape.clone()),
            type_: t.ty,
            buffer: t.buffer,
            name: Some(t.name.clone()),
            quantization: t.quant.as_ref().map(|q| {
                Box::new(schema::QuantizationParameters {
                    min: q.min_max.map(|m| vec![m.0]),
                    max: q.min_max.map(|m| vec![m.1]),
                    scale: Some(q.scale.clone()),
                    zero_point: Some(q.zero_point.clone()),
                    details: None,
                    quantized_dimension: q.quantized_dimension,
                })
            }),
            is_variable: false,
            sparsity: None,
            shape_signature: None,
            has_rank: false,
        })
        .collect();
    let subgraph = schema::SubGraph {
        tensors: Some(tensors),
        inputs: Some(graph.inputs.clone()),
        outputs: Some(graph.outputs.clone()),
        operators: Some(operators),
        name: Some("main".into()),
        debug_metadata_index: -1,
    };
    let metadata: Vec<schema::Metadata> = graph
        .metadata
        .iter()
        .enumerate()
        .map(|(k, (name, _))| schema::Metadata {
            name: Some(name.clone()),
            buffer: (n_model_buffers + k) as u32,
        })
        .collect();
    let model = schema::Model::create(
        &mut b,
        schema::SCHEMA_VERSION,
        operator_codes,
        vec![subgraph],
        graph.description.as_str(),
        buffers,
        None::<Vec<i32>>,
        metadata,
        None::<Vec<schema::SignatureDef>>,
    );
    let mut bytes = b.finish(model, Some(schema::FILE_IDENTIFIER)).to_vec();
    fix_identifier(&mut bytes);
    bytes
}

/// Puts the root offset at bytes 0..4 and the identifier at 4..8 (see the module docs).
fn fix_identifier(bytes: &mut [u8]) {
    if bytes.len() >= 8 && bytes[0..4] == schema::FILE_IDENTIFIER {
        let off = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) + 4;
        bytes[0..4].copy_from_slice(&off.to_le_bytes());
        bytes[4..8].copy_from_slice(&schema::FILE_IDENTIFIER);
    }
}

/// Reads the file back and checks that every buffer payload starts 16-aligned.
fn check_alignment(bytes: &[u8]) -> Result<(), ConvertError> {
    let err = |message: String| ConvertError::Writer { message };
    let model = schema::ModelRef::read_as_root(bytes)
        .map_err(|e| err(format!("written file does not read back: {e}")))?;
    let buffers = model
        .buffers()
        .map_err(|e| err(e.to_string()))?
        .ok_or_else(|| err("no buffers".into()))?;
    for (i, buf) in buffers.iter().enumerate() {
        let buf = buf.map_err(|e| err(e.to_string()))?;
        if let Some(d) = buf.data().map_err(|e| err(e.to_string()))? {
            let d: &[u8] = d;
            if d.is_empty() {
                continue;
            }
            let at = d.as_ptr() as usize - bytes.as_ptr() as usize;
            if !at.is_multiple_of(PAYLOAD_ALIGN) {
                return Err(err(format!(
                    "buffer {i} payload at byte {at} is not {PAYLOAD_ALIGN}-aligned"
                )));
            }
        }
    }
    Ok(())
}
