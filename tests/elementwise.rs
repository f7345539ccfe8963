//! Element-wise ADD, SUB and MUL against LiteRT run live, on models built here with planus:
//! - int8, every pair of int8 values (an input row against a constant of 256 values, the row
//!   rotated by one per inference) for random scales, zero points and fused activations: the
//!   multipliers of TFLite's `Prepare` and its double-rounding requantization, bit for bit;
//! - float32 with NumPy broadcasting in both directions (a scalar, a row, a column, both
//!   operands repeating), fused activations, and overflow to ±FLT_MAX, bit for bit;
//! - malformed operators refused at load with the reason.
//!
//! The official converter's files with these operators (fixtures/models/official/mlp_c_*:
//! Rescaling, Normalization, a residual Add with ReLU, a gated Multiply, a Subtract) are
//! checked against LiteRT by tests/interpreter_fixtures.rs.

mod convert_support;

use convert_support::{
    f32_spec, i8_spec, litert_batch, micro_outputs, op_model, write_owned, Rng, Spec,
};
use tflite_rs::micro::{Model, ModelError};
use tflite_rs::schema::{self, ActivationFunctionType as Act, BuiltinOptions};

const ADD: i32 = 0;
const MUL: i32 = 18;
const SUB: i32 = 41;

fn options(code: i32, act: Act) -> BuiltinOptions {
    match code {
        ADD => BuiltinOptions::AddOptions(Box::new(schema::AddOptions {
            fused_activation_function: act,
            pot_scale_int16: true,
        })),
        SUB => BuiltinOptions::SubOptions(Box::new(schema::SubOptions {
            fused_activation_function: act,
            pot_scale_int16: true,
        })),
        _ => BuiltinOptions::MulOptions(Box::new(schema::MulOptions {
            fused_activation_function: act,
        })),
    }
}

/// A one-operator model: `out = op(t[0], t[1])`; tensors with data are constants, the one
/// without (the first such) is the graph input.
fn model(code: i32, opts: Option<BuiltinOptions>, tensors: [Spec; 3]) -> Vec<u8> {
    op_model(
        code,
        2,
        opts,
        tensors.into(),
        &[0, 1],
        "tests/elementwise.rs",
    )
}

fn name(code: i32) -> &'static str {
    match code {
        ADD => "ADD",
        SUB => "SUB",
        _ => "MUL",
    }
}

#[test]
fn int8_every_pair_matches_litert() {
    let mut rng = Rng::new(0x00ad_d50b);
    let constant: Vec<u8> = (0..256).map(|k| (k - 128) as i8 as u8).collect();
    // Row r holds (k + r) mod 256 against the constant's k: 256 rows meet every pair.
    let rows: Vec<Vec<f64>> = (0..256)
        .map(|r| (0..256).map(|k| ((k + r) % 256) as f64 - 128.0).collect())
        .collect();
    let acts = [Act::None, Act::Relu, Act::Relu6, Act::ReluN1To1];
    let mut cases = Vec::new();
    for code in [ADD, SUB, MUL] {
        for k in 0..10 {
            let s_a = rng.uniform(0.002, 0.08) as f32;
            let s_b = s_a * rng.uniform(0.05, 1.5) as f32;
            // Output scales around what a converter picks (the sum's or product's range).
            let s_out = match code {
                MUL => s_a * s_b * rng.uniform(60.0, 400.0) as f32,
                _ => s_a.max(s_b) * rng.uniform(0.6, 3.0) as f32,
            };
            let zp = |rng: &mut Rng| (rng.next_u64() % 256) as i64 - 128;
            let (za, zb, zo) = (zp(&mut rng), zp(&mut rng), zp(&mut rng));
            let act = acts[k % 4];
            // The constant first for some, so both operand orders are read.
            let mut c = i8_spec(&[256], s_b, zb);
            c.data = Some(constant.clone());
            let x = i8_spec(&[1, 256], s_a, za);
            let out = i8_spec(&[1, 256], s_out, zo);
            let t = if k % 3 == 0 { [c, x, out] } else { [x, c, out] };
            let bytes = model(code, Some(options(code, act)), t);
            cases.push((format!("{} #{k} ({act:?})", name(code)), bytes));
        }
    }
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|(_, b)| (b.clone(), rows.clone()))
        .collect();
    let litert = litert_batch(&jobs);
    for ((what, bytes), want) in cases.iter().zip(litert) {
        assert_eq!(want.output_dtype, "int8", "{what}");
        let got = micro_outputs(bytes, &rows).unwrap_or_else(|e| panic!("{what}: {e}"));
        let diff = got
            .iter()
            .flatten()
            .zip(want.outputs.iter().flatten())
            .filter(|(g, w)| g != w)
            .count();
        assert_eq!(diff, 0, "{what}: {diff} of 65536 pairs differ from LiteRT");
        let distinct: std::collections::BTreeSet<i64> =
            got.iter().flatten().map(|&v| v as i64).collect();
        // RELU_N1_TO_1 and RELU6 clamp to a few steps of a coarse output scale.
        assert!(distinct.len() > 2, "{what}: {distinct:?} proves little");
    }
}

#[test]
fn float32_broadcasts_match_litert() {
    let mut rng = Rng::new(0xb40a_dca5);
    // (input shape, constant shape, output shape); the constant second or first.
    let shapes: [(&[i32], &[i32], &[i32]); 7] = [
        (&[1, 6], &[1, 6], &[1, 6]),
        (&[1, 6], &[], &[1, 6]),
        (&[2, 3, 4], &[4], &[2, 3, 4]),
        (&[2, 3, 4], &[3, 1], &[2, 3, 4]),
        (&[2, 3, 4], &[2, 1, 1], &[2, 3, 4]),
        (&[1, 4], &[3, 1], &[3, 4]),
        (&[3, 1, 2], &[1, 5, 1], &[3, 5, 2]),
    ];
    let acts = [Act::None, Act::Relu, Act::Relu6, Act::ReluN1To1];
    let mut cases = Vec::new();
    for code in [ADD, SUB, MUL] {
        for (k, (xs, cs, os)) in shapes.iter().enumerate() {
            let n: i32 = cs.iter().product();
            let mut data: Vec<f32> = (0..n).map(|_| rng.uniform(-4.0, 4.0) as f32).collect();
            if let Some(v) = data.first_mut() {
                *v = 3.0e38; // with the rows' large values: overflow to ±FLT_MAX
            }
            let mut c = f32_spec(cs);
            c.data = Some(data.iter().flat_map(|v| v.to_le_bytes()).collect());
            let act = acts[(k + code as usize) % 4];
            let t = if k % 2 == 0 {
                [f32_spec(xs), c, f32_spec(os)]
            } else {
                [c, f32_spec(xs), f32_spec(os)]
            };
            let bytes = model(code, Some(options(code, act)), t);
            let width: i32 = xs.iter().product();
            cases.push((
                format!("{} {xs:?} with {cs:?} ({act:?})", name(code)),
                bytes,
                width,
            ));
        }
    }
    let rows_of = |width: i32, rng: &mut Rng| -> Vec<Vec<f64>> {
        (0..24)
            .map(|r| {
                (0..width)
                    .map(|j| match (r + j) % 11 {
                        0 => 3.2e38,
                        1 => -3.2e38,
                        2 => -0.0,
                        _ => rng.uniform(-8.0, 8.0) as f32 as f64,
                    })
                    .collect()
            })
            .collect()
    };
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|(_, b, w)| (b.clone(), rows_of(*w, &mut rng)))
        .collect();
    let litert = litert_batch(&jobs);
    let mut saturated = 0;
    for (((what, bytes, _), (_, rows)), want) in cases.iter().zip(&jobs).zip(litert) {
        let got = micro_outputs(bytes, rows).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(bits(&got), bits(&want.outputs), "{what}");
        saturated += got
            .iter()
            .flatten()
            .filter(|v| v.abs() == f32::MAX as f64)
            .count();
    }
    assert!(saturated > 0, "no overflow reached ±FLT_MAX");
}

/// Every value of `rows` as the bits of its f32 (outputs compare bit for bit).
fn bits(rows: &[Vec<f64>]) -> Vec<u32> {
    rows.iter()
        .flatten()
        .map(|&v| (v as f32).to_bits())
        .collect()
}

fn int8_constant(shape: &[i32], scale: f32, zero_point: i64) -> Spec {
    let mut s = i8_spec(shape, scale, zero_point);
    s.data = Some(vec![0; shape.iter().product::<i32>() as usize]);
    s
}

/// One tensor as both operands (`x · x`, `x + x`, `x − x`), float32 and int8: the two reads
/// of the same arena tensor, against LiteRT run live.
#[test]
fn the_same_tensor_as_both_operands_matches_litert() {
    let mut cases = Vec::new();
    for code in [ADD, SUB, MUL] {
        for int8 in [false, true] {
            let spec = |scale: f32, zp: i64| {
                if int8 {
                    i8_spec(&[1, 64], scale, zp)
                } else {
                    f32_spec(&[1, 64])
                }
            };
            let out_scale = if code == MUL { 0.25 } else { 0.07 };
            let bytes = model(
                code,
                Some(options(code, Act::None)),
                [spec(0.05, 3), spec(0.05, 3), spec(out_scale, -5)],
            );
            // Operator inputs [0, 0]: tensor 1 is left unread.
            let mut m = convert_support::read_owned(&bytes);
            let sg = &mut m.subgraphs.as_mut().unwrap()[0];
            sg.operators.as_mut().unwrap()[0].inputs = Some(vec![0, 0]);
            cases.push((format!("{} int8={int8}", name(code)), write_owned(&m), int8));
        }
    }
    let rows = |int8: bool| -> Vec<Vec<f64>> {
        (0..4)
            .map(|r| {
                (0..64)
                    .map(|k| {
                        let v = (k * 37 + r * 11) % 256;
                        if int8 {
                            v as f64 - 128.0
                        } else {
                            (v as f64 - 128.0) / 16.0
                        }
                    })
                    .collect()
            })
            .collect()
    };
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|(_, b, int8)| (b.clone(), rows(*int8)))
        .collect();
    let litert = litert_batch(&jobs);
    for (((what, bytes, _), (_, rows)), want) in cases.iter().zip(&jobs).zip(litert) {
        let got = micro_outputs(bytes, rows).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(bits(&got), bits(&want.outputs), "{what}");
    }
}

fn refused(bytes: &[u8]) -> String {
    match Model::from_bytes(bytes) {
        Ok(_) => panic!(
            "loaded: {}",
            tflite_rs::convert::inspect::inspect(bytes)
                .map(|r| r.to_text())
                .unwrap_or_default()
        ),
        Err(e) => {
            let _: &ModelError = &e;
            e.to_string()
        }
    }
}

#[test]
fn malformed_elementwise_operators_are_refused_with_the_reason() {
    let constant = |shape: &[i32]| {
        let mut s = f32_spec(shape);
        let n: i32 = shape.iter().product();
        s.data = Some(vec![0; 4 * n as usize]);
        s
    };
    let add = Some(options(ADD, Act::None));
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            model(
                ADD,
                add.clone(),
                [f32_spec(&[2, 3]), constant(&[2]), f32_spec(&[2, 3])],
            ),
            "op 0 (ADD = 0): the input shapes do not broadcast to the output's shape",
        ),
        (
            model(
                SUB,
                Some(options(SUB, Act::None)),
                [f32_spec(&[1, 3]), constant(&[3]), f32_spec(&[2, 3])],
            ),
            "op 0 (SUB = 41): the input shapes do not broadcast to the output's shape",
        ),
        (
            model(
                MUL,
                Some(options(MUL, Act::Tanh)),
                [f32_spec(&[3]), constant(&[3]), f32_spec(&[3])],
            ),
            "op 0 (MUL = 18): fused activation is not NONE, RELU, RELU_N1_TO_1 or RELU6",
        ),
        (
            model(
                MUL,
                add.clone(),
                [f32_spec(&[3]), constant(&[3]), f32_spec(&[3])],
            ),
            "op 0 (MUL = 18): builtin_options is not MulOptions",
        ),
        (
            model(
                ADD,
                add.clone(),
                [f32_spec(&[3]), int8_constant(&[3], 0.1, 0), f32_spec(&[3])],
            ),
            "op 0 (ADD = 0): type combination inputs (FLOAT32, INT8, -) → FLOAT32 not supported",
        ),
        (
            model(
                ADD,
                add.clone(),
                [
                    i8_spec(&[3], 0.5, 0),
                    int8_constant(&[3], 0.5, 200),
                    i8_spec(&[3], 0.5, 0),
                ],
            ),
            "tensor 1: quantization zero point is outside the int8 range",
        ),
    ];
    for (bytes, want) in cases {
        let got = refused(&bytes);
        assert!(got.contains(want), "got {got:?}, want {want:?}");
    }
    // Both inputs constant: TFLite would fold it; we say so.
    let got = refused(&schema_two_constants());
    assert!(got.contains("both inputs are constant tensors"), "{got}");
}

/// ADD of two constants into the graph's output (its input an unused tensor).
fn schema_two_constants() -> Vec<u8> {
    let mut m = convert_support::read_owned(&model(
        ADD,
        Some(options(ADD, Act::None)),
        [f32_spec(&[3]), f32_spec(&[3]), f32_spec(&[3])],
    ));
    let sg = &mut m.subgraphs.as_mut().unwrap()[0];
    let buffers = m.buffers.as_mut().unwrap();
    for t in 0..2 {
        buffers.push(schema::Buffer {
            data: Some(vec![0; 12]),
            offset: 0,
            size: 0,
        });
        sg.tensors.as_mut().unwrap()[t].buffer = (buffers.len() - 1) as u32;
    }
    // A fourth tensor as the graph input, read by nobody.
    let unused = schema::Tensor {
        name: Some("unused".into()),
        ..sg.tensors.as_ref().unwrap()[2].clone()
    };
    sg.tensors.as_mut().unwrap().push(unused);
    sg.inputs = Some(vec![3]);
    write_owned(&m)
}

/// The compiled firmware does not take these operators: the build names the first one and
/// points at the generic firmware (which runs them with its `elementwise` feature).
#[test]
fn the_compiled_path_refuses_elementwise_operators_by_name() {
    use tflite_rs::micro::compile::emit_rust;
    let bytes =
        std::fs::read(convert_support::root().join("fixtures/models/official/mlp_c_int8.tflite"))
            .unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let mut source = String::new();
    let e = emit_rust(&model, &mut arena, &mut source).unwrap_err();
    let text = e.to_string();
    assert!(
        text.starts_with("operator 1 (MUL): an element-wise ADD, SUB or MUL is not supported by the compiled firmware"),
        "{text}"
    );
}
