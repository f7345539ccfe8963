//! Interop: every fixture model.json (fixtures/models/json/ and the authors' kinematics
//! network) converted in every mode, run in the official runtime (ai-edge-litert, reference
//! kernels), and compared with an independent computation of the same math:
//! - float32 (folded or not): `MlpModel::predict` / the f64 forward pass, to 1e-5 relative;
//! - float16: the f64 forward pass with every weight and bias rounded to float16, 1e-5;
//! - int8-weights: the hybrid FULLY_CONNECTED arithmetic written out below from TFLite's
//!   published semantics (asymmetric per-row input quantization), 1e-5;
//! - int8 and 16x8 (int16 activations, int8 weights): exactly equal to our
//!   micro-interpreter's output, and near the float model.

mod convert_support;

use half::f16;
use tflite_rs::convert::{
    self, fold, quantize_symmetric, Activation, ConvertOptions, DenseLayer, FoldedNet, IoType,
    MlpModel, Quantize,
};
use tflite_rs::micro::{ElementType, Interpreter, Model};

use convert_support::{fixture_models, input_rows, litert_batch, root};

/// Relative comparison with a floor: |a − b| ≤ tol · max(|b|, floor).
fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64, floor: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(floor),
            "{what}[{k}]: got {g}, want {w} (tolerance {tol} relative)"
        );
    }
}

/// TFLite's hybrid FULLY_CONNECTED with asymmetric input quantization, in f32 like the
/// reference kernel: per row of input, range → (scale, zero point), quantize, integer dot
/// products, rescale by input scale × weight scale, add the float bias.
fn hybrid_layer(
    x: &[f32],
    w: &[i8],
    w_scales: &[f32],
    bias: &[f32],
    units: usize,
    act: Activation,
) -> Vec<f32> {
    let fan_in = x.len();
    let (min, max) = x
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    // The activation in f64 on the row of float32 pre-activations (softmax needs the row).
    let apply = |pre: Vec<f32>| -> Vec<f32> {
        let mut row: Vec<f64> = pre.into_iter().map(f64::from).collect();
        act.apply_row(&mut row);
        row.into_iter().map(|v| v as f32).collect()
    };
    if x.iter().all(|&v| v == 0.0) {
        return apply(bias.to_vec());
    }
    let rmin = f64::from(min.min(0.0));
    let rmax = f64::from(max.max(0.0));
    let scale = (rmax - rmin) / 255.0;
    let zp_from_min = -128.0 - rmin / scale;
    let zp_from_max = 127.0 - rmax / scale;
    let err_min = 128.0 + (rmin / scale).abs();
    let err_max = 127.0 + (rmax / scale).abs();
    let zp_d = if err_min < err_max {
        zp_from_min
    } else {
        zp_from_max
    };
    let zp: i32 = if zp_d < -128.0 {
        -128
    } else if zp_d > 127.0 {
        127
    } else {
        zp_d.round() as i32
    };
    let sf = scale as f32;
    let inv = 1.0f32 / sf;
    let q: Vec<i32> = x
        .iter()
        .map(|&v| ((zp as f32 + v * inv).round() as i32).clamp(-128, 127))
        .collect();
    let pre = (0..units)
        .map(|r| {
            let row = &w[r * fan_in..(r + 1) * fan_in];
            let dot: i32 = row.iter().zip(&q).map(|(&a, &b)| i32::from(a) * b).sum();
            let rowsum: i32 = row.iter().map(|&a| i32::from(a)).sum();
            let s = sf
                * if w_scales.len() == 1 {
                    w_scales[0]
                } else {
                    w_scales[r]
                };
            bias[r] + (dot - rowsum * zp) as f32 * s
        })
        .collect();
    apply(pre)
}

fn hybrid_forward(net: &FoldedNet, x: &[f32], per_tensor: bool) -> Vec<f64> {
    let mut v = x.to_vec();
    for l in &net.layers {
        let q = quantize_symmetric(&l.weights, l.units, !per_tensor);
        v = hybrid_layer(&v, &q.values, &q.scales, &l.bias, l.units, l.activation);
        // A LayerNormalization stays float in these files.
        if let Some(norm) = &l.layer_norm {
            let mut y: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
            norm.apply_row(&mut y);
            v = y.into_iter().map(|x| x as f32).collect();
        }
    }
    v.into_iter().map(f64::from).collect()
}

fn f16_net(net: &FoldedNet) -> FoldedNet {
    let mut n = net.clone();
    for l in &mut n.layers {
        for w in l.weights.iter_mut().chain(l.bias.iter_mut()) {
            *w = f16::from_f32(*w).to_f32();
        }
    }
    n
}

/// Runs the micro-interpreter on raw input rows; outputs as raw tensor values. Err when it
/// does not support an operator of the file.
fn micro(bytes: &[u8], rows: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, String> {
    let model = Model::from_bytes(bytes).map_err(|e| format!("{e:?}"))?;
    let mut arena = vec![0u8; model.arena_size()];
    let mut it = Interpreter::new(&model, &mut arena).expect("arena_size() is enough");
    let in_ty = model.input(0).unwrap().element_type();
    let out_ty = model.output(0).unwrap().element_type();
    Ok(rows
        .iter()
        .map(|r| {
            match in_ty {
                ElementType::F32 => {
                    for (d, s) in it.input_f32_mut(0).unwrap().iter_mut().zip(r) {
                        *d = *s as f32;
                    }
                }
                ElementType::I16 => {
                    for (d, s) in it.input_i16_mut(0).unwrap().iter_mut().zip(r) {
                        *d = *s as i16;
                    }
                }
                _ => {
                    for (d, s) in it.input_i8_mut(0).unwrap().iter_mut().zip(r) {
                        *d = *s as i8;
                    }
                }
            }
            it.invoke().unwrap();
            if out_ty == ElementType::F32 {
                it.output_f32(0)
                    .unwrap()
                    .iter()
                    .map(|&v| f64::from(v))
                    .collect()
            } else if out_ty == ElementType::I16 {
                it.output_i16(0)
                    .unwrap()
                    .iter()
                    .map(|&v| f64::from(v))
                    .collect()
            } else {
                it.output_i8(0)
                    .unwrap()
                    .iter()
                    .map(|&v| f64::from(v))
                    .collect()
            }
        })
        .collect())
}

/// (scale, zero point) of a file's input or output tensor (from `inspect`).
fn io_quant(bytes: &[u8], output: bool) -> (f32, i32) {
    let r = tflite_rs::convert::inspect::inspect(bytes).unwrap();
    let t = if output { r.outputs[0] } else { r.inputs[0] };
    let q = r.tensors[t as usize]
        .quantization
        .clone()
        .expect("int8 I/O tensor is quantized");
    (q.scale[0], q.zero_point[0] as i32)
}

/// One step of the graph output: 1 for an integer output, the scale of the DEQUANTIZE's
/// input for a float output made by one.
fn output_step(bytes: &[u8]) -> f64 {
    let r = tflite_rs::convert::inspect::inspect(bytes).unwrap();
    let out = r.outputs[0];
    if r.tensors[out as usize].quantization.is_some() {
        return 1.0;
    }
    r.operators
        .iter()
        .find(|o| o.op == "DEQUANTIZE" && o.outputs.contains(&out))
        .and_then(|o| r.tensors[o.inputs[0] as usize].quantization.as_ref())
        .map_or(0.0, |q| f64::from(q.scale[0]))
}

fn as_f32(rows: &[Vec<f64>]) -> Vec<Vec<f32>> {
    rows.iter()
        .map(|r| r.iter().map(|&v| v as f32).collect())
        .collect()
}

struct Case {
    model: String,
    mode: &'static str,
    bytes: Vec<u8>,
    /// Rows as fed to the file (standardised for no-fold, quantized for int8 I/O).
    fed: Vec<Vec<f64>>,
    /// Independent expected outputs (float cases) in the file's output units.
    expected: Vec<Vec<f64>>,
    check: Check,
}

enum Check {
    /// Float: LiteRT and micro within 1e-5 relative of `expected`.
    Float,
    /// int8 or 16x8: LiteRT equals micro exactly; dequantized within `tol` of `expected`;
    /// `io` says whether the file's input and output are float32, int8 or int16.
    Int8 { io: IoType },
}

fn all_models() -> Vec<(String, MlpModel)> {
    let mut v: Vec<(String, MlpModel)> = fixture_models()
        .into_iter()
        .map(|(n, _)| {
            let p = root().join(format!("fixtures/models/json/{n}.json"));
            (n.to_string(), MlpModel::from_file(&p).unwrap())
        })
        .collect();
    // A HARD_SWISH whose input range is 200 times its output's: the converter widens the
    // output step to TFLite's minimum (s_in / 128), which LiteRT must accept and match.
    v.push((
        "hard_swish_wide_input".into(),
        MlpModel {
            inputs: vec!["x".into()],
            outputs: vec!["y0".into(), "y1".into()],
            layers: vec![
                DenseLayer {
                    units: 2,
                    activation: Activation::HardSwish,
                    kernel: vec![vec![25.0, -25.0]],
                    bias: vec![-49.95, -49.95],
                    layer_norm: None,
                },
                DenseLayer {
                    units: 2,
                    activation: Activation::Linear,
                    kernel: vec![vec![1.0, 0.5], vec![-0.25, 2.0]],
                    bias: vec![0.1, -0.2],
                    layer_norm: None,
                },
            ],
            input_scaler: None,
            output_scaler: None,
        },
    ));
    v.push((
        "kinematics_authors".into(),
        MlpModel::from_file(&root().join("fixtures/models/kinematics_authors.json")).unwrap(),
    ));
    v
}

fn standardise(model: &MlpModel, row: &[f32]) -> Vec<f64> {
    let mut x: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
    if let Some(sc) = &model.input_scaler {
        for (v, (m, s)) in x.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
            *v = (*v - m) / s;
        }
    }
    x
}

fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for (name, model) in all_models() {
        let rows = if name == "kinematics_authors" {
            // Targets inside the frame, frame sizes on and between the grid.
            let mut rng = convert_support::Rng::new(7);
            (0..24)
                .map(|_| {
                    let b = rng.uniform(1.0, 6.5);
                    let d = rng.uniform(1.0, 6.5);
                    let h = rng.uniform(1.0, 6.5);
                    vec![
                        rng.uniform(0.0, b) as f32,
                        rng.uniform(0.0, d) as f32,
                        rng.uniform(0.0, h) as f32,
                        b as f32,
                        d as f32,
                        h as f32,
                    ]
                })
                .collect()
        } else {
            input_rows(&model, 24, 11)
        };
        let raw: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| r.iter().map(|&v| f64::from(v)).collect())
            .collect();
        let reference: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| model.predict(r).iter().map(|&v| f64::from(v)).collect())
            .collect();
        let folded = fold(&model, true);
        let calibration = if name == "kinematics_authors" {
            convert::kinematics_grid_rows(&model.inputs).unwrap()
        } else {
            input_rows(&model, 256, 5)
        };

        // float32, scalers folded: the deployed model works in the data's units.
        let bytes = convert::convert(&model, &ConvertOptions::new(Quantize::None)).unwrap();
        cases.push(Case {
            model: name.clone(),
            mode: "float32",
            bytes,
            fed: raw.clone(),
            expected: reference.clone(),
            check: Check::Float,
        });

        // float32, not folded: standardised in, standardised out.
        let mut o = ConvertOptions::new(Quantize::None);
        o.fold_scalers = false;
        let fed: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| {
                standardise(&model, r)
                    .iter()
                    .map(|&v| f64::from(v as f32))
                    .collect()
            })
            .collect();
        let expected = fed.iter().map(|x| model.forward_standardised(x)).collect();
        let bytes = convert::convert(&model, &o).unwrap();
        cases.push(Case {
            model: name.clone(),
            mode: "float32_nofold",
            bytes,
            fed,
            expected,
            check: Check::Float,
        });

        // float16 weights: the same math with float16-rounded weights.
        let n16 = f16_net(&folded);
        let expected = raw.iter().map(|x| n16.forward(x)).collect();
        let bytes = convert::convert(&model, &ConvertOptions::new(Quantize::Float16)).unwrap();
        cases.push(Case {
            model: name.clone(),
            mode: "float16",
            bytes,
            fed: raw.clone(),
            expected,
            check: Check::Float,
        });

        // int8 weights (hybrid), per channel and per tensor.
        for (mode, per_tensor) in [("int8_weights", false), ("int8_weights_per_tensor", true)] {
            let mut o = ConvertOptions::new(Quantize::Int8Weights);
            o.per_tensor = per_tensor;
            let expected = rows
                .iter()
                .map(|r| hybrid_forward(&folded, r, per_tensor))
                .collect();
            let bytes = convert::convert(&model, &o).unwrap();
            cases.push(Case {
                model: name.clone(),
                mode,
                bytes,
                fed: raw.clone(),
                expected,
                check: Check::Float,
            });
        }

        // Full int8: float I/O (per channel, per tensor) and int8 I/O.
        for (mode, per_tensor, io) in [
            ("int8", false, IoType::Float),
            ("int8_per_tensor", true, IoType::Float),
            ("int8_io", false, IoType::Int8),
        ] {
            let mut o = ConvertOptions::new(Quantize::Int8);
            o.per_tensor = per_tensor;
            o.io = io;
            o.calibration = Some(calibration.clone());
            let bytes = convert::convert(&model, &o).unwrap();
            let fed = if io == IoType::Int8 {
                let (s, zp) = io_quant(&bytes, false);
                raw.iter()
                    .map(|r| {
                        r.iter()
                            .map(|&v| {
                                ((v / f64::from(s)).round() + f64::from(zp)).clamp(-128.0, 127.0)
                            })
                            .collect()
                    })
                    .collect()
            } else {
                raw.clone()
            };
            cases.push(Case {
                model: name.clone(),
                mode,
                bytes,
                fed,
                expected: reference.clone(),
                check: Check::Int8 { io },
            });
        }

        // 16x8 (int16 activations, int8 weights, int64 biases), per channel and per tensor,
        // float and int16 I/O.
        // GELU, HARD_SWISH, the exponential and ELU have no 16x8 form: refused by name.
        if !convert_support::has_int16x8(&model) {
            let mut o = ConvertOptions::new(Quantize::Int16x8);
            o.calibration = Some(calibration.clone());
            let e = convert::convert(&model, &o).unwrap_err().to_string();
            assert!(
                e.contains("cannot be lowered to --quantize int16x8"),
                "{name}: {e}"
            );
            continue;
        }
        for (mode, per_tensor, io) in [
            ("int16x8", false, IoType::Float),
            ("int16x8_per_tensor", true, IoType::Float),
            ("int16x8_io", false, IoType::Int16),
        ] {
            let mut o = ConvertOptions::new(Quantize::Int16x8);
            o.per_tensor = per_tensor;
            o.io = io;
            o.calibration = Some(calibration.clone());
            let bytes = convert::convert(&model, &o).unwrap();
            let fed = if io == IoType::Int16 {
                let (s, zp) = io_quant(&bytes, false);
                assert_eq!(zp, 0, "{name} {mode}: int16 input zero point");
                raw.iter()
                    .map(|r| {
                        r.iter()
                            .map(|&v| (v / f64::from(s)).round().clamp(-32768.0, 32767.0))
                            .collect()
                    })
                    .collect()
            } else {
                raw.clone()
            };
            cases.push(Case {
                model: name.clone(),
                mode,
                bytes,
                fed,
                expected: reference.clone(),
                check: Check::Int8 { io },
            });
        }
    }
    cases
}

#[test]
fn every_fixture_in_every_mode_runs_in_litert_like_the_same_math_in_rust() {
    let cases = cases();
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|c| (c.bytes.clone(), c.fed.clone()))
        .collect();
    let runs = litert_batch(&jobs);
    assert_eq!(runs.len(), cases.len());
    let mut int8_rel_err: Vec<(String, f64)> = Vec::new();
    for (c, run) in cases.iter().zip(&runs) {
        let what = format!("{} {}", c.model, c.mode);
        let ours = micro(&c.bytes, &c.fed);
        match c.check {
            Check::Float => {
                let ours =
                    ours.unwrap_or_else(|e| panic!("{what}: micro rejects a float file: {e}"));
                assert_eq!(run.input_dtype, "float32", "{what}");
                // Relative to the larger of the value and the batch's largest |output|:
                // a value that cancels to near 0 is only as exact as the terms it came from.
                let floor = c
                    .expected
                    .iter()
                    .flatten()
                    .fold(1e-6f64, |m, v| m.max(v.abs()));
                for (k, (got, want)) in run.outputs.iter().zip(&c.expected).enumerate() {
                    assert_close(&format!("{what} LiteRT row {k}"), got, want, 1e-5, floor);
                    assert_close(
                        &format!("{what} micro row {k}"),
                        &ours[k],
                        want,
                        1e-5,
                        floor,
                    );
                }
            }
            Check::Int8 { io } => {
                let dtype = match io {
                    IoType::Float => "float32",
                    IoType::Int8 => "int8",
                    IoType::Int16 => "int16",
                };
                assert_eq!(run.input_dtype, dtype, "{what}");
                assert_eq!(run.output_dtype, dtype, "{what}");
                // Compared as f32: both runtimes produce float32 (or int8) values; the
                // JSON round trip through f64 text may differ in the last f64 digit.
                let ours = ours.unwrap_or_else(|e| panic!("{what}: micro rejects our file: {e}"));
                if run.resolver == "BUILTIN_REF" {
                    assert_eq!(
                        as_f32(&run.outputs),
                        as_f32(&ours),
                        "{what}: LiteRT and tflite_rs::micro differ"
                    );
                } else {
                    // ELU: LiteRT's reference set lacks it, so its builtin kernels ran the
                    // file, and their int8 FULLY_CONNECTED rounds differently from the
                    // reference one on a few rows, a step the next layers can widen: up to
                    // three output steps there, on at most a third of the rows (ELU itself is
                    // bit for bit in activations_litert, every other operator against the
                    // reference kernels in the other fixtures).
                    let step = output_step(&c.bytes);
                    let (mut off, mut worst) = (0, 0.0f64);
                    for (a, b) in run.outputs.iter().zip(&ours) {
                        let d = a
                            .iter()
                            .zip(b)
                            .map(|(x, y)| (x - y).abs())
                            .fold(0.0, f64::max);
                        worst = worst.max(d / step);
                        off += usize::from(d > 0.0);
                    }
                    eprintln!(
                        "{what}: {off} of {} rows off LiteRT's builtin kernels, at most \
                         {worst:.2} output steps",
                        ours.len()
                    );
                    assert!(worst <= 3.0 + 1e-6, "{what}: {worst} output steps off");
                    assert!(off * 3 <= ours.len(), "{what}: {off} rows differ");
                }
                // Dequantize and compare with the float model: quantization error only.
                let deq: Vec<Vec<f64>> = if io != IoType::Float {
                    let (s, zp) = io_quant(&c.bytes, true);
                    run.outputs
                        .iter()
                        .map(|r| {
                            r.iter()
                                .map(|&q| (q - f64::from(zp)) * f64::from(s))
                                .collect()
                        })
                        .collect()
                } else {
                    run.outputs.clone()
                };
                let span = c
                    .expected
                    .iter()
                    .flatten()
                    .fold(0.0f64, |m, v| m.max(v.abs()))
                    .max(1e-6);
                let worst = deq
                    .iter()
                    .flatten()
                    .zip(c.expected.iter().flatten())
                    .map(|(a, b)| (a - b).abs() / span)
                    .fold(0.0, f64::max);
                int8_rel_err.push((what.clone(), worst));
                // The wide HARD_SWISH input is quantized at 0.39 per step, so only 8 steps fall
                // where hard_swish is not 0: what int8 can do there, in any runtime.
                let allowed = if c.model == "hard_swish_wide_input" {
                    0.25
                } else if c.model.starts_with("layer_norm") {
                    // An int8 LayerNormalization takes the variance to 256 levels and its
                    // RSQRT from there: TF's own int8 files of one (official mlp_o_int8) are
                    // 14.4 % off Keras at worst by this measure.
                    0.15
                } else {
                    0.05
                };
                assert!(
                    worst < allowed,
                    "{what}: int8 error {worst} of the output range"
                );
            }
        }
    }
    for (what, e) in &int8_rel_err {
        eprintln!("quantized worst error / max |output|: {what}: {e:.4}");
    }
}
