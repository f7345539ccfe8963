//! The model's JSON config → one chain of layers from the input to the output.
//!
//! Four dialects arrive here: Keras 2 Sequential (`config` a list, or an object with
//! `layers`), Keras 3 Sequential (entries with `module`/`build_config`), and functional models
//! in the Keras 2 node format (`[["name", 0, 0, {}]]`) and the Keras 3 one (`{"args": [...]}`
//! holding `__keras_tensor__` objects with a `keras_history`).

use serde_json::Value;

use super::{ConfigSource, KerasError};

/// One layer of the config, with what the importer needs to find it again.
#[derive(Debug, Clone)]
pub(crate) struct LayerSpec {
    /// `config.name` (or the entry's `name`).
    pub name: String,
    /// `class_name`, e.g. `Dense`.
    pub class: String,
    /// The layer's own `config` object.
    pub config: Value,
    /// JSON path of the layer's entry, for errors.
    pub json_path: String,
    /// The group Keras 3 saves this layer's variables under (`layers/dense_1`): the snake-case
    /// class name, numbered in order of appearance among the model's layers.
    pub keras3_path: String,
    /// The entry names a class outside Keras (`module` not `keras...`, or a registered name).
    pub custom: bool,
}

/// Sequential or functional.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ModelKind {
    Sequential,
    Functional,
}

/// A model as a single chain of layers, input first.
#[derive(Debug, Clone)]
pub(crate) struct Topology {
    /// Sequential or functional.
    pub kind: ModelKind,
    /// The model's own name, where the config has one.
    pub model_name: Option<String>,
    /// The layers in the order data flows through them (InputLayer, if any, first).
    pub chain: Vec<LayerSpec>,
    /// The input's shape without the batch axis, if the config says (`None` entries are
    /// axes of unknown size).
    pub input_shape: Option<Vec<Option<usize>>>,
    /// Where the config came from, for errors found later.
    pub source: ConfigSource,
}

/// Parses config JSON, turning a syntax error into one with a line and column.
pub(crate) fn parse_json(text: &str, source: ConfigSource) -> Result<Value, KerasError> {
    serde_json::from_str(text).map_err(|e| KerasError::ConfigSyntax {
        source,
        line: e.line(),
        column: e.column(),
        message: {
            let m = e.to_string();
            let suffix = format!(" at line {} column {}", e.line(), e.column());
            m.strip_suffix(&suffix).map_or(m.clone(), str::to_string)
        },
    })
}

struct Cx {
    source: ConfigSource,
}

impl Cx {
    fn err(&self, path: &str, message: impl Into<String>) -> KerasError {
        KerasError::Config {
            source: self.source,
            path: path.to_string(),
            message: message.into(),
        }
    }

    fn obj<'v>(
        &self,
        v: &'v Value,
        path: &str,
    ) -> Result<&'v serde_json::Map<String, Value>, KerasError> {
        v.as_object()
            .ok_or_else(|| self.err(path, format!("expected an object, found {}", kind(v))))
    }

    fn arr<'v>(&self, v: &'v Value, path: &str) -> Result<&'v [Value], KerasError> {
        v.as_array()
            .map(Vec::as_slice)
            .ok_or_else(|| self.err(path, format!("expected a list, found {}", kind(v))))
    }

    fn str<'v>(&self, v: &'v Value, path: &str) -> Result<&'v str, KerasError> {
        v.as_str()
            .ok_or_else(|| self.err(path, format!("expected a string, found {}", kind(v))))
    }
}

/// A JSON value's kind, for messages.
pub(crate) fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// Keras's `naming.to_snake_case` for the identifier class names layers have: an underscore
/// before each capitalised word (`BatchNormalization` → `batch_normalization`) and between a
/// lower-case letter and a capital (`Conv2D` stays `conv2d`).
pub(crate) fn snake_case(name: &str) -> String {
    let c: Vec<char> = name
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    // Pass 1: "(.)([A-Z][a-z]+)" → "\1_\2", matches taken left to right without overlap.
    let mut pass1 = String::new();
    let mut i = 0;
    while i < c.len() {
        pass1.push(c[i]);
        let word = i + 1;
        if word + 1 < c.len() && c[word].is_ascii_uppercase() && c[word + 1].is_ascii_lowercase() {
            let mut end = word + 1;
            while end < c.len() && c[end].is_ascii_lowercase() {
                end += 1;
            }
            pass1.push('_');
            pass1.extend(&c[word..end]);
            i = end;
        } else {
            i += 1;
        }
    }
    // Pass 2: "([a-z])([A-Z])" → "\1_\2".
    let p: Vec<char> = pass1.chars().collect();
    let mut out = String::new();
    for (k, &ch) in p.iter().enumerate() {
        out.push(ch);
        if ch.is_ascii_lowercase() && p.get(k + 1).is_some_and(|n| n.is_ascii_uppercase()) {
            out.push('_');
        }
    }
    out.to_lowercase()
}

/// Reads a shape list (`[null, 6]`), batch axis included.
fn shape_of(cx: &Cx, v: &Value, path: &str) -> Result<Vec<Option<usize>>, KerasError> {
    cx.arr(v, path)?
        .iter()
        .enumerate()
        .map(|(i, d)| match d {
            Value::Null => Ok(None),
            Value::Number(n) => n
                .as_u64()
                .and_then(|u| usize::try_from(u).ok())
                .map(Some)
                .ok_or_else(|| cx.err(&format!("{path}[{i}]"), format!("bad dimension {n}"))),
            other => Err(cx.err(
                &format!("{path}[{i}]"),
                format!("expected a dimension, found {}", kind(other)),
            )),
        })
        .collect()
}

/// The batch-free input shape a layer config declares (`batch_shape` in Keras 3,
/// `batch_input_shape` in Keras 2), if any.
fn declared_input_shape(
    cx: &Cx,
    layer: &LayerSpec,
) -> Result<Option<Vec<Option<usize>>>, KerasError> {
    for key in ["batch_shape", "batch_input_shape"] {
        if let Some(v) = layer.config.get(key).filter(|v| !v.is_null()) {
            let path = format!("{}.config.{key}", layer.json_path);
            let s = shape_of(cx, v, &path)?;
            if s.is_empty() {
                return Err(cx.err(&path, "a shape without its batch axis"));
            }
            return Ok(Some(s[1..].to_vec()));
        }
    }
    Ok(None)
}

impl Topology {
    /// Reads the chain of layers out of a whole-model config (`{"class_name": ..., "config":
    /// ...}`).
    pub(crate) fn from_json(root: &Value, source: ConfigSource) -> Result<Topology, KerasError> {
        let cx = Cx { source };
        let top = cx.obj(root, "(root)")?;
        // A Keras 2 `model_config` may wrap itself once more as {"config": {...}} only in
        // odd exports; the class name must be here.
        let class = cx.str(
            top.get("class_name")
                .ok_or_else(|| cx.err("class_name", "missing: not a Keras model config"))?,
            "class_name",
        )?;
        let cfg = top
            .get("config")
            .ok_or_else(|| cx.err("config", "missing: not a Keras model config"))?;
        let model_name = cfg.get("name").and_then(Value::as_str).map(str::to_string);
        let (kind, entries, entries_path) = match class {
            "Sequential" => match cfg {
                // Keras 2.0-2.2.4: the config is the layer list itself.
                Value::Array(a) => (ModelKind::Sequential, a.as_slice(), "config".to_string()),
                _ => {
                    let o = cx.obj(cfg, "config")?;
                    let l = o
                        .get("layers")
                        .ok_or_else(|| cx.err("config.layers", "missing"))?;
                    (
                        ModelKind::Sequential,
                        cx.arr(l, "config.layers")?,
                        "config.layers".to_string(),
                    )
                }
            },
            "Functional" | "Model" => {
                let o = cx.obj(cfg, "config")?;
                let l = o
                    .get("layers")
                    .ok_or_else(|| cx.err("config.layers", "missing"))?;
                (
                    ModelKind::Functional,
                    cx.arr(l, "config.layers")?,
                    "config.layers".to_string(),
                )
            }
            other => {
                return Err(KerasError::Unsupported {
                    layer: model_name.unwrap_or_else(|| "(model)".into()),
                    class: other.to_string(),
                    reason: "the model is neither Sequential nor functional (a subclassed or \
                             custom model has no layer graph in its config to import)"
                        .into(),
                })
            }
        };
        let mut layers = Vec::with_capacity(entries.len());
        for (i, e) in entries.iter().enumerate() {
            layers.push(layer_spec(&cx, e, &format!("{entries_path}[{i}]"))?);
        }
        assign_keras3_paths(&mut layers, kind);
        let chain = match kind {
            ModelKind::Sequential => layers,
            ModelKind::Functional => functional_chain(&cx, cfg, entries, &layers)?,
        };
        let mut input_shape = None;
        if let Some(first) = chain.first() {
            input_shape = declared_input_shape(&cx, first)?;
        }
        if input_shape.is_none() {
            // Keras 3 Sequential without an InputLayer entry keeps the shape in build_config.
            if let Some(v) = top
                .get("build_config")
                .and_then(|b| b.get("input_shape"))
                .filter(|v| !v.is_null())
            {
                let s = shape_of(&cx, v, "build_config.input_shape")?;
                if !s.is_empty() {
                    input_shape = Some(s[1..].to_vec());
                }
            }
        }
        Ok(Topology {
            kind,
            model_name,
            chain,
            input_shape,
            source,
        })
    }
}

fn layer_spec(cx: &Cx, entry: &Value, path: &str) -> Result<LayerSpec, KerasError> {
    let o = cx.obj(entry, path)?;
    let class = cx
        .str(
            o.get("class_name")
                .ok_or_else(|| cx.err(&format!("{path}.class_name"), "missing"))?,
            &format!("{path}.class_name"),
        )?
        .to_string();
    let config = o
        .get("config")
        .cloned()
        .ok_or_else(|| cx.err(&format!("{path}.config"), "missing"))?;
    let name = match o.get("name").or_else(|| config.get("name")) {
        Some(v) => cx.str(v, &format!("{path}.config.name"))?.to_string(),
        None => return Err(cx.err(&format!("{path}.config.name"), "missing")),
    };
    if !config.is_object() {
        return Err(cx.err(
            &format!("{path}.config"),
            format!("expected an object, found {}", kind(&config)),
        ));
    }
    let custom = o
        .get("module")
        .and_then(Value::as_str)
        .is_some_and(|m| !(m.starts_with("keras") || m.starts_with("tf_keras")))
        || o.get("registered_name").is_some_and(Value::is_string);
    Ok(LayerSpec {
        name,
        class,
        config,
        json_path: path.to_string(),
        keras3_path: String::new(),
        custom,
    })
}

/// Keras 3 saves each layer of `model.layers` under `layers/<snake_case(class)>[_<n>]`;
/// Sequential's `layers` leaves its InputLayer out, a functional model's keeps it.
fn assign_keras3_paths(layers: &mut [LayerSpec], kind: ModelKind) {
    let mut used: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for l in layers.iter_mut() {
        if kind == ModelKind::Sequential && l.class == "InputLayer" {
            continue;
        }
        let base = snake_case(&l.class);
        let name = match used.get_mut(&base) {
            Some(n) => {
                *n += 1;
                format!("{base}_{n}")
            }
            None => {
                used.insert(base.clone(), 0);
                base
            }
        };
        l.keras3_path = format!("layers/{name}");
    }
}

/// `input_layers`/`output_layers`: `["name", 0, 0]` for one, `[["a", 0, 0], ...]` for several.
fn endpoint_names(cx: &Cx, v: &Value, path: &str) -> Result<Vec<String>, KerasError> {
    let a = cx.arr(v, path)?;
    if a.first().is_some_and(Value::is_string) {
        return Ok(vec![cx.str(&a[0], &format!("{path}[0]"))?.to_string()]);
    }
    a.iter()
        .enumerate()
        .map(|(i, e)| {
            let p = format!("{path}[{i}]");
            let inner = cx.arr(e, &p)?;
            let first = inner
                .first()
                .ok_or_else(|| cx.err(&p, "empty tensor reference"))?;
            Ok(cx.str(first, &format!("{p}[0]"))?.to_string())
        })
        .collect()
}

/// The layers one call node reads from, in order.
fn node_inputs(cx: &Cx, node: &Value, path: &str) -> Result<Vec<String>, KerasError> {
    match node {
        // Keras 2: a list of [layer_name, node_index, tensor_index, kwargs].
        Value::Array(refs) => refs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let p = format!("{path}[{i}]");
                let inner = cx.arr(r, &p)?;
                let first = inner
                    .first()
                    .ok_or_else(|| cx.err(&p, "empty tensor reference"))?;
                Ok(cx.str(first, &format!("{p}[0]"))?.to_string())
            })
            .collect(),
        // Keras 3: {"args": [...], "kwargs": {...}} with tensors anywhere inside.
        Value::Object(o) => {
            let mut out = Vec::new();
            for key in ["args", "kwargs"] {
                if let Some(v) = o.get(key) {
                    collect_tensors(v, &mut out);
                }
            }
            Ok(out)
        }
        other => Err(cx.err(path, format!("expected a call node, found {}", kind(other)))),
    }
}

fn collect_tensors(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(o) => {
            if o.get("class_name").and_then(Value::as_str) == Some("__keras_tensor__") {
                if let Some(name) = o
                    .get("config")
                    .and_then(|c| c.get("keras_history"))
                    .and_then(|h| h.get(0))
                    .and_then(Value::as_str)
                {
                    out.push(name.to_string());
                }
            } else {
                o.values().for_each(|x| collect_tensors(x, out));
            }
        }
        Value::Array(a) => a.iter().for_each(|x| collect_tensors(x, out)),
        _ => {}
    }
}

/// Walks a functional model back from its output to its input, insisting on one chain.
fn functional_chain(
    cx: &Cx,
    cfg: &Value,
    entries: &[Value],
    layers: &[LayerSpec],
) -> Result<Vec<LayerSpec>, KerasError> {
    let model = cfg
        .get("name")
        .and_then(Value::as_str)
        .unwrap_or("(model)")
        .to_string();
    let class = "Functional".to_string();
    let inputs = endpoint_names(
        cx,
        cfg.get("input_layers")
            .ok_or_else(|| cx.err("config.input_layers", "missing"))?,
        "config.input_layers",
    )?;
    let outputs = endpoint_names(
        cx,
        cfg.get("output_layers")
            .ok_or_else(|| cx.err("config.output_layers", "missing"))?,
        "config.output_layers",
    )?;
    if inputs.len() != 1 {
        return Err(KerasError::Unsupported {
            layer: model,
            class,
            reason: format!(
                "the model has {} inputs ({}); only a single input is supported",
                inputs.len(),
                inputs.join(", ")
            ),
        });
    }
    if outputs.len() != 1 {
        return Err(KerasError::Unsupported {
            layer: model,
            class,
            reason: format!(
                "the model has {} outputs ({}); only a single output is supported",
                outputs.len(),
                outputs.join(", ")
            ),
        });
    }
    let find = |name: &str| layers.iter().position(|l| l.name == name);
    let mut chain = Vec::new();
    let mut current = outputs[0].clone();
    loop {
        let Some(idx) = find(&current) else {
            return Err(cx.err(
                "config.layers",
                format!("no layer named {current:?}, though the graph refers to it"),
            ));
        };
        if chain.contains(&idx) {
            return Err(cx.err(
                &layers[idx].json_path,
                format!("layer {current:?} is its own ancestor (a cycle)"),
            ));
        }
        chain.push(idx);
        let layer = &layers[idx];
        let nodes_path = format!("{}.inbound_nodes", layer.json_path);
        let nodes = match entries[idx].get("inbound_nodes") {
            Some(v) => cx.arr(v, &nodes_path)?,
            None => &[],
        };
        if nodes.is_empty() {
            if layer.class == "InputLayer" {
                if layer.name != inputs[0] {
                    return Err(cx.err(
                        &layer.json_path,
                        format!(
                            "the output is computed from InputLayer {:?}, not the model's \
                             input {:?}",
                            layer.name, inputs[0]
                        ),
                    ));
                }
                break;
            }
            return Err(cx.err(
                &nodes_path,
                format!(
                    "layer {:?} has no inputs and is not an InputLayer",
                    layer.name
                ),
            ));
        }
        if nodes.len() > 1 {
            return Err(KerasError::Unsupported {
                layer: layer.name.clone(),
                class: layer.class.clone(),
                reason: format!(
                    "the layer is called {} times (shared weights): not a single chain of \
                     layers",
                    nodes.len()
                ),
            });
        }
        let srcs = node_inputs(cx, &nodes[0], &format!("{nodes_path}[0]"))?;
        match srcs.len() {
            1 => current = srcs[0].clone(),
            0 => {
                return Err(cx.err(
                    &format!("{nodes_path}[0]"),
                    format!("layer {:?} is called on no tensor", layer.name),
                ))
            }
            n => {
                return Err(KerasError::Unsupported {
                    layer: layer.name.clone(),
                    class: layer.class.clone(),
                    reason: format!(
                        "it merges {n} branches ({}): not a single chain of Dense layers",
                        srcs.join(", ")
                    ),
                })
            }
        }
    }
    chain.reverse();
    // A layer outside the chain that reads from it makes a branch that does not reach the
    // output: impossible in a saved functional model, but say so rather than drop it.
    if let Some(extra) = layers
        .iter()
        .enumerate()
        .find(|(i, l)| !chain.contains(i) && l.class != "InputLayer")
    {
        return Err(KerasError::Unsupported {
            layer: extra.1.name.clone(),
            class: extra.1.class.clone(),
            reason: "the layer is not on the path from the input to the output: not a single \
                     chain of layers"
                .into(),
        });
    }
    Ok(chain.into_iter().map(|i| layers[i].clone()).collect())
}

#[cfg(test)]
mod tests {
    use super::snake_case;

    #[test]
    fn snake_case_matches_keras_naming() {
        for (class, path) in [
            ("Dense", "dense"),
            ("InputLayer", "input_layer"),
            ("BatchNormalization", "batch_normalization"),
            ("Conv2D", "conv2d"),
            ("LSTM", "lstm"),
            ("ReLU", "re_lu"),
            ("Dropout", "dropout"),
            ("GaussianNoise", "gaussian_noise"),
            ("Conv2DTranspose", "conv2d_transpose"),
            ("PReLU", "p_re_lu"),
            ("ABCDef", "abc_def"),
            ("aBCd", "a_b_cd"),
            ("XY", "xy"),
            ("My2Layer", "my2_layer"),
        ] {
            assert_eq!(snake_case(class), path, "{class}");
        }
    }
}
