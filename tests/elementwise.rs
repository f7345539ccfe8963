//! Element-wise ADD, SUB and MUL against LiteRT run live, on models built here with planus:
//! - int8, every pair of int8 values (an input row against a constant of 256 values, the row
//!   rotated by one per inference) for random scales, zero points and fused activations: the
//!   multipliers of TFLite's `Prepare` and its double-rounding requantization, bit for bit;
//! - int16 (16x8 models: zero points 0, TFLite's general int16 rescaling with its left shift
//!   of 15): 32,768 random pairs per case, extremes included, for random scales, fused
//!   activations, `pot_scale_int16` false and true, a scalar and a row constant broadcast;
//!   and TFLite's power-of-two path (`pot_scale_int16` with power-of-two scales), shifts 0
//!   to 15;
//! - float32 with NumPy broadcasting in both directions (a scalar, a row, a column, both
//!   operands repeating), fused activations, and overflow to ±FLT_MAX, bit for bit;
//! - malformed operators refused at load with the reason.
//!
//! The official converter's files with these operators (fixtures/models/official/mlp_c_*:
//! Rescaling, Normalization, a residual Add with ReLU, a gated Multiply, a Subtract) are
//! checked against LiteRT by tests/interpreter_fixtures.rs.

mod convert_support;

use convert_support::{
    f32_spec, i8_spec, litert_batch, micro_outputs, op_model, refused, write_owned, Rng, Spec,
};
use tflite_rs::micro::{Interpreter, Model};
use tflite_rs::schema::{self, ActivationFunctionType as Act, BuiltinOptions, TensorType};

const ADD: i32 = 0;
const MUL: i32 = 18;
const SUB: i32 = 41;
const DIV: i32 = 42;

fn options(code: i32, act: Act) -> BuiltinOptions {
    options_pot(code, act, true)
}

/// The operator's options with `pot_scale_int16` (ADD and SUB; MUL has none).
fn options_pot(code: i32, act: Act, pot_scale_int16: bool) -> BuiltinOptions {
    match code {
        ADD => BuiltinOptions::AddOptions(Box::new(schema::AddOptions {
            fused_activation_function: act,
            pot_scale_int16,
        })),
        SUB => BuiltinOptions::SubOptions(Box::new(schema::SubOptions {
            fused_activation_function: act,
            pot_scale_int16,
        })),
        DIV => BuiltinOptions::DivOptions(Box::new(schema::DivOptions {
            fused_activation_function: act,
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
        DIV => "DIV",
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
    // RELU_N1_TO_1 and RELU6 clamp to a few steps of a coarse output scale: > 2 values.
    same_integers_as_litert(&cases, &rows, Some("int8"), 2);
}

/// int8 DIV (Keras softsign's x / (1 + |x|) in the official converter's int8 files) at every
/// pair of int8 values, zero divisors included, for random scales and zero points: TFLite's
/// reciprocal fixed point, bit for bit with LiteRT; the output scales from a quotient's range
/// to far coarser ones (quotients below one step, where TFLite's shifts pass 31 bits).
#[test]
fn int8_div_every_pair_matches_litert() {
    let mut rng = Rng::new(0x0d1f_0042);
    let acts = [Act::None, Act::Relu, Act::Relu6, Act::ReluN1To1];
    // LiteRT fails the invoke on a divisor at its zero point (a real 0; checked below): the
    // divisor's zero point stands in for every such value, which then meets every dividend.
    let mut cases: Vec<(String, Vec<u8>, Vec<Vec<f64>>)> = Vec::new();
    for k in 0..12 {
        let s_a = rng.uniform(0.002, 0.08) as f32;
        let s_b = 10f64.powf(rng.uniform(-2.5, -0.5)) as f32;
        // |a / b| reaches (128 s_a) / s_b; an output range of a tenth to ten times that.
        let s_out = (s_a / s_b) * 10f64.powf(rng.uniform(-1.0, 1.0)) as f32;
        let zp = |rng: &mut Rng| (rng.next_u64() % 256) as i64 - 128;
        let (za, zb, zo) = (zp(&mut rng), zp(&mut rng), zp(&mut rng));
        let act = acts[k % 4];
        // A clamp to [−1, 1] or [0, 6] keeps several output steps.
        let s_out = if matches!(act, Act::ReluN1To1 | Act::Relu6) {
            s_out.min(0.02)
        } else {
            s_out
        };
        // The divisor (the second operand) is a constant of every value but its zero point,
        // the dividend the input; or (k % 3 == 0) the dividend a constant of every value and
        // the divisor the input.
        let off_zero = |v: i64| if v == zb { (v + 129) % 256 - 128 } else { v };
        let divisor_is_input = k % 3 == 0;
        let all = |f: &dyn Fn(i64) -> i64| -> Vec<u8> {
            (0..256).map(|v| f(v - 128) as i8 as u8).collect()
        };
        let rows: Vec<Vec<f64>> = (0..256)
            .map(|r| {
                (0..256)
                    .map(|k| {
                        let v = ((k + r) % 256) as i64 - 128;
                        (if divisor_is_input { off_zero(v) } else { v }) as f64
                    })
                    .collect()
            })
            .collect();
        let out = i8_spec(&[1, 256], s_out, zo);
        let t = if divisor_is_input {
            let mut c = i8_spec(&[256], s_a, za);
            c.data = Some(all(&|v| v));
            [c, i8_spec(&[1, 256], s_b, zb), out]
        } else {
            let mut c = i8_spec(&[256], s_b, zb);
            c.data = Some(all(&off_zero));
            [i8_spec(&[1, 256], s_a, za), c, out]
        };
        let bytes = model(DIV, Some(options(DIV, act)), t);
        cases.push((format!("DIV #{k} ({act:?})"), bytes, rows));
    }
    for (what, bytes, rows) in &cases {
        same_integers_as_litert(&[(what.clone(), bytes.clone())], rows, Some("int8"), 2);
    }
    // A divisor at its zero point: LiteRT fails the invoke (`data[i] != zero_point`), and so
    // do we, naming the operator.
    let (_, bytes, _) = &cases[0];
    let m = Model::from_bytes(bytes).unwrap();
    let zb = m.input(0).unwrap().quantization().unwrap().zero_point();
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    it.input_i8_mut(0).unwrap()[7] = zb as i8;
    assert_eq!(
        it.invoke().unwrap_err().to_string(),
        "op 0 (DIV): a divisor equals its zero point (a division by zero)"
    );
}

/// Every case of `cases` (name, model) run on `rows` in LiteRT and in the micro-interpreter:
/// the same integers everywhere, the output dtype `dtype` (when given), and more than
/// `distinct` different output values (so the case proves something).
fn same_integers_as_litert(
    cases: &[(String, Vec<u8>)],
    rows: &[Vec<f64>],
    dtype: Option<&str>,
    distinct: usize,
) {
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|(_, b)| (b.clone(), rows.to_vec()))
        .collect();
    let values: usize = rows.iter().map(Vec::len).sum();
    for ((what, bytes), want) in cases.iter().zip(litert_batch(&jobs)) {
        if let Some(d) = dtype {
            assert_eq!(want.output_dtype, d, "{what}");
        }
        let got = micro_outputs(bytes, rows).unwrap_or_else(|e| panic!("{what}: {e}"));
        let diff = got
            .iter()
            .flatten()
            .zip(want.outputs.iter().flatten())
            .filter(|(g, w)| g != w)
            .count();
        assert_eq!(
            diff, 0,
            "{what}: {diff} of {values} values differ from LiteRT"
        );
        let seen: std::collections::BTreeSet<i64> =
            got.iter().flatten().map(|&v| v as i64).collect();
        assert!(seen.len() > distinct, "{what}: {seen:?} proves little");
    }
}

fn i16_spec(shape: &[i32], scale: f32) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty: TensorType::Int16,
        quant: Some((scale, 0)),
        data: None,
    }
}

fn i16_constant(shape: &[i32], scale: f32) -> Spec {
    let mut s = i16_spec(shape, scale);
    s.data = Some(vec![0; 2 * shape.iter().product::<i32>() as usize]);
    s
}

/// `count` rows of [`int16_values`], as the LiteRT runner takes them.
fn int16_rows(rng: &mut Rng, count: usize, n: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|_| int16_values(rng, n).into_iter().map(|v| v as f64).collect())
        .collect()
}

/// `n` int16 values: the extremes and small values first, then uniform ones.
fn int16_values(rng: &mut Rng, n: usize) -> Vec<i64> {
    let edges = [-32768, -32767, -16384, -2, -1, 0, 1, 2, 16384, 32766, 32767];
    (0..n)
        .map(|k| match edges.get(k) {
            Some(&e) => e,
            None => (rng.next_u64() % 65536) as i64 - 32768,
        })
        .collect()
}

#[test]
fn int16_pairs_match_litert() {
    let mut rng = Rng::new(0x16ad_d50b);
    const N: usize = 4096;
    let acts = [Act::None, Act::Relu, Act::Relu6, Act::ReluN1To1];
    let mut cases = Vec::new();
    for code in [ADD, SUB, MUL] {
        for k in 0..12 {
            // Log-uniform over what max|x|/32767 gives for |x| from 0.3 to 300.
            let s_a = (10f64).powf(rng.uniform(-5.0, -2.0)) as f32;
            let s_b = s_a * rng.uniform(0.05, 1.5) as f32;
            let s_out = match code {
                MUL => s_a * s_b * rng.uniform(3000.0, 40000.0) as f32,
                _ => s_a.max(s_b) * rng.uniform(0.6, 3.0) as f32,
            };
            let act = acts[k % 4];
            // pot_scale_int16 true with these (not power-of-two) scales takes the general
            // path in TFLite as well.
            let pot = k % 5 == 4;
            // The constant: N values, or (k % 6 == 5) a scalar, or (k % 6 == 2) a row of
            // 64 repeated down a [64, 64] input.
            let (x_shape, c_shape, c_len): (&[i32], &[i32], usize) = match k % 6 {
                5 => (&[1, N as i32], &[], 1),
                2 => (&[64, 64], &[64], 64),
                _ => (&[1, N as i32], &[N as i32], N),
            };
            let mut c = i16_spec(c_shape, s_b);
            let values = match c_len {
                // A scalar: not an extreme, which would saturate every sum.
                1 => vec![(rng.next_u64() % 8000) as i64 - 4000],
                n => int16_values(&mut rng, n),
            };
            c.data = Some(
                values
                    .iter()
                    .flat_map(|&v| (v as i16).to_le_bytes())
                    .collect(),
            );
            let x = i16_spec(x_shape, s_a);
            let out = i16_spec(x_shape, s_out);
            let t = if k % 3 == 0 { [c, x, out] } else { [x, c, out] };
            let bytes = model(code, Some(options_pot(code, act, pot)), t);
            cases.push((
                format!("{} #{k} ({act:?}, pot_scale_int16 {pot})", name(code)),
                bytes,
            ));
        }
    }
    let rows = int16_rows(&mut rng, 8, N);
    same_integers_as_litert(&cases, &rows, Some("int16"), 2);
}

/// TFLite's power-of-two int16 ADD and SUB (`pot_scale_int16` true, absent included, and
/// every scale within 10^-3 of a power of two in log2): one input rescaled by a rounding
/// shift of 0 to 15, either operand, fused activations, SUB broadcasting a row; against
/// LiteRT run live, bit for bit. A scale just outside the tolerance takes the general path
/// (as TFLite's does); the shifts TFLite's `Prepare` refuses, shifts beyond 15 and a
/// broadcasting ADD are refused with the reason.
#[test]
fn the_power_of_two_int16_path_matches_litert() {
    let mut rng = Rng::new(0x0907_16ad);
    let acts = [Act::None, Act::Relu, Act::ReluN1To1, Act::Relu6];
    let mut cases = Vec::new();
    let mut k = 0;
    for code in [ADD, SUB] {
        for shift in [0, 1, 3, 7, 12, 15] {
            for shifted_first in [false, true] {
                k += 1;
                let e_out = 8 + (rng.next_u64() % 7) as i32; // s_out = 2^-e_out
                let s_out = (2f32).powi(-e_out);
                let s_small = (2f32).powi(-e_out - shift);
                let (s_a, s_b) = if shifted_first {
                    (s_small, s_out)
                } else {
                    (s_out, s_small)
                };
                let broadcast = code == SUB && k % 3 == 0;
                let (x_shape, c_shape): (&[i32], &[i32]) = if broadcast {
                    (&[64, 64], &[64])
                } else {
                    (&[1, 4096], &[1, 4096])
                };
                // Scales as a converter writes them: 1/32767 for 2^-15 (inside the tolerance).
                let jitter = |s: f32| if k % 4 == 1 { s * 32768.0 / 32767.0 } else { s };
                let mut c = i16_spec(c_shape, jitter(s_b));
                let n: i32 = c_shape.iter().product();
                c.data = Some(
                    int16_values(&mut rng, n as usize)
                        .iter()
                        .flat_map(|&v| (v as i16).to_le_bytes())
                        .collect(),
                );
                let act = acts[k % 4];
                let bytes = model(
                    code,
                    Some(options_pot(code, act, true)),
                    [i16_spec(x_shape, jitter(s_a)), c, i16_spec(x_shape, s_out)],
                );
                let what = format!("{} shift {shift} first {shifted_first} #{k}", name(code));
                let kernel = Model::from_bytes(&bytes)
                    .unwrap_or_else(|e| panic!("{what}: {e}"))
                    .operator(0)
                    .unwrap()
                    .kernel();
                assert!(kernel.ends_with("I16 (power of two)"), "{what}: {kernel}");
                cases.push((what, bytes));
            }
        }
    }
    let rows = int16_rows(&mut rng, 8, 4096);
    same_integers_as_litert(&cases, &rows, Some("int16"), 2);

    let m = |code: i32, s_a: f32, s_b: f32, s_out: f32, x: &[i32], c: &[i32]| {
        model(
            code,
            Some(options_pot(code, Act::None, true)),
            [i16_spec(x, s_a), i16_constant(c, s_b), i16_spec(x, s_out)],
        )
    };
    let p = |e: i32| (2f32).powi(-e);
    let row: &[i32] = &[1, 8];
    // Off the tolerance (log2 off by 2·10^-3): the general path. Without an options table
    // TFLite's zero-initialised parameters say pot_scale_int16 = false: the general path too
    // (test `int16_without_options_takes_the_general_path_as_litert_does`).
    let off = m(ADD, p(12) * 1.0014, p(10), p(10), row, row);
    let general = Model::from_bytes(&off).unwrap();
    assert_eq!(general.operator(0).unwrap().kernel(), "AddI16");
    for (bytes, reason) in [
        (
            m(ADD, p(9), p(10), p(10), row, row),
            "one input at the output's scale",
        ),
        (
            m(SUB, p(11), p(12), p(10), row, row),
            "one input at the output's scale",
        ),
        (
            m(SUB, p(26), p(10), p(10), row, row),
            "more than 2^15 below",
        ),
        (
            m(ADD, p(12), p(10), p(10), &[2, 8], &[8]),
            "TFLite's does not broadcast",
        ),
    ] {
        let e = refused(&bytes);
        assert!(e.contains(reason), "{e}");
        assert!(e.contains("power-of-two int16"), "{e}");
    }
}

/// An int16 ADD or SUB without an options table, power-of-two scales: LiteRT's parameters are
/// zero-initialised (pot_scale_int16 false, not the schema's default), so it takes the general
/// path, and so do we.
#[test]
fn int16_without_options_takes_the_general_path_as_litert_does() {
    let mut rng = Rng::new(0x0e0e_16ad);
    let mut cases = Vec::new();
    for code in [ADD, SUB] {
        let mut c = i16_spec(&[1, 4096], 1.0 / 8192.0);
        c.data = Some(
            int16_values(&mut rng, 4096)
                .iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect(),
        );
        let x = i16_spec(&[1, 4096], 1.0 / 1024.0);
        let bytes = model(code, None, [x, c, i16_spec(&[1, 4096], 1.0 / 1024.0)]);
        let kernel = Model::from_bytes(&bytes)
            .unwrap()
            .operator(0)
            .unwrap()
            .kernel();
        assert!(!kernel.contains("power of two"), "{kernel}");
        cases.push((format!("{} without options", name(code)), bytes));
    }
    let rows = int16_rows(&mut rng, 4, 4096);
    same_integers_as_litert(&cases, &rows, Some("int16"), 2);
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
    for code in [ADD, SUB, MUL, DIV] {
        for (k, (xs, cs, os)) in shapes.iter().enumerate() {
            let n: i32 = cs.iter().product();
            let mut data: Vec<f32> = (0..n).map(|_| rng.uniform(-4.0, 4.0) as f32).collect();
            if let Some(v) = data.first_mut() {
                // With the rows' large values: overflow to ±FLT_MAX (for DIV a tiny divisor,
                // or, as the numerator, a division by the rows' −0.0).
                *v = if code == DIV && k % 2 == 0 {
                    1e-30
                } else {
                    3.0e38
                };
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
                DIV,
                add.clone(),
                [f32_spec(&[3]), constant(&[3]), f32_spec(&[3])],
            ),
            "op 0 (DIV = 42): builtin_options is not DivOptions",
        ),
        (
            model(
                DIV,
                Some(options(DIV, Act::None)),
                [
                    i16_spec(&[3], 0.5),
                    i16_constant(&[3], 0.25),
                    i16_spec(&[3], 0.1),
                ],
            ),
            "op 0 (DIV = 42): an int16 DIV is not supported (TFLite has none); float32 and \
             int8 DIV are",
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
        text.starts_with("operator 1 (MUL): an element-wise ADD, SUB, MUL or DIV is not supported by the compiled firmware"),
        "{text}"
    );
}
