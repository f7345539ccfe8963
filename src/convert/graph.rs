//! The lowered graph: tensors, buffers and operators as they will appear in the file, built
//! from a [`FoldedNet`] for one quantization mode. The writer only serialises this.

use half::f16;

use super::fold::FoldedNet;
use super::layer_norm;
use super::model_json::Activation;
use super::quant::{self, ActivationQuant};
use super::{ConvertError, IoType, Quantize};
use crate::schema::{ActivationFunctionType, BuiltinOperator, TensorType};

/// Quantization of one tensor as stored in the file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TensorQuant {
    pub scale: Vec<f32>,
    pub zero_point: Vec<i64>,
    pub quantized_dimension: i32,
    /// Calibrated range, recorded for activations (as the official converter does).
    pub min_max: Option<(f32, f32)>,
}

/// One tensor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TensorDef {
    pub name: String,
    pub shape: Vec<i32>,
    pub ty: TensorType,
    /// Index into `Graph::buffers` (0 = no data).
    pub buffer: u32,
    pub quant: Option<TensorQuant>,
}

/// Builtin options of an operator.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum OpOptions {
    None,
    FullyConnected {
        activation: ActivationFunctionType,
        asymmetric_quantize_inputs: bool,
    },
    Quantize,
    Dequantize,
    Softmax {
        beta: f32,
    },
    Gelu {
        approximate: bool,
    },
    /// MUL with no fused activation.
    Mul,
    /// SUB with no fused activation.
    Sub,
    /// ADD with no fused activation.
    Add,
    /// MEAN's `ReducerOptions`.
    Reducer {
        keep_dims: bool,
    },
    LeakyRelu {
        alpha: f32,
    },
}

/// One operator.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OpDef {
    pub code: BuiltinOperator,
    pub version: i32,
    pub inputs: Vec<i32>,
    pub outputs: Vec<i32>,
    pub options: OpOptions,
}

/// A whole single-subgraph model.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Graph {
    pub tensors: Vec<TensorDef>,
    /// `buffers[0]` is the empty sentinel.
    pub buffers: Vec<Vec<u8>>,
    pub ops: Vec<OpDef>,
    pub inputs: Vec<i32>,
    pub outputs: Vec<i32>,
    pub description: String,
    /// (name, payload) pairs; each payload gets its own buffer.
    pub metadata: Vec<(String, Vec<u8>)>,
}

impl Graph {
    fn new() -> Graph {
        Graph {
            tensors: Vec::new(),
            buffers: vec![Vec::new()],
            ops: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            description: String::new(),
            metadata: Vec::new(),
        }
    }

    pub(crate) fn tensor(
        &mut self,
        name: String,
        shape: Vec<i32>,
        ty: TensorType,
        data: Option<Vec<u8>>,
        quant: Option<TensorQuant>,
    ) -> i32 {
        let buffer = match data {
            Some(d) => {
                self.buffers.push(d);
                (self.buffers.len() - 1) as u32
            }
            None => 0,
        };
        self.tensors.push(TensorDef {
            name,
            shape,
            ty,
            buffer,
            quant,
        });
        (self.tensors.len() - 1) as i32
    }

    pub(crate) fn op(
        &mut self,
        code: BuiltinOperator,
        version: i32,
        inputs: Vec<i32>,
        outputs: Vec<i32>,
        options: OpOptions,
    ) {
        self.ops.push(OpDef {
            code,
            version,
            inputs,
            outputs,
            options,
        });
    }
}

pub(crate) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn f16_bytes(v: &[f32]) -> Vec<u8> {
    v.iter()
        .flat_map(|&x| f16::from_f32(x).to_le_bytes())
        .collect()
}

pub(crate) fn i8_bytes(v: &[i8]) -> Vec<u8> {
    v.iter().map(|&x| x as u8).collect()
}

fn i32_bytes(v: &[i32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn i64_bytes(v: &[i64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn dim(n: usize, what: &str) -> Result<i32, ConvertError> {
    i32::try_from(n).map_err(|_| ConvertError::TooLarge {
        what: format!("{what} has {n} elements"),
    })
}

pub(crate) fn act_quant(q: &ActivationQuant) -> TensorQuant {
    TensorQuant {
        scale: vec![q.scale],
        zero_point: vec![i64::from(q.zero_point)],
        quantized_dimension: 0,
        min_max: Some((q.min, q.max)),
    }
}

/// TFLite's fixed output quantization of int16 TANH, LOGISTIC and SOFTMAX: 2^-15, zero point
/// 0 (the runtimes refuse any other).
fn fixed_output_quant_i16(code: BuiltinOperator) -> ActivationQuant {
    ActivationQuant {
        scale: 1.0 / 32768.0,
        zero_point: 0,
        min: if code == BuiltinOperator::Tanh {
            -1.0
        } else {
            0.0
        },
        max: 32767.0 / 32768.0,
    }
}

/// TFLite's fixed output quantization of int8 TANH (1/128, 0), LOGISTIC and SOFTMAX
/// (1/256, −128) and LOG_SOFTMAX (16/256, 127: −255/16 to 0).
pub(crate) fn fixed_output_quant(code: BuiltinOperator) -> ActivationQuant {
    match code {
        BuiltinOperator::LogSoftmax => ActivationQuant {
            scale: 16.0 / 256.0,
            zero_point: 127,
            min: -255.0 / 16.0,
            max: 0.0,
        },
        BuiltinOperator::Tanh => ActivationQuant {
            scale: 1.0 / 128.0,
            zero_point: 0,
            min: -1.0,
            max: 127.0 / 128.0,
        },
        _ => ActivationQuant {
            scale: 1.0 / 256.0,
            zero_point: -128,
            min: 0.0,
            max: 255.0 / 256.0,
        },
    }
}

/// How an activation is expressed: fused into the FULLY_CONNECTED, or after it.
#[derive(Debug, Clone, PartialEq)]
enum Lowered {
    Fused(ActivationFunctionType),
    /// One operator on the FC's output. `fixed`: its integer output quantization is TFLite's
    /// fixed one (TANH, LOGISTIC, SOFTMAX); otherwise it is calibrated.
    Op {
        code: BuiltinOperator,
        options: OpOptions,
        tag: &'static str,
        fixed: bool,
    },
    /// `x · LOGISTIC(x)`: LOGISTIC, then MUL of the FC's output by it (TensorFlow's lowering
    /// of Keras' silu).
    Silu,
    /// Keras' selu, `x > 0 ? λ·x : λα·(e^x − 1)`, as TensorFlow writes it: GREATER than a
    /// constant 0 (a bool tensor), MUL by λ, EXP, SUB 1, MUL by λα, SELECT_V2. (ELU would
    /// save an operator, but LiteRT's reference kernels have none.)
    Selu,
}

fn lower_activation(act: Activation) -> Lowered {
    let op = |code, options, tag, fixed| Lowered::Op {
        code,
        options,
        tag,
        fixed,
    };
    match act {
        Activation::Linear => Lowered::Fused(ActivationFunctionType::None),
        Activation::Relu => Lowered::Fused(ActivationFunctionType::Relu),
        Activation::Relu6 => Lowered::Fused(ActivationFunctionType::Relu6),
        Activation::Tanh => op(BuiltinOperator::Tanh, OpOptions::None, "tanh", true),
        Activation::Sigmoid => op(BuiltinOperator::Logistic, OpOptions::None, "sigmoid", true),
        Activation::Softmax => op(
            BuiltinOperator::Softmax,
            OpOptions::Softmax { beta: 1.0 },
            "softmax",
            true,
        ),
        Activation::LogSoftmax => op(
            BuiltinOperator::LogSoftmax,
            OpOptions::None,
            "log_softmax",
            true,
        ),
        Activation::Gelu | Activation::GeluTanh => op(
            BuiltinOperator::Gelu,
            OpOptions::Gelu {
                approximate: act == Activation::GeluTanh,
            },
            "gelu",
            false,
        ),
        Activation::HardSwish => op(
            BuiltinOperator::HardSwish,
            OpOptions::None,
            "hard_swish",
            false,
        ),
        Activation::Exponential => op(BuiltinOperator::Exp, OpOptions::None, "exp", false),
        Activation::Elu => op(BuiltinOperator::Elu, OpOptions::None, "elu", false),
        Activation::LeakyRelu(alpha) => op(
            BuiltinOperator::LeakyRelu,
            OpOptions::LeakyRelu { alpha },
            "leaky_relu",
            false,
        ),
        Activation::Silu => Lowered::Silu,
        Activation::Selu => Lowered::Selu,
    }
}

/// Why an activation cannot be lowered to int16 activations (16x8): TFLite has no int16
/// kernel for it (LOG_SOFTMAX, HARD_SWISH, ELU; selu's GREATER and SELECT_V2). GELU and EXP
/// have one (LiteRT's 513-entry tables).
fn int16_refusal(act: Activation) -> Option<&'static str> {
    match act {
        Activation::LogSoftmax => Some("TFLite's LOG_SOFTMAX has no int16 kernel"),
        Activation::HardSwish => Some("TFLite's HARD_SWISH has no int16 kernel"),
        Activation::Elu => Some("TFLite's ELU has no int16 kernel"),
        Activation::Selu => Some(
            "selu is lowered to GREATER, EXP and SELECT_V2, and TFLite's GREATER and SELECT_V2 \
             have no int16 kernels",
        ),
        _ => None,
    }
}

/// Calibration ranges: per layer, the FC output (after a fused activation, before a separate
/// one) and the layer output; plus the input.
struct Ranges {
    input: (f64, f64),
    fc_out: Vec<(f64, f64)>,
    out: Vec<(f64, f64)>,
    /// A LayerNormalization's tensors, after the layer's activation.
    norm: Vec<layer_norm::NormRanges>,
}

fn calibrate(net: &FoldedNet, rows: &[Vec<f64>]) -> Ranges {
    let n = net.layers.len();
    let mut input = (f64::INFINITY, f64::NEG_INFINITY);
    let mut fc_out = vec![(f64::INFINITY, f64::NEG_INFINITY); n];
    let mut out = fc_out.clone();
    let mut norm = vec![layer_norm::EMPTY_RANGES; n];
    let widen = |r: &mut (f64, f64), v: &[f64]| {
        for &x in v {
            r.0 = r.0.min(x);
            r.1 = r.1.max(x);
        }
    };
    // The FC's own output: ReLU/ReLU6 are fused into it, the others follow it.
    let fused: Vec<bool> = net
        .layers
        .iter()
        .map(|l| matches!(lower_activation(l.activation), Lowered::Fused(_)))
        .collect();
    for row in rows {
        widen(&mut input, row);
        let mut x = row.clone();
        for (k, l) in net.layers.iter().enumerate() {
            let mut y = l.affine(&x);
            if fused[k] {
                l.activation.apply_row(&mut y);
            }
            widen(&mut fc_out[k], &y);
            if !fused[k] {
                l.activation.apply_row(&mut y);
            }
            widen(&mut out[k], &y);
            if let Some(ln) = &l.layer_norm {
                layer_norm::calibrate_row(ln, &mut y, &mut norm[k]);
            }
            x = y;
        }
    }
    Ranges {
        input,
        fc_out,
        out,
        norm,
    }
}

/// The per-tensor check every TFLite runtime makes before it runs an int8 FULLY_CONNECTED
/// (ours in `micro::model`, LiteRT's `GetQuantizedConvolutionMultipler`):
/// `|s_x·s_w − s_b| / s_y ≤ 0.02`, in f64. The bias scale is the float32 rounding of the
/// product, so the check fails only when `s_x·s_w / s_y` is so large that float32's
/// rounding error alone exceeds 2 % of an output step. Per-channel weights are not checked
/// by the runtimes, so not here either.
fn check_bias_scale(
    layer: usize,
    input_scale: f32,
    weight_scales: &[f32],
    bias_scales: &[f32],
    output_scale: f32,
) -> Result<(), ConvertError> {
    let (&[s_w], &[s_b]) = (weight_scales, bias_scales) else {
        return Ok(());
    };
    let product = f64::from(input_scale) * f64::from(s_w);
    let diff = (product - f64::from(s_b)).abs();
    // Written so that a NaN ratio fails too.
    if diff / f64::from(output_scale) <= 0.02 {
        Ok(())
    } else {
        Err(ConvertError::BiasScaleMismatch {
            layer,
            product,
            bias_scale: s_b,
            output_scale,
        })
    }
}

/// The finest int8 input step the converter gives a SOFTMAX: TFLite refuses `β·s_in·2^26 ≤ 1`.
const SOFTMAX_MIN_INPUT_SCALE: f64 = 1.0 / (1u64 << 25) as f64;

/// The largest magnitude a 16x8 FC output keeps when an int16 TANH or LOGISTIC reads it.
const INT16_SIGMOID_INPUT_BOUND: f64 = 16.0;

/// Options the lowering needs (already validated by `convert`).
pub(crate) struct LowerOptions<'a> {
    pub quantize: Quantize,
    pub per_tensor: bool,
    pub io: IoType,
    /// Calibration rows in the deployed network's input units (int8 and int16x8 only).
    pub calibration: &'a [Vec<f64>],
}

/// A 16x8 FULLY_CONNECTED's output parameters: `q`, or where its step is so fine that some
/// `s_x · s_w / s_y` reaches 2^30 (the most TFLite's int16 requantization takes; the
/// interpreter refuses more), the range widened about 0 to the finest step that keeps every
/// ratio below it: a layer of pruned units with biases near 10^-10, say. Refused instead where
/// the widened step would leave the calibrated range fewer than 255 steps (worse than int8; a
/// weight far beyond the layer's outputs) or, before a TANH or LOGISTIC (`saturating`), pass
/// their ±16.
fn int16_fc_output_quant(
    q: quant::ActivationQuant,
    (lo, hi): (f64, f64),
    s_x: f32,
    s_w: &[f32],
    saturating: bool,
    layer: usize,
) -> Result<quant::ActivationQuant, ConvertError> {
    let max_w = f64::from(s_w.iter().fold(0f32, |m, &s| m.max(s)));
    // 2^-30, with a margin for the scale's rounding to f32.
    let min_scale = f64::from(s_x) * max_w / 1_073_741_824.0 * (1.0 + 1e-4);
    if f64::from(q.scale) >= min_scale {
        return Ok(q);
    }
    let bound = min_scale * 32767.0;
    if (-lo).max(hi) < 255.0 * min_scale || saturating && bound > INT16_SIGMOID_INPUT_BOUND {
        return Err(ConvertError::Int16Requantization {
            layer,
            ratio: f64::from(s_x) * max_w / f64::from(q.scale),
        });
    }
    Ok(quant::activation_quant_i16(lo, hi.max(bound)))
}

/// Lowers the network to a graph for the given mode.
pub(crate) fn lower(net: &FoldedNet, opts: &LowerOptions<'_>) -> Result<Graph, ConvertError> {
    let mut g = Graph::new();
    let n_in = dim(net.input_width(), "the input")?;
    // Integer activations: int8 (`int8`) or int16 with int8 weights (`int16x8`).
    let int16 = opts.quantize == Quantize::Int16x8;
    let integer = opts.quantize == Quantize::Int8 || int16;
    let (act_type, act_tag) = if int16 {
        (TensorType::Int16, "int16")
    } else {
        (TensorType::Int8, "int8")
    };
    let activation_quant = |lo: f64, hi: f64| {
        if int16 {
            quant::activation_quant_i16(lo, hi)
        } else {
            quant::activation_quant(lo, hi)
        }
    };
    let ranges = if integer {
        Some(calibrate(net, opts.calibration))
    } else {
        None
    };
    // Integer input and output tensors (int8 for int8, int16 for int16x8): no QUANTIZE in
    // front, no DEQUANTIZE behind.
    let int_io = integer && opts.io != IoType::Float;
    let input_q = match &ranges {
        Some(r) => {
            let q = activation_quant(r.input.0, r.input.1);
            let tensor = if int_io {
                "input".to_string()
            } else {
                format!("input/{act_tag}")
            };
            Some(finite(q, &tensor)?)
        }
        None => None,
    };

    // The graph input.
    let input = g.tensor(
        "input".into(),
        vec![1, n_in],
        if int_io {
            act_type
        } else {
            TensorType::Float32
        },
        None,
        if int_io {
            input_q.as_ref().map(act_quant)
        } else {
            None
        },
    );
    g.inputs.push(input);
    let mut x = input;
    if let (true, false, Some(q)) = (integer, int_io, &input_q) {
        let xq = g.tensor(
            format!("input/{act_tag}"),
            vec![1, n_in],
            act_type,
            None,
            Some(act_quant(q)),
        );
        g.op(
            BuiltinOperator::Quantize,
            1,
            vec![x],
            vec![xq],
            OpOptions::Quantize,
        );
        x = xq;
    }
    let mut x_q = input_q;

    let last = net.layers.len() - 1;
    for (k, l) in net.layers.iter().enumerate() {
        let units = dim(l.units, "a layer")?;
        let fan_in = dim(l.fan_in, "a layer")?;
        dim(l.weights.len(), "a weight matrix")?;
        let lowered = lower_activation(l.activation);
        if let Some(reason) = int16_refusal(l.activation).filter(|_| int16) {
            return Err(ConvertError::UnsupportedActivation {
                layer: k,
                activation: l.activation.name(),
                mode: opts.quantize.name(),
                reason,
            });
        }
        let (fused, separate) = match lowered {
            Lowered::Fused(f) => (f, false),
            _ => (ActivationFunctionType::None, true),
        };
        let name = |s: &str| format!("dense_{k}/{s}");
        let normed = l.layer_norm.is_some();
        if normed && int16 {
            return Err(ConvertError::UnsupportedActivation {
                layer: k,
                activation: "layer_norm",
                mode: opts.quantize.name(),
                reason: "TFLite has no int16 SQUARED_DIFFERENCE (LiteRT fails the invoke on one)",
            });
        }
        let out_name = if k == last && !separate && !integer && !normed {
            "output".to_string()
        } else {
            name("out")
        };
        match opts.quantize {
            Quantize::None | Quantize::Float16 => {
                let (w, b) = if opts.quantize == Quantize::None {
                    let w = g.tensor(
                        name("weights"),
                        vec![units, fan_in],
                        TensorType::Float32,
                        Some(f32_bytes(&l.weights)),
                        None,
                    );
                    let b = g.tensor(
                        name("bias"),
                        vec![units],
                        TensorType::Float32,
                        Some(f32_bytes(&l.bias)),
                        None,
                    );
                    (w, b)
                } else {
                    let w16 = g.tensor(
                        name("weights/f16"),
                        vec![units, fan_in],
                        TensorType::Float16,
                        Some(f16_bytes(&l.weights)),
                        None,
                    );
                    let b16 = g.tensor(
                        name("bias/f16"),
                        vec![units],
                        TensorType::Float16,
                        Some(f16_bytes(&l.bias)),
                        None,
                    );
                    let w = g.tensor(
                        name("weights"),
                        vec![units, fan_in],
                        TensorType::Float32,
                        None,
                        None,
                    );
                    let b = g.tensor(name("bias"), vec![units], TensorType::Float32, None, None);
                    g.op(
                        BuiltinOperator::Dequantize,
                        3,
                        vec![w16],
                        vec![w],
                        OpOptions::Dequantize,
                    );
                    g.op(
                        BuiltinOperator::Dequantize,
                        3,
                        vec![b16],
                        vec![b],
                        OpOptions::Dequantize,
                    );
                    (w, b)
                };
                let y = g.tensor(out_name, vec![1, units], TensorType::Float32, None, None);
                g.op(
                    BuiltinOperator::FullyConnected,
                    1,
                    vec![x, w, b],
                    vec![y],
                    OpOptions::FullyConnected {
                        activation: fused,
                        asymmetric_quantize_inputs: false,
                    },
                );
                x = y;
            }
            Quantize::Int8Weights => {
                let q = quant::quantize_symmetric(&l.weights, l.units, !opts.per_tensor);
                let wq = TensorQuant {
                    zero_point: vec![0; q.scales.len()],
                    scale: q.scales,
                    quantized_dimension: 0,
                    min_max: None,
                };
                let w = g.tensor(
                    name("weights"),
                    vec![units, fan_in],
                    TensorType::Int8,
                    Some(i8_bytes(&q.values)),
                    Some(wq),
                );
                let b = g.tensor(
                    name("bias"),
                    vec![units],
                    TensorType::Float32,
                    Some(f32_bytes(&l.bias)),
                    None,
                );
                let y = g.tensor(out_name, vec![1, units], TensorType::Float32, None, None);
                // Versions as TF assigns them: hybrid asymmetric per-tensor 9, per-channel 12.
                let version = if opts.per_tensor { 9 } else { 12 };
                g.op(
                    BuiltinOperator::FullyConnected,
                    version,
                    vec![x, w, b],
                    vec![y],
                    OpOptions::FullyConnected {
                        activation: fused,
                        asymmetric_quantize_inputs: true,
                    },
                );
                x = y;
            }
            Quantize::Int8 | Quantize::Int16x8 => {
                let ranges = ranges.as_ref().ok_or(ConvertError::MissingCalibration)?;
                let in_q = x_q.ok_or(ConvertError::MissingCalibration)?;
                let mut q = quant::quantize_symmetric(&l.weights, l.units, !opts.per_tensor);
                // int32 biases (int8) are stored as int32 and may need wider weight scales;
                // int64 biases (16x8) hold any trained bias at the product scale.
                let (bias_type, bias_bytes, bscales) = if int16 {
                    let (bq, bscales) = quant::quantize_bias_i64(&l.bias, in_q.scale, &q.scales);
                    (TensorType::Int64, i64_bytes(&bq), bscales)
                } else {
                    quant::fit_bias_range(&mut q, &l.weights, &l.bias, in_q.scale);
                    let (bq, bscales) = quant::quantize_bias(&l.bias, in_q.scale, &q.scales);
                    (TensorType::Int32, i32_bytes(&bq), bscales)
                };
                let (mut lo, mut hi) = ranges.fc_out[k];
                let saturating = matches!(l.activation, Activation::Tanh | Activation::Sigmoid);
                if int16 && saturating {
                    // int16 TANH and LOGISTIC saturate past |x| = 10.7 (their table's end),
                    // and TFLite's kernels cannot rescale an input step over about 1.7·10⁵:
                    // the FC feeding one keeps ±16 at most, losing nothing of the output.
                    // (SOFTMAX depends on the differences of its inputs: its range is kept.)
                    (lo, hi) = (
                        lo.max(-INT16_SIGMOID_INPUT_BOUND),
                        hi.min(INT16_SIGMOID_INPUT_BOUND),
                    );
                }
                let out_q = if !int16 && !l.activation.is_elementwise() {
                    // TFLite's int8 SOFTMAX and LOG_SOFTMAX need β·s_in·2^26 > 1 (β = 1).
                    quant::activation_quant_min_scale(lo, hi, SOFTMAX_MIN_INPUT_SCALE)
                } else {
                    activation_quant(lo, hi)
                };
                let out_q = finite(out_q, &out_name)?;
                check_bias_scale(k, in_q.scale, &q.scales, &bscales, out_q.scale)?;
                // (After the bias check, which a wider output step only relaxes.)
                let out_q = if int16 {
                    let q = int16_fc_output_quant(
                        out_q,
                        (lo, hi),
                        in_q.scale,
                        &q.scales,
                        saturating,
                        k,
                    )?;
                    finite(q, &out_name)?
                } else {
                    out_q
                };
                let nz = q.scales.len();
                let w = g.tensor(
                    name("weights"),
                    vec![units, fan_in],
                    TensorType::Int8,
                    Some(i8_bytes(&q.values)),
                    Some(TensorQuant {
                        zero_point: vec![0; nz],
                        scale: q.scales,
                        quantized_dimension: 0,
                        min_max: None,
                    }),
                );
                let b = g.tensor(
                    name("bias"),
                    vec![units],
                    bias_type,
                    Some(bias_bytes),
                    Some(TensorQuant {
                        zero_point: vec![0; bscales.len()],
                        scale: bscales,
                        quantized_dimension: 0,
                        min_max: None,
                    }),
                );
                let y = g.tensor(
                    name("out"),
                    vec![1, units],
                    act_type,
                    None,
                    Some(act_quant(&out_q)),
                );
                g.op(
                    BuiltinOperator::FullyConnected,
                    4,
                    vec![x, w, b],
                    vec![y],
                    OpOptions::FullyConnected {
                        activation: fused,
                        asymmetric_quantize_inputs: false,
                    },
                );
                x = y;
                x_q = Some(out_q);
            }
        }
        // The activation operator's output: the graph output for a float graph's last layer.
        let act_name = |tag: &str| {
            if k == last && !integer && !normed {
                "output".to_string()
            } else {
                name(tag)
            }
        };
        match lowered {
            Lowered::Fused(_) => {}
            Lowered::Op {
                code,
                options,
                tag,
                fixed,
            } => {
                if integer {
                    let q = if fixed && int16 {
                        fixed_output_quant_i16(code)
                    } else if fixed {
                        fixed_output_quant(code)
                    } else {
                        let ranges = ranges.as_ref().ok_or(ConvertError::MissingCalibration)?;
                        let (lo, hi) = ranges.out[k];
                        let q = match (code, &x_q) {
                            // TFLite's int8 HARD_SWISH needs its output step above the input's
                            // / 128 (an output multiplier below 1); a margin for its rounding.
                            (BuiltinOperator::HardSwish, Some(in_q)) => {
                                let min_scale = f64::from(in_q.scale) / 128.0 * (1.0 + 1e-4);
                                quant::activation_quant_min_scale(lo, hi, min_scale)
                            }
                            // int16 GELU and EXP read LiteRT's 513-entry table over the input's
                            // int16 range, whose entries clamp where the function leaves the
                            // output's range: interpolating towards a clamped entry flattens
                            // the step holding the calibrated maximum (measured: 43 output
                            // steps low). The range holds the function one table step past
                            // the calibrated inputs, within the table.
                            (BuiltinOperator::Gelu | BuiltinOperator::Exp, Some(in_q)) if int16 => {
                                let s = f64::from(in_q.scale);
                                let step = 65535.0 * s / 512.0;
                                let (a, b) = ranges.fc_out[k];
                                let edge =
                                    |x: f64| l.activation.apply(x.clamp(-32768.0 * s, 32767.0 * s));
                                let (fa, fb) = (edge(a - step), edge(b + step));
                                activation_quant(lo.min(fa).min(fb), hi.max(fa).max(fb))
                            }
                            _ => activation_quant(lo, hi),
                        };
                        finite(q, &name(tag))?
                    };
                    let y = g.tensor(
                        name(tag),
                        vec![1, units],
                        act_type,
                        None,
                        Some(act_quant(&q)),
                    );
                    // Versions as TF 2.21 writes them: 2 for int8 and int16 alike, but HARD_SWISH
                    // 1, LEAKY_RELU 1 (int8) and 2 (int16).
                    let version = match code {
                        // LiteRT registers ELU at version 1 only, int8 included.
                        BuiltinOperator::HardSwish | BuiltinOperator::Elu => 1,
                        BuiltinOperator::LeakyRelu if !int16 => 1,
                        _ => 2,
                    };
                    g.op(code, version, vec![x], vec![y], options);
                    x = y;
                    x_q = Some(q);
                } else {
                    let y = g.tensor(
                        act_name(tag),
                        vec![1, units],
                        TensorType::Float32,
                        None,
                        None,
                    );
                    g.op(code, 1, vec![x], vec![y], options);
                    x = y;
                }
            }
            Lowered::Silu => {
                let (ty, sq, yq, version) = if integer {
                    let ranges = ranges.as_ref().ok_or(ConvertError::MissingCalibration)?;
                    let (lo, hi) = ranges.out[k];
                    let sq = if int16 {
                        fixed_output_quant_i16(BuiltinOperator::Logistic)
                    } else {
                        fixed_output_quant(BuiltinOperator::Logistic)
                    };
                    let yq = finite(activation_quant(lo, hi), &name("silu"))?;
                    (act_type, Some(sq), Some(yq), 2)
                } else {
                    (TensorType::Float32, None, None, 1)
                };
                let s = g.tensor(
                    name("sigmoid"),
                    vec![1, units],
                    ty,
                    None,
                    sq.as_ref().map(act_quant),
                );
                g.op(
                    BuiltinOperator::Logistic,
                    version,
                    vec![x],
                    vec![s],
                    OpOptions::None,
                );
                let y = g.tensor(
                    act_name("silu"),
                    vec![1, units],
                    ty,
                    None,
                    yq.as_ref().map(act_quant),
                );
                g.op(
                    BuiltinOperator::Mul,
                    version,
                    vec![x, s],
                    vec![y],
                    OpOptions::Mul,
                );
                x = y;
                // None in the float modes, where no layer has a quantization.
                x_q = yq;
            }
            Lowered::Selu => {
                let quants = if integer {
                    let ranges = ranges.as_ref().ok_or(ConvertError::MissingCalibration)?;
                    let in_q = x_q.ok_or(ConvertError::MissingCalibration)?;
                    // TFLite's int8 comparison takes each side's scale as a multiplier below
                    // 1 (LiteRT aborts, our loader refuses): a wider pre-activation range has
                    // no int8 selu.
                    let side = (in_q.scale, in_q.zero_point);
                    if crate::micro::kernels::CompareI8Params::new(side, side).is_none() {
                        return Err(ConvertError::UnsupportedActivation {
                            layer: k,
                            activation: l.activation.name(),
                            mode: opts.quantize.name(),
                            reason: "its int8 GREATER needs the input's scale below 1 (TFLite's \
                                     comparison kernel), and this layer's calibrated \
                                     pre-activation range is wider than 255; use --quantize \
                                     int8-weights or float16",
                        });
                    }
                    let yq = finite(
                        activation_quant(ranges.out[k].0, ranges.out[k].1),
                        &name("selu"),
                    )?;
                    // EXP and SUB feed the output where x ≤ 0 only: e^x in (e^lo, 1] and
                    // e^x − 1 over the calibrated negative inputs (all of (0, 1] and (−1, 0]
                    // when calibration saw none).
                    let lo = ranges.fc_out[k].0.min(0.0);
                    let exp_lo = if lo < 0.0 { libm::exp(lo) } else { 0.0 };
                    let eq = finite(activation_quant(exp_lo, 1.0), &name("selu_exp"))?;
                    let dq = finite(activation_quant(exp_lo - 1.0, 0.0), &name("selu_expm1"))?;
                    Some((in_q, eq, dq, yq))
                } else {
                    None
                };
                x = lower_selu(&mut g, x, units, &name, &act_name("selu"), act_type, quants);
                x_q = quants.map(|(.., yq)| yq);
            }
        }
        if let Some(ln) = &l.layer_norm {
            let quants = match &ranges {
                Some(r) => {
                    let mut q = [x_q.ok_or(ConvertError::MissingCalibration)?; 10];
                    for (slot, (&(lo, hi), tag)) in q
                        .iter_mut()
                        .zip(r.norm[k].iter().zip(layer_norm::NORM_TENSORS))
                    {
                        *slot = finite(activation_quant(lo, hi), &name(tag))?;
                    }
                    Some(q)
                }
                None => None,
            };
            let graph_output = |tag: &str| {
                if k == last && !integer {
                    "output".to_string()
                } else {
                    name(tag)
                }
            };
            let activated = ln.activation != Activation::Linear;
            let out_name = if activated {
                name("norm")
            } else {
                graph_output("norm")
            };
            x = layer_norm::lower(&mut g, x, units, ln, &name, &out_name, quants.as_ref());
            if let Some(q) = quants {
                x_q = Some(q[8]);
            }
            if activated {
                (x, x_q) = layer_norm::lower_activation(
                    &mut g,
                    x,
                    units,
                    ln.activation,
                    graph_output("norm_activation"),
                    quants.map(|q| q[9]),
                    k,
                    opts.quantize.name(),
                )?;
            }
        }
    }
    if integer {
        if int_io {
            g.tensors[x as usize].name = "output".into();
        } else {
            let n_out = dim(net.output_width(), "the output")?;
            let y = g.tensor(
                "output".into(),
                vec![1, n_out],
                TensorType::Float32,
                None,
                None,
            );
            g.op(
                BuiltinOperator::Dequantize,
                2,
                vec![x],
                vec![y],
                OpOptions::Dequantize,
            );
            x = y;
        }
    }
    g.outputs.push(x);
    g.metadata
        .push(("min_runtime_version".into(), min_runtime_version(&g.ops)));
    check_scales(&g)?;
    Ok(g)
}

/// The quantizations of a lowered selu: the input's, EXP's, SUB's and the output's.
type SeluQuants = (
    ActivationQuant,
    ActivationQuant,
    ActivationQuant,
    ActivationQuant,
);

/// Keras' selu on the FC output `x` (`units` wide), as [`Lowered::Selu`]: returns the output
/// tensor, named `out_name`. `quants` in the integer modes; the two MULs write the output's
/// quantization, so SELECT_V2 copies values of one scale.
fn lower_selu(
    g: &mut Graph,
    x: i32,
    units: i32,
    name: &dyn Fn(&str) -> String,
    out_name: &str,
    act_type: TensorType,
    quants: Option<SeluQuants>,
) -> i32 {
    let shape = vec![1, units];
    let (ty, version) = if quants.is_some() {
        (act_type, 2)
    } else {
        (TensorType::Float32, 1)
    };
    // A constant c: float32, or int8 127 at scale c/127 (c > 0); the int8 zero is the input's
    // zero point at its scale (TFLite's comparison rescales both sides).
    let constant = |g: &mut Graph, tag: &str, c: f64| {
        let (bytes, q) = match quants {
            Some((in_q, ..)) if c == 0.0 => {
                (vec![in_q.zero_point as i8 as u8], Some(act_quant(&in_q)))
            }
            Some(_) => {
                let q = ActivationQuant {
                    scale: (c / 127.0) as f32,
                    zero_point: 0,
                    min: 0.0,
                    max: c as f32,
                };
                (vec![127], Some(act_quant(&q)))
            }
            None => (f32_bytes(&[c as f32]), None),
        };
        g.tensor(name(tag), vec![1], ty, Some(bytes), q)
    };
    let zero = constant(g, "selu_zero", 0.0);
    let one = constant(g, "selu_one", 1.0);
    let lambda = constant(g, "selu_scale", Activation::SELU_SCALE);
    let lambda_alpha = constant(
        g,
        "selu_scale_alpha",
        Activation::SELU_SCALE * Activation::SELU_ALPHA,
    );
    let (eq, dq, yq) = match quants {
        Some((_, eq, dq, yq)) => (
            Some(act_quant(&eq)),
            Some(act_quant(&dq)),
            Some(act_quant(&yq)),
        ),
        None => (None, None, None),
    };
    let tensor = |g: &mut Graph, tag: &str, ty, q: &Option<TensorQuant>| {
        g.tensor(name(tag), shape.clone(), ty, None, q.clone())
    };
    let positive = tensor(g, "selu_positive", TensorType::Bool, &None);
    g.op(
        BuiltinOperator::Greater,
        version,
        vec![x, zero],
        vec![positive],
        OpOptions::None,
    );
    let scaled = tensor(g, "selu_scaled", ty, &yq);
    g.op(
        BuiltinOperator::Mul,
        version,
        vec![x, lambda],
        vec![scaled],
        OpOptions::Mul,
    );
    let exp = tensor(g, "selu_exp", ty, &eq);
    g.op(
        BuiltinOperator::Exp,
        version,
        vec![x],
        vec![exp],
        OpOptions::None,
    );
    let expm1 = tensor(g, "selu_expm1", ty, &dq);
    g.op(
        BuiltinOperator::Sub,
        version,
        vec![exp, one],
        vec![expm1],
        OpOptions::Sub,
    );
    let negative = tensor(g, "selu_negative", ty, &yq);
    g.op(
        BuiltinOperator::Mul,
        version,
        vec![expm1, lambda_alpha],
        vec![negative],
        OpOptions::Mul,
    );
    let y = g.tensor(out_name.to_string(), shape, ty, None, yq);
    g.op(
        BuiltinOperator::SelectV2,
        1,
        vec![positive, scaled, negative],
        vec![y],
        OpOptions::None,
    );
    y
}

/// An activation's quantization, refused (naming `tensor`) unless its scale is a positive
/// finite float32: before the layers' other checks, which would report the infinite scale
/// less clearly.
fn finite(q: quant::ActivationQuant, tensor: &str) -> Result<quant::ActivationQuant, ConvertError> {
    if q.scale.is_finite() && q.scale > 0.0 {
        return Ok(q);
    }
    Err(ConvertError::Unquantizable {
        tensor: tensor.to_string(),
        channel: 0,
        scale: q.scale,
        range: Some((q.min, q.max)),
    })
}

/// Every quantization scale must be a positive finite float32 (TFLite's runtimes, ours
/// included, refuse the file otherwise). A calibrated range or a weight row too wide for
/// one (a scaler with a tiny `scale` left unfolded gives ranges near 10^89) is refused here,
/// naming the tensor, so no such file is written.
fn check_scales(g: &Graph) -> Result<(), ConvertError> {
    for t in &g.tensors {
        let Some(q) = &t.quant else { continue };
        if let Some((channel, &scale)) = q
            .scale
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s > 0.0))
        {
            return Err(ConvertError::Unquantizable {
                tensor: t.name.clone(),
                channel,
                scale,
                range: q.min_max,
            });
        }
    }
    Ok(())
}

/// The TensorFlow release that first runs every (op, version) used, as a 16-byte NUL-padded
/// string, like TF's exporter writes it (values from TF's runtime-version table, for the
/// pairs this converter emits).
fn min_runtime_version(ops: &[OpDef]) -> Vec<u8> {
    let needed = |op: &OpDef| -> [u32; 3] {
        match (op.code, op.version) {
            (BuiltinOperator::FullyConnected, 1) => [1, 5, 0],
            (BuiltinOperator::FullyConnected, 4) => [1, 14, 0],
            (BuiltinOperator::FullyConnected, 9) => [2, 3, 0],
            (BuiltinOperator::FullyConnected, 12) => [2, 17, 0],
            (BuiltinOperator::Dequantize, 2) => [1, 14, 0],
            (BuiltinOperator::Dequantize, 3) => [1, 15, 0],
            (BuiltinOperator::Quantize, 1) => [1, 14, 0],
            (BuiltinOperator::Tanh | BuiltinOperator::Logistic, 1 | 2) => [1, 14, 0],
            (BuiltinOperator::Softmax, 2) | (BuiltinOperator::Mul, 2) => [1, 14, 0],
            (BuiltinOperator::LogSoftmax, _) => [1, 14, 0],
            (BuiltinOperator::Gelu, _) => [2, 9, 0],
            (BuiltinOperator::HardSwish, _) => [1, 15, 0],
            (BuiltinOperator::LeakyRelu, 1) => [1, 13, 1],
            (BuiltinOperator::Elu, 1) => [1, 14, 0],
            (BuiltinOperator::Exp, 1) => [1, 7, 0],
            (BuiltinOperator::Exp, 2) => [2, 12, 0],
            (BuiltinOperator::Greater, 1 | 2) => [1, 14, 0],
            (BuiltinOperator::SelectV2, 1) => [2, 2, 0],
            (BuiltinOperator::Mean, 1) => [1, 6, 0],
            (BuiltinOperator::Relu | BuiltinOperator::Relu6, 2) => [1, 14, 0],
            (BuiltinOperator::Mean | BuiltinOperator::Add | BuiltinOperator::Sub, 2) => [1, 14, 0],
            (BuiltinOperator::SquaredDifference, 1) => [1, 13, 1],
            (BuiltinOperator::Rsqrt, 1) => [1, 10, 0],
            (BuiltinOperator::SquaredDifference | BuiltinOperator::Rsqrt, 2) => [2, 5, 0],
            _ => [1, 5, 0],
        }
    };
    let v = ops.iter().map(needed).max().unwrap_or([1, 5, 0]);
    let mut s = format!("{}.{}.{}", v[0], v[1], v[2]).into_bytes();
    s.resize(16, 0);
    s
}
