//! Activations as separate operators against LiteRT run live, on one-operator models built
//! here with planus, at every input value, bit for bit:
//! - int8 TANH and LOGISTIC (our 256-entry tables) for random input scales and zero points,
//!   with TFLite's fixed output quantization (1/128, 0 and 1/256, −128);
//! - LEAKY_RELU, float32, int8 and int16 (`leaky_relu_matches_litert_at_every_input`);
//! - RELU, RELU6 and RELU_N1_TO_1 (not fused into an FC), TFLite's `QuantizedReluX`, which
//!   requantizes from the input's scale and zero point to the output's and clamps: int8 and
//!   int16, for scale pairs with ratios below, at and above 1 and random zero points (int8).
//!   LiteRT has no int16 RELU_N1_TO_1; it is refused by name.

mod convert_support;

use convert_support::{f32_spec, litert, litert_batch, micro_outputs, op_model, Rng, Spec};
use tflite_rs::micro::Model;
use tflite_rs::schema::{ActivationFunctionType, BuiltinOptions, TensorType};

const LOGISTIC: i32 = 14;
const TANH: i32 = 28;
const RELU: i32 = 19;
const RELU_N1_TO_1: i32 = 20;
const RELU6: i32 = 21;

fn spec(ty: TensorType, len: i32, scale: f32, zero_point: i64) -> Spec {
    Spec {
        shape: vec![1, len],
        ty,
        quant: Some((scale, zero_point)),
        data: None,
    }
}

fn name(code: i32) -> &'static str {
    match code {
        RELU => "RELU",
        RELU6 => "RELU6",
        TANH => "TANH",
        LOGISTIC => "LOGISTIC",
        _ => "RELU_N1_TO_1",
    }
}

/// Scale pairs (input, output): equal, the output's range wider and narrower, exact thirds
/// (where the requantization's rounding shows), and random ones.
fn scale_pairs(rng: &mut Rng, base: f64) -> Vec<(f32, f32)> {
    let b = base as f32;
    let mut pairs = vec![
        (b, b),
        (b, 3.0 * b),
        (3.0 * b, b),
        (b, 0.7 * b),
        (b, 1.83 * b),
    ];
    for _ in 0..8 {
        let s_in = (base * 10f64.powf(rng.uniform(-1.0, 1.0))) as f32;
        pairs.push((s_in, s_in * rng.uniform(0.2, 3.0) as f32));
    }
    pairs
}

/// One case: what it is, the model, the input row (every value of the type, or a sweep), and
/// the kernel the loader must pick.
type Case = (String, Vec<u8>, Vec<f64>, &'static str);

/// Runs every case in LiteRT and in the micro-interpreter: the loader's kernel is the one
/// named, every output the same (as f32 bits: ±0 apart; integers are exact in f32), and more
/// than two distinct outputs (so the case proves something).
fn check(cases: Vec<Case>) {
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, b, row, _)| (b.clone(), vec![row.clone()]))
        .collect();
    for ((what, bytes, row, kernel), run) in cases.iter().zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(m.operator(0).unwrap().kernel(), *kernel, "{what}");
        let ours = micro_outputs(bytes, std::slice::from_ref(row)).unwrap();
        let differ: Vec<(f64, f64, f64)> = row
            .iter()
            .zip(ours[0].iter().zip(&run.outputs[0]))
            .filter(|(_, (a, b))| (**a as f32).to_bits() != (**b as f32).to_bits())
            .map(|(x, (a, b))| (*x, *a, *b))
            .collect();
        assert!(
            differ.is_empty(),
            "{what}: {} of {} inputs differ from LiteRT, first (x, ours, LiteRT): {:?}",
            differ.len(),
            row.len(),
            &differ[..differ.len().min(4)]
        );
        let distinct: std::collections::BTreeSet<u32> =
            ours[0].iter().map(|&v| (v as f32).to_bits()).collect();
        assert!(distinct.len() > 2, "{what}: {distinct:?} proves little");
    }
}

#[test]
fn int8_relu_family_matches_litert_at_every_input() {
    let mut rng = Rng::new(0x0e1f_0808);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for code in [RELU, RELU6, RELU_N1_TO_1] {
        for (k, (s_in, s_out)) in scale_pairs(&mut rng, 0.02).into_iter().enumerate() {
            let zp = |rng: &mut Rng| (rng.next_u64() % 256) as i64 - 128;
            let (zi, zo) = if k < 3 {
                (0, -128)
            } else {
                (zp(&mut rng), zp(&mut rng))
            };
            // LiteRT registers RELU_N1_TO_1 at version 1 only.
            let version = if code == RELU_N1_TO_1 { 1 } else { 2 };
            let bytes = op_model(
                code,
                version,
                None,
                vec![
                    spec(TensorType::Int8, 256, s_in, zi),
                    spec(TensorType::Int8, 256, s_out, zo),
                ],
                &[0],
                "tests/activations_litert.rs",
            );
            let what = format!("int8 {} {s_in:e} ({zi}) -> {s_out:e} ({zo})", name(code));
            cases.push((what, bytes, row.clone(), "ClampI8"));
        }
    }
    check(cases);
}

#[test]
fn int16_relu_and_relu6_match_litert_at_every_input() {
    let mut rng = Rng::new(0x0e1f_1616);
    let row: Vec<f64> = (i16::MIN..=i16::MAX).map(f64::from).collect();
    let mut cases = Vec::new();
    for code in [RELU, RELU6] {
        for (s_in, s_out) in scale_pairs(&mut rng, 2e-4) {
            let bytes = op_model(
                code,
                3,
                None,
                vec![
                    spec(TensorType::Int16, 65536, s_in, 0),
                    spec(TensorType::Int16, 65536, s_out, 0),
                ],
                &[0],
                "tests/activations_litert.rs",
            );
            let what = format!("int16 {} {s_in:e} -> {s_out:e}", name(code));
            cases.push((what, bytes, row.clone(), "ClampI16"));
        }
    }
    check(cases);
    let n1 = op_model(
        RELU_N1_TO_1,
        2,
        None,
        vec![
            spec(TensorType::Int16, 4, 1e-3, 0),
            spec(TensorType::Int16, 4, 1e-3, 0),
        ],
        &[0],
        "tests/activations_litert.rs",
    );
    let e = Model::from_bytes(&n1).map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("int16 RELU_N1_TO_1 is not a TFLite kernel"),
        "{e}"
    );
}

#[test]
fn int8_tanh_and_logistic_match_litert_at_every_input() {
    let mut rng = Rng::new(0x7a4b_0808);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for code in [TANH, LOGISTIC] {
        let (s_out, zp_out) = if code == TANH {
            (1.0 / 128.0, 0)
        } else {
            (1.0 / 256.0, -128)
        };
        for k in 0..24 {
            // Input ranges from ±0.1 to ±40 (a calibrated layer's), zero points anywhere.
            let s_in = 10f64.powf(rng.uniform(-3.1, -0.5)) as f32;
            let zp_in = if k < 4 {
                0
            } else {
                (rng.next_u64() % 256) as i64 - 128
            };
            let bytes = op_model(
                code,
                2,
                None,
                vec![
                    spec(TensorType::Int8, 256, s_in, zp_in),
                    spec(TensorType::Int8, 256, s_out, zp_out),
                ],
                &[0],
                "tests/activations_litert.rs",
            );
            let what = format!("int8 {} {s_in:e} ({zp_in})", name(code));
            cases.push((what, bytes, row.clone(), "LutI8 (256-entry table)"));
        }
    }
    check(cases);
}

/// Float LOGISTIC and TANH against LiteRT at 65,536 inputs each (a wide sweep, the points
/// around LOGISTIC's cutoffs at −9 and 16.619047, tiny and huge values): TFLite's reference
/// kernels call the C library's `expf`/`tanhf`, ours `micro::math`'s correctly rounded `exp`
/// and fdlibm-formula `tanh` (`tests/math.rs`). They agree bit for bit except where glibc's
/// `expf` is not correctly rounded (LOGISTIC: 20 of the 65,536, by one or two units in the last
/// place, each where `1 / (1 + expf(−x))` with glibc's `expf` gives LiteRT's value) or the
/// `expm1f` under our `tanh` differs from glibc's; the `libm` crate's functions, which the
/// interpreter used before, differ on thousands (LOGISTIC 2,208).
#[test]
fn float_logistic_and_tanh_match_litert() {
    let mut rng = Rng::new(0xf10a_7014);
    let mut row: Vec<f64> = vec![
        0.0, -0.0, 1e-30, -1e-30, 1e-8, -1e-8, 80.0, -80.0, 200.0, -200.0,
    ];
    for centre in [-9.0f32, 16.619_047, 22.0, -22.0, 1.0, -1.0] {
        let mut v = centre;
        for _ in 0..8 {
            v = v.next_down();
        }
        for _ in 0..16 {
            row.push(f64::from(v));
            v = v.next_up();
        }
    }
    while row.len() < 65_536 {
        let scale = [0.1, 1.0, 4.0, 20.0][row.len() % 4];
        row.push(rng.uniform(-scale, scale) as f32 as f64);
    }
    let float = |len| Spec {
        shape: vec![1, len],
        ty: TensorType::Float32,
        quant: None,
        data: None,
    };
    let n = row.len() as i32;
    let jobs: Vec<_> = [LOGISTIC, TANH]
        .iter()
        .map(|&code| {
            let bytes = op_model(code, 1, None, vec![float(n), float(n)], &[0], "t");
            (bytes, vec![row.clone()])
        })
        .collect();
    let old_logistic = |x: f32| -> f32 {
        if x > 16.619_047 {
            1.0
        } else if x < -9.0 {
            libm::expf(x)
        } else {
            1.0 / (1.0 + libm::expf(-x))
        }
    };
    for ((code, (bytes, _)), run) in [LOGISTIC, TANH].iter().zip(&jobs).zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap();
        assert_eq!(m.operator(0).unwrap().kernel(), "UnaryF32");
        let ours = micro_outputs(bytes, std::slice::from_ref(&row)).unwrap();
        let (mut differ, mut old_differ, mut worst) = (0usize, 0usize, 0u32);
        for ((&x, &a), &b) in row.iter().zip(&ours[0]).zip(&run.outputs[0]) {
            let (a, b) = ((a as f32).to_bits(), (b as f32).to_bits());
            if a != b {
                differ += 1;
                worst = worst.max(a.abs_diff(b));
            }
            let x = x as f32;
            let old = if *code == TANH {
                libm::tanhf(x)
            } else {
                old_logistic(x)
            };
            old_differ += usize::from(old.to_bits() != b);
        }
        eprintln!(
            "{}: {differ} of {} outputs differ from LiteRT (at most {worst} units), the libm \
             crate's functions {old_differ}",
            name(*code),
            row.len()
        );
        assert!(
            differ * 1_000 <= row.len() && worst <= 3,
            "{}: {differ}, {worst}",
            name(*code)
        );
        assert!(
            old_differ > 20 * differ.max(1),
            "{}: {old_differ}",
            name(*code)
        );
    }
}

const QUANTIZE: i32 = 114;

/// QUANTIZE between 8-bit types (TFLite's `Requantize`: what the official converter writes
/// for uint8 model inputs and outputs, and to align scales before a CONCATENATION), int8 and
/// uint8 either way, at every input value: the scale pairs of the clamp cases (ratios below,
/// at and above 1, exact thirds) with random zero points, plus the pure shift by 128 that
/// LiteRT takes a shortcut for; and int16 → int16 at every int16 input.
#[test]
fn requantize_matches_litert_at_every_input() {
    let mut rng = Rng::new(0x4e9a_0114);
    let mut cases = Vec::new();
    for (ty_in, ty_out, kernel) in [
        (TensorType::Int8, TensorType::Int8, "RequantizeI8ToI8"),
        (TensorType::Uint8, TensorType::Int8, "RequantizeU8ToI8"),
        (TensorType::Int8, TensorType::Uint8, "RequantizeI8ToU8"),
        (TensorType::Uint8, TensorType::Uint8, "RequantizeU8ToU8"),
    ] {
        let offset = |ty| if ty == TensorType::Uint8 { 128 } else { 0 };
        let zp = |rng: &mut Rng, ty| (rng.next_u64() % 256) as i64 - 128 + offset(ty);
        let row: Vec<f64> = (0..256)
            .map(|v| f64::from(v - 128 + offset(ty_in) as i32))
            .collect();
        let mut pairs = scale_pairs(&mut rng, 0.02);
        pairs.push((0.05, 0.05));
        for (k, (s_in, s_out)) in pairs.into_iter().enumerate() {
            let (zi, zo) = if k == 0 {
                // Same scale, zero points 128 apart where the types differ: a pure shift.
                (offset(ty_in) - 3, offset(ty_out) - 3)
            } else {
                (zp(&mut rng, ty_in), zp(&mut rng, ty_out))
            };
            let bytes = op_model(
                QUANTIZE,
                2,
                None,
                vec![spec(ty_in, 256, s_in, zi), spec(ty_out, 256, s_out, zo)],
                &[0],
                "t",
            );
            let what = format!("{ty_in:?} {s_in:e} ({zi}) -> {ty_out:?} {s_out:e} ({zo})");
            cases.push((what, bytes, row.clone(), kernel));
        }
    }
    // int16 → int16 (zero points 0), which the official 16x8 files put before a CONCATENATION.
    #[cfg(feature = "int16")]
    for (s_in, s_out) in scale_pairs(&mut rng, 1e-3) {
        let bytes = op_model(
            QUANTIZE,
            4,
            None,
            vec![
                spec(TensorType::Int16, 65536, s_in, 0),
                spec(TensorType::Int16, 65536, s_out, 0),
            ],
            &[0],
            "t",
        );
        let row: Vec<f64> = (i16::MIN..=i16::MAX).map(f64::from).collect();
        let what = format!("Int16 {s_in:e} -> Int16 {s_out:e}");
        cases.push((what, bytes, row, "RequantizeI16ToI16"));
    }
    check(cases);
}

const CONCATENATION: i32 = 2;

fn concat(axis: i32, activation: ActivationFunctionType) -> Option<BuiltinOptions> {
    Some(BuiltinOptions::ConcatenationOptions(Box::new(
        tflite_rs::schema::ConcatenationOptions {
            axis,
            fused_activation_function: activation,
        },
    )))
}

/// CONCATENATION against LiteRT: float32, int8 and int16, along the first, a middle and the
/// last axis (negative and positive), with constants and one tensor given twice, 1 to 4
/// inputs; and what TFLite's `Prepare` refuses is refused, naming the reason.
#[test]
fn concatenation_matches_litert() {
    let mut rng = Rng::new(0xc0ca_7002);
    let f = |shape: Vec<i32>| Spec {
        shape,
        ty: TensorType::Float32,
        quant: None,
        data: None,
    };
    let constant = |mut s: Spec, rng: &mut Rng| {
        let n: i32 = s.shape.iter().product();
        s.data = Some(match s.ty {
            TensorType::Float32 => (0..n)
                .flat_map(|_| (rng.uniform(-5.0, 5.0) as f32).to_le_bytes())
                .collect(),
            TensorType::Int16 => (0..n)
                .flat_map(|_| ((rng.next_u64() % 65536) as i64 - 32768).to_le_bytes()[..2].to_vec())
                .collect(),
            _ => (0..n).map(|_| rng.next_u64() as u8).collect(),
        });
        s
    };
    let q8 = |shape: Vec<i32>| Spec {
        shape,
        ty: TensorType::Int8,
        quant: Some((0.05, -3)),
        data: None,
    };
    let q16 = |shape: Vec<i32>| Spec {
        shape,
        ty: TensorType::Int16,
        quant: Some((1e-3, 0)),
        data: None,
    };
    let none = ActivationFunctionType::None;
    // (what, tensors (inputs…, output), operator inputs, axis)
    let shapes: Vec<(&str, Vec<Spec>, Vec<i32>, i32)> = vec![
        (
            "float, last axis, a constant",
            vec![
                f(vec![1, 2, 5]),
                constant(f(vec![1, 2, 3]), &mut rng),
                f(vec![1, 2, 8]),
            ],
            vec![0, 1],
            2,
        ),
        (
            "float, axis -1",
            vec![
                f(vec![1, 2, 5]),
                constant(f(vec![1, 2, 3]), &mut rng),
                f(vec![1, 2, 8]),
            ],
            vec![1, 0],
            -1,
        ),
        (
            "float, middle axis, the input twice",
            vec![
                f(vec![2, 3, 4]),
                constant(f(vec![2, 1, 4]), &mut rng),
                f(vec![2, 7, 4]),
            ],
            vec![0, 1, 0],
            1,
        ),
        (
            "float, axis 0",
            vec![
                f(vec![3, 4]),
                constant(f(vec![1, 4]), &mut rng),
                f(vec![4, 4]),
            ],
            vec![1, 0],
            0,
        ),
        (
            "float, one input",
            vec![f(vec![2, 6]), f(vec![2, 6])],
            vec![0],
            1,
        ),
        (
            "int8, four inputs",
            vec![
                q8(vec![1, 6]),
                constant(q8(vec![1, 4]), &mut rng),
                q8(vec![1, 22]),
            ],
            vec![0, 1, 0, 0],
            1,
        ),
        (
            "int8, axis 0",
            vec![
                q8(vec![2, 3]),
                constant(q8(vec![1, 3]), &mut rng),
                q8(vec![3, 3]),
            ],
            vec![0, 1],
            0,
        ),
    ];
    let mut cases = Vec::new();
    for (what, tensors, ins, axis) in shapes {
        let ty = tensors[0].ty;
        let graph_input = ins
            .iter()
            .find(|&&k| tensors[k as usize].data.is_none())
            .unwrap();
        let n: i32 = tensors[*graph_input as usize].shape.iter().product();
        let row: Vec<f64> = (0..n)
            .map(|_| match ty {
                TensorType::Float32 => rng.uniform(-9.0, 9.0) as f32 as f64,
                _ => ((rng.next_u64() % 256) as i64 - 128) as f64,
            })
            .collect();
        let bytes = op_model(CONCATENATION, 2, concat(axis, none), tensors, &ins, "t");
        cases.push((what.to_string(), bytes, row, "Concatenation"));
    }
    #[cfg(feature = "int16")]
    {
        let tensors = vec![
            q16(vec![2, 3]),
            constant(q16(vec![2, 1]), &mut rng),
            q16(vec![2, 4]),
        ];
        let bytes = op_model(CONCATENATION, 3, concat(-1, none), tensors, &[0, 1], "t");
        let row = (0..6).map(|k| f64::from(k * 9000 - 25000)).collect();
        cases.push(("int16, last axis".into(), bytes, row, "Concatenation"));
    }
    check(cases);

    let refused = |tensors: Vec<Spec>, ins: &[i32], opts, want: &str| {
        let bytes = op_model(CONCATENATION, 2, opts, tensors, ins, "t");
        let e = Model::from_bytes(&bytes)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{e}");
    };
    let relu = concat(1, ActivationFunctionType::Relu);
    refused(
        vec![f(vec![1, 2]), f(vec![1, 4])],
        &[0, 0],
        relu,
        "fused activation",
    );
    refused(
        vec![f(vec![1, 2]), f(vec![1, 4])],
        &[0, 0],
        concat(2, none),
        "axis is outside",
    );
    refused(
        vec![f(vec![1, 2]), f(vec![1, 5])],
        &[0, 0],
        concat(1, none),
        "do not add up",
    );
    refused(
        vec![f(vec![1, 2]), f(vec![2, 4])],
        &[0, 0],
        concat(1, none),
        "shape differs",
    );
    let mut other_scale = q8(vec![1, 4]);
    other_scale.quant = Some((0.1, -3));
    refused(
        vec![q8(vec![1, 2]), other_scale],
        &[0, 0],
        concat(1, none),
        "scale or zero point",
    );
}

const PRELU: i32 = 54;

/// PRELU (what the official converter writes for Keras `PReLU`) against LiteRT: float32 over a
/// sweep with ±0, subnormals and huge values, alpha per element, per row of a rank-2 input and
/// a single value; int8 at every input value for random scale triples and zero points, alpha
/// per element (256 random int8 values) or one value.
#[test]
fn prelu_matches_litert() {
    let mut rng = Rng::new(0x9e1a_0054);
    let mut cases = Vec::new();
    let float = |shape: Vec<i32>, data: Option<Vec<u8>>| Spec {
        shape,
        ty: TensorType::Float32,
        quant: None,
        data,
    };
    let mut float_row: Vec<f64> = vec![0.0, -0.0, 1e-40, -1e-40, 3e38, -3e38, 1.0, -1.0];
    while float_row.len() < 256 {
        float_row.push(rng.uniform(-40.0, 40.0) as f32 as f64);
    }
    let floats = |n: usize, rng: &mut Rng| -> Vec<u8> {
        (0..n)
            .flat_map(|_| (rng.uniform(-1.5, 1.5) as f32).to_le_bytes())
            .collect()
    };
    for (what, x_shape, alpha_shape) in [
        ("float, alpha per element", vec![1, 256], vec![256]),
        ("float, alpha per column of [4, 64]", vec![4, 64], vec![64]),
        ("float, one alpha", vec![1, 256], vec![1]),
    ] {
        let n = alpha_shape.iter().product::<i32>() as usize;
        let alpha = float(alpha_shape, Some(floats(n, &mut rng)));
        let tensors = vec![float(x_shape.clone(), None), alpha, float(x_shape, None)];
        let bytes = op_model(PRELU, 1, None, tensors, &[0, 1], "t");
        cases.push((what.to_string(), bytes, float_row.clone(), "PreluF32"));
    }
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    for k in 0..12 {
        let s_in = 10f64.powf(rng.uniform(-2.5, -0.5)) as f32;
        let s_alpha = 10f64.powf(rng.uniform(-3.0, -1.5)) as f32;
        let s_out = s_in * rng.uniform(0.3, 2.0) as f32;
        let zp = |rng: &mut Rng| (rng.next_u64() % 200) as i64 - 100;
        let (zi, za, zo) = (zp(&mut rng), zp(&mut rng), zp(&mut rng));
        let alpha_len = if k % 2 == 0 { 256 } else { 1 };
        let mut alpha = spec(TensorType::Int8, alpha_len, s_alpha, za);
        alpha.shape = vec![alpha_len];
        alpha.data = Some((0..alpha_len).map(|_| rng.next_u64() as u8).collect());
        let bytes = op_model(
            PRELU,
            1,
            None,
            vec![
                spec(TensorType::Int8, 256, s_in, zi),
                alpha,
                spec(TensorType::Int8, 256, s_out, zo),
            ],
            &[0, 1],
            "t",
        );
        let what = format!(
            "int8 {s_in:e} ({zi}), alpha {s_alpha:e} ({za}) x{alpha_len} -> {s_out:e} ({zo})"
        );
        cases.push((what, bytes, row.clone(), "PreluI8"));
    }
    check(cases);
}

const LEAKY_RELU: i32 = 98;

fn leaky(alpha: f32) -> Option<tflite_rs::schema::BuiltinOptions> {
    Some(tflite_rs::schema::BuiltinOptions::LeakyReluOptions(
        Box::new(tflite_rs::schema::LeakyReluOptions { alpha }),
    ))
}

/// LEAKY_RELU: float32 on a sweep of values (±0, subnormals, huge, the extremes), int8 at
/// every int8 input and int16 at every int16 input, for alphas from 0.01 to 0.9, above 1 and
/// negative, random scales and (int8) zero points; against LiteRT, bit for bit. A file without
/// options has alpha 0 (a RELU); a non-finite alpha is refused.
#[test]
fn leaky_relu_matches_litert_at_every_input() {
    let mut rng = Rng::new(0x1eac_0098);
    let alphas = [0.01f32, 0.2, 0.3, 0.9, 1.5, -0.25];
    let mut cases = Vec::new();
    let float_row: Vec<f64> = {
        let mut v = vec![0.0, -0.0, 1e-40, -1e-40, 3e38, -3e38, 1.0, -1.0, 0.5, -7.25];
        v.extend((0..246).map(|_| rng.uniform(-50.0, 50.0) as f32 as f64));
        v
    };
    for (k, &alpha) in alphas.iter().enumerate() {
        let f = |len| Spec {
            shape: vec![1, len],
            ty: TensorType::Float32,
            quant: None,
            data: None,
        };
        let bytes = op_model(LEAKY_RELU, 1, leaky(alpha), vec![f(256), f(256)], &[0], "t");
        cases.push((
            format!("float {alpha}"),
            bytes,
            float_row.clone(),
            "UnaryF32",
        ));
        let s_in = 10f64.powf(rng.uniform(-2.5, -1.0)) as f32;
        let s_out = s_in * rng.uniform(0.3, 2.0) as f32;
        let (zi, zo) = if k == 0 {
            (0, -128)
        } else {
            (
                (rng.next_u64() % 200) as i64 - 100,
                (rng.next_u64() % 200) as i64 - 100,
            )
        };
        let bytes = op_model(
            LEAKY_RELU,
            2,
            leaky(alpha),
            vec![
                spec(TensorType::Int8, 256, s_in, zi),
                spec(TensorType::Int8, 256, s_out, zo),
            ],
            &[0],
            "t",
        );
        let row: Vec<f64> = (-128..=127).map(f64::from).collect();
        let what = format!("int8 {alpha} {s_in:e} ({zi}) -> {s_out:e} ({zo})");
        cases.push((what, bytes, row, "LeakyReluI8"));
        let s_in = 10f64.powf(rng.uniform(-4.5, -3.0)) as f32;
        let s_out = s_in * rng.uniform(0.3, 2.0) as f32;
        let bytes = op_model(
            LEAKY_RELU,
            2,
            leaky(alpha),
            vec![
                spec(TensorType::Int16, 65536, s_in, 0),
                spec(TensorType::Int16, 65536, s_out, 0),
            ],
            &[0],
            "t",
        );
        let row: Vec<f64> = (i16::MIN..=i16::MAX).map(f64::from).collect();
        cases.push((
            format!("int16 {alpha} {s_in:e} -> {s_out:e}"),
            bytes,
            row,
            "LeakyReluI16",
        ));
    }
    // No options table: alpha 0 (LiteRT's zero-initialised parameters).
    let f = |len| Spec {
        shape: vec![1, len],
        ty: TensorType::Float32,
        quant: None,
        data: None,
    };
    let bytes = op_model(LEAKY_RELU, 1, None, vec![f(256), f(256)], &[0], "t");
    cases.push((
        "float, no options".into(),
        bytes,
        float_row.clone(),
        "UnaryF32",
    ));
    check(cases);
    let bad = op_model(
        LEAKY_RELU,
        2,
        leaky(f32::NAN),
        vec![
            spec(TensorType::Int8, 4, 0.1, 0),
            spec(TensorType::Int8, 4, 0.1, 0),
        ],
        &[0],
        "t",
    );
    let e = Model::from_bytes(&bad).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("alpha is not a finite number"), "{e}");
}

/// One-operator models of the operators this file and tests/elementwise.rs cover, kept as
/// cargo-fuzz seeds (`fuzz/seeds/model/op_*.tflite`) so the `model` target starts from files
/// that reach these kernels (the fixtures have no standalone LEAKY_RELU or RELU, and no
/// power-of-two int16 ADD). `TFLITE_RS_REGEN_FIXTURES=1` rewrites them; otherwise they must
/// be what these builders write, and each must load.
#[test]
fn fuzz_seeds_are_current() {
    let i16s = |len: i32, s: f32| spec(TensorType::Int16, len, s, 0);
    let mut constant = i16s(8, 1.0 / 8192.0);
    constant.data = Some(
        (0..8i16)
            .flat_map(|v| (v * 1000 - 3500).to_le_bytes())
            .collect(),
    );
    let pot_add =
        tflite_rs::schema::BuiltinOptions::AddOptions(Box::new(tflite_rs::schema::AddOptions {
            fused_activation_function: tflite_rs::schema::ActivationFunctionType::Relu,
            pot_scale_int16: true,
        }));
    let mut alpha = spec(TensorType::Int8, 8, 0.01, 5);
    alpha.shape = vec![8];
    alpha.data = Some((0..8u8).map(|v| v.wrapping_mul(37)).collect());
    // int8 DIV of the input by a constant with no value at its zero point.
    let mut divisor = spec(TensorType::Int8, 8, 0.02, -7);
    divisor.shape = vec![8];
    divisor.data = Some(
        (0..8u8)
            .map(|v| v.wrapping_mul(29).wrapping_add(3))
            .collect(),
    );
    let seeds: Vec<(&str, Vec<u8>)> = vec![
        (
            "op_div_int8",
            op_model(
                42,
                1,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    divisor,
                    spec(TensorType::Int8, 8, 0.3, -10),
                ],
                &[0, 1],
                "fuzz seed",
            ),
        ),
        (
            "op_elu_int8",
            op_model(
                ELU,
                1,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    spec(TensorType::Int8, 8, 0.03, -60),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_log_softmax_f32",
            op_model(
                LOG_SOFTMAX,
                1,
                None,
                vec![
                    Spec {
                        shape: vec![2, 4],
                        ty: TensorType::Float32,
                        quant: None,
                        data: None,
                    },
                    Spec {
                        shape: vec![2, 4],
                        ty: TensorType::Float32,
                        quant: None,
                        data: None,
                    },
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_abs_int8",
            op_model(
                ABS,
                2,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    spec(TensorType::Int8, 8, 0.03, -100),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_hard_swish_int8",
            op_model(
                HARD_SWISH,
                1,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    spec(TensorType::Int8, 8, 0.04, -100),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_log_int8",
            op_model(
                LOG,
                2,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, -20),
                    spec(TensorType::Int8, 8, 0.03, 40),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_gelu_int8",
            op_model(
                GELU,
                2,
                gelu_options(true),
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    spec(TensorType::Int8, 8, 0.04, -7),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_softmax_int8",
            op_model(
                SOFTMAX,
                2,
                softmax_options(1.0),
                vec![
                    spec(TensorType::Int8, 8, 0.1, 3),
                    spec(TensorType::Int8, 8, 1.0 / 256.0, -128),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_log_softmax_int8",
            op_model(
                LOG_SOFTMAX,
                2,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.1, 3),
                    spec(TensorType::Int8, 8, 16.0 / 256.0, 127),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_softmax_int16",
            op_model(
                SOFTMAX,
                3,
                softmax_options(1.0),
                vec![
                    spec(TensorType::Int16, 8, 1e-3, 0),
                    spec(TensorType::Int16, 8, 1.0 / 32768.0, 0),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_prelu_int8",
            op_model(
                PRELU,
                1,
                None,
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    alpha,
                    spec(TensorType::Int8, 8, 0.04, -7),
                ],
                &[0, 1],
                "fuzz seed",
            ),
        ),
        (
            "op_leaky_relu_int8",
            op_model(
                LEAKY_RELU,
                2,
                leaky(0.2),
                vec![
                    spec(TensorType::Int8, 8, 0.05, 3),
                    spec(TensorType::Int8, 8, 0.04, -7),
                ],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_leaky_relu_int16",
            op_model(
                LEAKY_RELU,
                2,
                leaky(0.1),
                vec![i16s(8, 1e-3), i16s(8, 8e-4)],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_relu6_int16",
            op_model(
                RELU6,
                3,
                None,
                vec![i16s(8, 1e-3), i16s(8, 3e-4)],
                &[0],
                "fuzz seed",
            ),
        ),
        (
            "op_add_int16_power_of_two",
            op_model(
                0,
                2,
                Some(pot_add),
                vec![i16s(8, 1.0 / 1024.0), constant, i16s(8, 1.0 / 1024.0)],
                &[0, 1],
                "fuzz seed",
            ),
        ),
    ];
    let dir = convert_support::root().join("fuzz/seeds/model");
    let regen = std::env::var_os("TFLITE_RS_REGEN_FIXTURES").is_some();
    for (name, bytes) in seeds {
        let m = Model::from_bytes(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(m.operator_count(), 1, "{name}");
        let path = dir.join(format!("{name}.tflite"));
        if regen {
            std::fs::write(&path, &bytes).unwrap();
        } else {
            let stored = std::fs::read(&path).unwrap_or_else(|e| {
                panic!(
                    "{}: {e} (TFLITE_RS_REGEN_FIXTURES=1 writes it)",
                    path.display()
                )
            });
            assert!(
                stored == bytes,
                "{} is stale (TFLITE_RS_REGEN_FIXTURES=1)",
                path.display()
            );
        }
    }
}

const SOFTMAX: i32 = 25;

fn softmax_options(beta: f32) -> Option<BuiltinOptions> {
    Some(BuiltinOptions::SoftmaxOptions(Box::new(
        tflite_rs::schema::SoftmaxOptions { beta },
    )))
}

/// SOFTMAX over the last dimension against LiteRT: float32 rows of 3 to 300 values (random,
/// tied, one far above the rest, tiny and large magnitudes) for several betas; int8 → int8
/// (TFLite's fixed point; output 1/256, −128) for random input scales and zero points, betas
/// from 0.3 to 2, rows of 2 to 511 values, and a beta · scale large enough that TFLite caps the
/// multiplier at 2^30 − 1. Bit for bit.
#[test]
fn softmax_matches_litert() {
    let mut rng = Rng::new(0x50f7_0025);
    let mut cases = Vec::new();
    for (k, (rows, depth, beta, spread)) in [
        (32, 10, 1.0f32, 3.0),
        (16, 4, 0.5, 20.0),
        (8, 100, 1.0, 1.0),
        (2, 300, 1.0, 10.0),
        (20, 7, 2.7, 1e-3),
        (10, 5, 1e-3, 1e4),
        (12, 3, 1.0, 60.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut row: Vec<f64> = (0..rows * depth)
            .map(|_| rng.uniform(-spread, spread) as f32 as f64)
            .collect();
        if depth > 1 {
            // A tied row and a row with one value far above the rest.
            for v in &mut row[..depth] {
                *v = 0.25;
            }
            row[depth] = 1e30;
        }
        let shape = [rows as i32, depth as i32];
        let bytes = op_model(
            SOFTMAX,
            1,
            softmax_options(beta),
            vec![f32_spec(&shape), f32_spec(&shape)],
            &[0],
            "t",
        );
        let what = format!("float {rows}x{depth} beta {beta} ({k})");
        cases.push((what, bytes, row, "SoftmaxF32"));
    }
    for (k, (rows, depth, beta)) in [
        (32, 10, 1.0f32),
        (16, 2, 1.0),
        (8, 64, 0.3),
        (4, 100, 2.0),
        (1, 511, 1.0),
        (24, 5, 0.7),
        (16, 10, 1.0),
        (16, 10, 1.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut s_in = 10f64.powf(rng.uniform(-2.5, -0.3)) as f32;
        let mut beta = beta;
        if k == 6 {
            // β · s_in · 2^26 above 2^30 − 1: the multiplier is capped.
            (s_in, beta) = (0.5, 100.0);
        }
        if k == 4 {
            s_in = 0.1;
        }
        if k == 7 {
            s_in = 1.0 / 16.0;
        }
        let zp = (rng.next_u64() % 256) as i64 - 128;
        let row: Vec<f64> = (0..rows * depth)
            .map(|_| ((rng.next_u64() % 256) as i64 - 128) as f64)
            .collect();
        let shape = vec![rows, depth];
        let tensors = vec![
            Spec {
                shape: shape.clone(),
                ..spec(TensorType::Int8, 0, s_in, zp)
            },
            Spec {
                shape,
                ..spec(TensorType::Int8, 0, 1.0 / 256.0, -128)
            },
        ];
        let bytes = op_model(SOFTMAX, 2, softmax_options(beta), tensors, &[0], "t");
        let what = format!("int8 {rows}x{depth} s_in {s_in:e} ({zp}) beta {beta}");
        cases.push((what, bytes, row, "SoftmaxI8 (fixed point)"));
    }
    check(cases);
}

/// int16 SOFTMAX (16x8 files) against LiteRT: TFLite's `SoftmaxInt16` with its two 513-entry
/// tables, for input scales from 10^-4.5 to 10^-0.5, betas 0.3 to 2.7, rows of 2 to 1,000
/// values (random over the whole int16 range, or within a few units of each other, tied, and
/// with one far above the rest), and rows (x, 0) for every even x. Bit for bit. What `Prepare` needs of the output (1/32768, 0)
/// is refused otherwise, by name.
#[test]
fn int16_softmax_matches_litert() {
    let mut rng = Rng::new(0x50f7_1616);
    let int16 = |shape: &[i32], scale: f32| Spec {
        shape: shape.to_vec(),
        ..spec(TensorType::Int16, 0, scale, 0)
    };
    let mut cases = Vec::new();
    for (k, (rows, depth, beta, spread)) in [
        (32, 10, 1.0f32, 32767.0),
        (16, 4, 0.5, 300.0),
        (8, 100, 1.0, 5000.0),
        (2, 1000, 1.0, 32767.0),
        (24, 5, 2.7, 20.0),
        (12, 3, 0.3, 32767.0),
        (20, 2, 1.0, 32767.0),
        (16, 10, 1.0, 2000.0),
    ]
    .into_iter()
    .enumerate()
    {
        let s_in = 10f64.powf(rng.uniform(-4.5, -0.5)) as f32;
        let mut row: Vec<f64> = (0..rows * depth)
            .map(|_| {
                rng.uniform(-spread, spread)
                    .round()
                    .clamp(-32768.0, 32767.0)
            })
            .collect();
        if depth > 1 {
            for v in &mut row[..depth] {
                *v = 123.0;
            }
            row[depth] = 32767.0;
            row[depth + 1] = -32768.0;
        }
        let shape = [rows as i32, depth as i32];
        let tensors = vec![int16(&shape, s_in), int16(&shape, 1.0 / 32768.0)];
        let bytes = op_model(SOFTMAX, 3, softmax_options(beta), tensors, &[0], "t");
        let what = format!("int16 {rows}x{depth} s_in {s_in:e} beta {beta} ({k})");
        cases.push((what, bytes, row, "SoftmaxI16 (tables)"));
    }
    // Every difference from the maximum the tables see: rows (x, 0) for every even x, at a
    // scale where −32768..0 spans the exp table's −10..0, one where it passes it, and two
    // whose multiplier shifts right (where the double rounding of LiteRT's rescaling shows:
    // the first is the official mlp_e_int16x8 file's, which a single rounding got wrong).
    for s_in in [10.0f32 / 32768.0, 1.3e-3, f32::from_bits(0x380e_61b4), 1e-4] {
        let row: Vec<f64> = (-16384..16384)
            .flat_map(|k| [f64::from(2 * k), 0.0])
            .collect();
        let shape = [32768, 2];
        let tensors = vec![int16(&shape, s_in), int16(&shape, 1.0 / 32768.0)];
        let bytes = op_model(SOFTMAX, 3, softmax_options(1.0), tensors, &[0], "t");
        let what = format!("int16 sweep of (x, 0), s_in {s_in:e}");
        cases.push((what, bytes, row, "SoftmaxI16 (tables)"));
    }
    check(cases);
    for (what, tensors, beta, reason) in [
        (
            "output scale",
            vec![int16(&[1, 10], 1e-3), int16(&[1, 10], 1.0 / 16384.0)],
            1.0,
            "scale 1/32768 and zero point 0",
        ),
        (
            "beta 0",
            vec![int16(&[1, 10], 1e-3), int16(&[1, 10], 1.0 / 32768.0)],
            0.0,
            "positive, finite beta",
        ),
    ] {
        let bytes = op_model(SOFTMAX, 3, softmax_options(beta), tensors, &[0], "t");
        let err = Model::from_bytes(&bytes).err().map(|e| e.to_string());
        assert!(
            err.as_deref()
                .is_some_and(|e| e.contains(reason) && e.contains("SOFTMAX")),
            "{what}: {err:?}"
        );
    }
}

const LOG_SOFTMAX: i32 = 50;

/// float32 LOG_SOFTMAX (Keras `log_softmax`) over the last dimension against LiteRT, on rows
/// of 2 to 300 values (random, tied, one far above the rest, tiny and large spreads): TFLite's
/// reference `(x − max) − log(Σ exp(x − max))`, bit for bit (int8 below).
#[test]
fn log_softmax_matches_litert() {
    let mut rng = Rng::new(0x106f_0050);
    let mut cases = Vec::new();
    for (k, (rows, depth, spread)) in [
        (32, 10, 3.0),
        (16, 4, 20.0),
        (8, 100, 1.0),
        (2, 300, 10.0),
        (20, 7, 1e-3),
        (10, 5, 1e4),
        (12, 2, 60.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut row: Vec<f64> = (0..rows * depth)
            .map(|_| rng.uniform(-spread, spread) as f32 as f64)
            .collect();
        for v in &mut row[..depth] {
            *v = 0.25;
        }
        row[depth] = 1e30;
        let shape = [rows as i32, depth as i32];
        let bytes = op_model(
            LOG_SOFTMAX,
            1,
            None,
            vec![f32_spec(&shape), f32_spec(&shape)],
            &[0],
            "t",
        );
        cases.push((
            format!("float {rows}x{depth} ({k})"),
            bytes,
            row,
            "LogSoftmaxF32",
        ));
    }
    // LiteRT's `exp` and `log` are glibc's; ours are our correctly rounded `exp_f32` and the
    // double `log` rounded to float, which agree with glibc on all but a few values: so each
    // output is held to one float rounding of the row's log-sum (2 ulp of the larger of the
    // output and it) and 97 % of the outputs to identical bits.
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, b, row, _)| (b.clone(), vec![row.clone()]))
        .collect();
    let (mut identical, mut total) = (0, 0);
    for ((what, bytes, row, kernel), run) in cases.iter().zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap();
        assert_eq!(m.operator(0).unwrap().kernel(), *kernel, "{what}");
        let ours = micro_outputs(bytes, std::slice::from_ref(row)).unwrap();
        for (a, b) in ours[0].iter().zip(&run.outputs[0]) {
            let (a, b) = (*a as f32, *b as f32);
            let scale = a.abs().max(b.abs()).max(f32::MIN_POSITIVE);
            assert!(
                (a - b).abs() <= 2.0 * f32::EPSILON * scale.max(1.0),
                "{what}: ours {a:e}, LiteRT {b:e}"
            );
            identical += usize::from(a.to_bits() == b.to_bits());
            total += 1;
        }
    }
    assert!(
        identical * 100 >= total * 97,
        "{identical} of {total} identical"
    );
    eprintln!("float LOG_SOFTMAX: {identical} of {total} identical");
}

/// int8 LOG_SOFTMAX against LiteRT: TFLite's reference fixed point (Q5.26 differences,
/// gemmlowp's exponential summed in Q12.19, its logarithm, the output at 16/256 and 127) for
/// random input scales (10^-2.5 to 10^-0.3, and 0.1, 1/16, 0.5 where the multiplier caps) and
/// zero points, rows of 2 to 511 values, and rows (x, zp) for every int8 x at three scales.
/// Bit for bit. An output quantized otherwise is refused, naming what `Prepare` needs.
#[test]
fn int8_log_softmax_matches_litert() {
    let mut rng = Rng::new(0x106f_0008);
    let int8 = |shape: &[i32], scale: f32, zp: i64| Spec {
        shape: shape.to_vec(),
        ..spec(TensorType::Int8, 0, scale, zp)
    };
    let mut cases = Vec::new();
    for (k, (rows, depth)) in [
        (32, 10),
        (16, 2),
        (8, 64),
        (4, 100),
        (1, 511),
        (24, 5),
        (16, 10),
        (16, 10),
        (16, 3),
    ]
    .into_iter()
    .enumerate()
    {
        let s_in = match k {
            4 => 0.1,
            6 => 1.0 / 16.0,
            7 => 0.5,
            _ => 10f64.powf(rng.uniform(-2.5, -0.3)) as f32,
        };
        let zp = (rng.next_u64() % 256) as i64 - 128;
        let row: Vec<f64> = (0..rows * depth)
            .map(|_| ((rng.next_u64() % 256) as i64 - 128) as f64)
            .collect();
        let shape = [rows, depth];
        let tensors = vec![int8(&shape, s_in, zp), int8(&shape, 16.0 / 256.0, 127)];
        let bytes = op_model(LOG_SOFTMAX, 2, None, tensors, &[0], "t");
        let what = format!("int8 {rows}x{depth} s_in {s_in:e} ({zp}) ({k})");
        cases.push((what, bytes, row, "LogSoftmaxI8 (fixed point)"));
    }
    for (s_in, zp) in [(0.05f32, 0i64), (0.0123, -7), (0.3, 100)] {
        let row: Vec<f64> = (-128..128)
            .flat_map(|x| [f64::from(x), zp as f64])
            .collect();
        let shape = [256, 2];
        let tensors = vec![int8(&shape, s_in, zp), int8(&shape, 16.0 / 256.0, 127)];
        let bytes = op_model(LOG_SOFTMAX, 2, None, tensors, &[0], "t");
        let what = format!("int8 sweep of (x, zp), s_in {s_in:e} ({zp})");
        cases.push((what, bytes, row, "LogSoftmaxI8 (fixed point)"));
    }
    check(cases);
    for (output, zp) in [(1.0f32 / 256.0, -128i64), (16.0 / 256.0, 0)] {
        let tensors = vec![int8(&[1, 8], 0.1, 3), int8(&[1, 8], output, zp)];
        let bytes = op_model(LOG_SOFTMAX, 2, None, tensors, &[0], "t");
        assert_eq!(
            Model::from_bytes(&bytes).unwrap_err().to_string(),
            "op 0 (LOG_SOFTMAX = 50): an int8 LOG_SOFTMAX output must be quantized with scale \
             16/256 and zero point 127"
        );
    }
}

/// What TFLite's `Prepare` refuses of an int8 SOFTMAX, we refuse at load, saying why.
#[test]
fn softmax_refusals_name_the_reason() {
    let int8 = |shape: &[i32], scale: f32, zp: i64| Spec {
        shape: shape.to_vec(),
        ..spec(TensorType::Int8, 0, scale, zp)
    };
    for (what, tensors, beta, reason) in [
        (
            "output scale",
            vec![int8(&[1, 10], 0.1, 0), int8(&[1, 10], 1.0 / 128.0, -128)],
            1.0,
            "scale 1/256 and zero point -128",
        ),
        (
            "output zero point",
            vec![int8(&[1, 10], 0.1, 0), int8(&[1, 10], 1.0 / 256.0, 0)],
            1.0,
            "scale 1/256 and zero point -128",
        ),
        (
            "beta 0",
            vec![int8(&[1, 10], 0.1, 0), int8(&[1, 10], 1.0 / 256.0, -128)],
            0.0,
            "is not above 1",
        ),
        (
            "row of 512",
            vec![int8(&[1, 512], 0.1, 0), int8(&[1, 512], 1.0 / 256.0, -128)],
            1.0,
            "longer than 511",
        ),
        (
            "shape",
            vec![int8(&[1, 10], 0.1, 0), int8(&[2, 5], 1.0 / 256.0, -128)],
            1.0,
            "shape is not the input's",
        ),
    ] {
        let bytes = op_model(SOFTMAX, 2, softmax_options(beta), tensors, &[0], "t");
        let err = Model::from_bytes(&bytes).err().map(|e| e.to_string());
        assert!(
            err.as_deref()
                .is_some_and(|e| e.contains(reason) && e.contains("SOFTMAX")),
            "{what}: {err:?}"
        );
    }
}

const GELU: i32 = 150;

fn gelu_options(approximate: bool) -> Option<BuiltinOptions> {
    Some(BuiltinOptions::GeluOptions(Box::new(
        tflite_rs::schema::GeluOptions { approximate },
    )))
}

/// int8 GELU (both forms, and a file without options: the exact form) against LiteRT at every
/// input for random scales and zero points: TFLite's 256-entry table of its float
/// `GeluTransform`, bit for bit.
#[test]
fn int8_gelu_matches_litert_at_every_input() {
    let mut rng = Rng::new(0x6e10_0150);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for k in 0..12 {
        let approximate = k % 3 == 1;
        let options = if k % 3 == 2 {
            None
        } else {
            gelu_options(approximate)
        };
        let s_in = 10f64.powf(rng.uniform(-2.0, -0.7)) as f32;
        let s_out = s_in * rng.uniform(0.4, 1.5) as f32;
        let zp_in = (rng.next_u64() % 200) as i64 - 100;
        let zp_out = (rng.next_u64() % 100) as i64 - 120;
        let bytes = op_model(
            GELU,
            2,
            options,
            vec![
                spec(TensorType::Int8, 256, s_in, zp_in),
                spec(TensorType::Int8, 256, s_out, zp_out),
            ],
            &[0],
            "t",
        );
        let what = format!(
            "int8 gelu {k} approximate {approximate}: {s_in:e} ({zp_in}) -> {s_out:e} ({zp_out})"
        );
        cases.push((what, bytes, row.clone(), "LutI8 (256-entry table)"));
    }
    check(cases);
}

/// float32 GELU against LiteRT on a sweep: TFLite's reference formulas in float (the libm
/// crate's `erfcf`; TANH's `tanh_f32`) against LiteRT's kernel, which evaluates them with
/// Eigen's vectorised `erfc`/`tanh`, so not bit for bit (on the official converter's GELU
/// file 71 % of LiteRT's outputs equal the formula with glibc's `erfcf`). The exact form
/// (erfc) has no cancellation: every output within 8 units in the last place. The tanh form
/// computes `1 + tanh(z)` where `tanh(z)` nears −1, which magnifies any unit of `tanh` (ours
/// or Eigen's): there every output within `|x| · 2^-21` (4 units of the sum, times `x/2`).
/// Most outputs of both are identical.
#[test]
fn float_gelu_is_close_to_litert() {
    let mut rng = Rng::new(0x6e1f_0150);
    let mut row: Vec<f64> = vec![0.0, -0.0, 1.0, -1.0, 3.0, -3.0, 10.0, -10.0, 1e-20, -1e-20];
    while row.len() < 2000 {
        row.push(rng.uniform(-8.0, 8.0) as f32 as f64);
    }
    let n = row.len() as i32;
    let f = || f32_spec(&[1, n]);
    let forms = [false, true];
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = forms
        .iter()
        .map(|&a| {
            let bytes = op_model(GELU, 1, gelu_options(a), vec![f(), f()], &[0], "t");
            (bytes, vec![row.clone()])
        })
        .collect();
    for ((approximate, (bytes, rows)), run) in forms.iter().zip(&jobs).zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap();
        assert_eq!(m.operator(0).unwrap().kernel(), "UnaryF32");
        let ours = micro_outputs(bytes, rows).unwrap();
        let mut exact = 0;
        for ((x, a), b) in row.iter().zip(&ours[0]).zip(&run.outputs[0]) {
            let (a, b) = (*a as f32, *b as f32);
            if a.to_bits() == b.to_bits() {
                exact += 1;
                continue;
            }
            let ulps = (i64::from(a.to_bits()) - i64::from(b.to_bits())).abs();
            let close = if *approximate {
                f64::from((a - b).abs()) <= x.abs() * 2f64.powi(-21)
            } else {
                ulps <= 8
            };
            assert!(
                close,
                "gelu({x}, approximate {approximate}): ours {a:e}, LiteRT {b:e} ({ulps} ulps)"
            );
        }
        assert!(
            exact * 2 > row.len(),
            "approximate {approximate}: only {exact} of {} identical",
            row.len()
        );
        eprintln!(
            "GELU approximate {approximate}: {exact} of {} identical",
            row.len()
        );
    }
}

const EXP: i32 = 47;
const LOG: i32 = 73;

/// int8 EXP and LOG (what the official converter writes for `softplus`: EXP, ADD 1, LOG)
/// against LiteRT at every input for random scales and zero points: TFLite's 256-entry table of
/// `exp`/`log` in float, bit for bit, LOG's inputs at and below zero included (−∞ and NaN
/// saturate to −128).
#[test]
fn int8_exp_and_log_match_litert_at_every_input() {
    let mut rng = Rng::new(0x0e10_0047);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for k in 0..16 {
        let code = if k % 2 == 0 { EXP } else { LOG };
        let s_in = 10f64.powf(rng.uniform(-2.3, -1.2)) as f32;
        let zp_in = (rng.next_u64() % 256) as i64 - 128;
        // An output range that holds most of the function's values on the input's range.
        let (lo, hi) = (
            f64::from(s_in) * (-128 - zp_in) as f64,
            f64::from(s_in) * (127 - zp_in) as f64,
        );
        let (out_lo, out_hi) = if code == EXP {
            (0.0, hi.exp().min(60.0))
        } else {
            (
                (hi.abs() * 1e-3).max(1e-3).ln().min(-0.5),
                hi.max(lo.abs()).max(1.0).ln() + 0.5,
            )
        };
        let s_out = ((out_hi - out_lo) / 255.0) as f32;
        let zp_out = (-128.0 - out_lo / f64::from(s_out))
            .round()
            .clamp(-128.0, 127.0) as i64;
        let bytes = op_model(
            code,
            2,
            None,
            vec![
                spec(TensorType::Int8, 256, s_in, zp_in),
                spec(TensorType::Int8, 256, s_out, zp_out),
            ],
            &[0],
            "t",
        );
        let name = if code == EXP { "EXP" } else { "LOG" };
        let what = format!("int8 {name} {s_in:e} ({zp_in}) -> {s_out:e} ({zp_out})");
        cases.push((what, bytes, row.clone(), "LutI8 (256-entry table)"));
    }
    check(cases);
}

/// Float outputs of `name` on `row`: ours within one unit in the last place of LiteRT's and at
/// least 99 % of them identical (float functions whose LiteRT versions are the C library's or
/// vectorised loops, not correctly rounded).
fn within_one_ulp(name: &str, row: &[f64], ours: &[f64], litert: &[f64]) {
    let mut identical = 0;
    for ((x, a), b) in row.iter().zip(ours).zip(litert) {
        let (a, b) = (*a as f32, *b as f32);
        let ulps = (i64::from(a.to_bits()) - i64::from(b.to_bits())).abs();
        identical += usize::from(ulps == 0);
        assert!(ulps <= 1, "{name}({x}): ours {a:e}, LiteRT {b:e}");
    }
    assert!(
        identical * 100 >= row.len() * 99,
        "{name}: {identical} identical"
    );
    eprintln!("float {name}: {identical} of {} identical", row.len());
}

/// float32 EXP and LOG against LiteRT on a sweep (EXP from −103 to 88.7 with ±0 and
/// subnormals, into its subnormal results; LOG from the smallest subnormal to the largest
/// float): our correctly rounded `exp_f32` and `log_f32`. LiteRT calls glibc's `expf` and
/// `logf` (the versions C code links; on this machine's FMA-capable CPU not always the values
/// Rust's `f32::exp` gets from the same glibc: −0.15578878 gives 0x3f5b11c6 from C, 0x3f5b11c5,
/// the correctly rounded value, from Rust), both within about half a unit but not correctly
/// rounded, so both are held to one unit in the last place and 99 % identical (measured: EXP
/// 1,998 of 2,000; LOG 2,000, where the libm crate's `logf`, which we used before, gave 1,989),
/// and LOG to 1,999 identical.
#[test]
fn float_exp_and_log_match_litert() {
    let mut rng = Rng::new(0x0e1f_0047);
    let mut jobs = Vec::new();
    for code in [EXP, LOG] {
        // Finite outputs only (the LiteRT runner's JSON has no infinities or NaN).
        let mut row: Vec<f64> = if code == EXP {
            vec![0.0, -0.0, 1.0, -1.0, 1e-40, -1e-40, 88.7, -88.0, -103.0]
        } else {
            vec![1.0, 1e-40, 1.4e-45, 3e38, 3.4028235e38, 0.5, 2.0, 1.0000001]
        };
        while row.len() < 2000 {
            let v = if code == EXP {
                rng.uniform(-90.0, 90.0)
            } else {
                10f64.powf(rng.uniform(-40.0, 38.0))
            };
            row.push(v as f32 as f64);
        }
        let n = row.len() as i32;
        let f = || f32_spec(&[1, n]);
        let bytes = op_model(code, 1, None, vec![f(), f()], &[0], "t");
        jobs.push((code, bytes, row));
    }
    let batch: Vec<_> = jobs
        .iter()
        .map(|(_, b, r)| (b.clone(), vec![r.clone()]))
        .collect();
    for ((code, bytes, row), run) in jobs.iter().zip(litert_batch(&batch)) {
        let name = if *code == EXP { "EXP" } else { "LOG" };
        assert_eq!(
            Model::from_bytes(bytes)
                .unwrap()
                .operator(0)
                .unwrap()
                .kernel(),
            "UnaryF32"
        );
        let ours = micro_outputs(bytes, std::slice::from_ref(row)).unwrap();
        within_one_ulp(name, row, &ours[0], &run.outputs[0]);
        if *code == LOG {
            let identical = ours[0]
                .iter()
                .zip(&run.outputs[0])
                .filter(|(a, b)| (**a as f32).to_bits() == (**b as f32).to_bits())
                .count();
            assert!(identical + 1 >= row.len(), "LOG: {identical} identical");
        }
    }
}

const ELU: i32 = 111;

/// ELU (Keras `elu`; TFLite's has no alpha): int8 at every input for random scale and
/// zero-point pairs (TFLite's 256-entry table of `exp(x) − 1` in float), bit for bit; float32
/// on a sweep from −104 (past `expm1`'s −1) across 0 to large positives, within one unit in the
/// last place of LiteRT's `expm1f` and 99 % identical.
#[test]
fn elu_matches_litert() {
    let mut rng = Rng::new(0x0e1a_0111);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for _ in 0..12 {
        let s_in = 10f64.powf(rng.uniform(-2.3, -0.7)) as f32;
        let zp_in = (rng.next_u64() % 256) as i64 - 128;
        let hi = f64::from(s_in) * (127 - zp_in) as f64;
        // Outputs from −1 (the minimum) to the input's maximum, narrower or wider.
        let out_hi = hi.max(0.1) * rng.uniform(0.5, 1.5);
        let out_lo = -rng.uniform(0.6, 1.3);
        let s_out = ((out_hi - out_lo) / 255.0) as f32;
        let zp_out = (-128.0 - out_lo / f64::from(s_out))
            .round()
            .clamp(-128.0, 127.0) as i64;
        // LiteRT registers ELU at version 1 only, int8 included.
        let bytes = op_model(
            ELU,
            1,
            None,
            vec![
                spec(TensorType::Int8, 256, s_in, zp_in),
                spec(TensorType::Int8, 256, s_out, zp_out),
            ],
            &[0],
            "t",
        );
        let what = format!("int8 ELU {s_in:e} ({zp_in}) -> {s_out:e} ({zp_out})");
        cases.push((what, bytes, row.clone(), "LutI8 (256-entry table)"));
    }
    check(cases);

    let mut row: Vec<f64> = vec![0.0, -0.0, 1e-40, -1e-40, -1e-8, -104.0, -17.0, 3e38, -3e38];
    while row.len() < 2000 {
        row.push(rng.uniform(-20.0, 20.0) as f32 as f64);
    }
    let n = row.len() as i32;
    let f = || f32_spec(&[1, n]);
    let bytes = op_model(ELU, 1, None, vec![f(), f()], &[0], "t");
    let run = litert(&bytes, std::slice::from_ref(&row));
    // LiteRT's reference op set has no ELU; its builtin kernel is a scalar loop of `expm1f`.
    assert_eq!(run.resolver, "BUILTIN_WITHOUT_DEFAULT_DELEGATES");
    let ours = micro_outputs(&bytes, std::slice::from_ref(&row)).unwrap();
    within_one_ulp("ELU", &row, &ours[0], &run.outputs[0]);
}

const HARD_SWISH: i32 = 117;

/// HARD_SWISH (Keras `hard_silu`): int8 at every input for random scale and zero-point pairs
/// (TFLite's 16-bit fixed point), float32 on a sweep across the kinks at ±3; against LiteRT, bit
/// for bit.
#[test]
fn hard_swish_matches_litert() {
    let mut rng = Rng::new(0x4a2d_0117);
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    let mut cases = Vec::new();
    for k in 0..16 {
        let s_in = 10f64.powf(rng.uniform(-2.5, -0.5)) as f32;
        // Outputs from −0.375 (the minimum) to the input's maximum, and wider or narrower.
        let s_out = s_in * rng.uniform(0.3, 2.5) as f32;
        let zp_in = (rng.next_u64() % 256) as i64 - 128;
        let zp_out = (rng.next_u64() % 60) as i64 - 128;
        let bytes = op_model(
            HARD_SWISH,
            1,
            None,
            vec![
                spec(TensorType::Int8, 256, s_in, zp_in),
                spec(TensorType::Int8, 256, s_out, zp_out),
            ],
            &[0],
            "t",
        );
        let what = format!("int8 hard_swish {k}: {s_in:e} ({zp_in}) -> {s_out:e} ({zp_out})");
        cases.push((what, bytes, row.clone(), "HardSwishI8 (fixed point)"));
    }
    let mut float_row: Vec<f64> = vec![0.0, -0.0, 3.0, -3.0, 2.9999998, -2.9999998, 1e-40, 3e38];
    while float_row.len() < 1000 {
        float_row.push(rng.uniform(-6.0, 6.0) as f32 as f64);
    }
    let n = float_row.len() as i32;
    let f = || f32_spec(&[1, n]);
    let bytes = op_model(HARD_SWISH, 1, None, vec![f(), f()], &[0], "t");
    cases.push(("float hard_swish".into(), bytes, float_row, "UnaryF32"));
    check(cases);
}

const MAXIMUM: i32 = 55;
const MINIMUM: i32 = 57;
const NEG: i32 = 59;
const SQRT: i32 = 75;
const SQUARE: i32 = 92;
const ABS: i32 = 101;

/// NEG, ABS, SQUARE and SQRT: float32 on sweeps (SQRT on non-negative values: the runner's JSON
/// has no NaN), int8 ABS at every input for equal and differing scales (TFLite's
/// `AbsEvalQuantized`: a multiplier only where the scales differ, rounded twice); against
/// LiteRT, bit for bit.
/// (int8 SQRT, and RSQRT, are held to LiteRT in `tests/layer_norm.rs`.)
#[test]
fn neg_abs_square_sqrt_match_litert() {
    let mut rng = Rng::new(0x0ab5_0101);
    let mut cases = Vec::new();
    let f = |n: usize| Spec {
        shape: vec![1, n as i32],
        ty: TensorType::Float32,
        quant: None,
        data: None,
    };
    for code in [NEG, ABS, SQUARE, SQRT] {
        let mut row: Vec<f64> = vec![0.0, 1.0, 2.0, 1e-40, 1e-20, 3e18, 0.5];
        if code != SQRT {
            row.extend([-0.0, -1.0, -2.5, -1e-40, -3e18]);
        }
        while row.len() < 500 {
            let v = rng.uniform(0.0, 30.0);
            row.push(if code != SQRT && rng.next_u64().is_multiple_of(2) {
                -v
            } else {
                v
            } as f32 as f64);
        }
        let bytes = op_model(code, 1, None, vec![f(row.len()), f(row.len())], &[0], "t");
        cases.push((format!("float {code}"), bytes, row, "UnaryF32"));
    }
    let row: Vec<f64> = (-128..=127).map(f64::from).collect();
    for k in 0..12 {
        let (code, kernel) = (ABS, "AbsI8");
        let s_in = 10f64.powf(rng.uniform(-2.0, -0.5)) as f32;
        // Equal scales; s_in / s_out above 1/2 (a left shift or none); below 1/2 (a right
        // shift, where LiteRT's double rounding differs from a single one near halves).
        let s_out = match k % 4 {
            0 => s_in,
            1 => s_in * rng.uniform(0.2, 2.0) as f32,
            _ => s_in * rng.uniform(2.5, 40.0) as f32,
        };
        let zp_in = (rng.next_u64() % 256) as i64 - 128;
        let zp_out = (rng.next_u64() % 100) as i64 - 128;
        let bytes = op_model(
            code,
            2,
            None,
            vec![
                spec(TensorType::Int8, 256, s_in, zp_in),
                spec(TensorType::Int8, 256, s_out, zp_out),
            ],
            &[0],
            "t",
        );
        let what = format!("int8 {code} {k}: {s_in:e} ({zp_in}) -> {s_out:e} ({zp_out})");
        cases.push((what, bytes, row.clone(), kernel));
    }
    check(cases);
}

/// MAXIMUM and MINIMUM: float32, int8 and int16 (raw values, one quantization), against a
/// second input, a broadcast row and a constant scalar (what Keras' celu becomes: MINIMUM(x,
/// 0), and a capped ReLU in a 16x8 file: MINIMUM(x, cap)); against LiteRT, bit for bit.
#[test]
fn maximum_minimum_match_litert() {
    let mut rng = Rng::new(0x03a3_0055);
    let mut cases = Vec::new();
    for code in [MAXIMUM, MINIMUM] {
        for width in [4usize, 1, 2] {
            let (ty, quant) = match width {
                1 => (TensorType::Int8, Some((0.05f32, 3i64))),
                2 => (TensorType::Int16, Some((0.001f32, 0i64))),
                _ => (TensorType::Float32, None),
            };
            let t = |shape: Vec<i32>, data: Option<Vec<u8>>| Spec {
                shape,
                ty,
                quant,
                data,
            };
            let constant: Vec<u8> = match width {
                1 => vec![7],
                2 => 1234i16.to_le_bytes().to_vec(),
                _ => 0.25f32.to_le_bytes().to_vec(),
            };
            let row: Vec<f64> = (0..64)
                .map(|_| match width {
                    1 => ((rng.next_u64() % 256) as i64 - 128) as f64,
                    2 => ((rng.next_u64() % 65536) as i64 - 32768) as f64,
                    _ => rng.uniform(-3.0, 3.0) as f32 as f64,
                })
                .collect();
            let name = if code == MAXIMUM {
                "Maximum"
            } else {
                "Minimum"
            };
            let kernel = match (code, width) {
                (MAXIMUM, 4) => "MaximumF32",
                (MAXIMUM, 1) => "MaximumI8",
                (MAXIMUM, _) => "MaximumI16",
                (_, 4) => "MinimumF32",
                (_, 1) => "MinimumI8",
                (_, _) => "MinimumI16",
            };
            let version = if width == 4 { 1 } else { width as i32 + 1 };
            // Against a constant scalar.
            let bytes = op_model(
                code,
                version,
                None,
                vec![
                    t(vec![1, 64], None),
                    t(vec![1], Some(constant)),
                    t(vec![1, 64], None),
                ],
                &[0, 1],
                "t",
            );
            cases.push((
                format!("{name} width {width} scalar"),
                bytes,
                row.clone(),
                kernel,
            ));
            // The input against itself reversed through a constant row of the same shape.
            let other: Vec<u8> = match width {
                1 => (0..64).map(|k| (k * 4) as u8).collect(),
                2 => (0..64)
                    .flat_map(|k| ((k * 1021 - 32000) as i16).to_le_bytes())
                    .collect(),
                _ => (0..64)
                    .flat_map(|k| (k as f32 * 0.1 - 3.2).to_le_bytes())
                    .collect(),
            };
            let bytes = op_model(
                code,
                version,
                None,
                vec![
                    t(vec![4, 16], Some(other)),
                    t(vec![4, 16], None),
                    t(vec![4, 16], None),
                ],
                &[0, 1],
                "t",
            );
            cases.push((format!("{name} width {width} row"), bytes, row, kernel));
        }
    }
    check(cases);
}
