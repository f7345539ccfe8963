//! Comparisons into bool tensors, SELECT_V2, ZEROS_LIKE and CAST against LiteRT run live, on
//! one-operator models built here with planus, bit for bit (bools as 0 and 1):
//! - LESS, LESS_EQUAL, GREATER, GREATER_EQUAL, EQUAL and NOT_EQUAL, float32 (against a scalar,
//!   a row of the input's shape and a broadcast row, either side constant) and int8 at every
//!   input value, on TFLite's rescaled values (`((q − zp) · 2^8) · M`, each side its own scale):
//!   equal scales, differing ones, scales so small that neighbouring values rescale to one, and
//!   scales near 1;
//! - SELECT_V2 with the condition, one value or none as the graph's input, broadcasting, float32
//!   and int8 (copied as stored);
//! - CAST between bool, int8, uint8, int16, int32 and float32;
//! - ZEROS_LIKE (float32).
//!
//! What the loader refuses (float-to-integer CAST, an int8 comparison with a scale of 1 or more,
//! a SELECT_V2 whose values are quantized differently, ZEROS_LIKE of int8) is named.

mod convert_support;

use convert_support::{f32_bytes, litert_batch, micro_outputs, op_model, refused, Rng, Spec};
use tflite_rs::micro::Model;
use tflite_rs::schema::TensorType;

const CAST: i32 = 53;
const LESS: i32 = 58;
const GREATER: i32 = 61;
const GREATER_EQUAL: i32 = 62;
const LESS_EQUAL: i32 = 63;
const EQUAL: i32 = 71;
const NOT_EQUAL: i32 = 72;
const ZEROS_LIKE: i32 = 93;
const SELECT_V2: i32 = 123;

const COMPARISONS: [(i32, &str); 6] = [
    (LESS, "Less"),
    (LESS_EQUAL, "LessEqual"),
    (GREATER, "Greater"),
    (GREATER_EQUAL, "GreaterEqual"),
    (EQUAL, "Equal"),
    (NOT_EQUAL, "NotEqual"),
];

fn t(shape: &[i32], ty: TensorType, quant: Option<(f32, i64)>, data: Option<Vec<u8>>) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty,
        quant,
        data,
    }
}

/// One case: what it is, the model, its input rows, and the kernel the loader must pick.
type Case = (String, Vec<u8>, Vec<Vec<f64>>, String);

/// Runs every case in LiteRT (one process) and in the micro-interpreter: the loader's kernel
/// is the one named and every output the same (as f32 bits). Returns how many cases had more
/// than one output value (a case whose outputs are all one value proves little).
fn check(cases: Vec<Case>) -> usize {
    let mut varied = 0;
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, bytes, rows, _)| (bytes.clone(), rows.clone()))
        .collect();
    for ((what, bytes, rows, kernel), run) in cases.iter().zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(m.operator(0).unwrap().kernel(), kernel.as_str(), "{what}");
        let ours = micro_outputs(bytes, rows).unwrap();
        let mut distinct = std::collections::BTreeSet::new();
        for (r, (a, b)) in ours.iter().zip(&run.outputs).enumerate() {
            assert_eq!(a.len(), b.len(), "{what}: row {r} length");
            let differ: Vec<(usize, f64, f64)> = a
                .iter()
                .zip(b)
                .enumerate()
                .filter(|(_, (x, y))| (**x as f32).to_bits() != (**y as f32).to_bits())
                .map(|(k, (x, y))| (k, *x, *y))
                .collect();
            assert!(
                differ.is_empty(),
                "{what}: row {r}: {} of {} outputs differ from LiteRT, first (index, ours, \
                 LiteRT): {:?}",
                differ.len(),
                a.len(),
                &differ[..differ.len().min(4)]
            );
            distinct.extend(a.iter().map(|v| (*v as f32).to_bits()));
        }
        varied += usize::from(distinct.len() >= 2);
    }
    varied
}

/// [`check`], every case with more than one output value.
fn check_all(cases: Vec<Case>) {
    let n = cases.len();
    assert_eq!(
        check(cases),
        n,
        "a case with one output value proves little"
    );
}

#[test]
fn float32_comparisons_match_litert() {
    let mut rng = Rng::new(0x0c0a_0061);
    let mut row: Vec<f64> = vec![0.25, 0.25, 0.0, -0.0, -0.25, 1.0, -1.0, 0.5];
    while row.len() < 64 {
        // Quarters, so many values equal the constants.
        row.push((rng.next_u64() % 17) as f64 * 0.25 - 2.0);
    }
    let other: Vec<f32> = (0..64).map(|k| (k % 17) as f32 * 0.25 - 2.0).collect();
    let columns: Vec<f32> = (0..16).map(|k| k as f32 * 0.25 - 2.0).collect();
    let f = TensorType::Float32;
    let b = TensorType::Bool;
    let mut cases = Vec::new();
    for (code, name) in COMPARISONS {
        let kernel = format!("{name}F32");
        let scalar = Some(f32_bytes(&[0.25]));
        let bytes = op_model(
            code,
            1,
            None,
            vec![
                t(&[1, 64], f, None, None),
                t(&[1], f, None, scalar.clone()),
                t(&[1, 64], b, None, None),
            ],
            &[0, 1],
            "t",
        );
        cases.push((
            format!("{name} x vs 0.25"),
            bytes,
            vec![row.clone()],
            kernel.clone(),
        ));
        // The constant first: `0.25 op x`.
        let bytes = op_model(
            code,
            1,
            None,
            vec![
                t(&[1], f, None, scalar),
                t(&[1, 64], f, None, None),
                t(&[1, 64], b, None, None),
            ],
            &[0, 1],
            "t",
        );
        cases.push((
            format!("{name} 0.25 vs x"),
            bytes,
            vec![row.clone()],
            kernel.clone(),
        ));
        let bytes = op_model(
            code,
            1,
            None,
            vec![
                t(&[1, 64], f, None, None),
                t(&[1, 64], f, None, Some(f32_bytes(&other))),
                t(&[1, 64], b, None, None),
            ],
            &[0, 1],
            "t",
        );
        cases.push((
            format!("{name} x vs a row"),
            bytes,
            vec![row.clone()],
            kernel.clone(),
        ));
        let bytes = op_model(
            code,
            1,
            None,
            vec![
                t(&[4, 16], f, None, None),
                t(&[16], f, None, Some(f32_bytes(&columns))),
                t(&[4, 16], b, None, None),
            ],
            &[0, 1],
            "t",
        );
        cases.push((
            format!("{name} [4, 16] vs [16]"),
            bytes,
            vec![row.clone()],
            kernel,
        ));
    }
    check_all(cases);
}

#[test]
fn int8_comparisons_match_litert_at_every_input() {
    let mut rng = Rng::new(0x0c0a_0862);
    let every: Vec<f64> = (-128..=127).map(f64::from).collect();
    // (input scale, constant's scale): equal, differing, tiny (values merge once rescaled),
    // near 1, and random.
    let mut scales: Vec<(f32, f32)> = vec![
        (0.05, 0.05),
        (0.05, 0.0371),
        (0.001, 0.001),
        (2e-4, 3e-4),
        (0.9, 0.3),
        (0.99, 0.999),
    ];
    for _ in 0..4 {
        scales.push((
            10f64.powf(rng.uniform(-3.0, -0.1)) as f32,
            10f64.powf(rng.uniform(-3.0, -0.1)) as f32,
        ));
    }
    let i8t = TensorType::Int8;
    let b = TensorType::Bool;
    let mut cases = Vec::new();
    for (k, &(s_x, s_c)) in scales.iter().enumerate() {
        let (code, name) = COMPARISONS[k % COMPARISONS.len()];
        let zp = |rng: &mut Rng| (rng.next_u64() % 256) as i64 - 128;
        let (z_x, z_c) = (zp(&mut rng), zp(&mut rng));
        let kernel = format!("{name}I8 (rescaled)");
        // Against a scalar: every input value, the constant at its zero point, at -128 and at
        // the values nearest four inputs' real values (clamped to int8).
        let mut constants = vec![z_c as i8, -128];
        for _ in 0..4 {
            let q = (rng.next_u64() % 256) as i64 - 128;
            let real = (q - z_x) as f64 * f64::from(s_x);
            constants.push(((real / f64::from(s_c)).round() as i64 + z_c).clamp(-128, 127) as i8);
        }
        for c in constants {
            let bytes = op_model(
                code,
                2,
                None,
                vec![
                    t(&[1, 256], i8t, Some((s_x, z_x)), None),
                    t(&[1], i8t, Some((s_c, z_c)), Some(vec![c as u8])),
                    t(&[1, 256], b, None, None),
                ],
                &[0, 1],
                "t",
            );
            cases.push((
                format!("{name} {s_x:e} ({z_x}) vs {c} at {s_c:e} ({z_c})"),
                bytes,
                vec![every.clone()],
                kernel.clone(),
            ));
        }
        // Against a constant row, each comparison at this scale pair.
        let other: Vec<u8> = (0..256).map(|_| rng.next_u64() as u8).collect();
        for (code, name) in COMPARISONS {
            let bytes = op_model(
                code,
                2,
                None,
                vec![
                    t(&[1, 256], i8t, Some((s_x, z_x)), None),
                    t(&[1, 256], i8t, Some((s_c, z_c)), Some(other.clone())),
                    t(&[1, 256], b, None, None),
                ],
                &[0, 1],
                "t",
            );
            cases.push((
                format!("{name} {s_x:e} ({z_x}) vs a row at {s_c:e} ({z_c})"),
                bytes,
                vec![every.clone()],
                format!("{name}I8 (rescaled)"),
            ));
        }
    }
    let n = cases.len();
    let varied = check(cases);
    // A constant beyond the input's range (the -128 case, some clamped ones) gives one value.
    assert!(
        varied * 4 >= n * 3,
        "only {varied} of {n} cases had two output values"
    );
}

#[test]
fn select_v2_matches_litert() {
    let mut rng = Rng::new(0x5e1e_0123);
    let f = TensorType::Float32;
    let b = TensorType::Bool;
    let i8t = TensorType::Int8;
    let conditions: Vec<Vec<f64>> = (0..4)
        .map(|_| (0..64).map(|_| (rng.next_u64() % 2) as f64).collect())
        .collect();
    let xs: Vec<f32> = (0..64).map(|k| k as f32 * 0.5 - 7.0).collect();
    let mut cases = Vec::new();
    // The condition is the graph's input; x a constant row, y a constant scalar.
    let bytes = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[1, 64], b, None, None),
            t(&[1, 64], f, None, Some(f32_bytes(&xs))),
            t(&[1], f, None, Some(f32_bytes(&[-99.5]))),
            t(&[1, 64], f, None, None),
        ],
        &[0, 1, 2],
        "t",
    );
    cases.push((
        "condition input, x row, y scalar".to_string(),
        bytes,
        conditions.clone(),
        "SelectV2 (copy)".to_string(),
    ));
    // x is the graph's input [4, 16]; the condition a constant [16], y a constant [4, 1].
    let condition: Vec<u8> = (0..16).map(|k| u8::from(k % 3 != 0)).collect();
    let bytes = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[16], b, None, Some(condition.clone())),
            t(&[4, 16], f, None, None),
            t(&[4, 1], f, None, Some(f32_bytes(&[1.5, -2.5, 3.5, -4.5]))),
            t(&[4, 16], f, None, None),
        ],
        &[0, 1, 2],
        "t",
    );
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|_| {
            (0..64)
                .map(|_| rng.uniform(-5.0, 5.0) as f32 as f64)
                .collect()
        })
        .collect();
    cases.push((
        "x input [4, 16], condition [16], y [4, 1]".to_string(),
        bytes,
        rows,
        "SelectV2 (copy)".to_string(),
    ));
    // int8: x every value, copied as stored; y a constant of the same quantization.
    let q = Some((0.037f32, -5i64));
    let condition: Vec<u8> = (0..256).map(|k| u8::from(k % 5 < 2)).collect();
    let bytes = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[1, 256], b, None, Some(condition)),
            t(&[1, 256], i8t, q, None),
            t(&[1], i8t, q, Some(vec![77])),
            t(&[1, 256], i8t, q, None),
        ],
        &[0, 1, 2],
        "t",
    );
    cases.push((
        "int8 x input, condition row, y scalar".to_string(),
        bytes,
        vec![(-128..=127).map(f64::from).collect()],
        "SelectV2 (copy)".to_string(),
    ));
    check_all(cases);
}

#[test]
fn cast_and_zeros_like_match_litert() {
    use TensorType as T;
    let mut cases = Vec::new();
    let every_i8: Vec<f64> = (-128..=127).map(f64::from).collect();
    let every_u8: Vec<f64> = (0..=255).map(f64::from).collect();
    let i16s: Vec<f64> = (0..256).map(|k| (k * 257 - 32768) as f64).collect();
    let bools: Vec<f64> = (0..256).map(|k| ((k * 7) % 3 == 0) as u8 as f64).collect();
    let floats: Vec<f64> = (0..256)
        .map(|k| {
            if k % 4 == 0 {
                0.0
            } else {
                (k as f64 - 128.0) * 0.3
            }
        })
        .chain([-0.0])
        .collect();
    let n = floats.len() as i32;
    let pairs: [(T, T, &Vec<f64>, i32); 10] = [
        (T::Bool, T::Float32, &bools, 256),
        (T::Bool, T::Int8, &bools, 256),
        (T::Int8, T::Float32, &every_i8, 256),
        (T::Int8, T::Int16, &every_i8, 256),
        (T::Int8, T::Uint8, &every_i8, 256),
        (T::Int8, T::Bool, &every_i8, 256),
        (T::Uint8, T::Int32, &every_u8, 256),
        (T::Int16, T::Int8, &i16s, 256),
        (T::Int16, T::Float32, &i16s, 256),
        (T::Float32, T::Bool, &floats, n),
    ];
    for (from, to, row, len) in pairs {
        let bytes = op_model(
            CAST,
            1,
            None,
            vec![t(&[1, len], from, None, None), t(&[1, len], to, None, None)],
            &[0],
            "t",
        );
        cases.push((
            format!("CAST {from:?} -> {to:?}"),
            bytes,
            vec![row.clone()],
            "Cast".to_string(),
        ));
    }
    check_all(cases);
    // ZEROS_LIKE's output is all zeros whatever the input.
    let bytes = op_model(
        ZEROS_LIKE,
        1,
        None,
        vec![
            t(&[2, 8], T::Float32, None, None),
            t(&[2, 8], T::Float32, None, None),
        ],
        &[0],
        "t",
    );
    let row: Vec<f64> = (0..16).map(|k| k as f64 - 7.5).collect();
    let run = &litert_batch(&[(bytes.clone(), vec![row.clone()])])[0];
    let m = Model::from_bytes(&bytes).unwrap();
    assert_eq!(m.operator(0).unwrap().kernel(), "ZerosLike");
    let ours = micro_outputs(&bytes, &[row]).unwrap();
    assert_eq!(ours, run.outputs);
    assert_eq!(ours[0], vec![0.0; 16]);
}

#[test]
fn what_the_loader_refuses_is_named() {
    use TensorType as T;
    let cast = op_model(
        CAST,
        1,
        None,
        vec![
            t(&[1, 4], T::Float32, None, None),
            t(&[1, 4], T::Int8, None, None),
        ],
        &[0],
        "t",
    );
    let e = refused(&cast);
    assert!(
        e.contains("op 0 (CAST = 53)") && e.contains("float to integer"),
        "{e}"
    );
    let big_scale = op_model(
        GREATER,
        2,
        None,
        vec![
            t(&[1, 4], T::Int8, Some((1.5, 0)), None),
            t(&[1], T::Int8, Some((0.5, 0)), Some(vec![0])),
            t(&[1, 4], T::Bool, None, None),
        ],
        &[0, 1],
        "t",
    );
    let e = refused(&big_scale);
    assert!(
        e.contains("op 0 (GREATER = 61)") && e.contains("scale in (0, 1)"),
        "{e}"
    );
    let float_out = op_model(
        LESS,
        1,
        None,
        vec![
            t(&[1, 4], T::Float32, None, None),
            t(&[1], T::Float32, None, Some(f32_bytes(&[0.0]))),
            t(&[1, 4], T::Float32, None, None),
        ],
        &[0, 1],
        "t",
    );
    let e = refused(&float_out);
    assert!(
        e.contains("op 0 (LESS = 58)") && e.contains("FLOAT32"),
        "{e}"
    );
    let mixed = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[1, 4], T::Bool, None, None),
            t(&[1, 4], T::Int8, Some((0.5, 0)), Some(vec![1, 2, 3, 4])),
            t(&[1], T::Int8, Some((0.25, 0)), Some(vec![9])),
            t(&[1, 4], T::Int8, Some((0.5, 0)), None),
        ],
        &[0, 1, 2],
        "t",
    );
    let e = refused(&mixed);
    assert!(
        e.contains("op 0 (SELECT_V2 = 123)") && e.contains("one scale"),
        "{e}"
    );
    let two_inputs = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[1, 4], T::Bool, None, None),
            t(&[1, 4], T::Float32, None, Some(f32_bytes(&[1.0; 4]))),
            t(&[1, 4], T::Float32, None, None),
        ],
        &[0, 1],
        "t",
    );
    let e = refused(&two_inputs);
    assert!(e.contains("exactly three inputs"), "{e}");
    let zeros_i8 = op_model(
        ZEROS_LIKE,
        1,
        None,
        vec![
            t(&[1, 4], T::Int8, Some((0.5, 3)), None),
            t(&[1, 4], T::Int8, Some((0.5, 3)), None),
        ],
        &[0],
        "t",
    );
    let e = refused(&zeros_i8);
    assert!(
        e.contains("op 0 (ZEROS_LIKE = 93)") && e.contains("INT8"),
        "{e}"
    );
    let bad_broadcast = op_model(
        SELECT_V2,
        1,
        None,
        vec![
            t(&[1, 3], T::Bool, None, None),
            t(&[1, 4], T::Float32, None, Some(f32_bytes(&[1.0; 4]))),
            t(&[1], T::Float32, None, Some(f32_bytes(&[0.0]))),
            t(&[1, 4], T::Float32, None, None),
        ],
        &[0, 1, 2],
        "t",
    );
    let e = refused(&bad_broadcast);
    assert!(e.contains("do not broadcast"), "{e}");
}
