//! SQUEEZE and EXPAND_DIMS, the shape-only operators other converters write where TF's writes a
//! RESHAPE (onnx2tf for ONNX's Squeeze and Unsqueeze, TF for `tf.expand_dims`): one-operator
//! models built here with planus, run by LiteRT live and here, every output identical; outputs
//! whose static shape is not the one TFLite computes refused by name.

mod convert_support;

use convert_support::{
    f32_spec as f32s, i8_spec, litert_batch, micro_outputs, op_model, refused, Rng, Spec,
};
use tflite_rs::micro::Model;
use tflite_rs::schema::TensorType;

const SQUEEZE: i32 = 43;
const EXPAND_DIMS: i32 = 70;

/// A constant int32 axis.
fn axis(a: i32) -> Spec {
    Spec {
        ty: TensorType::Int32,
        data: Some(a.to_le_bytes().to_vec()),
        ..f32s(&[1])
    }
}

fn i8s(shape: &[i32]) -> Spec {
    i8_spec(shape, 0.05, -3)
}

/// A SQUEEZE of `x` into `out`.
fn squeeze(x: Spec, out: Spec) -> Vec<u8> {
    op_model(SQUEEZE, 1, None, vec![x, out], &[0], "t")
}

/// An EXPAND_DIMS of `x` at `axis` into `out`.
fn expand_dims(x: Spec, axis: Spec, out: Spec) -> Vec<u8> {
    op_model(EXPAND_DIMS, 1, None, vec![x, axis, out], &[0, 1], "t")
}

/// (what, model) pairs: SQUEEZE of every length-1 axis (no options) and EXPAND_DIMS at a
/// positive and a negative axis, float32 and int8.
fn cases() -> Vec<(&'static str, Vec<u8>)> {
    vec![
        (
            "SQUEEZE float32 [1, 1, 6] -> [6]",
            squeeze(f32s(&[1, 1, 6]), f32s(&[6])),
        ),
        (
            "SQUEEZE int8 [1, 6, 1] -> [6]",
            squeeze(i8s(&[1, 6, 1]), i8s(&[6])),
        ),
        (
            "EXPAND_DIMS float32 [6] axis 0 -> [1, 6]",
            expand_dims(f32s(&[6]), axis(0), f32s(&[1, 6])),
        ),
        (
            "EXPAND_DIMS int8 [1, 6] axis -1 -> [1, 6, 1]",
            expand_dims(i8s(&[1, 6]), axis(-1), i8s(&[1, 6, 1])),
        ),
    ]
}

#[test]
fn squeeze_and_expand_dims_match_litert() {
    let mut rng = Rng::new(0x5a0e_e2e0);
    let cases = cases();
    let jobs: Vec<_> = cases
        .iter()
        .map(|(what, bytes)| {
            let int8 = what.contains("int8");
            let rows: Vec<Vec<f64>> = (0..8)
                .map(|_| {
                    (0..6)
                        .map(|_| {
                            if int8 {
                                (rng.next_u64() % 256) as f64 - 128.0
                            } else {
                                rng.uniform(-1e3, 1e3) as f32 as f64
                            }
                        })
                        .collect()
                })
                .collect();
            (bytes.clone(), rows)
        })
        .collect();
    for ((what, bytes), (run, (_, rows))) in cases.iter().zip(litert_batch(&jobs).iter().zip(&jobs))
    {
        let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(m.operator(0).unwrap().kernel(), "Reshape (copy)", "{what}");
        let ours = micro_outputs(bytes, rows).unwrap();
        let bits = |v: &[Vec<f64>]| -> Vec<Vec<u32>> {
            v.iter()
                .map(|r| r.iter().map(|&x| (x as f32).to_bits()).collect())
                .collect()
        };
        assert_eq!(bits(&ours), bits(&run.outputs), "{what}");
        // A copy: the outputs are the inputs.
        assert_eq!(bits(&ours), bits(rows), "{what}");
    }
}

#[test]
fn a_shape_tflite_would_not_compute_is_refused() {
    let e = refused(&squeeze(f32s(&[1, 6]), f32s(&[2, 3])));
    assert!(
        e.contains("op 0 (SQUEEZE = 43)") && e.contains("lengths of 1 removed"),
        "{e}"
    );
    // The 1 at the wrong place for the axis.
    let e = refused(&expand_dims(f32s(&[6]), axis(0), f32s(&[6, 1])));
    assert!(
        e.contains("op 0 (EXPAND_DIMS = 70)") && e.contains("inserted at the axis"),
        "{e}"
    );
    // The axis as a graph input: not a constant.
    let x = Spec {
        data: Some(vec![0; 24]),
        ..f32s(&[6])
    };
    let graph_axis = Spec {
        ty: TensorType::Int32,
        ..f32s(&[1])
    };
    let e = refused(&expand_dims(x, graph_axis, f32s(&[1, 6])));
    assert!(e.contains("op 0 (EXPAND_DIMS = 70)"), "{e}");
}
