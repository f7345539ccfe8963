//! What the official converter writes for Keras' `LayerNormalization` in float32 and int8-weights
//! files (MEAN over the units, SQUARED_DIFFERENCE, MEAN, ADD, RSQRT, MUL, SUB, MUL), against
//! LiteRT run live on one-operator models built here with planus, bit for bit:
//! - MEAN over the innermost axes (one, two, all but the first), with and without `keep_dims`,
//!   on rows whose sum depends on its order (values from 10^-3 to 10^6, both signs);
//! - SQUARED_DIFFERENCE against a `[1, 1]` column (the mean), a row and a broadcast row;
//! - RSQRT on a sweep of positive values from 10^-30 to 10^30.
//!
//! The int8 forms TF writes in its full-integer files are refused by name, and so are axes the
//! kernel does not take (not the innermost, repeated, out of range, not constant).

mod convert_support;

use convert_support::{f32_bytes, litert_batch, micro_outputs, op_model, refused, Rng, Spec};
use tflite_rs::micro::Model;
use tflite_rs::schema::TensorType;

const MEAN: i32 = 40;
const RSQRT: i32 = 76;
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
    let shapes: [(&[i32], &[i32], &[i32]); 6] = [
        (&[1, 16], &[-1], &[1, 1]),
        (&[1, 64], &[1], &[1, 1]),
        (&[4, 16], &[1], &[4]),
        (&[2, 3, 8], &[-1], &[2, 3, 1]),
        (&[2, 3, 8], &[1, 2], &[2, 1, 1]),
        (&[2, 3, 8], &[2, -2], &[2]),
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
    let e = mean(&[2, 3, 8], &[1], &[2, 8]);
    assert!(
        e.contains("op 0 (MEAN = 40)") && e.contains("innermost"),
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
    // int8 forms, which TF writes in its full-integer files.
    let q = Some((0.05f32, 3i64));
    let i8s = |shape: &[i32]| Spec {
        shape: shape.to_vec(),
        ty: TensorType::Int8,
        quant: q,
        data: None,
    };
    let e = refused(&op_model(
        MEAN,
        2,
        None,
        vec![i8s(&[1, 16]), axes(&[1]), i8s(&[1, 1])],
        &[0, 1],
        "t",
    ));
    assert!(e.contains("op 0 (MEAN = 40)") && e.contains("INT8"), "{e}");
    let e = refused(&op_model(
        RSQRT,
        2,
        None,
        vec![i8s(&[1, 4]), i8s(&[1, 4])],
        &[0],
        "t",
    ));
    assert!(e.contains("op 0 (RSQRT = 76)") && e.contains("INT8"), "{e}");
    let mut c = i8s(&[1, 1]);
    c.data = Some(vec![7]);
    let e = refused(&op_model(
        SQUARED_DIFFERENCE,
        2,
        None,
        vec![i8s(&[1, 4]), c, i8s(&[1, 4])],
        &[0, 1],
        "t",
    ));
    assert!(
        e.contains("op 0 (SQUARED_DIFFERENCE = 99)") && e.contains("INT8"),
        "{e}"
    );
}
