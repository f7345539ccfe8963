//! A chain of Keras layers → the dense layers of a [`MlpModel`].
//!
//! The chain is walked once with the shape of the value flowing through it: Dense layers take
//! their weights, activation layers are fused into the Dense before them (where the two
//! compose into one of the five activations), inference-time identities are dropped,
//! Flatten/Reshape only re-label the shape, which is exact because both keep row-major order,
//! and Rescaling, Normalization and BatchNormalization layers (per-value affine maps) compose:
//! before the first Dense or after the last one into model.json's input and output scalers
//! (exact up to f64 rounding), between Dense layers into a Dense's weights (on the next
//! Dense's inputs, or on the outputs of a linear Dense that an activation follows).

use serde_json::Value;

use super::config::{kind, LayerSpec, ModelKind, Topology};
use super::weights::Store;
use super::KerasError;
use crate::convert::{Activation, DenseLayer, LayerNorm, MlpModel, Scaler};

/// The activation names the importer maps, as the messages list them.
const SUPPORTED_ACTIVATIONS: &str =
    "linear, relu, relu6, tanh, sigmoid, softmax, log_softmax, gelu, \
     silu (swish), hard_silu (hard_swish), exponential, elu, selu, leaky_relu";

/// Layers that are the identity at inference time.
const IDENTITIES: [&str; 4] = [
    "Dropout",
    "GaussianDropout",
    "GaussianNoise",
    "AlphaDropout",
];

fn unsupported(layer: &LayerSpec, reason: impl Into<String>) -> KerasError {
    KerasError::Unsupported {
        layer: layer.name.clone(),
        class: layer.class.clone(),
        reason: reason.into(),
    }
}

fn config_err(
    t: &Topology,
    layer: &LayerSpec,
    key: &str,
    message: impl Into<String>,
) -> KerasError {
    KerasError::Config {
        source: t.source,
        path: format!("{}.config.{key}", layer.json_path),
        message: message.into(),
    }
}

fn fmt_shape(shape: &[Option<usize>]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| d.map_or("?".to_string(), |n| n.to_string()))
        .collect();
    format!("[{}]", dims.join(", "))
}

/// Why a layer class cannot be imported.
fn reason_for(layer: &LayerSpec) -> String {
    let c = layer.class.as_str();
    let hint =
        "this importer reads chains of InputLayer, Dense, Activation, ReLU, LeakyReLU, PReLU, ELU, \
         Softmax, Dropout, Flatten, Reshape, Rescaling, Normalization, BatchNormalization and \
         LayerNormalization";
    if layer.custom {
        return format!("a custom layer class: not a Dense-family layer; {hint}");
    }
    if c.contains("Conv") && !c.contains("LSTM") {
        return "not a Dense-family layer (a convolution)".into();
    }
    if ["LSTM", "GRU", "SimpleRNN", "RNN", "Bidirectional"]
        .iter()
        .any(|r| c.contains(r))
    {
        return "recurrent layer: not a Dense-family layer".into();
    }
    if c.ends_with("Normalization") {
        return "a normalisation by each sample's own statistics: not a fixed per-value map that \
                folds into a Dense (Normalization and BatchNormalization are imported, and \
                LayerNormalization after a Dense)"
            .into();
    }
    if [
        "Add",
        "Subtract",
        "Multiply",
        "Average",
        "Maximum",
        "Minimum",
        "Concatenate",
        "Dot",
    ]
    .contains(&c)
    {
        return "a merge layer: not a single chain of Dense layers".into();
    }
    if c.contains("Pooling") {
        return "not a Dense-family layer (a pooling layer)".into();
    }
    if ["Sequential", "Functional", "Model"].contains(&c) {
        return "a nested model: rebuild it as one flat model of Dense layers".into();
    }
    if ["Lambda", "TFOpLambda", "SlicingOpLambda"].contains(&c) {
        return "it runs Python or TensorFlow code that its config does not describe".into();
    }
    if c == "ThresholdedReLU" {
        return format!("activation layer {c} is not one of {SUPPORTED_ACTIVATIONS}");
    }
    if ["TimeDistributed", "Wrapper"].contains(&c) {
        return "a wrapper layer: not a Dense-family layer".into();
    }
    format!("not a Dense-family layer; {hint}")
}

/// An activation spelled in a config (`"relu"`, `null`, or Keras 3's serialised function).
fn activation_of(t: &Topology, layer: &LayerSpec, key: &str) -> Result<Activation, KerasError> {
    let name = match layer.config.get(key) {
        None | Some(Value::Null) => return Ok(Activation::Linear),
        Some(Value::String(s)) => s.clone(),
        Some(Value::Object(o)) => {
            let name = o.get("config").and_then(Value::as_str).unwrap_or("?");
            let module = o.get("module").and_then(Value::as_str).unwrap_or("");
            if !(module.starts_with("keras") || module.starts_with("tf_keras")) {
                return Err(unsupported(
                    layer,
                    format!(
                        "custom activation function {name:?} (module {module:?}) is not one of \
                         {SUPPORTED_ACTIVATIONS}"
                    ),
                ));
            }
            name.to_string()
        }
        Some(other) => {
            return Err(config_err(
                t,
                layer,
                key,
                format!("expected an activation name, found {}", kind(other)),
            ))
        }
    };
    match name.as_str() {
        "linear" => Ok(Activation::Linear),
        "relu" => Ok(Activation::Relu),
        "relu6" => Ok(Activation::Relu6),
        "tanh" => Ok(Activation::Tanh),
        "sigmoid" => Ok(Activation::Sigmoid),
        "softmax" => Ok(Activation::Softmax),
        "log_softmax" => Ok(Activation::LogSoftmax),
        // Keras' `gelu` by name is the exact (erf) form; `approximate=True` needs a call.
        "gelu" => Ok(Activation::Gelu),
        "silu" | "swish" => Ok(Activation::Silu),
        "hard_silu" | "hard_swish" => Ok(Activation::HardSwish),
        "exponential" => Ok(Activation::Exponential),
        "elu" => Ok(Activation::Elu),
        "selu" => Ok(Activation::Selu),
        "leaky_relu" => Ok(Activation::LeakyRelu(Activation::LEAKY_RELU_DEFAULT_SLOPE)),
        other => Err(unsupported(
            layer,
            format!("activation {other} is not one of {SUPPORTED_ACTIVATIONS}"),
        )),
    }
}

/// `outer(inner(x))` as one activation, where there is one.
fn compose(inner: Activation, outer: Activation) -> Option<Activation> {
    use Activation::*;
    match (inner, outer) {
        (a, Linear) => Some(a),
        (Linear, b) => Some(b),
        (Relu, Relu) => Some(Relu),
        (Relu | Relu6, Relu | Relu6) => Some(Relu6),
        // The sigmoid and softmax are already in [0, 1], where both ReLUs are the identity.
        (Sigmoid, Relu | Relu6) => Some(Sigmoid),
        (Softmax, Relu | Relu6) => Some(Softmax),
        // e^x > 0: ReLU is the identity on it (ReLU6 is not); so is a leaky ReLU on any of
        // these non-negative outputs.
        (Exponential, Relu) => Some(Exponential),
        (a @ (Relu | Relu6 | Sigmoid | Softmax | Exponential), LeakyRelu(_)) => Some(a),
        // A ReLU after a leaky ReLU with a non-negative slope: the negative side is ≤ 0.
        (LeakyRelu(alpha), Relu) if alpha >= 0.0 => Some(Relu),
        _ => None,
    }
}

/// A map `x ↦ a·x + c` per value (f64), composed from Rescaling and Normalization layers on
/// the model's inputs or outputs; a vector of one entry applies to every value.
#[derive(Debug, Clone, PartialEq)]
struct Affine {
    a: Vec<f64>,
    c: Vec<f64>,
    /// The layers composed into it, in order: name and class.
    from: Vec<(String, String)>,
}

impl Affine {
    fn identity() -> Affine {
        Affine {
            a: vec![1.0],
            c: vec![0.0],
            from: Vec::new(),
        }
    }

    /// `then ∘ self`: `x ↦ a2·(a·x + c) + c2`, element by element (one entry broadcasts);
    /// `None` where the lengths differ and neither is 1.
    fn then(&self, a2: &[f64], c2: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let n = [self.a.len(), a2.len(), c2.len()].into_iter().max()?;
        let at = |v: &[f64], i: usize| -> Option<f64> {
            match v.len() {
                1 => Some(v[0]),
                m if m == n => Some(v[i]),
                _ => None,
            }
        };
        let mut a = Vec::with_capacity(n);
        let mut c = Vec::with_capacity(n);
        for i in 0..n {
            let (x, y, p, q) = (at(&self.a, i)?, at(&self.c, i)?, at(a2, i)?, at(c2, i)?);
            a.push(p * x);
            c.push(p * y + q);
        }
        Some((a, c))
    }

    /// The entries for `n` values.
    fn expanded(&self, n: usize) -> Option<(Vec<f64>, Vec<f64>)> {
        let grow = |v: &[f64]| match v.len() {
            1 => Some(vec![v[0]; n]),
            m if m == n => Some(v.to_vec()),
            _ => None,
        };
        Some((grow(&self.a)?, grow(&self.c)?))
    }

    /// The layers composed into it, for notes and messages: `BatchNormalization "bn"`, ...
    fn names(&self) -> String {
        let names: Vec<String> = self
            .from
            .iter()
            .map(|(name, class)| format!("{class} {name:?}"))
            .collect();
        names.join(" and ")
    }
}

/// Which side of a Dense layer an affine map is folded into.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    /// `W·(a·x + c) + b = (W·diag a)·x + (W·c + b)`: a map between a Dense's activation and
    /// the next Dense.
    Inputs,
    /// `a·(W·x + b) + c = (diag a·W)·x + (a·b + c)`: a map after a linear Dense, before an
    /// activation.
    Outputs,
}

/// Folds `affine` into `dense`'s weights and bias on `side`: computed in f64 from the f32
/// weights, rounded once to f32 (the error of one float32 rounding per weight, as TF's
/// converter has when it folds a batch normalisation). `dense_name` names the layer in errors.
fn fold(
    dense: &mut DenseLayer,
    affine: &Affine,
    side: Side,
    dense_name: &str,
) -> Result<(), KerasError> {
    let (layer, class) = affine.from[0].clone();
    let n = match side {
        Side::Inputs => dense.kernel.len(),
        Side::Outputs => dense.units,
    };
    let (a, c) = affine.expanded(n).ok_or_else(|| KerasError::Unsupported {
        layer: layer.clone(),
        class: class.clone(),
        reason: format!(
            "{} values, but Dense {dense_name:?} has {n} {}",
            affine.a.len().max(affine.c.len()),
            if side == Side::Inputs {
                "inputs"
            } else {
                "units"
            }
        ),
    })?;
    let mut bias: Vec<f64> = dense.bias.iter().map(|&b| f64::from(b)).collect();
    if side == Side::Outputs {
        for ((b, a), c) in bias.iter_mut().zip(&a).zip(&c) {
            *b = a * *b + c;
        }
    }
    for (i, row) in dense.kernel.iter_mut().enumerate() {
        for (j, w) in row.iter_mut().enumerate() {
            let wf = f64::from(*w);
            let scale = match side {
                Side::Inputs => {
                    bias[j] += c[i] * wf;
                    a[i]
                }
                Side::Outputs => a[j],
            };
            *w = (scale * wf) as f32;
        }
    }
    dense.bias = bias.into_iter().map(|b| b as f32).collect();
    let finite = |v: &f32| v.is_finite();
    if !(dense.bias.iter().all(finite) && dense.kernel.iter().flatten().all(finite)) {
        return Err(KerasError::Unsupported {
            layer,
            class,
            reason: format!(
                "folded into Dense {dense_name:?} it gives a weight or bias beyond float32"
            ),
        });
    }
    Ok(())
}

/// A number, or a list of numbers, of a layer's config (Rescaling's `scale` and `offset`,
/// Normalization's `mean` and `variance`); `None` where the key is absent or null.
fn numbers(t: &Topology, layer: &LayerSpec, key: &str) -> Result<Option<Vec<f64>>, KerasError> {
    let bad = |what: &str| {
        config_err(
            t,
            layer,
            key,
            format!("expected a number or a list of numbers, found {what}"),
        )
    };
    let finite = |v: &Value| v.as_f64().filter(|x| x.is_finite());
    match layer.config.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v @ Value::Number(_)) => finite(v)
            .map(|x| Some(vec![x]))
            .ok_or_else(|| bad("a non-finite number")),
        Some(Value::Array(items)) if !items.is_empty() => items
            .iter()
            .map(finite)
            .collect::<Option<Vec<f64>>>()
            .map(Some)
            .ok_or_else(|| bad("a list with something other than finite numbers")),
        Some(other) => Err(bad(kind(other))),
    }
}

/// f32 weights as f64.
fn widen(x: Vec<f32>) -> Vec<f64> {
    x.into_iter().map(f64::from).collect()
}

/// Refuses statistics along any axis but the last one (the one a flat Dense input has):
/// `axis` -1, or the last axis counted with the batch axis (`[1]` on a flat value, as Keras 2's
/// BatchNormalization saves it).
fn check_last_axis(layer: &LayerSpec, shape: Option<&[Option<usize>]>) -> Result<(), KerasError> {
    let last = shape.map(|s| s.len() as i64);
    let is_last = |v: &Value| v.as_i64().is_some_and(|a| a == -1 || Some(a) == last);
    let ok = match layer.config.get("axis") {
        Some(v @ Value::Number(_)) => is_last(v),
        Some(Value::Array(a)) => a.len() == 1 && is_last(&a[0]),
        _ => false,
    };
    if ok {
        return Ok(());
    }
    Err(unsupported(
        layer,
        format!(
            "axis {}: only statistics along the last axis (axis=-1) are imported",
            layer
                .config
                .get("axis")
                .map_or("(none)".into(), Value::to_string)
        ),
    ))
}

/// A normalisation layer's `scale` and `center` flags (true where absent) and the names of the
/// weights they store, in order: `gamma` where scaled, `beta` where centred.
fn gamma_beta(
    t: &Topology,
    layer: &LayerSpec,
) -> Result<(bool, bool, Vec<&'static str>), KerasError> {
    let (scale, center) = (
        flag(t, layer, "scale", true)?,
        flag(t, layer, "center", true)?,
    );
    let names = [("gamma", scale), ("beta", center)]
        .into_iter()
        .filter_map(|(n, on)| on.then_some(n))
        .collect();
    Ok((scale, center, names))
}

/// Keras' `LayerNormalization` after the last Dense (and its activation): the last axis,
/// `epsilon`, γ and β where `scale` and `center` (ones and zeros where not), attached to that
/// Dense. Refused: before any Dense, after a rescaling of the Dense's output, a second one,
/// Keras 3's `rms_scaling`.
fn layer_norm_layer(
    t: &Topology,
    store: &Store,
    layer: &LayerSpec,
    shape: Option<&[Option<usize>]>,
    layers: &mut [DenseLayer],
    pending: &Affine,
) -> Result<(), KerasError> {
    check_last_axis(layer, shape)?;
    if flag(t, layer, "rms_scaling", false)? {
        return Err(unsupported(
            layer,
            "rms_scaling (RMS normalisation, no mean) is not imported",
        ));
    }
    let Some(prev) = layers.last_mut() else {
        return Err(unsupported(
            layer,
            "it normalises the model's inputs, before any Dense layer; a LayerNormalization \
             can only follow a Dense",
        ));
    };
    if !pending.from.is_empty() {
        return Err(unsupported(
            layer,
            format!(
                "it follows {}, which rescales the Dense layer's output; put the \
                 LayerNormalization right after the Dense",
                pending.names()
            ),
        ));
    }
    if prev.layer_norm.is_some() {
        return Err(unsupported(
            layer,
            "a second LayerNormalization on the same Dense layer's units",
        ));
    }
    let epsilon = number(t, layer, "epsilon", 1e-3)?;
    if !(epsilon > 0.0 && (epsilon as f32).is_finite() && epsilon as f32 > 0.0) {
        return Err(config_err(
            t,
            layer,
            "epsilon",
            "expected a positive float32",
        ));
    }
    let (scale, center, names) = gamma_beta(t, layer)?;
    let mut vectors = store.vectors(layer, &names)?.into_iter();
    let units = prev.units;
    // Only the vectors the flags name are stored (and read), in order: γ, then β; a flag
    // that is off consumes nothing.
    let mut take = |on: bool, default: f32| -> Result<Vec<f32>, KerasError> {
        let Some((v, object)) = on.then(|| vectors.next()).flatten() else {
            return Ok(vec![default; units]);
        };
        if v.len() != units {
            return Err(KerasError::Weights {
                layer: layer.name.clone(),
                object,
                message: format!(
                    "{} values, but the Dense before it has {units} units",
                    v.len()
                ),
            });
        }
        Ok(v)
    };
    let gamma = take(scale, 1.0)?;
    let beta = take(center, 0.0)?;
    prev.layer_norm = Some(LayerNorm {
        gamma,
        beta,
        epsilon: epsilon as f32,
        activation: Activation::Linear,
    });
    Ok(())
}

/// A boolean of a layer's config, `default` where absent or null.
fn flag(t: &Topology, layer: &LayerSpec, key: &str, default: bool) -> Result<bool, KerasError> {
    match layer.config.get(key) {
        None | Some(Value::Null) => Ok(default),
        Some(Value::Bool(b)) => Ok(*b),
        Some(other) => Err(config_err(
            t,
            layer,
            key,
            format!("expected true or false, found {}", kind(other)),
        )),
    }
}

/// A BatchNormalization at inference, as `x ↦ a·x + c` per value: `γ·(x − moving_mean) /
/// √(moving_variance + ε) + β`, with `γ` 1 without `scale` and `β` 0 without `center`.
fn batch_norm_affine(
    t: &Topology,
    store: &Store,
    layer: &LayerSpec,
) -> Result<(Vec<f64>, Vec<f64>), KerasError> {
    match layer.config.get("virtual_batch_size") {
        None | Some(Value::Null) => {}
        Some(v) => {
            return Err(unsupported(
                layer,
                format!("virtual_batch_size {v}: ghost batch normalisation is not imported"),
            ))
        }
    }
    let epsilon = number(t, layer, "epsilon", 1e-3)?;
    let (scale, center, mut names) = gamma_beta(t, layer)?;
    names.extend(["moving_mean", "moving_variance"]);
    let mut vectors = store.vectors(layer, &names)?;
    let (variance, var_object) = vectors.pop().expect("moving_variance");
    let (mean, _) = vectors.pop().expect("moving_mean");
    let beta = if center { vectors.pop() } else { None };
    let gamma = if scale { vectors.pop() } else { None };
    let n = mean.len();
    for (v, object) in [
        Some((&variance, &var_object)),
        gamma.as_ref().map(|(g, o)| (g, o)),
    ]
    .into_iter()
    .chain([beta.as_ref().map(|(b, o)| (b, o))])
    .flatten()
    {
        if v.len() != n {
            return Err(KerasError::Weights {
                layer: layer.name.clone(),
                object: object.clone(),
                message: format!("{} values, but moving_mean has {n}", v.len()),
            });
        }
    }
    let (mut a, mut c) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for j in 0..n {
        let var = f64::from(variance[j]) + epsilon;
        if var.is_nan() || var <= 0.0 {
            return Err(unsupported(
                layer,
                format!(
                    "moving_variance {} + epsilon {epsilon} is not positive ({var_object})",
                    variance[j]
                ),
            ));
        }
        let g = gamma.as_ref().map_or(1.0, |(g, _)| f64::from(g[j]));
        let b = beta.as_ref().map_or(0.0, |(b, _)| f64::from(b[j]));
        let aj = g / var.sqrt();
        a.push(aj);
        c.push(b - f64::from(mean[j]) * aj);
    }
    Ok((a, c))
}

/// A Rescaling, Normalization or BatchNormalization layer as `x ↦ a·x + c` per value, as Keras
/// computes it at inference: Rescaling `x·scale + offset`; Normalization `(x − mean) / σ` with
/// `σ = max(√variance, 1e-7)` (Keras's epsilon), or with `invert` `mean + x·σ`, the statistics
/// the config's (`mean=`, `variance=` given to the constructor) or, for an adapted layer, its
/// weights; BatchNormalization from its moving statistics (`batch_norm_affine`).
fn affine_of(
    t: &Topology,
    store: &Store,
    layer: &LayerSpec,
    shape: Option<&[Option<usize>]>,
) -> Result<(Vec<f64>, Vec<f64>), KerasError> {
    if layer.class == "Rescaling" {
        let scale = numbers(t, layer, "scale")?.unwrap_or_else(|| vec![1.0]);
        let offset = numbers(t, layer, "offset")?.unwrap_or_else(|| vec![0.0]);
        if scale.contains(&0.0) {
            return Err(unsupported(
                layer,
                "a scale of 0 maps every value to the offset: the inputs would be ignored",
            ));
        }
        return Ok((scale, offset));
    }
    check_last_axis(layer, shape)?;
    if layer.class == "BatchNormalization" {
        return batch_norm_affine(t, store, layer);
    }
    let invert = flag(t, layer, "invert", false)?;
    let (mean, variance, origin) =
        match (numbers(t, layer, "mean")?, numbers(t, layer, "variance")?) {
            (Some(m), Some(v)) => (m, v, format!("{}.config", layer.json_path)),
            (None, None) => {
                let mut stats = store.vectors(layer, &["mean", "variance"])?.into_iter();
                let (Some((m, mo)), Some((v, _))) = (stats.next(), stats.next()) else {
                    unreachable!("two names, two vectors")
                };
                (widen(m), widen(v), mo)
            }
            _ => {
                return Err(config_err(
                    t,
                    layer,
                    "mean",
                    "mean and variance must be given together",
                ))
            }
        };
    if mean.len() != variance.len() && mean.len() != 1 && variance.len() != 1 {
        return Err(unsupported(
            layer,
            format!(
                "{} means and {} variances ({origin})",
                mean.len(),
                variance.len()
            ),
        ));
    }
    if let Some(v) = variance.iter().find(|v| **v < 0.0) {
        return Err(unsupported(
            layer,
            format!("variance {v} is negative ({origin})"),
        ));
    }
    // Keras: `ops.maximum(ops.sqrt(variance), epsilon())`, epsilon 1e-7.
    let sigma: Vec<f64> = variance.iter().map(|v| v.sqrt().max(1e-7)).collect();
    let n = mean.len().max(sigma.len());
    let at = |v: &[f64], i: usize| if v.len() == 1 { v[0] } else { v[i] };
    let (mut a, mut c) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let (m, s) = (at(&mean, i), at(&sigma, i));
        if invert {
            a.push(s);
            c.push(m);
        } else {
            a.push(1.0 / s);
            c.push(-m / s);
        }
    }
    Ok((a, c))
}

fn number(t: &Topology, layer: &LayerSpec, key: &str, default: f64) -> Result<f64, KerasError> {
    match layer.config.get(key) {
        None | Some(Value::Null) => Ok(default),
        Some(Value::Number(n)) => n
            .as_f64()
            .ok_or_else(|| config_err(t, layer, key, format!("bad number {n}"))),
        Some(other) => Err(config_err(
            t,
            layer,
            key,
            format!("expected a number, found {}", kind(other)),
        )),
    }
}

/// The Softmax layer as the softmax activation, when it normalises over the last axis (a
/// Dense layer's units): `axis` −1, or the last axis counted from the batch axis.
fn softmax_layer(
    t: &Topology,
    layer: &LayerSpec,
    shape: Option<&[Option<usize>]>,
) -> Result<Activation, KerasError> {
    let axis = match layer.config.get("axis") {
        Some(Value::Array(a)) if a.len() == 1 => a[0].as_i64(),
        Some(Value::Number(n)) => n.as_i64(),
        None | Some(Value::Null) => Some(-1),
        Some(other) => {
            return Err(config_err(
                t,
                layer,
                "axis",
                format!("expected an axis number, found {}", kind(other)),
            ))
        }
    };
    let last = shape.map(|s| s.len() as i64);
    match axis {
        Some(-1) => Ok(Activation::Softmax),
        Some(a) if Some(a) == last => Ok(Activation::Softmax),
        _ => Err(unsupported(
            layer,
            format!(
                "Softmax over axis {} is not over the units of the layer before it (axis -1)",
                layer
                    .config
                    .get("axis")
                    .map_or("?".to_string(), Value::to_string)
            ),
        )),
    }
}

/// A leaky ReLU's negative slope as the activation, if it is a finite float32.
fn leaky_slope(layer: &LayerSpec, slope: f64) -> Result<Activation, KerasError> {
    let alpha = slope as f32;
    if alpha.is_finite() {
        return Ok(Activation::LeakyRelu(alpha));
    }
    Err(unsupported(
        layer,
        format!("negative slope {slope} is not a finite float32"),
    ))
}

/// A PReLU layer whose slopes are one value (an `alpha` of one entry, as `shared_axes` over the
/// units gives, or every entry equal): exactly the leaky ReLU with that slope. Per-unit slopes
/// are refused: model.json's `leaky_relu` has one.
fn prelu_layer(store: &Store, layer: &LayerSpec) -> Result<Activation, KerasError> {
    let (alpha, object) = store
        .vectors(layer, &["alpha"])?
        .pop()
        .expect("one vector for one name");
    let Some(&first) = alpha.first() else {
        return Err(KerasError::Weights {
            layer: layer.name.clone(),
            object,
            message: "alpha has no values".into(),
        });
    };
    if alpha.iter().all(|&a| a == first) {
        return leaky_slope(layer, f64::from(first));
    }
    let (lo, hi) = alpha
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &a| {
            (l.min(a), h.max(a))
        });
    Err(unsupported(
        layer,
        format!(
            "PReLU with per-unit slopes ({} values from {lo} to {hi}): model.json's leaky_relu \
             has one slope (a PReLU with shared_axes over the units, or a LeakyReLU, is \
             imported)",
            alpha.len()
        ),
    ))
}

/// The ELU layer, if its `alpha` is 1 (TFLite's ELU has none; TF writes another alpha as ELU,
/// MUL, GREATER and SELECT_V2).
fn elu_layer(t: &Topology, layer: &LayerSpec) -> Result<Activation, KerasError> {
    let alpha = number(t, layer, "alpha", 1.0)?;
    if alpha == 1.0 {
        return Ok(Activation::Elu);
    }
    Err(unsupported(
        layer,
        format!("ELU with alpha {alpha}: TFLite's ELU has no alpha (only 1 is imported)"),
    ))
}

/// The LeakyReLU layer: Keras 3 calls its slope `negative_slope`, Keras 2 `alpha`; both
/// default to 0.3.
fn leaky_relu_layer(t: &Topology, layer: &LayerSpec) -> Result<Activation, KerasError> {
    let key = if layer.config.get("negative_slope").is_some() {
        "negative_slope"
    } else {
        "alpha"
    };
    leaky_slope(layer, number(t, layer, key, 0.3)?)
}

/// The ReLU layer's parameters as one of the activations, if they are plain ReLU or ReLU6.
fn relu_layer(t: &Topology, layer: &LayerSpec) -> Result<Activation, KerasError> {
    let max_value = match layer.config.get("max_value") {
        None | Some(Value::Null) => None,
        Some(_) => Some(number(t, layer, "max_value", 0.0)?),
    };
    let slope = number(t, layer, "negative_slope", 0.0)?;
    let threshold = number(t, layer, "threshold", 0.0)?;
    if slope != 0.0 && threshold == 0.0 && max_value.is_none() {
        return leaky_slope(layer, slope);
    }
    if slope != 0.0 || threshold != 0.0 {
        let cap = max_value.map_or(String::new(), |m| format!(", max_value {m}"));
        return Err(unsupported(
            layer,
            format!(
                "ReLU with negative_slope {slope}, threshold {threshold}{cap} is not one of \
                 {SUPPORTED_ACTIVATIONS} (leaky_relu is a negative_slope with threshold 0 and \
                 no max_value; the others need negative_slope and threshold 0)"
            ),
        ));
    }
    match max_value {
        None => Ok(Activation::Relu),
        Some(6.0) => Ok(Activation::Relu6),
        Some(m) => Err(unsupported(
            layer,
            format!(
                "ReLU with max_value {m} is not one of {SUPPORTED_ACTIVATIONS} (relu6 is \
                 max_value 6)"
            ),
        )),
    }
}

/// Rejects a Dense whose weights are stored quantized (Keras 3 `int8_from_float32` and kin).
fn check_dense_dtype(layer: &LayerSpec) -> Result<(), KerasError> {
    let (class, name) = match layer.config.get("dtype") {
        Some(Value::String(s)) => (String::new(), s.clone()),
        Some(Value::Object(o)) => (
            o.get("class_name")
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_string(),
            o.get("config")
                .and_then(|c| c.get("name"))
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_string(),
        ),
        _ => (String::new(), String::new()),
    };
    let quantized = class.starts_with("Quantized")
        || ["int8", "int4", "float8", "gptq"]
            .iter()
            .any(|q| name.contains(q))
        || layer
            .config
            .get("quantization_config")
            .is_some_and(|q| !q.is_null());
    if quantized {
        return Err(unsupported(
            layer,
            format!(
                "a Keras-quantized Dense (dtype policy {:?}): import the float model and let \
                 `convert --quantize` quantize it",
                if name.is_empty() { class } else { name }
            ),
        ));
    }
    Ok(())
}

fn positive_int(t: &Topology, layer: &LayerSpec, key: &str) -> Result<usize, KerasError> {
    match layer.config.get(key) {
        Some(Value::Number(n)) => n
            .as_u64()
            .filter(|&u| u > 0)
            .and_then(|u| usize::try_from(u).ok())
            .ok_or_else(|| {
                config_err(
                    t,
                    layer,
                    key,
                    format!("expected a positive integer, found {n}"),
                )
            }),
        Some(other) => Err(config_err(
            t,
            layer,
            key,
            format!("expected a positive integer, found {}", kind(other)),
        )),
        None => Err(config_err(t, layer, key, "missing")),
    }
}

/// Builds the model, returning it with one note per layer dropped, fused or filled in.
pub(crate) fn lower(t: &Topology, store: &Store) -> Result<(MlpModel, Vec<String>), KerasError> {
    let mut notes = Vec::new();
    let mut layers: Vec<DenseLayer> = Vec::new();
    // Rescaling/Normalization/BatchNormalization before the first Dense (the input scaler),
    // and those after the last Dense so far (`pending`): folded into the next Dense's inputs,
    // into the last Dense's outputs when an activation follows, or at the end the output
    // scaler.
    let (mut input_affine, mut pending) = (Affine::identity(), Affine::identity());
    let mut last_dense: Option<String> = None;
    // The value's shape without the batch axis; `None`: not declared (the first kernel says).
    let mut shape: Option<Vec<Option<usize>>> = t.input_shape.clone();
    let input_shape = t.input_shape.clone();

    for (i, layer) in t.chain.iter().enumerate() {
        match layer.class.as_str() {
            "InputLayer" => {
                if i != 0 {
                    return Err(unsupported(
                        layer,
                        "an InputLayer inside the chain of layers",
                    ));
                }
            }
            "Dense" => {
                check_dense_dtype(layer)?;
                let units = positive_int(t, layer, "units")?;
                let activation = activation_of(t, layer, "activation")?;
                let use_bias = match layer.config.get("use_bias") {
                    None | Some(Value::Null) => true,
                    Some(Value::Bool(b)) => *b,
                    Some(other) => {
                        return Err(config_err(
                            t,
                            layer,
                            "use_bias",
                            format!("expected true or false, found {}", kind(other)),
                        ))
                    }
                };
                let width = match &shape {
                    Some(s) if s.len() != 1 => {
                        return Err(unsupported(
                            layer,
                            format!(
                                "its input has shape {} and a Dense acts on the last axis \
                                 only; put a Flatten before it",
                                fmt_shape(s)
                            ),
                        ))
                    }
                    Some(s) => s[0],
                    None => None,
                };
                let w = store.dense(layer)?;
                let [rows, cols] = w.kernel_shape;
                let weights_err = |message: String| KerasError::Weights {
                    layer: layer.name.clone(),
                    object: w.kernel_object.clone(),
                    message,
                };
                if cols != units {
                    return Err(weights_err(format!(
                        "kernel is [{rows}, {cols}] but the layer has {units} units"
                    )));
                }
                if let Some(n) = width {
                    if rows != n {
                        return Err(weights_err(format!(
                            "kernel is [{rows}, {cols}] but the layer's input has {n} values"
                        )));
                    }
                }
                if rows == 0 {
                    return Err(weights_err(format!(
                        "kernel is [{rows}, {cols}]: no inputs"
                    )));
                }
                let bias = match (use_bias, w.bias) {
                    (true, Some((b, object))) => {
                        if b.len() != units {
                            return Err(KerasError::Weights {
                                layer: layer.name.clone(),
                                object,
                                message: format!(
                                    "bias has {} values but the layer has {units} units",
                                    b.len()
                                ),
                            });
                        }
                        b
                    }
                    (true, None) => {
                        return Err(weights_err(
                            "use_bias is true but the file stores no bias".into(),
                        ))
                    }
                    (false, None) => {
                        notes.push(format!(
                            "Dense {:?} has use_bias=false: its bias is {units} zeros",
                            layer.name
                        ));
                        vec![0.0; units]
                    }
                    (false, Some((_, object))) => {
                        return Err(KerasError::Weights {
                            layer: layer.name.clone(),
                            object,
                            message: "use_bias is false but the file stores a bias".into(),
                        })
                    }
                };
                let mut dense = DenseLayer {
                    units,
                    activation,
                    kernel: w.kernel.chunks(cols).map(<[f32]>::to_vec).collect(),
                    bias,
                    layer_norm: None,
                };
                if !pending.from.is_empty() {
                    fold(&mut dense, &pending, Side::Inputs, &layer.name)?;
                    notes.push(format!(
                        "{} folded into the weights of Dense {:?} (on its inputs)",
                        pending.names(),
                        layer.name
                    ));
                    pending = Affine::identity();
                }
                layers.push(dense);
                last_dense = Some(layer.name.clone());
                shape = Some(vec![Some(units)]);
            }
            "Rescaling" | "Normalization" | "BatchNormalization" => {
                let (a2, c2) = affine_of(t, store, layer, shape.as_deref())?;
                let width = match &shape {
                    Some(s) if s.len() == 1 => s[0],
                    Some(s) if a2.len() > 1 || c2.len() > 1 => {
                        return Err(unsupported(
                            layer,
                            format!(
                                "per-value statistics on an input of shape {}: put it after \
                                 a Flatten",
                                fmt_shape(s)
                            ),
                        ))
                    }
                    _ => None,
                };
                for v in [&a2, &c2] {
                    if let (Some(n), m) = (width, v.len()) {
                        if m != 1 && m != n {
                            return Err(unsupported(
                                layer,
                                format!("{m} values for an input of {n}"),
                            ));
                        }
                    }
                }
                let side = if layers.is_empty() {
                    &mut input_affine
                } else {
                    &mut pending
                };
                let (a, c) = side.then(&a2, &c2).ok_or_else(|| {
                    unsupported(
                        layer,
                        format!(
                            "{} values do not match the {} of {:?} before it",
                            a2.len().max(c2.len()),
                            side.a.len(),
                            side.from.last().map_or("", |(n, _)| n.as_str())
                        ),
                    )
                })?;
                side.a = a;
                side.c = c;
                side.from.push((layer.name.clone(), layer.class.clone()));
                // Where a map after a Dense goes is known at the next Dense, activation or
                // the end; its note is written then.
                if layers.is_empty() {
                    notes.push(format!(
                        "{} {:?} folded into the input scaler",
                        layer.class, layer.name
                    ));
                }
            }
            "LayerNormalization" => {
                layer_norm_layer(t, store, layer, shape.as_deref(), &mut layers, &pending)?;
                notes.push(format!(
                    "LayerNormalization {:?} normalises the units of Dense {:?}",
                    layer.name,
                    last_dense.as_deref().unwrap_or("")
                ));
            }
            "Activation" | "ReLU" | "Softmax" | "LeakyReLU" | "ELU" | "PReLU" => {
                let act = match layer.class.as_str() {
                    "ReLU" => relu_layer(t, layer)?,
                    "PReLU" => prelu_layer(store, layer)?,
                    "ELU" => elu_layer(t, layer)?,
                    "LeakyReLU" => leaky_relu_layer(t, layer)?,
                    "Softmax" => softmax_layer(t, layer, shape.as_deref())?,
                    _ => activation_of(t, layer, "activation")?,
                };
                // After a LayerNormalization (and nothing between): the normalisation's own
                // activation, which the converter writes after it.
                if let (
                    Some(DenseLayer {
                        layer_norm: Some(norm),
                        ..
                    }),
                    Some(prev_name),
                    true,
                ) = (layers.last_mut(), &last_dense, pending.from.is_empty())
                {
                    let Some(a) = compose(norm.activation, act) else {
                        return Err(unsupported(
                            layer,
                            format!(
                                "it applies {act} after the LayerNormalization of Dense \
                                 {prev_name:?} already applies {}, and the two do not \
                                 compose into one of {SUPPORTED_ACTIVATIONS}",
                                norm.activation
                            ),
                        ));
                    };
                    notes.push(format!(
                        "{} {:?} ({act}) applied after the LayerNormalization of Dense \
                         {prev_name:?}",
                        layer.class, layer.name
                    ));
                    norm.activation = a;
                    continue;
                }
                if let (false, Some(prev), Some(prev_name)) = (
                    pending.from.is_empty() || act == Activation::Linear,
                    layers.last_mut(),
                    &last_dense,
                ) {
                    if prev.activation != Activation::Linear {
                        return Err(unsupported(
                            layer,
                            format!(
                                "it applies {act} after {}, which rescales the output of Dense \
                                 {prev_name:?} after its {}: a map between two activations \
                                 cannot be folded into a Dense",
                                pending.names(),
                                prev.activation
                            ),
                        ));
                    }
                    fold(prev, &pending, Side::Outputs, prev_name)?;
                    notes.push(format!(
                        "{} folded into the weights of Dense {prev_name:?} (on its outputs)",
                        pending.names()
                    ));
                    pending = Affine::identity();
                }
                match (layers.last_mut(), &last_dense) {
                    (Some(prev), Some(prev_name)) => match compose(prev.activation, act) {
                        Some(a) => {
                            notes.push(format!(
                                "{} {:?} ({act}) fused into Dense {prev_name:?}, which now \
                                 applies {a}",
                                layer.class, layer.name
                            ));
                            prev.activation = a;
                        }
                        None => {
                            return Err(unsupported(
                                layer,
                                format!(
                                    "it applies {act} after Dense {prev_name:?} already applies \
                                     {}, and the two do not compose into one of \
                                     {SUPPORTED_ACTIVATIONS}",
                                    prev.activation
                                ),
                            ))
                        }
                    },
                    _ if act == Activation::Linear => {
                        notes.push(format!(
                            "{} {:?} (linear) dropped: the identity",
                            layer.class, layer.name
                        ));
                    }
                    _ => {
                        return Err(unsupported(
                            layer,
                            format!(
                                "it applies {act} to the model's inputs, before any Dense \
                                 layer; activations can only follow a Dense"
                            ),
                        ))
                    }
                }
            }
            c if IDENTITIES.contains(&c) => {
                notes.push(format!(
                    "{c} {:?} dropped: the identity at inference",
                    layer.name
                ));
            }
            "Flatten" => {
                let channels_first = layer.config.get("data_format").and_then(Value::as_str)
                    == Some("channels_first");
                shape = match shape {
                    Some(s) if channels_first && s.len() >= 2 => {
                        return Err(unsupported(
                            layer,
                            format!(
                                "Flatten with data_format channels_first moves the first axis \
                                 of its {} input last, which reorders the values",
                                fmt_shape(&s)
                            ),
                        ))
                    }
                    Some(s) => {
                        let n = s
                            .iter()
                            .try_fold(1usize, |a, d| d.and_then(|d| a.checked_mul(d)));
                        if s.len() != 1 {
                            notes.push(format!(
                                "Flatten {:?}: {} flattened row-major to {} values",
                                layer.name,
                                fmt_shape(&s),
                                n.map_or("?".into(), |n| n.to_string())
                            ));
                        } else {
                            notes.push(format!(
                                "Flatten {:?} dropped: its input is already flat",
                                layer.name
                            ));
                        }
                        Some(vec![n])
                    }
                    None => Some(vec![None]),
                };
            }
            "Reshape" => {
                let path_key = "target_shape";
                let target = match layer.config.get(path_key) {
                    Some(Value::Array(a)) => a
                        .iter()
                        .map(|d| d.as_i64().filter(|&d| d == -1 || d > 0))
                        .collect::<Option<Vec<i64>>>()
                        .ok_or_else(|| {
                            config_err(t, layer, path_key, "expected positive sizes or one -1")
                        })?,
                    _ => return Err(config_err(t, layer, path_key, "expected a list of sizes")),
                };
                let Some(total) = shape.as_ref().and_then(|s| {
                    s.iter()
                        .try_fold(1usize, |a, d| d.and_then(|d| a.checked_mul(d)))
                }) else {
                    return Err(unsupported(
                        layer,
                        format!(
                            "Reshape of an input of unknown shape {}: the sizes must be known",
                            shape.as_deref().map_or("(not declared)".into(), fmt_shape)
                        ),
                    ));
                };
                let unknown = target.iter().filter(|&&d| d == -1).count();
                let known: usize = target
                    .iter()
                    .filter(|&&d| d > 0)
                    .map(|&d| d as usize)
                    .try_fold(1usize, |a, d| a.checked_mul(d))
                    .unwrap_or(usize::MAX);
                let resolved: Option<Vec<usize>> = match unknown {
                    0 if known == total => Some(target.iter().map(|&d| d as usize).collect()),
                    1 if known > 0 && total.is_multiple_of(known) => Some(
                        target
                            .iter()
                            .map(|&d| if d == -1 { total / known } else { d as usize })
                            .collect(),
                    ),
                    _ => None,
                };
                let Some(resolved) = resolved else {
                    return Err(unsupported(
                        layer,
                        format!(
                            "target_shape {target:?} does not hold the {total} values of its \
                             input"
                        ),
                    ));
                };
                notes.push(format!(
                    "Reshape {:?}: {} → {:?}, the same values in the same order",
                    layer.name,
                    shape.as_deref().map_or("?".into(), fmt_shape),
                    resolved
                ));
                shape = Some(resolved.into_iter().map(Some).collect());
            }
            _ => return Err(unsupported(layer, reason_for(layer))),
        }
    }

    let Some(first) = layers.first() else {
        return Err(KerasError::Unsupported {
            layer: t.model_name.clone().unwrap_or_else(|| "(model)".into()),
            class: match t.kind {
                ModelKind::Sequential => "Sequential".into(),
                ModelKind::Functional => "Functional".into(),
            },
            reason: "the model has no Dense layer".into(),
        });
    };
    let n_in = first.kernel.len();
    if let Some(s) = input_shape.filter(|s| s.len() > 1) {
        notes.insert(
            0,
            format!(
                "the {} input is fed as {n_in} values, row-major",
                fmt_shape(&s)
            ),
        );
    }
    let n_out = layers.last().map_or(0, |l| l.units);
    // x' = a·x + c is model.json's (x − mean) / scale with scale = 1/a, mean = −c/a; the
    // output's y = a·y' + c its y' · scale + mean.
    let scaler = |affine: &Affine, n: usize, input: bool| -> Result<Option<Scaler>, KerasError> {
        if affine.from.is_empty() {
            return Ok(None);
        }
        let (layer, class) = affine.from[0].clone();
        let (a, c) = affine.expanded(n).ok_or_else(|| KerasError::Unsupported {
            layer: layer.clone(),
            class: class.clone(),
            reason: format!(
                "{} values for {n} {}",
                affine.a.len(),
                if input { "inputs" } else { "outputs" }
            ),
        })?;
        let (mean, scale): (Vec<f64>, Vec<f64>) = if input {
            a.iter().zip(&c).map(|(a, c)| (-c / a, 1.0 / a)).unzip()
        } else {
            (c, a)
        };
        if mean.iter().chain(&scale).any(|v| !v.is_finite()) || scale.contains(&0.0) {
            return Err(KerasError::Unsupported {
                layer,
                class,
                reason: "the composed scaling is not finite and non-zero".into(),
            });
        }
        Ok(Some(Scaler { mean, scale }))
    };
    let input_scaler = scaler(&input_affine, n_in, true)?;
    if !pending.from.is_empty() {
        notes.push(format!("{} folded into the output scaler", pending.names()));
    }
    let output_scaler = scaler(&pending, n_out, false)?;
    let model = MlpModel {
        inputs: (0..n_in).map(|i| format!("input{i}")).collect(),
        outputs: (0..n_out).map(|i| format!("output{i}")).collect(),
        layers,
        input_scaler,
        output_scaler,
    };
    Ok((model, notes))
}

#[cfg(test)]
mod tests {
    use super::{compose, Affine};

    #[test]
    fn affine_maps_compose_in_order_and_broadcast_single_entries() {
        // Rescaling(0.5, offset 0.25), then (x − m)/σ with m = (1, 2), σ = (2, 4).
        let mut f = Affine::identity();
        (f.a, f.c) = f.then(&[0.5], &[0.25]).unwrap();
        (f.a, f.c) = f.then(&[0.5, 0.25], &[-0.5, -0.5]).unwrap();
        for x in [-3.0f64, 0.0, 1.5, 10.0] {
            let want = [
                ((x * 0.5 + 0.25) - 1.0) / 2.0,
                ((x * 0.5 + 0.25) - 2.0) / 4.0,
            ];
            let (a, c) = f.expanded(2).unwrap();
            for k in 0..2 {
                assert!((a[k] * x + c[k] - want[k]).abs() < 1e-15, "{x} {k}");
            }
        }
        assert!(f.then(&[1.0, 2.0, 3.0], &[0.0]).is_none());
        assert!(f.expanded(3).is_none());
        assert_eq!(
            Affine::identity().expanded(3).unwrap(),
            (vec![1.0; 3], vec![0.0; 3])
        );
    }
    use crate::convert::Activation::{self, *};

    #[test]
    fn composition_is_exact_where_it_exists() {
        // Check each claimed composition on a grid of points, including the kinks at 0 and 6.
        let xs: Vec<f64> = (-80..=80).map(|i| f64::from(i) / 8.0).collect();
        for inner in Activation::ALL {
            for outer in Activation::ALL {
                if let Some(c) = compose(inner, outer) {
                    // Whole rows, for softmax; a slice of the grid is a row of its own too.
                    for row in [&xs[..], &xs[70..90]] {
                        let mut one = row.to_vec();
                        c.apply_row(&mut one);
                        let mut two = row.to_vec();
                        inner.apply_row(&mut two);
                        outer.apply_row(&mut two);
                        assert_eq!(one, two, "{inner}∘{outer}");
                    }
                }
            }
        }
        assert_eq!(compose(Tanh, Sigmoid), None);
        assert_eq!(compose(Relu, Tanh), None);
        assert_eq!(compose(Tanh, Relu), None);
        assert_eq!(compose(Sigmoid, Relu), Some(Sigmoid));
        assert_eq!(compose(Softmax, Relu6), Some(Softmax));
        assert_eq!(compose(Exponential, Relu), Some(Exponential));
        assert_eq!(compose(Exponential, Relu6), None);
        assert_eq!(compose(Gelu, Relu), None);
        assert_eq!(compose(Relu, Softmax), None);
        assert_eq!(compose(LeakyRelu(0.1), Relu), Some(Relu));
        assert_eq!(compose(LeakyRelu(-0.1), Relu), None);
        assert_eq!(compose(Relu6, LeakyRelu(0.3)), Some(Relu6));
        assert_eq!(compose(Tanh, LeakyRelu(0.3)), None);
    }
}
