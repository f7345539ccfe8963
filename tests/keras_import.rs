//! Keras import against Keras itself: the fixtures in fixtures/keras/ (written by
//! fixtures/make_keras.py with Keras 3.16 and the authors' own Keras 2 files) carry Keras's
//! predictions; the imported model, and every .tflite converted from it and run through our
//! micro-interpreter, must reproduce them.

mod convert_support;

use std::path::{Path, PathBuf};

use serde_json::Value;
use tflite_rs::convert::{self, Activation, ConvertOptions, DenseLayer, MlpModel, Quantize};
use tflite_rs::keras::{self, KerasError, KerasFormat};
use tflite_rs::micro::{Interpreter, Model};

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/keras")
}

struct Fixture {
    name: String,
    files: Vec<String>,
    supported: bool,
    inputs: Vec<Vec<f32>>,
    outputs: Vec<Vec<f32>>,
    expect_error: Option<Value>,
    /// The class of each layer, as Keras saved it.
    classes: Vec<String>,
}

/// The layers that are per-value affine maps, which the importer folds.
const AFFINE: [&str; 3] = ["Rescaling", "Normalization", "BatchNormalization"];

impl Fixture {
    /// Whether an affine layer comes before the first Dense or after the last one: the
    /// layers that become model.json's input and output scalers (those between Dense layers
    /// are folded into weights).
    fn affine_at_an_end(&self) -> bool {
        let dense: Vec<usize> = (0..self.classes.len())
            .filter(|&i| self.classes[i] == "Dense")
            .collect();
        let (Some(&first), Some(&last)) = (dense.first(), dense.last()) else {
            return false;
        };
        self.classes
            .iter()
            .enumerate()
            .any(|(i, c)| AFFINE.contains(&c.as_str()) && (i < first || i > last))
    }
}

fn json_rows(v: &Value) -> Vec<Vec<f32>> {
    v.as_array()
        .map(|a| {
            a.iter()
                .map(|r| {
                    r.as_array()
                        .expect("a row")
                        .iter()
                        .map(|x| x.as_f64().expect("a number") as f32)
                        .collect()
                })
                .collect()
        })
        .unwrap_or_default()
}

fn fixtures() -> Vec<Fixture> {
    let mut out = Vec::new();
    let mut paths: Vec<PathBuf> = std::fs::read_dir(fixture_dir())
        .expect("fixtures/keras exists (fixtures/make_keras.py)")
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".predictions.json"))
        .collect();
    paths.sort();
    for p in paths {
        let v: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        out.push(Fixture {
            name: v["model"].as_str().unwrap().to_string(),
            files: v["files"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f.as_str().unwrap().to_string())
                .collect(),
            supported: v["supported"].as_bool().unwrap(),
            inputs: json_rows(&v["inputs"]),
            outputs: json_rows(&v["outputs"]),
            expect_error: v.get("expect_error").cloned(),
            classes: v["layers"]
                .as_array()
                .unwrap()
                .iter()
                .map(|l| l["class"].as_str().unwrap_or_default().to_string())
                .collect(),
        });
    }
    assert!(
        out.iter().filter(|f| f.supported).count() >= 6 && out.iter().any(|f| !f.supported),
        "fixtures/keras is missing cases: run fixtures/make_keras.py"
    );
    out
}

fn import(file: &str) -> keras::Imported {
    keras::import_file(&fixture_dir().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"))
}

/// The float agreement the issue asks for: 1e-5 relative, with values below 1 in magnitude
/// held to 1e-5 absolute (the fixtures' outputs are O(1), so a value near 0 comes from
/// cancelling O(1) terms, where float32 summation order alone moves it by ~1e-7 per term).
fn float_close(got: f32, want: f32) -> bool {
    (got - want).abs() <= 1e-5 * want.abs().max(1.0)
}

#[test]
fn every_supported_fixture_predicts_what_keras_predicts() {
    let mut checked = 0;
    for fx in fixtures().iter().filter(|f| f.supported) {
        assert!(!fx.inputs.is_empty(), "{}: no inputs", fx.name);
        for file in &fx.files {
            let imported = import(file);
            let want_format = if file.ends_with(".keras") {
                KerasFormat::Keras3Archive
            } else {
                KerasFormat::LegacyHdf5
            };
            assert_eq!(imported.format, want_format, "{file}");
            let m = &imported.model;
            // Scalers come only from affine layers before the first or after the last Dense.
            let rescaled = fx.affine_at_an_end();
            assert_eq!(
                m.input_scaler.is_some() || m.output_scaler.is_some(),
                rescaled,
                "{file}"
            );
            for (x, want) in fx.inputs.iter().zip(&fx.outputs) {
                let got = m.try_predict(x).unwrap_or_else(|e| panic!("{file}: {e}"));
                assert_eq!(got.len(), want.len(), "{file}");
                for (g, w) in got.iter().zip(want) {
                    assert!(float_close(*g, *w), "{file}: predicted {g}, Keras {w}");
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 80, "only {checked} rows checked");
}

#[test]
fn keras_archive_and_legacy_h5_of_one_model_import_to_the_same_model() {
    for fx in fixtures()
        .iter()
        .filter(|f| f.supported && f.files.len() == 2)
    {
        let a = import(&fx.files[0]);
        let b = import(&fx.files[1]);
        assert_eq!(a.model, b.model, "{}", fx.name);
        assert_eq!(a.notes, b.notes, "{}", fx.name);
    }
}

/// fixtures/models/kinematics_authors.json was written by the fixtures engineer with h5py from
/// the same file: the layers must be identical, value for value.
#[test]
fn authors_keras2_file_gives_exactly_the_layers_of_kinematics_authors_json() {
    let reference = MlpModel::from_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models/kinematics_authors.json"),
    )
    .unwrap();
    // fixtures/keras/authors_keras2.h5 is shared/reference/authors_ver2.1_keras2.h5, copied
    // unchanged; where the shared original is at hand, read it too.
    let mut files = vec![fixture_dir().join("authors_keras2.h5")];
    let shared =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/authors_ver2.1_keras2.h5");
    if shared.exists() {
        files.push(shared);
    }
    for f in files {
        let imported = keras::import_file(&f).unwrap();
        assert_eq!(imported.keras_version.as_deref(), Some("2.1.6"));
        assert_eq!(imported.model.layers, reference.layers, "{}", f.display());
        assert!(imported.notes.is_empty(), "{:?}", imported.notes);
    }
    // The Colab file is the same architecture with other weights (Keras 2.2.5 config layout).
    let colab = import("authors_keras2_colab.h5");
    assert_eq!(colab.keras_version.as_deref(), Some("2.2.5"));
    let shape: Vec<(usize, Activation)> = colab
        .model
        .layers
        .iter()
        .map(|l| (l.units, l.activation))
        .collect();
    let want: Vec<(usize, Activation)> = reference
        .layers
        .iter()
        .map(|l| (l.units, l.activation))
        .collect();
    assert_eq!(shape, want);
    assert_ne!(colab.model.layers, reference.layers);
}

#[test]
fn unsupported_layers_are_named_with_their_class_and_why() {
    let mut messages = String::new();
    for fx in fixtures().iter().filter(|f| !f.supported) {
        let expect = fx
            .expect_error
            .as_ref()
            .expect("negative fixture says what to expect");
        let mut names = vec![expect["layer"].as_str().unwrap().to_string()];
        if let Some(a) = expect.get("also_acceptable").and_then(Value::as_array) {
            names.extend(a.iter().map(|v| v.as_str().unwrap().to_string()));
        }
        for file in &fx.files {
            let err = keras::import_file(&fixture_dir().join(file))
                .err()
                .unwrap_or_else(|| {
                    panic!("{file} imported, but Keras layer {names:?} is not a Dense chain")
                });
            match err.innermost() {
                KerasError::Unsupported { layer, class, .. } => {
                    assert!(
                        names.contains(layer),
                        "{file}: blamed {layer:?}, expected {names:?}"
                    );
                    assert_eq!(class, expect["class"].as_str().unwrap(), "{file}");
                }
                other => panic!("{file}: expected Unsupported, got {other:?}"),
            }
            messages.push_str(&format!("{file}: {}\n", err.innermost()));
        }
    }
    insta::assert_snapshot!(messages);
}

// ---------------------------------------------------------------------------------------------
// Import → convert (every mode) → our micro-interpreter, against Keras's predictions.

/// Runs float rows through a .tflite with our micro-interpreter.
fn run_micro(tflite: &[u8], rows: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let m = Model::from_bytes(tflite)
        .unwrap_or_else(|e| panic!("our converter's file does not load in micro: {e:?}"));
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).expect("arena of arena_size() is enough");
    rows.iter()
        .map(|x| {
            it.input_f32_mut(0).unwrap().copy_from_slice(x);
            it.invoke().expect("invoke");
            it.output_f32(0).unwrap().to_vec()
        })
        .collect()
}

/// Per-layer quantization steps read from the converted file, for the error bound.
struct LayerSteps {
    /// Weight scale per output unit (int8 modes).
    weight: Vec<f64>,
    /// Scale of the FC's int8 input and output tensors (full int8).
    input: f64,
    output: f64,
    /// Output scale of the separate activation op (full int8: TANH, LOGISTIC, SOFTMAX,
    /// LOG_SOFTMAX, GELU, HARD_SWISH, EXP, or silu's MUL), if any.
    activation: Option<f64>,
    /// Output scale of silu's LOGISTIC, which its MUL multiplies by the FC's output.
    silu_sigmoid: Option<f64>,
}

/// Reads the steps with the converter's `inspect` (not the interpreter: the check must not
/// depend on what it runs).
fn steps(tflite: &[u8]) -> Vec<LayerSteps> {
    let r = convert::inspect::inspect(tflite).expect("our converter's file inspects");
    let scales = |t: i32| -> Vec<f64> {
        r.tensors[t as usize]
            .quantization
            .as_ref()
            .map_or(Vec::new(), |q| {
                q.scale.iter().map(|&s| f64::from(s)).collect()
            })
    };
    let scale = |t: i32| scales(t).first().copied().unwrap_or(0.0);
    let mut out = Vec::new();
    for op in r.operators.iter().filter(|o| o.op == "FULLY_CONNECTED") {
        let units = r.tensors[op.inputs[1] as usize].shape[0] as usize;
        let w = scales(op.inputs[1]);
        let weight = match w.len() {
            0 => vec![0.0; units],
            1 => vec![w[0]; units],
            n => {
                assert_eq!(n, units, "one weight scale per unit");
                w
            }
        };
        let fc_out = op.outputs[0];
        let after = |name: &str| {
            r.operators
                .iter()
                .find(|o| o.op == name && o.inputs.contains(&fc_out))
        };
        // silu: LOGISTIC of the FC's output, then MUL of the two.
        let silu = after("MUL");
        let silu_sigmoid = silu
            .and_then(|_| after("LOGISTIC"))
            .map(|o| scale(o.outputs[0]));
        let activation = silu
            .or_else(|| {
                r.operators.iter().find(|o| {
                    matches!(
                        o.op.as_str(),
                        "TANH"
                            | "LOGISTIC"
                            | "SOFTMAX"
                            | "LOG_SOFTMAX"
                            | "GELU"
                            | "HARD_SWISH"
                            | "EXP"
                            | "ELU"
                            | "LEAKY_RELU"
                    ) && o.inputs[0] == fc_out
                })
            })
            .map(|o| scale(o.outputs[0]));
        out.push(LayerSteps {
            weight,
            input: scale(op.inputs[0]),
            output: scale(fc_out),
            activation,
            silu_sigmoid,
        });
    }
    out
}

/// A worst-case bound on |quantized − float| per output, propagated layer by layer from the
/// quantization steps: a weight is off by at most half its step (exactly its float16
/// rounding in float16 mode), an int8 activation by half its step where it is quantized and
/// one step where it is requantized (two roundings), the int32 bias by half of
/// s_in·s_w; TFLite's int8 activation operators are allowed two output steps (silu's MUL also
/// takes its LOGISTIC's two steps times |x|); errors pass through |W| and the activation's
/// Lipschitz constant (1 for the ReLUs and tanh, 1/4 for the sigmoid, 1.13 for GELU, 1.1 for
/// silu, 1.5 for HARD_SWISH; softmax moves each output by at most half the largest input
/// error, and `e^x` by `e^x·(e^d − 1)`).
fn error_bound(model: &MlpModel, mode: Quantize, steps: &[LayerSteps], x: &[f32]) -> Vec<f64> {
    assert_eq!(
        steps.len(),
        model.layers.len(),
        "one FULLY_CONNECTED per layer"
    );
    let mut x: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    let mut e: Vec<f64> = match mode {
        Quantize::Int8 | Quantize::Int16x8 => vec![steps[0].input / 2.0; x.len()],
        _ => vec![0.0; x.len()],
    };
    for (layer, st) in model.layers.iter().zip(steps) {
        // The hybrid kernel quantizes its input row at run time: symmetric (max|x|/127) or
        // asymmetric (range/255); the symmetric step is the larger, so bound with it.
        if mode == Quantize::Int8Weights {
            let max = x
                .iter()
                .zip(&e)
                .map(|(v, d)| v.abs() + d)
                .fold(0.0, f64::max);
            e.iter_mut().for_each(|d| *d += max / 127.0 / 2.0);
        }
        let mut y_err = vec![0.0; layer.units];
        let mut pre = vec![0.0; layer.units];
        for (j, (yj, pj)) in y_err.iter_mut().zip(pre.iter_mut()).enumerate() {
            let mut acc = f64::from(layer.bias[j]);
            let mut err = 0.0;
            for (i, row) in layer.kernel.iter().enumerate() {
                let w = f64::from(row[j]);
                let dw = match mode {
                    Quantize::Float16 => (w - f64::from(half::f16::from_f32(row[j]))).abs(),
                    Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8 => {
                        st.weight[j] / 2.0
                    }
                    Quantize::None => 0.0,
                };
                acc += w * x[i];
                err += w.abs() * e[i] + dw * (x[i].abs() + e[i]);
            }
            err += match mode {
                Quantize::Float16 => {
                    let b = layer.bias[j];
                    f64::from((b - half::f16::from_f32(b).to_f32()).abs())
                }
                Quantize::Int8 | Quantize::Int16x8 => st.input * st.weight[j] / 2.0 + st.output,
                _ => 0.0,
            };
            *pj = acc;
            *yj = err;
        }
        let lipschitz = match layer.activation {
            Activation::Sigmoid => 0.25,
            Activation::Gelu | Activation::GeluTanh => 1.13,
            Activation::Silu => 1.1,
            Activation::HardSwish => 1.5,
            Activation::LeakyRelu(alpha) => f64::from(alpha.abs()).max(1.0),
            _ => 1.0,
        };
        let steps_allowed = match mode {
            Quantize::Int8 => 2.0,
            // int16 TANH/LOGISTIC interpolate a table: within 3 output steps.
            Quantize::Int16x8 => 4.0,
            _ => 0.0,
        };
        let act_step = st.activation.map_or(0.0, |s| steps_allowed * s);
        let sig_step = st.silu_sigmoid.map_or(0.0, |s| steps_allowed * s);
        let largest = y_err.iter().copied().fold(0.0, f64::max);
        e = y_err
            .iter()
            .zip(&pre)
            .map(|(&d, &p)| match layer.activation {
                Activation::Softmax => 0.5 * largest + act_step,
                // Its own input's error and the log-sum's (whose gradient sums to 1).
                Activation::LogSoftmax => 2.0 * largest + act_step,
                Activation::Exponential => p.exp() * d.exp_m1() + act_step,
                Activation::Silu => lipschitz * d + (p.abs() + d) * sig_step + act_step,
                _ => lipschitz * d + act_step,
            })
            .collect();
        x = pre.clone();
        layer.activation.apply_row(&mut x);
    }
    e
}

/// The typical size of the same error: each rounding treated as independent and uniform over
/// its step (variance step²/12), propagated through W² and the activation's slope at the
/// reference point (1 near a ReLU kink, where the side is uncertain). A sum of many such
/// errors is close to normal, so six of these σ bound what a correct file shows; the
/// worst-case bound above is rigorous but, for 100-wide layers, loose.
fn typical_error(model: &MlpModel, mode: Quantize, steps: &[LayerSteps], x: &[f32]) -> Vec<f64> {
    let mut x: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    let mut var: Vec<f64> = match mode {
        Quantize::Int8 | Quantize::Int16x8 => vec![steps[0].input.powi(2) / 12.0; x.len()],
        _ => vec![0.0; x.len()],
    };
    for (layer, st) in model.layers.iter().zip(steps) {
        if mode == Quantize::Int8Weights {
            let max = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            var.iter_mut()
                .for_each(|v| *v += (max / 127.0).powi(2) / 12.0);
        }
        let mut out_var = vec![0.0; layer.units];
        let mut pre = vec![0.0; layer.units];
        let mut pre_var = vec![0.0; layer.units];
        for j in 0..layer.units {
            let mut acc = f64::from(layer.bias[j]);
            let mut v = 0.0;
            for (i, row) in layer.kernel.iter().enumerate() {
                let w = f64::from(row[j]);
                let dw2 = match mode {
                    Quantize::Float16 => (w - f64::from(half::f16::from_f32(row[j]))).powi(2),
                    Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8 => {
                        st.weight[j].powi(2) / 12.0
                    }
                    Quantize::None => 0.0,
                };
                acc += w * x[i];
                v += w * w * var[i] + dw2 * x[i] * x[i];
            }
            if mode.is_calibrated() {
                v += (st.input * st.weight[j]).powi(2) / 12.0 + 2.0 * st.output.powi(2) / 12.0;
            }
            let sd = v.sqrt();
            pre_var[j] = v;
            let slope = match layer.activation {
                Activation::Linear => 1.0,
                Activation::Relu if acc.abs() < 3.0 * sd => 1.0,
                Activation::Relu => f64::from(u8::from(acc > 0.0)),
                Activation::Relu6 if acc.abs() < 3.0 * sd || (acc - 6.0).abs() < 3.0 * sd => 1.0,
                Activation::Relu6 => f64::from(u8::from(acc > 0.0 && acc < 6.0)),
                Activation::Tanh => 1.0 - acc.tanh().powi(2),
                Activation::Sigmoid => {
                    let s = Activation::Sigmoid.apply(acc);
                    s * (1.0 - s)
                }
                // HARD_SWISH has kinks at ±3; the others are smooth. Softmax is below.
                Activation::HardSwish if (acc.abs() - 3.0).abs() < 3.0 * sd => 1.0,
                Activation::Gelu
                | Activation::GeluTanh
                | Activation::Silu
                | Activation::HardSwish
                | Activation::Exponential
                | Activation::Elu
                | Activation::Selu => {
                    let h = 1e-6 * acc.abs().max(1.0);
                    let a = layer.activation;
                    (a.apply(acc + h) - a.apply(acc - h)) / (2.0 * h)
                }
                Activation::Softmax | Activation::LogSoftmax => 0.0,
                Activation::LeakyRelu(alpha) if acc.abs() < 3.0 * sd => {
                    f64::from(alpha.abs()).max(1.0)
                }
                Activation::LeakyRelu(alpha) if acc < 0.0 => f64::from(alpha),
                Activation::LeakyRelu(_) => 1.0,
            };
            let steps = match (mode, st.activation) {
                (Quantize::Int8 | Quantize::Int16x8, Some(s)) => 4.0 * s * s / 12.0,
                _ => 0.0,
            };
            let sigmoid_steps = match (mode, st.silu_sigmoid) {
                (Quantize::Int8 | Quantize::Int16x8, Some(s)) => acc * acc * 4.0 * s * s / 12.0,
                _ => 0.0,
            };
            out_var[j] = slope * slope * v + steps + sigmoid_steps;
            pre[j] = acc;
        }
        if layer.activation == Activation::Softmax {
            // Through the Jacobian diag(p) − p·pᵀ at the reference point.
            let mut p = pre.clone();
            Activation::Softmax.apply_row(&mut p);
            for (i, ov) in out_var.iter_mut().enumerate() {
                let through: f64 = (0..p.len())
                    .map(|j| {
                        let jij = if i == j {
                            p[i] * (1.0 - p[i])
                        } else {
                            -p[i] * p[j]
                        };
                        jij * jij * pre_var[j]
                    })
                    .sum();
                *ov += through;
            }
        }
        if layer.activation == Activation::LogSoftmax {
            // Through the Jacobian I − 1·pᵀ at the reference point.
            let mut p = pre.clone();
            Activation::Softmax.apply_row(&mut p);
            for (i, ov) in out_var.iter_mut().enumerate() {
                let through: f64 = (0..p.len())
                    .map(|j| (f64::from(u8::from(i == j)) - p[j]).powi(2) * pre_var[j])
                    .sum();
                *ov += through;
            }
        }
        var = out_var;
        x = pre;
        layer.activation.apply_row(&mut x);
    }
    var.into_iter().map(f64::sqrt).collect()
}

/// The network `convert` writes: the scalers folded into the first and last layers (its
/// default), as a scaler-free model for the error bounds to walk on raw inputs.
fn as_converted(model: &MlpModel) -> MlpModel {
    let net = convert::fold(model, true);
    let layers = net
        .layers
        .iter()
        .map(|l| DenseLayer {
            units: l.units,
            activation: l.activation,
            kernel: (0..l.fan_in)
                .map(|i| (0..l.units).map(|u| l.weights[u * l.fan_in + i]).collect())
                .collect(),
            bias: l.bias.clone(),
            layer_norm: None,
        })
        .collect();
    MlpModel {
        inputs: model.inputs.clone(),
        outputs: model.outputs.clone(),
        layers,
        input_scaler: None,
        output_scaler: None,
    }
}

/// A model with a LayerNormalization, which the error models above do not follow (it divides
/// by each row's spread): its worst error over the largest |output| is held to what each mode
/// gives, measured: float32 rounding, float16 weights, int8 weights (the LayerNormalization
/// stays float), and full int8 (its variance in 256 levels: TF's own int8 file of a
/// LayerNormalization MLP, the official mlp_o_int8, is 14.4 % off Keras by this measure).
fn layer_norm_accuracy(
    file: &str,
    mode: Quantize,
    tflite: &[u8],
    inputs: &[Vec<f32>],
    outputs: &[Vec<f32>],
) -> String {
    let got = run_micro(tflite, inputs);
    let span = outputs
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(f64::from(v.abs())))
        .max(1e-6);
    let worst = got
        .iter()
        .flatten()
        .zip(outputs.iter().flatten())
        .map(|(g, w)| f64::from((g - w).abs()) / span)
        .fold(0.0, f64::max);
    let allowed = match mode {
        Quantize::None => 1e-5,
        Quantize::Float16 => 5e-3,
        Quantize::Int8Weights => 3e-2,
        _ => 0.15,
    };
    assert!(
        worst <= allowed,
        "{file} {}: worst error {worst:.3e} of the largest |output|, over {allowed:.0e}",
        mode.name()
    );
    format!(
        "{file:32} {:13} worst error {worst:.2e} of max |output| (LayerNormalization)\n",
        mode.name()
    )
}

#[test]
fn import_convert_every_mode_and_run_in_micro_matches_keras() {
    let mut report = String::new();
    for fx in fixtures().iter().filter(|f| f.supported) {
        for file in &fx.files {
            let model = import(file).model;
            let converted = as_converted(&model);
            for mode in [
                Quantize::None,
                Quantize::Float16,
                Quantize::Int8Weights,
                Quantize::Int8,
                Quantize::Int16x8,
            ] {
                let mut opts = ConvertOptions::new(mode);
                if mode.is_calibrated() {
                    opts.calibration = Some(fx.inputs.clone());
                }
                if mode == Quantize::Int16x8 && !convert_support::has_int16x8(&model) {
                    // No int16 kernel for these: refused, naming the layer's activation.
                    let e = convert::convert(&model, &opts).unwrap_err().to_string();
                    assert!(
                        e.contains("cannot be lowered to --quantize int16x8"),
                        "{file}: {e}"
                    );
                    report.push_str(&format!("{file:32} {:13} refused: {e}\n", mode.name()));
                    continue;
                }
                let tflite = convert::convert(&model, &opts)
                    .unwrap_or_else(|e| panic!("{file} {}: {e}", mode.name()));
                if model.layers.iter().any(|l| l.layer_norm.is_some()) {
                    let line = layer_norm_accuracy(file, mode, &tflite, &fx.inputs, &fx.outputs);
                    report.push_str(&line);
                    continue;
                }
                let st = steps(&tflite);
                let (mut worst, mut worst_bound, mut worst_sigmas) = (0.0f64, 0.0f64, 0.0f64);
                let outputs = run_micro(&tflite, &fx.inputs);
                for ((x, want), got) in fx.inputs.iter().zip(&fx.outputs).zip(&outputs) {
                    assert_eq!(got.len(), want.len());
                    let bound = error_bound(&converted, mode, &st, x);
                    let sigma = typical_error(&converted, mode, &st, x);
                    for (((g, w), b), sd) in got.iter().zip(want).zip(&bound).zip(&sigma) {
                        let err = f64::from((g - w).abs());
                        let float = 1e-5 * f64::from(w.abs().max(1.0));
                        assert!(
                            err <= b + float,
                            "{file} {}: got {g}, Keras {w}: error {err:.3e} over \
                             the bound {b:.3e} (+{float:.0e} float)",
                            mode.name()
                        );
                        // float16 rounding is not spread over a step but fixed per weight,
                        // so only the int8 modes get the statistical check.
                        let statistical = matches!(
                            mode,
                            Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8
                        );
                        assert!(
                            !statistical || err <= 6.0 * sd + float,
                            "{file} {}: got {g}, Keras {w}: error {err:.3e} over \
                             6σ = {:.3e} (+{float:.0e} float)",
                            mode.name(),
                            6.0 * sd
                        );
                        worst = worst.max(err);
                        worst_bound = worst_bound.max(*b);
                        if statistical && *sd > 0.0 {
                            worst_sigmas = worst_sigmas.max(err / sd);
                        }
                    }
                }
                if mode == Quantize::None {
                    assert_eq!(worst_bound, 0.0);
                }
                report.push_str(&format!(
                    "{file:32} {:13} worst error {worst:.2e}{}, bound {worst_bound:.2e}\n",
                    mode.name(),
                    if worst_sigmas > 0.0 {
                        format!(" = {worst_sigmas:.1}σ")
                    } else {
                        String::new()
                    }
                ));
            }
        }
    }
    println!("{report}");
}

/// Hostile Keras files: every truncation of three real files (a Keras 3 `.h5` and `.keras`, the
/// authors' Keras 2 `.h5`) is an error, and every single-byte corruption (0x00, 0xff, 0x80 at
/// evenly spread offsets, about 4,000 per file) an error or a model, never a panic (in our
/// code or in the HDF5 and zip readers under it).
#[test]
fn every_truncation_and_byte_corruption_of_a_keras_file_is_handled() {
    for file in ["func_dense.h5", "func_dense.keras", "authors_keras2.h5"] {
        let bytes = std::fs::read(fixture_dir().join(file)).unwrap();
        let n = bytes.len();
        let step = (n / 4000).max(1);
        let mut panics = Vec::new();
        let mut imported = 0;
        for cut in (0..n).step_by(step) {
            let cut_bytes = bytes[..cut].to_vec();
            match std::panic::catch_unwind(|| keras::import_bytes(cut_bytes).is_ok()) {
                Ok(false) => {}
                Ok(true) => panic!("{file}: its first {cut} of {n} bytes imported"),
                Err(_) => panics.push(format!("first {cut} bytes")),
            }
        }
        for at in (0..n).step_by(step) {
            for v in [0x00u8, 0xff, 0x80] {
                let mut b = bytes.clone();
                b[at] = v;
                match std::panic::catch_unwind(|| keras::import_bytes(b).is_ok()) {
                    Ok(ok) => imported += usize::from(ok),
                    Err(_) => panics.push(format!("byte {at} = {v:#04x}")),
                }
            }
        }
        assert!(panics.is_empty(), "{file}: panicked on {panics:?}");
        eprintln!("{file}: {n} bytes, {imported} corrupted copies still import");
    }
}
