//! Property test of the whole path for random valid networks: `MlpModel` → `convert` (every
//! quantization mode, per-channel and per-tensor, scalers folded or kept) → bytes →
//! `Model::from_bytes` → `Interpreter::invoke`, against the float reference
//! `MlpModel::predict` (f64 arithmetic, scalers applied); and, on the same random cases, the
//! file's structure as our reader sees it against what the format's rules say the converter
//! must have written (operators, shapes, types, every stored weight and bias).
//!
//! The tolerance is not a constant: it is an error bound propagated layer by layer through
//! the deployed network (every activation is 1-Lipschitz): the weight rounding of the mode
//! (f32 ulp, f16 ulp, or half an int8 step of the row's scale), half an input quantization
//! step for the hybrid and full-int8 kernels, half an output step after every int8
//! requantization, plus f32 accumulation. A kernel or converter bug shows up as an error
//! far outside it; the bound itself needs no trust in the code under test beyond the
//! folded weights (whose own correctness the comparison with `predict` checks).

mod convert_support;

use proptest::prelude::*;
use tflite_rs::convert::{
    convert, fold, Activation, ConvertOptions, DenseLayer, FoldedNet, IoType, MlpModel, Quantize,
    Scaler,
};
use tflite_rs::micro::{quant, ElementType, Interpreter, Model};

#[derive(Debug, Clone)]
struct Case {
    model: MlpModel,
    rows: Vec<Vec<f32>>,
    opts: ConvertOptions,
}

fn activation() -> impl Strategy<Value = Activation> {
    prop_oneof![
        prop::sample::select(Activation::ALL.to_vec()),
        (-0.5f32..1.5).prop_map(Activation::LeakyRelu),
    ]
}

fn layer(fan_in: usize, units: usize) -> impl Strategy<Value = DenseLayer> {
    (
        prop::collection::vec(prop::collection::vec(-1.0f32..1.0, units), fan_in),
        prop::collection::vec(-0.5f32..0.5, units),
        activation(),
    )
        .prop_map(move |(kernel, bias, activation)| DenseLayer {
            units,
            activation,
            kernel,
            bias,
            layer_norm: None,
        })
}

fn scaler(n: usize) -> impl Strategy<Value = Option<Scaler>> {
    prop::option::of(
        (
            prop::collection::vec(-2.0f64..2.0, n),
            prop::collection::vec(0.25f64..3.0, n),
        )
            .prop_map(|(mean, scale)| Scaler { mean, scale }),
    )
}

fn network() -> impl Strategy<Value = MlpModel> {
    (1usize..=6, prop::collection::vec(1usize..=10, 1..=4)).prop_flat_map(|(n_in, widths)| {
        let mut fan_ins = vec![n_in];
        fan_ins.extend(widths.iter().copied());
        let layers: Vec<_> = widths
            .iter()
            .zip(&fan_ins)
            .map(|(&u, &f)| layer(f, u))
            .collect();
        let n_out = *widths.last().unwrap();
        (layers, scaler(n_in), scaler(n_out)).prop_map(
            move |(layers, input_scaler, output_scaler)| MlpModel {
                inputs: (0..n_in).map(|i| format!("in{i}")).collect(),
                outputs: (0..n_out).map(|i| format!("out{i}")).collect(),
                layers,
                input_scaler,
                output_scaler,
            },
        )
    })
}

fn options() -> impl Strategy<Value = ConvertOptions> {
    (0usize..5, any::<bool>(), any::<bool>(), any::<bool>()).prop_map(
        |(m, per_tensor, fold, io8)| {
            let quantize = [
                Quantize::None,
                Quantize::Int8Weights,
                Quantize::Float16,
                Quantize::Int8,
                Quantize::Int16x8,
            ][m];
            let int8_weights = matches!(
                quantize,
                Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8
            );
            ConvertOptions {
                quantize,
                per_tensor: per_tensor && int8_weights,
                fold_scalers: fold,
                io: if io8 && quantize == Quantize::Int8 {
                    IoType::Int8
                } else {
                    IoType::Float
                },
                calibration: None,
            }
        },
    )
}

fn case() -> impl Strategy<Value = Case> {
    (network(), options()).prop_flat_map(|(model, opts)| {
        let n = model.inputs.len();
        prop::collection::vec(prop::collection::vec(-2.0f32..2.0, n), 1..=6).prop_map(move |rows| {
            let mut opts = opts.clone();
            if opts.quantize.is_calibrated() {
                // Calibrated on the rows it is tested on: no activation leaves its range.
                opts.calibration = Some(rows.clone());
            }
            Case {
                model: model.clone(),
                rows,
                opts,
            }
        })
    })
}

/// Rounding error of one stored weight in this mode.
fn weight_error(opts: &ConvertOptions, w: f32, group_max: f32) -> f64 {
    match opts.quantize {
        Quantize::None => f64::from(w.abs()) * f64::from(f32::EPSILON),
        // f16: relative 2^-11, and an absolute 2^-25 for the subnormals.
        Quantize::Float16 => f64::from(w.abs()) * 2f64.powi(-11) + 2f64.powi(-25),
        Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8 => {
            f64::from(group_max) / 127.0 / 2.0
        }
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, a| m.max(a.abs()))
}

/// The largest magnitude of every activation tensor (the input, then each layer's output
/// before and after its activation) over the calibration rows: a calibrated int8 step is at
/// most 2·max|v|/255, since a range always includes 0.
fn calibrated_magnitudes(net: &FoldedNet, rows: &[Vec<f64>]) -> Vec<f64> {
    let mut mags = vec![0.0; net.layers.len() + 1];
    for x in rows {
        let mut v = x.clone();
        mags[0] = max_abs(&v).max(mags[0]);
        for (li, l) in net.layers.iter().enumerate() {
            let pre = l.affine(&v);
            v = l.forward(&v);
            mags[li + 1] = max_abs(&pre).max(max_abs(&v)).max(mags[li + 1]);
        }
    }
    mags
}

/// The error bound on each output of the deployed network for one input row `x` (in the
/// deployed network's units), and the deployed network's f64 output.
fn bound(net: &FoldedNet, opts: &ConvertOptions, x: &[f64], calibrated: &[f64]) -> Vec<f64> {
    let int8 = opts.quantize.is_calibrated();
    let hybrid = opts.quantize == Quantize::Int8Weights;
    let step = |v: &[f64]| 2.0 * max_abs(v) / 255.0;
    // A calibrated step is at most 2·max|v| / levels: 255 for int8 (asymmetric), 65534 for
    // int16 (symmetric, max|v| / 32767).
    let levels = if opts.quantize == Quantize::Int16x8 {
        65534.0
    } else {
        255.0
    };
    let mut truth = x.to_vec();
    let mut err: Vec<f64> = if int8 {
        vec![2.0 * calibrated[0] / levels / 2.0; truth.len()]
    } else {
        vec![0.0; truth.len()]
    };
    for (li, l) in net.layers.iter().enumerate() {
        let mag: Vec<f64> = truth.iter().zip(&err).map(|(t, e)| t.abs() + e).collect();
        let x_step = if hybrid { step(&mag) } else { 0.0 };
        let tensor_max = l.weights.iter().fold(0f32, |m, w| m.max(w.abs()));
        let pre = l.affine(&truth);
        let next_truth = l.forward(&truth);
        let out_step = if int8 {
            2.0 * calibrated[li + 1] / levels
        } else {
            0.0
        };
        let mut next_err = Vec::with_capacity(l.units);
        for u in 0..l.units {
            let row = &l.weights[u * l.fan_in..(u + 1) * l.fan_in];
            let row_max = row.iter().fold(0f32, |m, w| m.max(w.abs()));
            let group = if opts.per_tensor { tensor_max } else { row_max };
            let mut e = 0.0;
            let mut acc_mag = f64::from(l.bias[u].abs());
            for (i, &w) in row.iter().enumerate() {
                let dw = weight_error(opts, w, group);
                e += f64::from(w.abs()) * err[i] + dw * mag[i];
                e += (f64::from(w.abs()) + dw) * x_step / 2.0;
                acc_mag += (f64::from(w.abs()) + dw) * mag[i];
            }
            if int8 {
                // int32 (int64) bias at scale s_x·s_w: half a step; requantized output: one step
                // (half for rounding, half for the fused clamp's own rounding).
                e += out_step * 1.0 + 1e-6;
            }
            if matches!(opts.quantize, Quantize::Float16) {
                e += f64::from(l.bias[u].abs()) * 2f64.powi(-11);
            }
            e += acc_mag * 8.0 * f64::from(f32::EPSILON);
            // int16 TANH/LOGISTIC: table interpolation, within 3 steps of 2^-15; the fixed
            // output grids of int8 TANH (1/128) and LOGISTIC (1/256), ±1 step.
            let sigmoid_step = if opts.quantize == Quantize::Int16x8 {
                4.0 / 32768.0
            } else {
                2.0 / 128.0
            };
            // The error after the activation: through its Lipschitz constant (1 for the
            // ReLUs, tanh and the sigmoid, which the sigmoid's 1/4 only tightens), plus the
            // activation operator's own output rounding where it has one (a calibrated int8
            // output: one step of the layer's range).
            e = match l.activation {
                Activation::Gelu | Activation::GeluTanh => 1.13 * e,
                Activation::HardSwish => 1.5 * e,
                Activation::LeakyRelu(alpha) => f64::from(alpha.abs()).max(1.0) * e,
                // x·σ(x): the product's error and σ's output step times |x|.
                Activation::Silu => {
                    1.1 * e
                        + if int8 {
                            sigmoid_step * (pre[u].abs() + e)
                        } else {
                            0.0
                        }
                }
                // e^x·(e^d − 1); an overflowing bound (inf·0) bounds nothing: infinite.
                Activation::Exponential if e > 0.0 => {
                    let d = pre[u].exp() * e.exp_m1();
                    if d.is_nan() {
                        f64::INFINITY
                    } else {
                        d
                    }
                }
                _ => e,
            };
            if int8 {
                e += match l.activation {
                    Activation::Tanh | Activation::Sigmoid => sigmoid_step,
                    Activation::Gelu
                    | Activation::GeluTanh
                    | Activation::HardSwish
                    | Activation::Silu
                    | Activation::Exponential
                    | Activation::Elu
                    | Activation::Selu
                    | Activation::LeakyRelu(_) => out_step,
                    _ => 0.0,
                };
            }
            // float32 evaluation of the transcendental activations: a few ulp of the output.
            e += 8.0 * f64::from(f32::EPSILON) * next_truth[u].abs();
            // An infinite bound (stacked exponentials) times a zero weight bounds nothing.
            next_err.push(if e.is_nan() { f64::INFINITY } else { e });
        }
        if l.activation == Activation::Softmax {
            // Each output moves by at most half the largest input error (the Jacobian's
            // rows sum in absolute value to 2·p(1−p) ≤ 1/2), plus int8 SOFTMAX's output grid
            // (1/256) ±1 step.
            let largest = next_err.iter().copied().fold(0.0, f64::max);
            let grid = if int8 { 2.0 / 256.0 } else { 0.0 };
            next_err.iter_mut().for_each(|d| *d = 0.5 * largest + grid);
        }
        if l.activation == Activation::LogSoftmax {
            // x_i − ln Σ e^x_j: each output moves by at most twice the largest input error
            // (its own and the log-sum's, whose gradient sums to 1); int8 LOG_SOFTMAX's fixed
            // output grid (1/16) ±2 steps, and its floor, −255/16, where smaller values clamp.
            let largest = next_err.iter().copied().fold(0.0, f64::max);
            let grid = if int8 { 2.0 / 16.0 } else { 0.0 };
            for (d, t) in next_err.iter_mut().zip(&next_truth) {
                let base = 2.0 * largest + grid;
                let floor = if int8 {
                    (-255.0 / 16.0 - (t - base)).max(0.0)
                } else {
                    0.0
                };
                *d = base + floor;
            }
        }
        truth = next_truth;
        err = next_err;
    }
    err
}

fn run(bytes: &[u8], rows: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, String> {
    let m = Model::from_bytes(bytes).map_err(|e| format!("reader refused: {e:?}"))?;
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).map_err(|e| format!("{e:?}"))?;
    let (inp, out) = (m.input(0).unwrap(), m.output(0).unwrap());
    let mut all = Vec::new();
    for row in rows {
        match inp.element_type() {
            ElementType::F32 => it.input_f32_mut(0).unwrap().copy_from_slice(row),
            ElementType::I8 => {
                let q = inp.quantization().unwrap();
                for (d, &v) in it.input_i8_mut(0).unwrap().iter_mut().zip(row) {
                    *d = quant::quantize_i8(v, q.scale(), q.zero_point());
                }
            }
            t => return Err(format!("input type {t}")),
        }
        it.invoke().map_err(|e| format!("invoke: {e:?}"))?;
        all.push(match out.element_type() {
            ElementType::F32 => it.output_f32(0).unwrap().to_vec(),
            ElementType::I8 => {
                let q = out.quantization().unwrap();
                it.output_i8(0)
                    .unwrap()
                    .iter()
                    .map(|&v| quant::dequantize_i8(v, q.scale(), q.zero_point()))
                    .collect()
            }
            t => return Err(format!("output type {t}")),
        });
    }
    Ok(all)
}

/// The converter's file for the case, or `None` where the mode is 16x8 and a layer's
/// activation has no int16 kernel (softmax, GELU, HARD_SWISH, the exponential): then the
/// conversion must fail naming that layer and activation.
fn converted(c: &Case) -> Result<Option<Vec<u8>>, TestCaseError> {
    // Stacked exponentials can leave float32's range (the converter then refuses the int8
    // range as not quantizable, and a float file computes inf): not a case this test checks.
    let net = fold(&c.model, c.opts.fold_scalers);
    let mut rows: Vec<Vec<f64>> = c
        .rows
        .iter()
        .map(|r| r.iter().map(|&v| f64::from(v)).collect())
        .collect();
    if !c.opts.fold_scalers {
        if let Some(sc) = &c.model.input_scaler {
            for r in &mut rows {
                for (v, (m, s)) in r.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
                    *v = (*v - m) / s;
                }
            }
        }
    }
    prop_assume!(calibrated_magnitudes(&net, &rows).iter().all(|&m| m < 1e30));
    let no_int16 = c
        .model
        .layers
        .iter()
        .position(|l| convert_support::lacks_int16_kernel(l.activation));
    match (convert(&c.model, &c.opts), no_int16) {
        (Err(e), Some(k)) if c.opts.quantize == Quantize::Int16x8 => {
            let msg = e.to_string();
            let name = c.model.layers[k].activation.name();
            prop_assert!(
                msg.starts_with(&format!(
                    "deployed layer {k}: activation {name} cannot be lowered"
                )),
                "{}",
                msg
            );
            Ok(None)
        }
        // The exponential's outputs can be far beyond the next layer's output range: a
        // per-tensor int32 bias scale then misses s_x·s_w by more than TFLite allows, which
        // the converter reports instead of writing a file every runtime refuses.
        (Err(e @ tflite_rs::convert::ConvertError::BiasScaleMismatch { .. }), _) => {
            prop_assert!(c.opts.per_tensor, "{}", e);
            prop_assert!(
                c.model
                    .layers
                    .iter()
                    .any(|l| l.activation == Activation::Exponential),
                "{}",
                e
            );
            Ok(None)
        }
        // int8 selu's GREATER needs an input step below 1: a calibrated pre-activation range
        // wider than 255 is refused, naming the layer (rare in random networks; found by
        // 20,000 cases).
        (
            Err(
                e @ tflite_rs::convert::ConvertError::UnsupportedActivation {
                    activation: "selu",
                    ..
                },
            ),
            _,
        ) if c.opts.quantize == Quantize::Int8 => {
            prop_assert!(e.to_string().contains("wider than 255"), "{}", e);
            Ok(None)
        }
        (Ok(_), Some(_)) if c.opts.quantize == Quantize::Int16x8 => Err(TestCaseError::fail(
            "a 16x8 file for an activation without int16 kernels",
        )),
        (r, _) => r
            .map(Some)
            .map_err(|e| TestCaseError::fail(format!("convert: {e}"))),
    }
}

fn check(c: &Case) -> Result<(), TestCaseError> {
    let Some(bytes) = converted(c)? else {
        return Ok(());
    };
    let net = fold(&c.model, c.opts.fold_scalers);
    // Without folding the file takes and returns standardised units.
    let standardise = |row: &[f32]| -> Vec<f64> {
        let mut x: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
        if let (false, Some(sc)) = (c.opts.fold_scalers, &c.model.input_scaler) {
            for (v, (m, s)) in x.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
                *v = (*v - m) / s;
            }
        }
        x
    };
    let fed: Vec<Vec<f32>> = c
        .rows
        .iter()
        .map(|r| standardise(r).into_iter().map(|v| v as f32).collect())
        .collect();
    let got = run(&bytes, &fed).map_err(TestCaseError::fail)?;
    let standardised: Vec<Vec<f64>> = c.rows.iter().map(|r| standardise(r)).collect();
    let calibrated = calibrated_magnitudes(&net, &standardised);
    for ((row, y), x) in c.rows.iter().zip(&got).zip(&standardised) {
        let reference = c.model.predict(row);
        let mut y: Vec<f64> = y.iter().map(|&v| f64::from(v)).collect();
        let mut tol = bound(&net, &c.opts, x, &calibrated);
        if let (false, Some(sc)) = (c.opts.fold_scalers, &c.model.output_scaler) {
            for ((v, t), (m, s)) in y
                .iter_mut()
                .zip(&mut tol)
                .zip(sc.mean.iter().zip(&sc.scale))
            {
                *v = *v * s + m;
                *t *= s;
            }
        }
        prop_assert_eq!(y.len(), reference.len());
        for (k, (&v, &r)) in y.iter().zip(&reference).enumerate() {
            prop_assert!(v.is_finite(), "output {} is {}", k, v);
            let allowed = tol[k] * 1.25 + 1e-6 * (1.0 + f64::from(r.abs()));
            prop_assert!(
                (v - f64::from(r)).abs() <= allowed,
                "{:?}: output {} = {} vs reference {} (|diff| {} > bound {})",
                c.opts.quantize,
                k,
                v,
                r,
                (v - f64::from(r)).abs(),
                allowed
            );
        }
    }
    Ok(())
}

/// The operators the converter must write for this deployed network and mode, by schema name.
fn expected_ops(net: &FoldedNet, opts: &ConvertOptions) -> Vec<&'static str> {
    let float_io_int8 = opts.quantize.is_calibrated() && opts.io == IoType::Float;
    let mut ops = Vec::new();
    if float_io_int8 {
        ops.push("QUANTIZE");
    }
    for l in &net.layers {
        if opts.quantize == Quantize::Float16 {
            ops.extend(["DEQUANTIZE", "DEQUANTIZE"]);
        }
        ops.push("FULLY_CONNECTED");
        match l.activation {
            Activation::Tanh => ops.push("TANH"),
            Activation::Sigmoid => ops.push("LOGISTIC"),
            Activation::Softmax => ops.push("SOFTMAX"),
            Activation::LogSoftmax => ops.push("LOG_SOFTMAX"),
            Activation::Gelu | Activation::GeluTanh => ops.push("GELU"),
            Activation::HardSwish => ops.push("HARD_SWISH"),
            Activation::Exponential => ops.push("EXP"),
            Activation::Silu => ops.extend(["LOGISTIC", "MUL"]),
            Activation::LeakyRelu(_) => ops.push("LEAKY_RELU"),
            Activation::Elu => ops.push("ELU"),
            Activation::Selu => ops.extend(["GREATER", "MUL", "EXP", "SUB", "MUL", "SELECT_V2"]),
            Activation::Linear | Activation::Relu | Activation::Relu6 => {}
        }
    }
    if float_io_int8 {
        ops.push("DEQUANTIZE");
    }
    ops
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The stored values of a constant FULLY_CONNECTED operand (weights or bias), following a
/// float16 DEQUANTIZE back to its constant. Returns the constant tensor.
fn constant_operand<'a>(m: &Model<'a>, t: usize) -> tflite_rs::micro::TensorInfo<'a> {
    let info = m.tensor(t).unwrap();
    if info.is_constant() {
        return info;
    }
    let producer = (0..m.operator_count())
        .map(|i| m.operator(i).unwrap())
        .find(|o| o.output() == t)
        .expect("a non-constant FC operand has a producer");
    assert_eq!(producer.name(), "DEQUANTIZE");
    m.tensor(producer.inputs()[0] as usize).unwrap()
}

/// Writer → reader structure: what our reader sees in the file is what the converter was
/// asked to write: I/O shapes and types, the operator sequence, every weight and bias with
/// its type, shape and value (f32 bit-exact; f16 the nearest half; int8 `round(w/s)` with
/// `s = max|w|/127` per row or per tensor; int32 bias `round(b/(s_x·s_w))` at scale
/// `s_x·s_w`), recomputed here from the folded network by the format's rules.
fn check_structure(c: &Case) -> Result<(), TestCaseError> {
    let Some(bytes) = converted(c)? else {
        return Ok(());
    };
    let net = fold(&c.model, c.opts.fold_scalers);
    let m = Model::from_bytes(&bytes).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
    let int8_io = c.opts.io == IoType::Int8;
    let io_type = if int8_io {
        ElementType::I8
    } else {
        ElementType::F32
    };
    prop_assert_eq!((m.input_count(), m.output_count()), (1, 1));
    let (inp, out) = (m.input(0).unwrap(), m.output(0).unwrap());
    prop_assert_eq!(inp.shape(), &[1, net.input_width() as u32][..]);
    prop_assert_eq!(out.shape(), &[1, net.output_width() as u32][..]);
    prop_assert_eq!((inp.element_type(), out.element_type()), (io_type, io_type));

    let ops: Vec<_> = (0..m.operator_count())
        .map(|i| m.operator(i).unwrap())
        .collect();
    let names: Vec<&str> = ops.iter().map(|o| o.name()).collect();
    prop_assert_eq!(names, expected_ops(&net, &c.opts));

    let fcs: Vec<_> = ops
        .iter()
        .filter(|o| o.name() == "FULLY_CONNECTED")
        .collect();
    for (k, (fc, l)) in fcs.iter().zip(&net.layers).enumerate() {
        let (w, b) = (
            constant_operand(&m, fc.inputs()[1] as usize),
            constant_operand(&m, fc.inputs()[2] as usize),
        );
        prop_assert_eq!(
            w.shape(),
            &[l.units as u32, l.fan_in as u32][..],
            "layer {}",
            k
        );
        prop_assert_eq!(b.shape(), &[l.units as u32][..], "layer {}", k);
        let (wd, bd) = (w.constant_data().unwrap(), b.constant_data().unwrap());
        match c.opts.quantize {
            Quantize::None => {
                prop_assert_eq!(w.element_type(), ElementType::F32);
                prop_assert_eq!(f32s(wd), l.weights.clone(), "layer {}", k);
            }
            Quantize::Float16 => {
                prop_assert_eq!(w.element_type(), ElementType::F16);
                let want: Vec<u8> = l
                    .weights
                    .iter()
                    .flat_map(|&v| half::f16::from_f32(v).to_le_bytes())
                    .collect();
                prop_assert_eq!(wd, &want[..], "layer {}", k);
                let want: Vec<u8> = l
                    .bias
                    .iter()
                    .flat_map(|&v| half::f16::from_f32(v).to_le_bytes())
                    .collect();
                prop_assert_eq!(bd, &want[..], "layer {}", k);
            }
            Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8 => {
                prop_assert_eq!(w.element_type(), ElementType::I8);
                let q = w.quantization().unwrap();
                let groups = if c.opts.per_tensor { 1 } else { l.units };
                prop_assert_eq!(q.channel_count(), groups, "layer {}", k);
                let rows_per_group = l.units / groups;
                let full_int8 = c.opts.quantize.is_calibrated();
                // The input scale of a full-int8 or 16x8 layer (1 for the hybrid, where it is
                // unused).
                let s_x = if full_int8 {
                    m.tensor(fc.inputs()[0] as usize)
                        .unwrap()
                        .quantization()
                        .unwrap()
                        .scale()
                } else {
                    1.0
                };
                for g in 0..groups {
                    let span = g * rows_per_group * l.fan_in..(g + 1) * rows_per_group * l.fan_in;
                    let group = &l.weights[span.clone()];
                    let max = group.iter().fold(0.0f64, |a, &v| a.max(f64::from(v).abs()));
                    let mut s = if max == 0.0 {
                        1.0
                    } else {
                        (max / 127.0) as f32
                    };
                    // Full int8: widened where an int32 bias would saturate (2^31 − 1 steps,
                    // 10⁻⁴ margin).
                    let bmax = l.bias[g * rows_per_group..(g + 1) * rows_per_group]
                        .iter()
                        .fold(0.0f64, |a, &v| a.max(f64::from(v).abs()));
                    let need = bmax / (f64::from(s_x) * f64::from(i32::MAX)) * 1.0001;
                    if c.opts.quantize == Quantize::Int8
                        && f64::from(s) < need
                        && (need as f32).is_finite()
                    {
                        s = need as f32;
                    }
                    prop_assert_eq!(q.channel_scale(g), Some(s), "layer {} group {}", k, g);
                    prop_assert_eq!(q.channel_zero_point(g), Some(0));
                    for (i, &v) in group.iter().enumerate() {
                        let want = (f64::from(v) / f64::from(s)).round().clamp(-127.0, 127.0);
                        prop_assert_eq!(
                            f64::from(wd[span.start + i] as i8),
                            want,
                            "layer {} weight {}",
                            k,
                            span.start + i
                        );
                    }
                }
                if c.opts.quantize == Quantize::Int8Weights {
                    prop_assert_eq!(b.element_type(), ElementType::F32);
                    prop_assert_eq!(f32s(bd), l.bias.clone(), "layer {}", k);
                } else if c.opts.quantize == Quantize::Int16x8 {
                    // 16x8: int64 bias at s_x·s_w, never saturated for these weights.
                    prop_assert_eq!(b.element_type(), ElementType::I64);
                    let bq = b.quantization().unwrap();
                    prop_assert_eq!(bq.channel_count(), groups);
                    for (u, chunk) in bd.chunks_exact(8).enumerate() {
                        let g = u / rows_per_group;
                        let s_b = (f64::from(s_x) * f64::from(q.channel_scale(g).unwrap())) as f32;
                        prop_assert_eq!(bq.channel_scale(g), Some(s_b), "layer {} bias {}", k, u);
                        let want = (f64::from(l.bias[u]) / f64::from(s_b)).round();
                        let got = i64::from_le_bytes(chunk.try_into().unwrap());
                        prop_assert_eq!(got as f64, want, "layer {} bias {}", k, u);
                    }
                } else {
                    prop_assert_eq!(b.element_type(), ElementType::I32);
                    let bq = b.quantization().unwrap();
                    prop_assert_eq!(bq.channel_count(), groups);
                    for (u, chunk) in bd.chunks_exact(4).enumerate() {
                        let g = u / rows_per_group;
                        let s_b = (f64::from(s_x) * f64::from(q.channel_scale(g).unwrap())) as f32;
                        prop_assert_eq!(bq.channel_scale(g), Some(s_b), "layer {} bias {}", k, u);
                        let want = (f64::from(l.bias[u]) / f64::from(s_b))
                            .round()
                            .clamp(f64::from(i32::MIN), f64::from(i32::MAX));
                        let got = i32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
                        prop_assert_eq!(f64::from(got), want, "layer {} bias {}", k, u);
                        prop_assert!(want.abs() < f64::from(i32::MAX), "bias {} saturated", u);
                    }
                }
            }
        }
        if c.opts.quantize == Quantize::None {
            prop_assert_eq!(b.element_type(), ElementType::F32);
            prop_assert_eq!(f32s(bd), l.bias.clone(), "layer {}", k);
        }
    }
    prop_assert_eq!(fcs.len(), net.layers.len());
    Ok(())
}

/// Found by this property test (shrunk case, also in the regressions file): a relu6 layer
/// fed by a one-unit layer whose calibrated range is tiny (s_x ≈ 10⁻⁶) and with a weight of
/// 0.0103 (s_w ≈ 8·10⁻⁵) has a bias of 0.495 that is 6.3·10⁹ steps of `s_x·s_w`: the int32
/// bias saturated and output 2 came out 0.33 low, in LiteRT as in ours. The converter now
/// widens that channel's weight scale until the bias fits (`fit_bias_range`).
#[test]
fn int32_bias_that_would_saturate_widens_the_weight_scale() {
    let model = MlpModel::from_json_str(MODEL).unwrap();
    let rows = vec![vec![-1.587_233_f32]];
    let c = Case {
        model,
        rows: rows.clone(),
        opts: ConvertOptions {
            quantize: Quantize::Int8,
            fold_scalers: false,
            calibration: Some(rows),
            ..Default::default()
        },
    };
    check(&c).unwrap();
    check_structure(&c).unwrap();
}

const MODEL: &str = r#"{"format": "tflite-rs/mlp@1", "inputs": ["in0"], "outputs": ["out0", "out1", "out2", "out3", "out4"],
"layers": [
{"type": "dense", "units": 3, "activation": "sigmoid", "kernel": [[0.5649735, 0.71166235, 0.4673475]], "bias": [-0.16609725, 0.4547742, -0.05081119]},
{"type": "dense", "units": 1, "activation": "relu", "kernel": [[-0.8968606], [0.9865068], [-0.88432205]], "bias": [0.17322633]},
{"type": "dense", "units": 5, "activation": "relu6", "kernel": [[0.7404074, 0.7885165, 0.010291493, 0.60478616, -0.49490517]], "bias": [-0.28028625, -0.2255139, 0.49525505, 0.037654653, 0.29123762]}],
"output_scaler": {"mean": [-1.193319160945625, 0.7274169408057127, -0.3618041101119516, 0.5019540108956883, -0.7511205118203191], "scale": [2.5840120787611074, 0.796974076373474, 1.3529318366501626, 2.81326105671029, 1.2657647427713037]}}"#;

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_networks_round_trip_through_converter_and_interpreter(c in case()) {
        check(&c)?;
    }

    #[test]
    fn what_the_writer_writes_the_reader_reads(c in case()) {
        check_structure(&c)?;
    }
}
