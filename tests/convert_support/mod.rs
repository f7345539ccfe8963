//! Shared by the converter tests: the deterministic fixture models, LiteRT and micro runners.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use tflite_rs::convert::{Activation, DenseLayer, LayerNorm, MlpModel, Scaler};
use tflite_rs::micro::{ElementType, Interpreter, Model, ModelError};
use tflite_rs::schema::{self, BuiltinOptions, TensorType};

/// The repository root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// splitmix64: a tiny seeded generator, so the fixtures need no dependency and never change.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn dense(rng: &mut Rng, fan_in: usize, units: usize, activation: Activation) -> DenseLayer {
    let limit = (6.0 / (fan_in + units) as f64).sqrt();
    DenseLayer {
        units,
        activation,
        kernel: (0..fan_in)
            .map(|_| {
                (0..units)
                    .map(|_| rng.uniform(-limit, limit) as f32)
                    .collect()
            })
            .collect(),
        bias: (0..units).map(|_| rng.uniform(-0.1, 0.1) as f32).collect(),
        layer_norm: None,
    }
}

/// `layer` followed by a LayerNormalization with γ in [0.5, 1.5] and β in [−0.3, 0.3].
fn normalised(rng: &mut Rng, mut layer: DenseLayer, epsilon: f32) -> DenseLayer {
    let n = layer.units;
    layer.layer_norm = Some(LayerNorm {
        gamma: (0..n).map(|_| rng.uniform(0.5, 1.5) as f32).collect(),
        beta: (0..n).map(|_| rng.uniform(-0.3, 0.3) as f32).collect(),
        epsilon,
        activation: Activation::Linear,
    });
    layer
}

fn names(prefix: &str, n: usize) -> Vec<String> {
    (0..n).map(|i| format!("{prefix}{i}")).collect()
}

fn scaler(rng: &mut Rng, n: usize) -> Scaler {
    Scaler {
        mean: (0..n).map(|_| rng.uniform(-2.0, 3.0)).collect(),
        scale: (0..n).map(|_| rng.uniform(0.5, 4.0)).collect(),
    }
}

/// The fixture models of fixtures/models/json/, by file stem. Together they use every
/// activation, with and without scalers, and a non-linear last layer under an output scaler.
/// Models with log_softmax, HARD_SWISH, ELU or selu have no 16x8 form (the converter refuses
/// them in that mode, naming the activation): see [`has_int16x8`].
pub fn fixture_models() -> Vec<(&'static str, MlpModel)> {
    let mut out = Vec::new();
    let mut rng = Rng::new(1);
    out.push((
        "linear_2x3",
        MlpModel {
            inputs: names("x", 3),
            outputs: names("y", 2),
            layers: vec![dense(&mut rng, 3, 2, Activation::Linear)],
            input_scaler: None,
            output_scaler: None,
        },
    ));
    let mut rng = Rng::new(2);
    out.push((
        "all_activations",
        MlpModel {
            inputs: names("x", 4),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 4, 12, Activation::Relu),
                dense(&mut rng, 12, 10, Activation::Relu6),
                dense(&mut rng, 10, 8, Activation::Tanh),
                dense(&mut rng, 8, 6, Activation::Sigmoid),
                dense(&mut rng, 6, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 4)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(3);
    out.push((
        "tanh_output_scaled",
        MlpModel {
            inputs: names("x", 5),
            outputs: names("y", 2),
            layers: vec![
                dense(&mut rng, 5, 16, Activation::Relu),
                dense(&mut rng, 16, 2, Activation::Tanh),
            ],
            input_scaler: Some(scaler(&mut rng, 5)),
            output_scaler: Some(scaler(&mut rng, 2)),
        },
    ));
    let mut rng = Rng::new(4);
    out.push((
        "sigmoid_relu6",
        MlpModel {
            inputs: names("x", 6),
            outputs: names("y", 4),
            layers: vec![
                dense(&mut rng, 6, 24, Activation::Sigmoid),
                dense(&mut rng, 24, 20, Activation::Relu6),
                dense(&mut rng, 20, 4, Activation::Linear),
            ],
            input_scaler: None,
            output_scaler: Some(scaler(&mut rng, 4)),
        },
    ));
    let mut rng = Rng::new(6);
    out.push((
        "classifier_softmax",
        MlpModel {
            inputs: names("x", 6),
            outputs: names("p", 5),
            layers: vec![
                dense(&mut rng, 6, 24, Activation::Relu),
                dense(&mut rng, 24, 16, Activation::Relu),
                dense(&mut rng, 16, 5, Activation::Softmax),
            ],
            input_scaler: Some(scaler(&mut rng, 6)),
            output_scaler: None,
        },
    ));
    let mut rng = Rng::new(7);
    out.push((
        "smooth_activations",
        MlpModel {
            inputs: names("x", 5),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 5, 20, Activation::Gelu),
                dense(&mut rng, 20, 16, Activation::HardSwish),
                dense(&mut rng, 16, 12, Activation::GeluTanh),
                dense(&mut rng, 12, 8, Activation::Exponential),
                dense(&mut rng, 8, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 5)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(8);
    out.push((
        "silu_output_scaled",
        MlpModel {
            inputs: names("x", 4),
            outputs: names("y", 2),
            layers: vec![
                dense(&mut rng, 4, 16, Activation::Silu),
                dense(&mut rng, 16, 12, Activation::Silu),
                dense(&mut rng, 12, 2, Activation::Silu),
            ],
            input_scaler: Some(scaler(&mut rng, 4)),
            output_scaler: Some(scaler(&mut rng, 2)),
        },
    ));
    let mut rng = Rng::new(9);
    out.push((
        "leaky_relu_scaled",
        MlpModel {
            inputs: names("x", 5),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 5, 16, Activation::LeakyRelu(0.2)),
                dense(&mut rng, 16, 12, Activation::LeakyRelu(0.05)),
                dense(&mut rng, 12, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 5)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(10);
    out.push((
        "elu_scaled",
        MlpModel {
            inputs: names("x", 4),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 4, 16, Activation::Elu),
                dense(&mut rng, 16, 8, Activation::Elu),
                dense(&mut rng, 8, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 4)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(11);
    out.push((
        "classifier_log_softmax",
        MlpModel {
            inputs: names("x", 6),
            outputs: names("log_p", 5),
            layers: vec![
                dense(&mut rng, 6, 24, Activation::Relu),
                dense(&mut rng, 24, 16, Activation::Tanh),
                dense(&mut rng, 16, 5, Activation::LogSoftmax),
            ],
            input_scaler: Some(scaler(&mut rng, 6)),
            output_scaler: None,
        },
    ));
    let mut rng = Rng::new(13);
    let layers = vec![
        dense(&mut rng, 6, 24, Activation::Relu),
        dense(&mut rng, 24, 16, Activation::Tanh),
        dense(&mut rng, 16, 3, Activation::Linear),
    ];
    let mut it = layers.into_iter();
    let (a, b, c) = (it.next().unwrap(), it.next().unwrap(), it.next().unwrap());
    out.push((
        "layer_norm_scaled",
        MlpModel {
            inputs: names("x", 6),
            outputs: names("y", 3),
            // A LayerNormalization after each layer: the first with ε 1e-5 (their β fold into
            // the next bias), the last one's β an ADD, then the output scaler's diagonal
            // layer. Its float16 file (weights behind DEQUANTIZE) has 38 operators.
            layers: vec![
                normalised(&mut rng, a, 1e-5),
                normalised(&mut rng, b, 1e-3),
                normalised(&mut rng, c, 1e-3),
            ],
            input_scaler: Some(scaler(&mut rng, 6)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(14);
    let plain = [
        dense(&mut rng, 6, 16, Activation::Linear),
        dense(&mut rng, 16, 12, Activation::Linear),
        dense(&mut rng, 12, 8, Activation::Relu),
        dense(&mut rng, 8, 3, Activation::Linear),
    ];
    // Keras' Dense → LayerNormalization → activation: each normalisation's own activation
    // (its β kept: it cannot fold through the activation), the last one the graph's output.
    let after = [
        Activation::Relu,
        Activation::LeakyRelu(0.1),
        Activation::Sigmoid,
        Activation::Tanh,
    ];
    let layers = plain
        .into_iter()
        .zip(after)
        .map(|(l, a)| {
            let mut l = normalised(&mut rng, l, 1e-3);
            if let Some(n) = l.layer_norm.as_mut() {
                n.activation = a;
            }
            l
        })
        .collect();
    out.push((
        "layer_norm_activations",
        MlpModel {
            inputs: names("x", 6),
            outputs: names("y", 3),
            layers,
            input_scaler: Some(scaler(&mut rng, 6)),
            output_scaler: None,
        },
    ));
    let mut rng = Rng::new(12);
    out.push((
        "selu_scaled",
        MlpModel {
            inputs: names("x", 5),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 5, 16, Activation::Selu),
                dense(&mut rng, 16, 12, Activation::Selu),
                dense(&mut rng, 12, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 5)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    let mut rng = Rng::new(5);
    out.push((
        "kinematics_small",
        MlpModel {
            inputs: ["x", "y", "z", "b", "d", "h"].map(String::from).to_vec(),
            outputs: ["theta0", "theta1", "theta2", "theta3"]
                .map(String::from)
                .to_vec(),
            layers: vec![
                dense(&mut rng, 6, 32, Activation::Relu),
                dense(&mut rng, 32, 16, Activation::Relu),
                dense(&mut rng, 16, 4, Activation::Linear),
            ],
            input_scaler: Some(Scaler {
                mean: vec![2.0, 2.0, 1.5, 4.0, 4.0, 3.5],
                scale: vec![1.5, 1.5, 1.2, 1.7, 1.7, 1.5],
            }),
            output_scaler: Some(Scaler {
                mean: vec![134.6, 178.6, 219.6, 178.6],
                scale: vec![200.8, 199.5, 198.4, 199.5],
            }),
        },
    ));
    // GELU (both forms) and the exponential, which have int16 kernels (16x8 too).
    let mut rng = Rng::new(17);
    out.push((
        "gelu_exponential",
        MlpModel {
            inputs: names("x", 5),
            outputs: names("y", 3),
            layers: vec![
                dense(&mut rng, 5, 24, Activation::Gelu),
                dense(&mut rng, 24, 16, Activation::GeluTanh),
                dense(&mut rng, 16, 8, Activation::Exponential),
                dense(&mut rng, 8, 3, Activation::Linear),
            ],
            input_scaler: Some(scaler(&mut rng, 5)),
            output_scaler: Some(scaler(&mut rng, 3)),
        },
    ));
    // A layer of pruned units (every weight zero) with biases near 10^-10: its output range is
    // almost nothing, so its integer output step is tiny beside the input's (16x8: widened
    // until TFLite's requantization ratio stays below 2^30).
    let mut rng = Rng::new(18);
    let mut pruned = dense(&mut rng, 5, 3, Activation::Relu);
    pruned.kernel = vec![vec![0.0; 3]; 5];
    pruned.bias = vec![1.0e-10, 0.0, 5.0e-11];
    out.push((
        "pruned_tiny_bias",
        MlpModel {
            inputs: names("x", 3),
            outputs: names("y", 2),
            layers: vec![
                dense(&mut rng, 3, 5, Activation::Relu),
                pruned,
                dense(&mut rng, 3, 2, Activation::Linear),
            ],
            input_scaler: None,
            output_scaler: None,
        },
    ));
    out
}

/// Whether an activation has no 16x8 form: log_softmax, HARD_SWISH, ELU and selu (TFLite has
/// no int16 kernels for them or, for selu, its GREATER and SELECT_V2). The converter must
/// refuse these in `int16x8`, naming the layer.
pub fn lacks_int16_kernel(act: Activation) -> bool {
    matches!(
        act,
        Activation::LogSoftmax | Activation::HardSwish | Activation::Elu | Activation::Selu
    )
}

/// Whether a fixture model has a 16x8 form (every activation has int16 kernels).
pub fn has_int16x8(model: &MlpModel) -> bool {
    !model
        .layers
        .iter()
        .any(|l| lacks_int16_kernel(l.activation) || l.layer_norm.is_some())
}

/// Input rows for a model: uniform in a box around its input scaler (or [−2, 2]).
pub fn input_rows(model: &MlpModel, n: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            (0..model.inputs.len())
                .map(|i| match &model.input_scaler {
                    Some(sc) => (sc.mean[i] + sc.scale[i] * rng.uniform(-1.7, 1.7)) as f32,
                    None => rng.uniform(-2.0, 2.0) as f32,
                })
                .collect()
        })
        .collect()
}

/// The Python with ai-edge-litert: $TFLITE_RS_PYTHON or .venv/bin/python. Fails (never
/// skips) when it is missing.
pub fn python() -> PathBuf {
    let p = std::env::var_os("TFLITE_RS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "{} not found: the interop tests need the official TFLite runtime; run `bash .ci/setup` (or set TFLITE_RS_PYTHON)",
        p.display()
    );
    p
}

/// What LiteRT reports for one model and a batch of rows.
pub struct LiteRtRun {
    pub input_dtype: String,
    pub output_dtype: String,
    pub outputs: Vec<Vec<f64>>,
    /// The op resolver that ran it: `BUILTIN_REF` (the reference kernels), or
    /// `BUILTIN_WITHOUT_DEFAULT_DELEGATES` for an operator the reference set does not register.
    pub resolver: String,
}

/// Runs `bytes` in LiteRT with the reference kernels (tests/litert/run_tflite.py).
pub fn litert(bytes: &[u8], rows: &[Vec<f64>]) -> LiteRtRun {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.tflite");
    std::fs::write(&path, bytes).unwrap();
    let mut child = Command::new(python())
        .arg(root().join("tests/litert/run_tflite.py"))
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the LiteRT runner");
    let input = serde_json::to_string(rows).unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "LiteRT failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    LiteRtRun {
        resolver: v["resolver"].as_str().unwrap().to_string(),
        input_dtype: v["input_dtype"].as_str().unwrap().to_string(),
        output_dtype: v["output_dtype"].as_str().unwrap().to_string(),
        outputs: v["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_array().unwrap().iter().map(output_value).collect())
            .collect(),
    }
}

/// One output value of run_tflite.py: a number, a bool (as 0 or 1), or "nan", "inf", "-inf"
/// for the non-finite.
fn output_value(x: &serde_json::Value) -> f64 {
    x.as_f64()
        .or_else(|| x.as_bool().map(|b| f64::from(u8::from(b))))
        .or_else(|| x.as_str().and_then(|s| s.parse().ok()))
        .unwrap_or_else(|| panic!("not an output value: {x}"))
}

/// Runs many models in one LiteRT process (`run_tflite.py --batch`).
pub fn litert_batch(jobs: &[(Vec<u8>, Vec<Vec<f64>>)]) -> Vec<LiteRtRun> {
    let dir = tempfile::tempdir().unwrap();
    let mut spec = Vec::new();
    for (k, (bytes, rows)) in jobs.iter().enumerate() {
        let path = dir.path().join(format!("m{k}.tflite"));
        std::fs::write(&path, bytes).unwrap();
        spec.push(serde_json::json!({"model": path, "rows": rows}));
    }
    let mut child = Command::new(python())
        .arg(root().join("tests/litert/run_tflite.py"))
        .arg("--batch")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the LiteRT runner");
    let input = serde_json::to_string(&spec).unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "LiteRT failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| LiteRtRun {
            resolver: r["resolver"].as_str().unwrap().to_string(),
            input_dtype: r["input_dtype"].as_str().unwrap().to_string(),
            output_dtype: r["output_dtype"].as_str().unwrap().to_string(),
            outputs: r["outputs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|row| row.as_array().unwrap().iter().map(output_value).collect())
                .collect(),
        })
        .collect()
}

/// One tensor of a test model: shape, type, quantization (scale, zero point), constant data.
pub struct Spec {
    pub shape: Vec<i32>,
    pub ty: TensorType,
    pub quant: Option<(f32, i64)>,
    pub data: Option<Vec<u8>>,
}

pub fn f32_spec(shape: &[i32]) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty: TensorType::Float32,
        quant: None,
        data: None,
    }
}

pub fn i8_spec(shape: &[i32], scale: f32, zero_point: i64) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty: TensorType::Int8,
        quant: Some((scale, zero_point)),
        data: None,
    }
}

/// A one-operator model (operator `code` at `version`) over `tensors`: the operator reads
/// `op_inputs` and writes the last tensor, the graph's output; tensors with data are constants
/// and the first input without data is the graph's input.
pub fn op_model(
    code: i32,
    version: i32,
    opts: Option<BuiltinOptions>,
    tensors: Vec<Spec>,
    op_inputs: &[i32],
    description: &str,
) -> Vec<u8> {
    let output = tensors.len() as i32 - 1;
    let mut buffers = vec![schema::Buffer::default()];
    let mut input = None;
    let tensors: Vec<schema::Tensor> = tensors
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            let buffer = match s.data {
                Some(d) => {
                    buffers.push(schema::Buffer {
                        data: Some(d),
                        offset: 0,
                        size: 0,
                    });
                    (buffers.len() - 1) as u32
                }
                None => {
                    if op_inputs.contains(&(i as i32)) && input.is_none() {
                        input = Some(i as i32);
                    }
                    0
                }
            };
            schema::Tensor {
                shape: Some(s.shape),
                type_: s.ty,
                buffer,
                name: Some(format!("t{i}")),
                quantization: s.quant.map(|(scale, zp)| {
                    Box::new(schema::QuantizationParameters {
                        min: None,
                        max: None,
                        scale: Some(vec![scale]),
                        zero_point: Some(vec![zp]),
                        details: None,
                        quantized_dimension: 0,
                    })
                }),
                is_variable: false,
                sparsity: None,
                shape_signature: None,
                has_rank: false,
            }
        })
        .collect();
    let operator = schema::Operator {
        opcode_index: 0,
        inputs: Some(op_inputs.to_vec()),
        outputs: Some(vec![output]),
        builtin_options: opts,
        custom_options: None,
        custom_options_format: schema::CustomOptionsFormat::Flexbuffers,
        mutating_variable_inputs: None,
        intermediates: None,
        large_custom_options_offset: 0,
        large_custom_options_size: 0,
    };
    let m = schema::Model {
        version: 3,
        operator_codes: Some(vec![schema::OperatorCode {
            deprecated_builtin_code: code.min(127) as i8,
            custom_code: None,
            version,
            builtin_code: code,
        }]),
        subgraphs: Some(vec![schema::SubGraph {
            tensors: Some(tensors),
            inputs: Some(vec![input.expect("one input")]),
            outputs: Some(vec![output]),
            operators: Some(vec![operator]),
            name: Some("main".into()),
            debug_metadata_index: -1,
        }]),
        description: Some(description.into()),
        buffers: Some(buffers),
        metadata_buffer: None,
        metadata: None,
        signature_defs: None,
    };
    write_owned(&m)
}

/// A .tflite file as planus's owned object tree (for tests that edit real models).
pub fn read_owned(bytes: &[u8]) -> tflite_rs::schema::Model {
    use planus::ReadAsRoot;
    let root = tflite_rs::schema::ModelRef::read_as_root(bytes).unwrap();
    tflite_rs::schema::Model::try_from(root).unwrap()
}

/// The owned tree written back as a .tflite file.
pub fn write_owned(model: &tflite_rs::schema::Model) -> Vec<u8> {
    let id = tflite_rs::schema::FILE_IDENTIFIER;
    let mut b = planus::Builder::new();
    let mut bytes = b.finish(model, Some(id)).to_vec();
    // planus 1.3 writes [identifier][root offset]; TFLite wants them the other way round.
    let off = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) + 4;
    bytes[0..4].copy_from_slice(&off.to_le_bytes());
    bytes[4..8].copy_from_slice(&id);
    bytes
}

/// Why the loader refuses a model (its `ModelError` as text); panics, with the model's
/// `inspect` text, if it loads.
pub fn refused(bytes: &[u8]) -> String {
    match Model::from_bytes(bytes) {
        Ok(_) => panic!(
            "loaded: {}",
            tflite_rs::convert::inspect::inspect(bytes)
                .map(|r| r.to_text())
                .unwrap_or_default()
        ),
        Err(e) => e.to_string(),
    }
}

/// Little-endian float32 bytes, as a constant tensor's buffer holds them.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// `tflite_rs::micro`'s output 0 for each row of input 0 (floats, or int8 or int16 values), as
/// f64.
pub fn micro_outputs(bytes: &[u8], rows: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, ModelError> {
    let model = Model::from_bytes(bytes)?;
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).unwrap();
    let mut out = Vec::new();
    for row in rows {
        match model.input(0).unwrap().element_type() {
            ElementType::I8 => {
                for (d, &v) in interp.input_i8_mut(0).unwrap().iter_mut().zip(row) {
                    *d = v as i8;
                }
            }
            ElementType::I16 => {
                for (d, &v) in interp.input_i16_mut(0).unwrap().iter_mut().zip(row) {
                    *d = v as i16;
                }
            }
            ElementType::U8 => {
                for (d, &v) in interp.input_u8_mut(0).unwrap().iter_mut().zip(row) {
                    *d = v as u8;
                }
            }
            ElementType::Bool => {
                for (d, &v) in interp.input_bytes_mut(0).unwrap().iter_mut().zip(row) {
                    *d = u8::from(v != 0.0);
                }
            }
            _ => {
                for (d, &v) in interp.input_f32_mut(0).unwrap().iter_mut().zip(row) {
                    *d = v as f32;
                }
            }
        }
        interp.invoke().unwrap();
        out.push(match model.output(0).unwrap().element_type() {
            ElementType::I8 => interp
                .output_i8(0)
                .unwrap()
                .iter()
                .map(|&v| f64::from(v))
                .collect(),
            ElementType::I16 => interp
                .output_i16(0)
                .unwrap()
                .iter()
                .map(|&v| f64::from(v))
                .collect(),
            ElementType::U8 => interp
                .output_u8(0)
                .unwrap()
                .iter()
                .map(|&v| f64::from(v))
                .collect(),
            ElementType::I32 => interp
                .output_bytes(0)
                .unwrap()
                .chunks_exact(4)
                .map(|v| f64::from(i32::from_le_bytes([v[0], v[1], v[2], v[3]])))
                .collect(),
            // A bool as 0 or 1, as `output_value` reads LiteRT's.
            ElementType::Bool => interp
                .output_bytes(0)
                .unwrap()
                .iter()
                .map(|&v| f64::from(u8::from(v != 0)))
                .collect(),
            _ => interp
                .output_f32(0)
                .unwrap()
                .iter()
                .map(|&v| f64::from(v))
                .collect(),
        });
    }
    Ok(out)
}
