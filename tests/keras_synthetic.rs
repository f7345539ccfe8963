//! Legacy Keras `.h5` files written here with hdf5-pure's writer, in the exact layout Keras 2
//! uses (`model_config` JSON attribute; `/model_weights/<layer>/<layer>/kernel:0` listed by
//! fixed-length `weight_names`): the dialects and the cases the Keras fixtures do not cover
//! (Keras 2 functional node lists, ReLU layers, chained activations, weights that do not fit
//! their config), each checked against values worked out by hand.

use hdf5_pure::{AttrValue, FileBuilder};
use serde_json::{json, Value};
use tflite_rs::convert::Activation;
use tflite_rs::keras::{self, KerasError};

/// One Dense layer's stored weights: kernel [inputs][units] and an optional bias.
struct W<'a> {
    layer: &'a str,
    kernel: Vec<Vec<f32>>,
    bias: Option<Vec<f32>>,
}

/// A non-Dense layer's stored vectors (a BatchNormalization's `gamma`, `beta`,
/// `moving_mean`, `moving_variance`), by name, in the order Keras 2 lists them.
struct V<'a> {
    layer: &'a str,
    vectors: Vec<(&'a str, Vec<f32>)>,
}

/// A Keras 2.x whole-model HDF5 file: `model_config`, `/model_weights` with `layer_names`,
/// each layer group listing its `weight_names` as fixed-length strings.
fn legacy_h5(config: &Value, layer_names: &[&str], weights: &[W]) -> Vec<u8> {
    legacy_h5_with(config, layer_names, weights, &[])
}

/// [`legacy_h5`] with vector weights for other layers too.
fn legacy_h5_with(config: &Value, layer_names: &[&str], weights: &[W], vectors: &[V]) -> Vec<u8> {
    let mut fb = FileBuilder::new();
    fb.set_attr("model_config", AttrValue::AsciiString(config.to_string()));
    fb.set_attr("keras_version", AttrValue::AsciiString("2.2.4".into()));
    fb.set_attr("backend", AttrValue::AsciiString("tensorflow".into()));
    let mut mw = fb.create_group("model_weights");
    mw.set_attr(
        "layer_names",
        AttrValue::AsciiStringArray(layer_names.iter().map(|s| s.to_string()).collect()),
    );
    for name in layer_names {
        let mut g = mw.create_group(name);
        let w = weights.iter().find(|w| w.layer == *name);
        let mut names = Vec::new();
        if let Some(w) = w {
            let mut inner = g.create_group(name);
            let rows = w.kernel.len();
            let cols = w.kernel.first().map_or(0, Vec::len);
            let flat: Vec<f32> = w.kernel.iter().flatten().copied().collect();
            inner
                .create_dataset("kernel:0")
                .with_f32_data(&flat)
                .with_shape(&[rows as u64, cols as u64]);
            names.push(format!("{name}/kernel:0"));
            if let Some(b) = &w.bias {
                inner.create_dataset("bias:0").with_f32_data(b);
                names.push(format!("{name}/bias:0"));
            }
            g.add_group(inner.finish());
        }
        if let Some(v) = vectors.iter().find(|v| v.layer == *name) {
            let mut inner = g.create_group(name);
            for (leaf, data) in &v.vectors {
                inner
                    .create_dataset(&format!("{leaf}:0"))
                    .with_f32_data(data);
                names.push(format!("{name}/{leaf}:0"));
            }
            g.add_group(inner.finish());
        }
        if names.is_empty() {
            g.set_attr("weight_names", AttrValue::F64Array(Vec::new()));
        } else {
            g.set_attr("weight_names", AttrValue::AsciiStringArray(names));
        }
        mw.add_group(g.finish());
    }
    fb.add_group(mw.finish());
    fb.finish().unwrap()
}

fn dense(name: &str, units: usize, activation: &str) -> Value {
    json!({"class_name": "Dense", "config": {"name": name, "units": units,
           "activation": activation, "use_bias": true}})
}

fn sequential(layers: Vec<Value>) -> Value {
    json!({"class_name": "Sequential", "config": {"name": "sequential_1", "layers": layers}})
}

/// Keras 2 functional config: each layer called once on the previous one.
fn functional(layers: Vec<(Value, Option<&str>)>, input: &str, output: &str) -> Value {
    let layers: Vec<Value> = layers
        .into_iter()
        .map(|(mut l, src)| {
            let name = l["config"]["name"].clone();
            l["name"] = name;
            l["inbound_nodes"] = match src {
                Some(s) => json!([[[s, 0, 0, {}]]]),
                None => json!([]),
            };
            l
        })
        .collect();
    json!({"class_name": "Model", "config": {"name": "model_1", "layers": layers,
           "input_layers": [[input, 0, 0]], "output_layers": [[output, 0, 0]]}})
}

fn input_layer(name: &str, shape: &[Option<usize>]) -> Value {
    let mut batch = vec![Value::Null];
    batch.extend(shape.iter().map(|d| json!(d)));
    json!({"class_name": "InputLayer", "config": {"name": name, "batch_input_shape": batch,
           "dtype": "float32", "sparse": false}})
}

fn w2x2() -> Vec<Vec<f32>> {
    vec![vec![1.0, -2.0], vec![0.5, 4.0]]
}

fn error_of(bytes: Vec<u8>) -> KerasError {
    match keras::import_bytes(bytes) {
        Ok(m) => panic!("imported: {:?}", m.model),
        Err(e) => e,
    }
}

#[test]
fn keras2_functional_with_relu_layers_imports_and_computes_by_hand() {
    // x (2) → d1 linear → ReLU(max_value 6) → drop → d2 linear → ReLU() : out (2)
    let config = functional(
        vec![
            (input_layer("input_1", &[Some(2)]), None),
            (dense("d1", 2, "linear"), Some("input_1")),
            (
                json!({"class_name": "ReLU", "config": {"name": "re_lu_1", "max_value": 6.0,
                       "negative_slope": 0.0, "threshold": 0.0}}),
                Some("d1"),
            ),
            (
                json!({"class_name": "Dropout", "config": {"name": "drop", "rate": 0.5}}),
                Some("re_lu_1"),
            ),
            (dense("d2", 2, "linear"), Some("drop")),
            (
                json!({"class_name": "ReLU", "config": {"name": "re_lu_2", "max_value": null}}),
                Some("d2"),
            ),
        ],
        "input_1",
        "re_lu_2",
    );
    let bytes = legacy_h5(
        &config,
        &["input_1", "d1", "re_lu_1", "drop", "d2", "re_lu_2"],
        &[
            W {
                layer: "d1",
                kernel: w2x2(),
                bias: Some(vec![0.25, 0.0]),
            },
            W {
                layer: "d2",
                kernel: vec![vec![1.0, 0.0], vec![-1.0, 1.0]],
                bias: Some(vec![0.0, -10.0]),
            },
        ],
    );
    let imported = keras::import_bytes(bytes).unwrap();
    let m = &imported.model;
    assert_eq!(imported.keras_version.as_deref(), Some("2.2.4"));
    assert_eq!(
        m.layers.iter().map(|l| l.activation).collect::<Vec<_>>(),
        [Activation::Relu6, Activation::Relu]
    );
    // x = (2, 1): d1 = (2·1 + 1·0.5 + 0.25, 2·-2 + 1·4) = (2.75, 0) → relu6 (2.75, 0)
    // d2 = (2.75 - 0, 0 - 10) = (2.75, -10) → relu (2.75, 0)
    assert_eq!(m.predict(&[2.0, 1.0]), vec![2.75, 0.0]);
    // x = (10, 0): d1 = (10.25, -20) → relu6 (6, 0); d2 = (6, -10) → relu (6, 0)
    assert_eq!(m.predict(&[10.0, 0.0]), vec![6.0, 0.0]);
    insta::assert_snapshot!(imported.notes.join("\n"), @r#"
    ReLU "re_lu_1" (relu6) fused into Dense "d1", which now applies relu6
    Dropout "drop" dropped: the identity at inference
    ReLU "re_lu_2" (relu) fused into Dense "d2", which now applies relu
    "#);
}

/// A Keras 2 BatchNormalization config (`axis` as Keras 2 saves it after build: `[1]`).
fn batch_norm(name: &str, extra: Value) -> Value {
    let mut c = json!({"name": name, "axis": [1], "momentum": 0.99, "epsilon": 0.001,
                       "center": true, "scale": true});
    for (k, v) in extra.as_object().unwrap() {
        c[k] = v.clone();
    }
    json!({"class_name": "BatchNormalization", "config": c})
}

#[test]
fn keras2_batch_normalization_folds_into_the_dense_layers_and_computes_by_hand() {
    // x (2) → d1 linear → bn1 → ReLU → d2 linear → bn2 (no gamma, ε 0.25): out (2). bn1
    // folds into d1's outputs (a ReLU follows), bn2 becomes the output scaler.
    let config = sequential(vec![
        input_layer("in", &[Some(2)]),
        dense("d1", 2, "linear"),
        batch_norm("bn1", json!({})),
        json!({"class_name": "Activation", "config": {"name": "act", "activation": "relu"}}),
        dense("d2", 2, "linear"),
        batch_norm("bn2", json!({"scale": false, "epsilon": 0.25, "axis": -1})),
    ]);
    let (gamma, beta, mean, var) = (
        [2.0f32, -0.5],
        [0.25f32, 1.0],
        [1.0f32, -2.0],
        [3.999f32, 0.249],
    );
    let bytes = legacy_h5_with(
        &config,
        &["d1", "bn1", "act", "d2", "bn2"],
        &[
            W {
                layer: "d1",
                kernel: w2x2(),
                bias: Some(vec![0.5, 0.0]),
            },
            W {
                layer: "d2",
                kernel: vec![vec![1.0, 0.0], vec![-1.0, 1.0]],
                bias: Some(vec![0.0, 0.5]),
            },
        ],
        &[
            V {
                layer: "bn1",
                vectors: vec![
                    ("gamma", gamma.to_vec()),
                    ("beta", beta.to_vec()),
                    ("moving_mean", mean.to_vec()),
                    ("moving_variance", var.to_vec()),
                ],
            },
            V {
                layer: "bn2",
                vectors: vec![
                    ("beta", vec![-1.0, 2.0]),
                    ("moving_mean", vec![0.5, 0.0]),
                    ("moving_variance", vec![0.75, 3.75]),
                ],
            },
        ],
    );
    let imported = keras::import_bytes(bytes).unwrap();
    let m = &imported.model;
    assert_eq!(
        m.layers.iter().map(|l| l.activation).collect::<Vec<_>>(),
        [Activation::Relu, Activation::Linear]
    );
    assert!(m.input_scaler.is_none() && m.output_scaler.is_some());
    let by_hand = |x: [f64; 2]| -> [f64; 2] {
        // d1: kernel [inputs][units] = [[1, -2], [0.5, 4]], bias (0.5, 0)
        let d1 = [x[0] + 0.5 * x[1] + 0.5, -2.0 * x[0] + 4.0 * x[1]];
        let bn1: Vec<f64> = (0..2)
            .map(|j| {
                let a = f64::from(gamma[j]) / (f64::from(var[j]) + 0.001).sqrt();
                (a * (d1[j] - f64::from(mean[j])) + f64::from(beta[j])).max(0.0)
            })
            .collect();
        // d2: [[1, 0], [-1, 1]], bias (0, 0.5); bn2: (y − mean) / √(var + 0.25) + beta
        let d2 = [bn1[0] - bn1[1], bn1[1] + 0.5];
        [(d2[0] - 0.5) / 1.0 - 1.0, d2[1] / 2.0 + 2.0]
    };
    for x in [
        [0.0f32, 0.0],
        [1.0, 0.5],
        [-2.0, 3.0],
        [4.0, -1.0],
        [0.3, 0.7],
    ] {
        let want = by_hand([f64::from(x[0]), f64::from(x[1])]);
        let got = m.predict(&x);
        for (g, w) in got.iter().zip(want) {
            assert!(
                (f64::from(*g) - w).abs() <= 1e-6 * w.abs().max(1.0),
                "{x:?}: {g} vs {w}"
            );
        }
    }
    insta::assert_snapshot!(imported.notes.join("\n"), @r#"
    BatchNormalization "bn1" folded into the weights of Dense "d1" (on its outputs)
    Activation "act" (relu) fused into Dense "d1", which now applies relu
    BatchNormalization "bn2" folded into the output scaler
    "#);
}

#[test]
fn keras2_swish_and_a_softmax_layer_import_and_compute_by_hand() {
    // x (2) → d1 swish (Keras 2's name for silu) → d2 linear → Softmax(axis 1, Keras 2's
    // spelling of the last axis after the batch) → ReLU (the identity on probabilities).
    let config = sequential(vec![
        input_layer("in", &[Some(2)]),
        dense("d1", 2, "swish"),
        dense("d2", 2, "linear"),
        json!({"class_name": "Softmax", "config": {"name": "probs", "axis": 1}}),
        json!({"class_name": "ReLU", "config": {"name": "re_lu_1", "max_value": null,
               "negative_slope": 0.0, "threshold": 0.0}}),
    ]);
    let bytes = legacy_h5(
        &config,
        &["in", "d1", "d2", "probs", "re_lu_1"],
        &[
            W {
                layer: "d1",
                kernel: w2x2(),
                bias: Some(vec![0.0, 1.0]),
            },
            W {
                layer: "d2",
                kernel: vec![vec![1.0, -1.0], vec![0.5, 2.0]],
                bias: Some(vec![0.0, 0.0]),
            },
        ],
    );
    let imported = keras::import_bytes(bytes).unwrap();
    let m = &imported.model;
    assert_eq!(
        m.layers.iter().map(|l| l.activation).collect::<Vec<_>>(),
        [Activation::Silu, Activation::Softmax]
    );
    // x = (2, 1): d1 = (2·1 + 1·0.5, 2·-2 + 1·4 + 1) = (2.5, 1) → silu; d2 → softmax.
    let silu = |v: f64| v / (1.0 + (-v).exp());
    let (h0, h1) = (silu(2.5), silu(1.0));
    let (z0, z1) = (h0 + 0.5 * h1, -h0 + 2.0 * h1);
    let p0 = 1.0 / (1.0 + (z1 - z0).exp());
    let got = m.predict(&[2.0, 1.0]);
    assert!((f64::from(got[0]) - p0).abs() < 1e-7, "{got:?} vs {p0}");
    assert!((f64::from(got[1]) - (1.0 - p0)).abs() < 1e-7, "{got:?}");
    insta::assert_snapshot!(imported.notes.join("\n"), @r#"
    Softmax "probs" (softmax) fused into Dense "d2", which now applies softmax
    ReLU "re_lu_1" (relu) fused into Dense "d2", which now applies softmax
    "#);

    // A Softmax over another axis than the units is refused, naming it.
    let config = sequential(vec![
        input_layer("in", &[Some(2)]),
        dense("d1", 2, "linear"),
        json!({"class_name": "Softmax", "config": {"name": "probs", "axis": 0}}),
    ]);
    let bytes = legacy_h5(
        &config,
        &["in", "d1", "probs"],
        &[W {
            layer: "d1",
            kernel: w2x2(),
            bias: Some(vec![0.0, 0.0]),
        }],
    );
    assert_eq!(
        error_of(bytes).to_string(),
        "layer \"probs\" (Softmax) is not supported: Softmax over axis 0 is not over the units \
         of the layer before it (axis -1)"
    );
}

#[test]
fn keras2_leaky_relu_layers_import_with_their_slopes_and_compute_by_hand() {
    // x (2) → d1 → LeakyReLU (Keras 2's `alpha`) → d2 → ReLU(negative_slope 0.05) → d3
    // leaky_relu (the activation's default slope 0.2).
    let config = sequential(vec![
        input_layer("in", &[Some(2)]),
        dense("d1", 2, "linear"),
        json!({"class_name": "LeakyReLU", "config": {"name": "leaky", "alpha": 0.25}}),
        dense("d2", 2, "linear"),
        json!({"class_name": "ReLU", "config": {"name": "re_lu_1", "max_value": null,
               "negative_slope": 0.05, "threshold": 0.0}}),
        dense("d3", 2, "leaky_relu"),
    ]);
    let weights = |layer| W {
        layer,
        kernel: w2x2(),
        bias: Some(vec![0.0, 0.0]),
    };
    let bytes = legacy_h5(
        &config,
        &["in", "d1", "leaky", "d2", "re_lu_1", "d3"],
        &[weights("d1"), weights("d2"), weights("d3")],
    );
    let imported = keras::import_bytes(bytes).unwrap();
    let m = &imported.model;
    assert_eq!(
        m.layers.iter().map(|l| l.activation).collect::<Vec<_>>(),
        [
            Activation::LeakyRelu(0.25),
            Activation::LeakyRelu(0.05),
            Activation::LeakyRelu(0.2)
        ]
    );
    // x = (1, 1): d1 = (1.5, 2) → (1.5, 2); d2 = (2.5, 5); d3 = (5, 15).
    assert_eq!(m.predict(&[1.0, 1.0]), vec![5.0, 15.0]);
    // x = (0, -1): d1 = (-0.5, -4) → ·0.25 (-0.125, -1); d2 = (-0.625, -3.75) → ·0.05
    // (-0.03125, -0.1875); d3 = (-0.125, -0.6875) → ·0.2 (-0.025, -0.1375).
    let got = m.predict(&[0.0, -1.0]);
    assert!(
        (got[0] + 0.025).abs() < 1e-7 && (got[1] + 0.1375).abs() < 1e-7,
        "{got:?}"
    );
    // Keras 3's name for the slope.
    let config = sequential(vec![
        input_layer("in", &[Some(2)]),
        dense("d1", 2, "linear"),
        json!({"class_name": "LeakyReLU", "config": {"name": "leaky", "negative_slope": 0.5}}),
    ]);
    let bytes = legacy_h5(&config, &["in", "d1", "leaky"], &[weights("d1")]);
    let m = keras::import_bytes(bytes).unwrap().model;
    assert_eq!(m.layers[0].activation, Activation::LeakyRelu(0.5));
}

#[test]
fn keras2_sequential_config_as_a_bare_list_imports() {
    // Keras 2.0–2.2.0 wrote Sequential's config as the layer list itself.
    let mut first = dense("dense_1", 2, "tanh");
    first["config"]["batch_input_shape"] = json!([null, 2]);
    let config =
        json!({"class_name": "Sequential", "config": [first, dense("dense_2", 1, "sigmoid")]});
    let bytes = legacy_h5(
        &config,
        &["dense_1", "dense_2"],
        &[
            W {
                layer: "dense_1",
                kernel: w2x2(),
                bias: Some(vec![0.0, 0.0]),
            },
            W {
                layer: "dense_2",
                kernel: vec![vec![1.0], vec![1.0]],
                bias: Some(vec![0.0]),
            },
        ],
    );
    let m = keras::import_bytes(bytes).unwrap().model;
    let x = [0.3f32, -0.2];
    let h = [
        (0.3f64 * 1.0 + -0.2 * 0.5).tanh(),
        (0.3f64 * -2.0 + -0.2 * 4.0).tanh(),
    ];
    let want = 1.0 / (1.0 + (-(h[0] + h[1])).exp());
    assert!((f64::from(m.predict(&x)[0]) - want).abs() < 1e-7);
}

/// Each case: a file that must be refused, what the error must be, and its message.
#[test]
fn models_that_cannot_be_a_dense_chain_are_refused_with_the_layer_and_why() {
    let ok_weights = || {
        vec![
            W {
                layer: "d1",
                kernel: w2x2(),
                bias: Some(vec![0.0, 0.0]),
            },
            W {
                layer: "d2",
                kernel: w2x2(),
                bias: Some(vec![0.0, 0.0]),
            },
        ]
    };
    let seq = |layers: Vec<Value>| {
        let mut l = vec![input_layer("in", &[Some(2)])];
        l.extend(layers);
        sequential(l)
    };
    let mut cases: Vec<(&str, Vec<u8>)> = Vec::new();
    cases.push((
        "two activations in a row",
        legacy_h5(
            &seq(vec![
                dense("d1", 2, "sigmoid"),
                json!({"class_name": "Activation", "config": {"name": "act", "activation": "tanh"}}),
                dense("d2", 2, "linear"),
            ]),
            &["d1", "act", "d2"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "leaky ReLU layer capped at 6",
        legacy_h5(
            &seq(vec![
                dense("d1", 2, "linear"),
                json!({"class_name": "ReLU", "config": {"name": "leaky", "negative_slope": 0.1,
                       "max_value": 6.0}}),
                dense("d2", 2, "linear"),
            ]),
            &["d1", "leaky", "d2"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "activation before any Dense",
        legacy_h5(
            &seq(vec![
                json!({"class_name": "Activation", "config": {"name": "pre", "activation": "relu"}}),
                dense("d1", 2, "linear"),
            ]),
            &["pre", "d1"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "Dense on a matrix input",
        legacy_h5(
            &sequential(vec![
                input_layer("in", &[Some(3), Some(2)]),
                dense("d1", 2, "linear"),
            ]),
            &["d1"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "kernel of the wrong size",
        legacy_h5(&seq(vec![dense("d1", 3, "linear")]), &["d1"], &ok_weights()),
    ));
    cases.push((
        "non-finite weight",
        legacy_h5(
            &seq(vec![dense("d1", 2, "linear")]),
            &["d1"],
            &[W {
                layer: "d1",
                kernel: vec![vec![1.0, f32::NAN], vec![0.0, 0.0]],
                bias: Some(vec![0.0, 0.0]),
            }],
        ),
    ));
    cases.push((
        "bias missing",
        legacy_h5(
            &seq(vec![dense("d1", 2, "linear")]),
            &["d1"],
            &[W {
                layer: "d1",
                kernel: w2x2(),
                bias: None,
            }],
        ),
    ));
    cases.push((
        "weight group missing",
        legacy_h5(&seq(vec![dense("d1", 2, "linear")]), &[], &[]),
    ));
    cases.push((
        "two inputs",
        legacy_h5(
            &json!({"class_name": "Model", "config": {"name": "two_in", "layers": [],
                    "input_layers": [["a", 0, 0], ["b", 0, 0]], "output_layers": [["c", 0, 0]]}}),
            &[],
            &[],
        ),
    ));
    cases.push((
        "shared layer",
        legacy_h5(
            &json!({"class_name": "Model", "config": {"name": "shared",
                "layers": [
                    {"class_name": "InputLayer", "name": "in", "inbound_nodes": [],
                     "config": {"name": "in", "batch_input_shape": [null, 2]}},
                    {"class_name": "Dense", "name": "d1",
                     "config": {"name": "d1", "units": 2, "activation": "linear"},
                     "inbound_nodes": [[["in", 0, 0, {}]], [["d1", 0, 0, {}]]]}],
                "input_layers": [["in", 0, 0]], "output_layers": [["d1", 1, 0]]}}),
            &["in", "d1"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "nested model",
        legacy_h5(
            &seq(vec![json!({"class_name": "Sequential",
                             "config": {"name": "inner", "layers": []}})]),
            &["inner"],
            &[],
        ),
    ));
    cases.push((
        "custom layer (Keras 3 config)",
        legacy_h5(
            &seq(vec![
                json!({"module": "my_project.layers", "class_name": "Scale",
                             "registered_name": "my_project>Scale",
                             "config": {"name": "scale", "factor": 2.0}}),
            ]),
            &["scale"],
            &[],
        ),
    ));
    cases.push((
        "custom activation function (Keras 3 config)",
        legacy_h5(
            &seq(vec![
                json!({"class_name": "Dense", "config": {"name": "d1", "units": 2,
                "activation": {"module": "builtins", "class_name": "function",
                               "config": "swishish", "registered_name": "function"}}}),
            ]),
            &["d1"],
            &ok_weights(),
        ),
    ));
    cases.push((
        "subclassed model",
        legacy_h5(
            &json!({"class_name": "MyModel", "config": {"name": "mine"}}),
            &[],
            &[],
        ),
    ));
    cases.push((
        "no Dense at all",
        legacy_h5(
            &seq(vec![
                json!({"class_name": "Flatten", "config": {"name": "flat"}}),
            ]),
            &["flat"],
            &[],
        ),
    ));
    // Rescaling and Normalization that do not make an input or output scaler.
    let norm = |extra: Value| {
        let mut c =
            json!({"name": "norm", "axis": [-1], "mean": [0.0, 1.0], "variance": [1.0, 4.0]});
        for (k, v) in extra.as_object().unwrap() {
            c[k] = v.clone();
        }
        json!({"class_name": "Normalization", "config": c})
    };
    for (what, layer) in [
        (
            "Normalization with a negative variance",
            norm(json!({"variance": [1.0, -4.0]})),
        ),
        (
            "Normalization over the first axis",
            norm(json!({"axis": [0]})),
        ),
        (
            "Normalization with 3 means for 2 inputs",
            norm(json!({"mean": [0.0, 1.0, 2.0], "variance": [1.0]})),
        ),
        (
            "Rescaling by 0",
            json!({"class_name": "Rescaling", "config": {"name": "rescale", "scale": 0.0, "offset": 1.0}}),
        ),
    ] {
        cases.push((
            what,
            legacy_h5(
                &seq(vec![layer, dense("d1", 2, "linear")]),
                &["norm", "rescale", "d1"],
                &ok_weights()[..1],
            ),
        ));
    }

    // BatchNormalization that cannot fold, or whose weights do not fit its config.
    let bn_vectors = |vectors: Vec<(&'static str, Vec<f32>)>| V {
        layer: "bn",
        vectors,
    };
    let full = || {
        vec![
            ("gamma", vec![1.0, 2.0]),
            ("beta", vec![0.0, 0.5]),
            ("moving_mean", vec![0.0, 1.0]),
            ("moving_variance", vec![1.0, 4.0]),
        ]
    };
    for (what, layer, vectors) in [
        (
            "BatchNormalization with a variance below -epsilon",
            batch_norm("bn", json!({})),
            bn_vectors(vec![
                ("gamma", vec![1.0, 2.0]),
                ("beta", vec![0.0, 0.5]),
                ("moving_mean", vec![0.0, 1.0]),
                ("moving_variance", vec![1.0, -0.5]),
            ]),
        ),
        (
            "BatchNormalization over the first axis",
            batch_norm("bn", json!({"axis": [0]})),
            bn_vectors(full()),
        ),
        (
            "BatchNormalization with scale but no gamma stored",
            batch_norm("bn", json!({})),
            bn_vectors(full().into_iter().skip(1).collect()),
        ),
        (
            "BatchNormalization with 3 means for 2 values",
            batch_norm("bn", json!({})),
            bn_vectors(vec![
                ("gamma", vec![1.0, 2.0]),
                ("beta", vec![0.0, 0.5]),
                ("moving_mean", vec![0.0, 1.0, 2.0]),
                ("moving_variance", vec![1.0, 4.0]),
            ]),
        ),
        (
            "BatchNormalization with a virtual batch size",
            batch_norm("bn", json!({"virtual_batch_size": 8})),
            bn_vectors(full()),
        ),
    ] {
        cases.push((
            what,
            legacy_h5_with(
                &seq(vec![
                    dense("d1", 2, "relu"),
                    layer,
                    dense("d2", 2, "linear"),
                ]),
                &["d1", "bn", "d2"],
                &ok_weights(),
                &[vectors],
            ),
        ));
    }
    cases.push((
        "BatchNormalization whose fold overflows float32",
        legacy_h5_with(
            &seq(vec![
                dense("d1", 2, "relu"),
                batch_norm("bn", json!({"epsilon": 0.0})),
                dense("d2", 2, "linear"),
            ]),
            &["d1", "bn", "d2"],
            &ok_weights(),
            &[bn_vectors(vec![
                ("gamma", vec![1e30, 2.0]),
                ("beta", vec![0.0, 0.5]),
                ("moving_mean", vec![0.0, 1.0]),
                ("moving_variance", vec![1e-30, 4.0]),
            ])],
        ),
    ));

    let mut out = String::new();
    for (what, bytes) in cases {
        let e = error_of(bytes);
        assert!(
            matches!(
                e,
                KerasError::Unsupported { .. } | KerasError::Weights { .. }
            ),
            "{what}: {e:?}"
        );
        out.push_str(&format!("{what}: {e}\n"));
    }
    insta::assert_snapshot!(out);
}

#[test]
fn broken_configs_and_weights_only_files_say_what_and_where() {
    let mut out = String::new();
    // Not JSON: the position is reported.
    let mut fb = FileBuilder::new();
    fb.set_attr(
        "model_config",
        AttrValue::AsciiString("{\"class_name\": \"Sequential\",\n \"config\": [}".into()),
    );
    let e = error_of(fb.finish().unwrap());
    assert!(
        matches!(e, KerasError::ConfigSyntax { line: 2, .. }),
        "{e:?}"
    );
    out.push_str(&format!("{e}\n"));
    // A field of the wrong type: the JSON path is reported.
    let bad = sequential(vec![json!({"class_name": "Dense",
        "config": {"name": "d1", "units": "ten", "activation": "relu"}})]);
    let e = error_of(legacy_h5(&bad, &["d1"], &[]));
    assert!(matches!(e, KerasError::Config { .. }), "{e:?}");
    out.push_str(&format!("{e}\n"));
    // save_weights output: weights, no architecture.
    let mut fb = FileBuilder::new();
    fb.set_attr("backend", AttrValue::AsciiString("tensorflow".into()));
    fb.set_attr("keras_version", AttrValue::AsciiString("2.2.4".into()));
    let e = error_of(fb.finish().unwrap());
    assert!(matches!(e, KerasError::NoModelConfig { .. }), "{e:?}");
    out.push_str(&format!("{e}\n"));
    insta::assert_snapshot!(out);
}

/// A `.keras` archive as an older Keras 3 writes it (no `name` attribute on the `vars` groups,
/// so the auto paths alone must find the weights), with its members deflated.
#[test]
fn keras3_archive_without_recorded_names_and_deflated_imports_the_same() {
    use std::io::{Read, Write};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/keras");
    for name in ["seq_activations.keras", "func_dense.keras"] {
        let original = keras::import_file(&path.join(name)).unwrap();
        let mut zip = zip::ZipArchive::new(std::fs::File::open(path.join(name)).unwrap()).unwrap();
        let mut config = Vec::new();
        zip.by_name("config.json")
            .unwrap()
            .read_to_end(&mut config)
            .unwrap();
        let mut weights = Vec::new();
        zip.by_name("model.weights.h5")
            .unwrap()
            .read_to_end(&mut weights)
            .unwrap();
        // Copy /layers/<g>/vars/<i> into a fresh file, leaving every attribute out.
        let src = hdf5_pure::File::from_bytes(weights).unwrap();
        let layers = src.group("layers").unwrap();
        let mut fb = FileBuilder::new();
        let mut top = fb.create_group("layers");
        for g in layers.groups().unwrap() {
            let mut lg = top.create_group(&g);
            let mut vg = lg.create_group("vars");
            let vars = layers.group(&format!("{g}/vars")).unwrap();
            for d in vars.datasets().unwrap() {
                let ds = vars.dataset(&d).unwrap();
                let shape = ds.shape().unwrap();
                vg.create_dataset(&d)
                    .with_f32_data(&ds.read_f32().unwrap())
                    .with_shape(&shape);
            }
            lg.add_group(vg.finish());
            top.add_group(lg.finish());
        }
        fb.add_group(top.finish());
        let stripped = fb.finish().unwrap();
        let check = hdf5_pure::File::from_bytes(stripped.clone()).unwrap();
        assert!(check
            .group("layers/dense/vars")
            .unwrap()
            .attrs()
            .unwrap()
            .is_empty());

        let mut out = Vec::new();
        {
            let mut z = zip::ZipWriter::new(std::io::Cursor::new(&mut out));
            let opts = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Deflated);
            z.start_file("config.json", opts).unwrap();
            z.write_all(&config).unwrap();
            z.start_file("model.weights.h5", opts).unwrap();
            z.write_all(&stripped).unwrap();
            z.finish().unwrap();
        }
        let again = keras::import_bytes(out).unwrap();
        assert_eq!(again.model, original.model, "{name}");
        assert_eq!(again.keras_version, None, "no metadata.json");
    }
}
