//! A chain of Keras layers → the dense layers of a [`MlpModel`].
//!
//! The chain is walked once with the shape of the value flowing through it: Dense layers take
//! their weights, activation layers are fused into the Dense before them (where the two
//! compose into one of the five activations), inference-time identities are dropped, and
//! Flatten/Reshape only re-label the shape, which is exact because both keep row-major order.

use serde_json::Value;

use super::config::{kind, LayerSpec, ModelKind, Topology};
use super::weights::Store;
use super::KerasError;
use crate::convert::{Activation, DenseLayer, MlpModel};

/// The activation names the importer maps, as the messages list them.
const SUPPORTED_ACTIVATIONS: &str = "linear, relu, relu6, tanh, sigmoid";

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
    let hint = "this importer reads chains of InputLayer, Dense, Activation, ReLU, Dropout, \
                Flatten and Reshape";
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
        return "not a Dense-family layer (a normalisation; fold it into the neighbouring Dense \
                weights before saving to import the model)"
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
    if ["Softmax", "LeakyReLU", "PReLU", "ELU", "ThresholdedReLU"].contains(&c) {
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
        // The sigmoid is already in (0, 1), where both ReLUs are the identity.
        (Sigmoid, Relu | Relu6) => Some(Sigmoid),
        _ => None,
    }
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

/// The ReLU layer's parameters as one of the activations, if they are plain ReLU or ReLU6.
fn relu_layer(t: &Topology, layer: &LayerSpec) -> Result<Activation, KerasError> {
    let max_value = match layer.config.get("max_value") {
        None | Some(Value::Null) => None,
        Some(_) => Some(number(t, layer, "max_value", 0.0)?),
    };
    let slope = number(t, layer, "negative_slope", 0.0)?;
    let threshold = number(t, layer, "threshold", 0.0)?;
    if slope != 0.0 || threshold != 0.0 {
        return Err(unsupported(
            layer,
            format!(
                "ReLU with negative_slope {slope} and threshold {threshold} is not one of \
                 {SUPPORTED_ACTIVATIONS} (those need both 0)"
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
                layers.push(DenseLayer {
                    units,
                    activation,
                    kernel: w.kernel.chunks(cols).map(<[f32]>::to_vec).collect(),
                    bias,
                });
                last_dense = Some(layer.name.clone());
                shape = Some(vec![Some(units)]);
            }
            "Activation" | "ReLU" => {
                let act = if layer.class == "ReLU" {
                    relu_layer(t, layer)?
                } else {
                    activation_of(t, layer, "activation")?
                };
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
    let model = MlpModel {
        inputs: (0..n_in).map(|i| format!("input{i}")).collect(),
        outputs: (0..n_out).map(|i| format!("output{i}")).collect(),
        layers,
        input_scaler: None,
        output_scaler: None,
    };
    Ok((model, notes))
}

#[cfg(test)]
mod tests {
    use super::compose;
    use crate::convert::Activation::{self, *};

    #[test]
    fn composition_is_exact_where_it_exists() {
        // Check each claimed composition on a grid of points, including the kinks at 0 and 6.
        let xs: Vec<f64> = (-80..=80).map(|i| f64::from(i) / 8.0).collect();
        for inner in Activation::ALL {
            for outer in Activation::ALL {
                if let Some(c) = compose(inner, outer) {
                    for &x in &xs {
                        assert_eq!(
                            c.apply(x),
                            outer.apply(inner.apply(x)),
                            "{inner}∘{outer} at {x}"
                        );
                    }
                }
            }
        }
        assert_eq!(compose(Tanh, Sigmoid), None);
        assert_eq!(compose(Relu, Tanh), None);
        assert_eq!(compose(Tanh, Relu), None);
        assert_eq!(compose(Sigmoid, Relu), Some(Sigmoid));
    }
}
