//! Keras' `LayerNormalization` lowered as TensorFlow's converter writes it: MEAN over the units,
//! SQUARED_DIFFERENCE from that mean, MEAN (the variance), ADD ε, RSQRT, SUB the mean, MUL by
//! γ, MUL; β is folded into the next layer's bias (`fold`), or added by one more ADD after the
//! last layer. float32 in the float modes (γ, β and ε stay float32 in float16 files: ε is often
//! below float16's normal range), int8 in the full-integer mode with every intermediate
//! tensor calibrated; TFLite has no int16 SQUARED_DIFFERENCE, so 16x8 files are refused.

use super::graph::{act_quant, f32_bytes, fixed_output_quant, i8_bytes, Graph, OpOptions};
use super::model_json::{Activation, LayerNorm};
use super::quant::{self, ActivationQuant};
use super::ConvertError;
use crate::micro::quant::quantize_i8;
use crate::schema::{BuiltinOperator, TensorType};

/// Calibrated ranges of a LayerNormalization's tensors, in the order of [`NORM_TENSORS`].
pub(crate) type NormRanges = [(f64, f64); 10];

/// The lowered tensors' name tags, in the order of the operators that write them (the last,
/// an activation after the normalisation, where there is one).
pub(crate) const NORM_TENSORS: [&str; 10] = [
    "norm_mean",
    "norm_squared_difference",
    "norm_variance",
    "norm_variance_epsilon",
    "norm_rsqrt",
    "norm_centred",
    "norm_gamma_rsqrt",
    "norm_scaled",
    "norm",
    "norm_activation",
];

/// Widens `ranges` with the tensors of `norm` applied to the row `y` (in f64, exactly the
/// operations the lowered graph computes), and normalises `y`.
pub(crate) fn calibrate_row(norm: &LayerNorm, y: &mut [f64], ranges: &mut NormRanges) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let squares: Vec<f64> = y.iter().map(|v| (v - mean) * (v - mean)).collect();
    let variance = squares.iter().sum::<f64>() / n;
    let with_epsilon = variance + f64::from(norm.epsilon);
    let rsqrt = 1.0 / with_epsilon.sqrt();
    let widen = |r: &mut (f64, f64), v: f64| {
        r.0 = r.0.min(v);
        r.1 = r.1.max(v);
    };
    widen(&mut ranges[0], mean);
    squares.iter().for_each(|&v| widen(&mut ranges[1], v));
    widen(&mut ranges[2], variance);
    widen(&mut ranges[3], with_epsilon);
    widen(&mut ranges[4], rsqrt);
    for (v, (g, b)) in y.iter_mut().zip(norm.gamma.iter().zip(&norm.beta)) {
        let centred = *v - mean;
        let gamma_rsqrt = rsqrt * f64::from(*g);
        let scaled = centred * gamma_rsqrt;
        widen(&mut ranges[5], centred);
        widen(&mut ranges[6], gamma_rsqrt);
        widen(&mut ranges[7], scaled);
        *v = scaled + f64::from(*b);
        widen(&mut ranges[8], *v);
    }
    norm.activation.apply_row(y);
    y.iter().for_each(|&v| widen(&mut ranges[9], v));
}

/// An empty range per tensor, for [`calibrate_row`] to widen.
pub(crate) const EMPTY_RANGES: NormRanges = [(f64::INFINITY, f64::NEG_INFINITY); 10];

/// Lowers `norm` on the layer output `x` (`units` wide) into `g`; returns the output tensor
/// (named `out_name`), before any activation after it ([`lower_activation`]). `quants` are the
/// int8 quantizations of the tensors (the integer mode), `None` in the float modes.
pub(crate) fn lower(
    g: &mut Graph,
    x: i32,
    units: i32,
    norm: &LayerNorm,
    name: &dyn Fn(&str) -> String,
    out_name: &str,
    quants: Option<&[ActivationQuant; 10]>,
) -> i32 {
    let (ty, version) = match quants {
        Some(_) => (TensorType::Int8, 2),
        None => (TensorType::Float32, 1),
    };
    let with_beta = norm.beta.iter().any(|&b| b != 0.0);
    // Tensor `k` of [`NORM_TENSORS`] (a row of `units`, or one value per row: `wide` false),
    // written by one operator on `inputs`.
    let step = |g: &mut Graph,
                k: usize,
                wide: bool,
                code: BuiltinOperator,
                inputs: Vec<i32>,
                options: OpOptions| {
        let tensor_name = if k == 8 || (k == 7 && !with_beta) {
            out_name.to_string()
        } else {
            name(NORM_TENSORS[k])
        };
        let shape = vec![1, if wide { units } else { 1 }];
        let t = g.tensor(
            tensor_name,
            shape,
            ty,
            None,
            quants.map(|q| act_quant(&q[k])),
        );
        g.op(code, version, inputs, vec![t], options);
        t
    };
    // A constant: float32, or int8 in its own per-tensor quantization (0 included, as TF's
    // converter quantizes them).
    let constant = |g: &mut Graph, tag: &str, shape: Vec<i32>, values: &[f32]| {
        if quants.is_none() {
            return g.tensor(name(tag), shape, ty, Some(f32_bytes(values)), None);
        }
        let lo = values.iter().fold(0.0f32, |m, &v| m.min(v));
        let hi = values.iter().fold(0.0f32, |m, &v| m.max(v));
        let q = quant::activation_quant(f64::from(lo), f64::from(hi));
        let stored: Vec<i8> = values
            .iter()
            .map(|&v| quantize_i8(v, q.scale, q.zero_point))
            .collect();
        g.tensor(
            name(tag),
            shape,
            ty,
            Some(i8_bytes(&stored)),
            Some(act_quant(&q)),
        )
    };
    let axes = g.tensor(
        name("norm_axes"),
        vec![1],
        TensorType::Int32,
        Some((-1i32).to_le_bytes().to_vec()),
        None,
    );
    let epsilon = constant(g, "norm_epsilon", vec![], &[norm.epsilon]);
    let gamma = constant(g, "norm_gamma", vec![units], &norm.gamma);
    let reducer = OpOptions::Reducer { keep_dims: true };
    let mean = step(
        g,
        0,
        false,
        BuiltinOperator::Mean,
        vec![x, axes],
        reducer.clone(),
    );
    let squares = step(
        g,
        1,
        true,
        BuiltinOperator::SquaredDifference,
        vec![x, mean],
        OpOptions::None,
    );
    let variance = step(
        g,
        2,
        false,
        BuiltinOperator::Mean,
        vec![squares, axes],
        reducer,
    );
    let with_epsilon = step(
        g,
        3,
        false,
        BuiltinOperator::Add,
        vec![variance, epsilon],
        OpOptions::Add,
    );
    let rsqrt = step(
        g,
        4,
        false,
        BuiltinOperator::Rsqrt,
        vec![with_epsilon],
        OpOptions::None,
    );
    let centred = step(
        g,
        5,
        true,
        BuiltinOperator::Sub,
        vec![x, mean],
        OpOptions::Sub,
    );
    let gamma_rsqrt = step(
        g,
        6,
        true,
        BuiltinOperator::Mul,
        vec![rsqrt, gamma],
        OpOptions::Mul,
    );
    let scaled = step(
        g,
        7,
        true,
        BuiltinOperator::Mul,
        vec![centred, gamma_rsqrt],
        OpOptions::Mul,
    );
    if !with_beta {
        return scaled;
    }
    let beta = constant(g, "norm_beta", vec![units], &norm.beta);
    step(
        g,
        8,
        true,
        BuiltinOperator::Add,
        vec![scaled, beta],
        OpOptions::Add,
    )
}

/// The activation after a normalisation (Keras' Dense → LayerNormalization → activation) on its
/// output `x`: RELU, RELU6, TANH, LOGISTIC or LEAKY_RELU, as one operator of the file's
/// type, named `out_name` (int8: `q`, the calibrated output quantization, or TANH's and
/// LOGISTIC's fixed one). The others are refused, naming the layer.
#[allow(clippy::too_many_arguments)]
pub(crate) fn lower_activation(
    g: &mut Graph,
    x: i32,
    units: i32,
    activation: Activation,
    out_name: String,
    q: Option<ActivationQuant>,
    layer: usize,
    mode: &'static str,
) -> Result<(i32, Option<ActivationQuant>), ConvertError> {
    let (code, options) = match activation {
        Activation::Relu => (BuiltinOperator::Relu, OpOptions::None),
        Activation::Relu6 => (BuiltinOperator::Relu6, OpOptions::None),
        Activation::Tanh => (BuiltinOperator::Tanh, OpOptions::None),
        Activation::Sigmoid => (BuiltinOperator::Logistic, OpOptions::None),
        Activation::LeakyRelu(alpha) => {
            (BuiltinOperator::LeakyRelu, OpOptions::LeakyRelu { alpha })
        }
        other => {
            return Err(ConvertError::UnsupportedActivation {
                layer,
                activation: other.name(),
                mode,
                reason: "after a layer_norm only relu, relu6, tanh, sigmoid and leaky_relu are \
                         lowered; apply it on the dense layer, before the normalisation",
            })
        }
    };
    let (ty, version, q) = match q {
        Some(q) => {
            let q = match code {
                BuiltinOperator::Tanh | BuiltinOperator::Logistic => fixed_output_quant(code),
                _ => q,
            };
            // TF's versions for int8: LEAKY_RELU 1, the others 2.
            let version = if code == BuiltinOperator::LeakyRelu {
                1
            } else {
                2
            };
            (TensorType::Int8, version, Some(q))
        }
        None => (TensorType::Float32, 1, None),
    };
    let y = g.tensor(
        out_name,
        vec![1, units],
        ty,
        None,
        q.as_ref().map(act_quant),
    );
    g.op(code, version, vec![x], vec![y], options);
    Ok((y, q))
}
