//! What the official converter writes for Keras' `LayerNormalization` (MEAN over the units,
//! SQUARED_DIFFERENCE, MEAN, ADD, RSQRT, MUL, SUB, MUL), against LiteRT run live on one-operator
//! models built here with planus, bit for bit:
//! - float32 (float32 and int8-weights files): MEAN over the innermost axes (one, two, all but
//!   the first), with and without `keep_dims`, on rows whose sum depends on its order (values
//!   from 10^-3 to 10^6, both signs); SQUARED_DIFFERENCE against a `[1, 1]` column (the mean),
//!   a row and a broadcast row; RSQRT on a sweep of positive values from 10^-30 to 10^30;
//! - int8 (TF's full-integer files), at every input value: MEAN for equal and differing
//!   quantizations, SQUARED_DIFFERENCE against a column and a row, RSQRT, and SQRT (what an
//!   int8 `tf.sqrt` becomes); a root of a value below its zero point fails the invoke, as in
//!   LiteRT.
//!
//! Axes the kernel does not take (not the innermost, repeated, out of range, not constant), an
//! int8 MEAN into a float and a SQUARED_DIFFERENCE whose output multiplier TFLite aborts on are
//! refused by name.

mod convert_support;

use convert_support::{f32_bytes, litert_batch, micro_outputs, op_model, refused, Rng, Spec};
use tflite_rs::micro::Model;
use tflite_rs::schema::TensorType;

const MEAN: i32 = 40;
const RSQRT: i32 = 76;
const SQRT: i32 = 75;
const SQUARED_DIFFERENCE: i32 = 99;

fn t(shape: &[i32], ty: TensorType, data: Option<Vec<u8>>) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty,
        quant: None,
        data,
    }
}

fn f32s(shape: &[i32]) -> Spec {
    t(shape, TensorType::Float32, None)
}

/// An int8 tensor with one scale and zero point.
fn i8s(shape: &[i32], quant: Option<(f32, i64)>) -> Spec {
    Spec {
        shape: shape.to_vec(),
        ty: TensorType::Int8,
        quant,
        data: None,
    }
}

/// A constant int8 tensor.
fn i8c(shape: &[i32], quant: (f32, i64), values: Vec<i8>) -> Spec {
    Spec {
        data: Some(values.iter().map(|&v| v as u8).collect()),
        ..i8s(shape, Some(quant))
    }
}

/// Scale and zero-point pairs for int8 tensors: the ones TF's LayerNormalization file has and
/// spread ones (`seed` picks them).
fn int8_quants(seed: u64, n: usize) -> Vec<(f32, i64)> {
    let mut rng = Rng::new(seed);
    let mut q = vec![
        (7.0724464e-3, -128),
        (1.2191774e-3, -128),
        (9.543475e-3, -128),
        (6.601705e-4, -128),
        (0.05, 3),
    ];
    while q.len() < n {
        let scale = 10f64.powf(rng.uniform(-4.0, 0.0)) as f32;
        q.push((scale, (rng.next_u64() % 256) as i64 - 128));
    }
    q
}

/// Every int8 value once, shuffled into rows of `width`.
fn every_i8_rows(rng: &mut Rng, width: usize) -> Vec<Vec<f64>> {
    let mut v: Vec<f64> = (-128..=127).map(f64::from).collect();
    for k in (1..v.len()).rev() {
        v.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
    }
    v.chunks(width).map(<[f64]>::to_vec).collect()
}

fn axes(a: &[i32]) -> Spec {
    let bytes = a.iter().flat_map(|x| x.to_le_bytes()).collect();
    t(&[a.len() as i32], TensorType::Int32, Some(bytes))
}

/// Values whose float32 sum depends on the order: magnitudes from 10^-3 to 10^6, both signs.
fn wide_row(rng: &mut Rng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let v = 10f64.powf(rng.uniform(-3.0, 6.0));
            (if rng.next_u64().is_multiple_of(2) {
                v
            } else {
                -v
            }) as f32 as f64
        })
        .collect()
}

/// One case: what it is, the model, its input rows, and the kernel the loader must pick.
type Case = (String, Vec<u8>, Vec<Vec<f64>>, &'static str);

/// [`check`] for int8 cases, which must also not all give one output value (a case whose
/// outputs are all one value proves little).
fn check_varied(cases: Vec<Case>) {
    for (what, bytes, rows, _) in &cases {
        let ours = micro_outputs(bytes, rows).unwrap();
        let mut values: Vec<i64> = ours.iter().flatten().map(|&v| v as i64).collect();
        values.sort_unstable();
        values.dedup();
        assert!(values.len() >= 2, "{what}: every output is {values:?}");
    }
    check(cases);
}

/// Runs each case in LiteRT and here: the kernel named, every output identical as f32 bits.
fn check(cases: Vec<Case>) {
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, b, rows, _)| (b.clone(), rows.clone()))
        .collect();
    for ((what, bytes, rows, kernel), run) in cases.iter().zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(m.operator(0).unwrap().kernel(), *kernel, "{what}");
        let ours = micro_outputs(bytes, rows).unwrap();
        for (r, (a, b)) in ours.iter().zip(&run.outputs).enumerate() {
            let bits = |v: &[f64]| v.iter().map(|&x| (x as f32).to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a), bits(b), "{what}: row {r} differs from LiteRT");
        }
    }
}

#[test]
fn mean_matches_litert() {
    let mut rng = Rng::new(0x3ea0_0040);
    let mut cases = Vec::new();
    // (input shape, axes, output shape)
    // The last four: a middle axis (a pooling over a sequence), the outermost one, and
    // litert-torch's LayerNormalization over [0, 2] of [1, 1, n] and [1, 4, 16] over [0, 1].
    let shapes: [(&[i32], &[i32], &[i32]); 10] = [
        (&[1, 16], &[-1], &[1, 1]),
        (&[1, 64], &[1], &[1, 1]),
        (&[4, 16], &[1], &[4]),
        (&[2, 3, 8], &[-1], &[2, 3, 1]),
        (&[2, 3, 8], &[1, 2], &[2, 1, 1]),
        (&[2, 3, 8], &[2, -2], &[2]),
        (&[2, 3, 8], &[1], &[2, 8]),
        (&[2, 3, 8], &[0], &[1, 3, 8]),
        (&[1, 1, 64], &[0, 2], &[1]),
        (&[1, 4, 16], &[0, 1], &[16]),
    ];
    for (input, ax, output) in shapes {
        let n: i32 = input.iter().product();
        let rows: Vec<Vec<f64>> = (0..4).map(|_| wide_row(&mut rng, n as usize)).collect();
        let bytes = op_model(
            MEAN,
            1,
            None,
            vec![f32s(input), axes(ax), f32s(output)],
            &[0, 1],
            "t",
        );
        cases.push((
            format!("MEAN {input:?} over {ax:?}"),
            bytes,
            rows,
            "MeanF32",
        ));
    }
    check(cases);
}

#[test]
fn squared_difference_and_rsqrt_match_litert() {
    let mut rng = Rng::new(0x5d1f_0099);
    let mut cases = Vec::new();
    let column = Some(f32_bytes(&[0.3125]));
    let row: Vec<f32> = (0..16).map(|k| k as f32 * 0.37 - 2.9).collect();
    for (what, other) in [
        ("a [1, 1] column", t(&[1, 1], TensorType::Float32, column)),
        (
            "a row",
            t(&[1, 16], TensorType::Float32, Some(f32_bytes(&row))),
        ),
        (
            "a [16] row",
            t(&[16], TensorType::Float32, Some(f32_bytes(&row))),
        ),
    ] {
        let bytes = op_model(
            SQUARED_DIFFERENCE,
            1,
            None,
            vec![f32s(&[1, 16]), other, f32s(&[1, 16])],
            &[0, 1],
            "t",
        );
        let rows: Vec<Vec<f64>> = (0..4).map(|_| wide_row(&mut rng, 16)).collect();
        cases.push((
            format!("SQUARED_DIFFERENCE against {what}"),
            bytes,
            rows,
            "SquaredDifferenceF32",
        ));
    }
    let sweep: Vec<f64> = (0..600)
        .map(|k| 10f64.powf(-30.0 + 60.0 * f64::from(k) / 600.0) as f32 as f64)
        .chain((0..200).map(|_| rng.uniform(0.0, 4.0) as f32 as f64))
        .collect();
    let n = sweep.len() as i32;
    let bytes = op_model(
        RSQRT,
        1,
        None,
        vec![f32s(&[1, n]), f32s(&[1, n])],
        &[0],
        "t",
    );
    cases.push(("RSQRT".into(), bytes, vec![sweep], "UnaryF32"));
    check(cases);
}

#[test]
fn what_the_kernels_do_not_take_is_named() {
    let mean = |input: &[i32], ax: &[i32], output: &[i32]| {
        refused(&op_model(
            MEAN,
            1,
            None,
            vec![f32s(input), axes(ax), f32s(output)],
            &[0, 1],
            "t",
        ))
    };
    // Two reduced axes with a kept one between them.
    let e = mean(&[2, 3, 8], &[0, 2], &[3]);
    assert!(
        e.contains("op 0 (MEAN = 40)") && e.contains("adjacent axes"),
        "{e}"
    );
    let e = mean(&[1, 16], &[1, -1], &[1, 1]);
    assert!(e.contains("named twice"), "{e}");
    let e = mean(&[1, 16], &[2], &[1, 1]);
    assert!(e.contains("outside the input's rank"), "{e}");
    let e = mean(&[1, 16], &[1], &[1, 2]);
    assert!(e.contains("one per reduced row"), "{e}");
    // The axes as the graph's input: not a constant.
    let e = refused(&op_model(
        MEAN,
        1,
        None,
        vec![
            t(&[1, 16], TensorType::Float32, Some(f32_bytes(&[0.0; 16]))),
            t(&[1], TensorType::Int32, None),
            f32s(&[1, 1]),
        ],
        &[0, 1],
        "t",
    ));
    assert!(e.contains("op 0 (MEAN = 40)"), "{e}");
    // An int8 MEAN into a float output: not a form TFLite has.
    let q = Some((0.05f32, 3i64));
    let e = refused(&op_model(
        MEAN,
        2,
        None,
        vec![i8s(&[1, 16], q), axes(&[1]), f32s(&[1, 1])],
        &[0, 1],
        "t",
    ));
    assert!(e.contains("op 0 (MEAN = 40)") && e.contains("INT8"), "{e}");
    // The output multiplier (2·max(s_a, s_b))² / (2^14 · s_out) at 1 or more, where TFLite's
    // Prepare aborts.
    let e = refused(&op_model(
        SQUARED_DIFFERENCE,
        2,
        None,
        vec![
            i8s(&[1, 4], Some((0.5, 0))),
            i8c(&[1, 1], (0.5, 0), vec![7]),
            i8s(&[1, 4], Some((1e-5, 0))),
        ],
        &[0, 1],
        "t",
    ));
    assert!(
        e.contains("op 0 (SQUARED_DIFFERENCE = 99)") && e.contains("not below 1"),
        "{e}"
    );
}

#[test]
fn int8_mean_matches_litert() {
    let mut rng = Rng::new(0x3ea0_0008);
    let quants = int8_quants(0x3ea0_1008, 24);
    let mut cases = Vec::new();
    for (k, &q_in) in quants.iter().enumerate() {
        // The same quantization (TFLite's integer division), the next pair's and this one's
        // scale with another zero point.
        for q_out in [
            q_in,
            quants[(k + 1) % quants.len()],
            (q_in.0 * 0.37, -q_in.1 / 2),
        ] {
            // Rows of the innermost axis, or (every third pair) of the middle axis of
            // [1, 16, 4], a pooling over 16 steps of 4 channels.
            let (input, ax, output): (&[i32], &[i32], &[i32]) = match k % 3 {
                0 => (&[1, 64], &[-1], &[1, 1]),
                1 => (&[4, 16], &[-1], &[4, 1]),
                _ => (&[1, 16, 4], &[1], &[1, 4]),
            };
            let bytes = op_model(
                MEAN,
                2,
                None,
                vec![i8s(input, Some(q_in)), axes(ax), i8s(output, Some(q_out))],
                &[0, 1],
                "t",
            );
            // Every value four times, and rows near the extremes (the clamp).
            let mut rows = every_i8_rows(&mut rng, 64);
            rows.push(vec![127.0; 64]);
            rows.push(vec![-128.0; 64]);
            rows.push((0..64).map(|j| f64::from(120 - (j % 9))).collect());
            cases.push((
                format!("int8 MEAN {q_in:?} -> {q_out:?}"),
                bytes,
                rows,
                "MeanI8",
            ));
        }
    }
    check_varied(cases);
}

#[test]
fn int8_squared_difference_matches_litert() {
    let mut rng = Rng::new(0x5d1f_0008);
    let quants = int8_quants(0x5d1f_1008, 20);
    let mut cases = Vec::new();
    for (k, &qa) in quants.iter().enumerate() {
        let qb = quants[(k + 3) % quants.len()];
        // b's values within 24 steps of its zero point; the output scale spans the largest
        // square (both extremes apart) over 250 steps, times 1/2, 1 or 2 (so some saturate).
        let near = |j: usize| (qb.1 as i32 + (j as i32 * 7 + k as i32) % 49 - 24).clamp(-128, 127);
        let span = qa.0 * 255.0 + qb.0 * 48.0;
        let factor = [0.5f32, 1.0, 2.0][k % 3];
        let zp_out = if k % 4 == 0 { -20 } else { -128 };
        let q_out = (span * span / 250.0 * factor, zp_out);
        let column = i8c(&[1, 1], qb, vec![near(0) as i8]);
        let row = i8c(&[1, 64], qb, (0..64).map(|j| near(j) as i8).collect());
        for (what, other) in [("a [1, 1] column", column), ("a row", row)] {
            let bytes = op_model(
                SQUARED_DIFFERENCE,
                2,
                None,
                vec![i8s(&[1, 64], Some(qa)), other, i8s(&[1, 64], Some(q_out))],
                &[0, 1],
                "t",
            );
            cases.push((
                format!("int8 SQUARED_DIFFERENCE {qa:?} against {what} {qb:?} -> {q_out:?}"),
                bytes,
                every_i8_rows(&mut rng, 64),
                "SquaredDifferenceI8",
            ));
        }
    }
    check_varied(cases);
}

#[test]
fn int8_rsqrt_and_sqrt_match_litert() {
    let mut cases = Vec::new();
    let quants = int8_quants(0x76a0_0008, 24);
    for (k, &(s_in, _)) in quants.iter().enumerate() {
        // The input's zero point at −128, so that every value is defined, and at a value
        // that leaves the upper half.
        let zp_in = if k % 2 == 0 { -128 } else { -1 };
        let q_in = (s_in, zp_in);
        let lowest = zp_in as i32;
        let row: Vec<f64> = (lowest..=127).map(f64::from).collect();
        let n = row.len() as i32;
        // 1/√s_in (at one step above the zero point) over 255 steps, times 1/2, 1 or 2.
        let top = 1.0 / s_in.sqrt();
        let rsqrt_out = (
            top / 255.0 * [0.5f32, 1.0, 2.0][k % 3],
            -128 + (k as i64 % 5),
        );
        let bytes = op_model(
            RSQRT,
            2,
            None,
            vec![i8s(&[1, n], Some(q_in)), i8s(&[1, n], Some(rsqrt_out))],
            &[0],
            "t",
        );
        cases.push((
            format!("int8 RSQRT {q_in:?} -> {rsqrt_out:?}"),
            bytes,
            vec![row.clone()],
            "RsqrtI8",
        ));
        let sqrt_out = ((s_in * 255.0).sqrt() / 200.0, -100 + k as i64);
        let bytes = op_model(
            SQRT,
            2,
            None,
            vec![i8s(&[1, n], Some(q_in)), i8s(&[1, n], Some(sqrt_out))],
            &[0],
            "t",
        );
        cases.push((
            format!("int8 SQRT {q_in:?} -> {sqrt_out:?}"),
            bytes,
            vec![row],
            "SqrtI8",
        ));
    }
    check_varied(cases);
}

#[test]
fn an_int8_root_of_a_negative_value_fails_the_invoke() {
    use tflite_rs::micro::{Interpreter, InterpreterError};
    for (code, name) in [(RSQRT, "RSQRT"), (SQRT, "SQRT")] {
        let bytes = op_model(
            code,
            2,
            None,
            vec![
                i8s(&[1, 4], Some((0.01, 5))),
                i8s(&[1, 4], Some((0.02, -128))),
            ],
            &[0],
            "t",
        );
        let model = Model::from_bytes(&bytes).unwrap();
        let mut arena = vec![0u8; model.arena_size()];
        let mut interp = Interpreter::new(&model, &mut arena).unwrap();
        interp
            .input_i8_mut(0)
            .unwrap()
            .copy_from_slice(&[9, 5, 4, 100]);
        let e = interp.invoke().unwrap_err();
        assert!(
            matches!(e, InterpreterError::NegativeRoot { op: 0, .. }),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(
            text.contains(&format!("op 0 ({name})")) && text.contains("below its zero point"),
            "{text}"
        );
        // At the zero point and above, it runs.
        interp
            .input_i8_mut(0)
            .unwrap()
            .copy_from_slice(&[9, 5, 5, 100]);
        interp.invoke().unwrap();
    }
}
