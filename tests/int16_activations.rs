//! int16 TANH and LOGISTIC (the 16x8 activations) against LiteRT run live, on one-operator
//! models built here with planus: every one of the 65,536 int16 inputs, for power-of-two
//! input scales (TFLite's special case), random scales over the range a calibrated layer
//! gets, and the extremes of the input rescaling; bit for bit. And the refusals, which
//! LiteRT shares: an output scale other than 2^-15, a zero point other than 0. (int16 RELU
//! and RELU6: tests/activations_litert.rs.)

mod convert_support;

use convert_support::{litert, litert_batch, micro_outputs, op_model, Rng, Spec};
use tflite_rs::micro::{Model, ModelError};
use tflite_rs::schema::TensorType;

const LOGISTIC: i32 = 14;
const TANH: i32 = 28;

fn i16_spec(len: i32, scale: f32, zero_point: i64) -> Spec {
    Spec {
        shape: vec![1, len],
        ty: TensorType::Int16,
        quant: Some((scale, zero_point)),
        data: None,
    }
}

/// `code` from int16 at `(scale, zp)` to int16 at `(out_scale, out_zp)`, `len` values.
fn model(code: i32, len: i32, (scale, zp): (f32, i64), (out_scale, out_zp): (f32, i64)) -> Vec<u8> {
    op_model(
        code,
        3,
        None,
        vec![i16_spec(len, scale, zp), i16_spec(len, out_scale, out_zp)],
        &[0],
        "tests/int16_activations.rs",
    )
}

#[test]
fn every_int16_input_matches_litert() {
    let mut scales: Vec<f32> = vec![
        // Power-of-two scales, TFLite's special case for TANH (2^-12, 2^-11) and LOGISTIC
        // (2^-12), and their neighbours.
        1.0 / 4096.0,
        1.0 / 2048.0,
        1.0 / 8192.0,
        1.0 / 1024.0,
        1.0 / 32768.0,
        // The paper network's calibrated layer scales (official 16x8 file).
        1.125_582_7e-4,
        3.966_520_3e-4,
        // Extremes of the rescaling: shift 0 (scale ≥ 4/3), a multiplier near 2^15, the
        // 31-doubling limit never reached, tiny and huge products.
        2.0,
        1.333_333_4,
        0.666_666_7,
        1e-7,
        40.0,
    ];
    let mut rng = Rng::new(0x1616_7a4b);
    for _ in 0..16 {
        // Log-uniform over 10^-6 .. 0.05, what max|x|/32767 gives for |x| from 0.03 to 1600.
        scales.push(10f64.powf(rng.uniform(-6.0, -1.3)) as f32);
    }
    let row: Vec<f64> = (i16::MIN..=i16::MAX).map(f64::from).collect();
    let mut cases = Vec::new();
    for code in [TANH, LOGISTIC] {
        for &s in &scales {
            cases.push((code, s, model(code, 65536, (s, 0), (1.0 / 32768.0, 0))));
        }
    }
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, _, b)| (b.clone(), vec![row.clone()]))
        .collect();
    let runs = litert_batch(&jobs);
    for ((code, s, bytes), run) in cases.iter().zip(&runs) {
        let what = format!(
            "{} input scale {s:e}",
            if *code == TANH { "TANH" } else { "LOGISTIC" }
        );
        assert_eq!(run.input_dtype, "int16", "{what}");
        let ours = micro_outputs(bytes, std::slice::from_ref(&row))
            .unwrap_or_else(|e| panic!("{what}: {e:?}"));
        let mismatches: Vec<(f64, f64, f64)> = row
            .iter()
            .zip(&run.outputs[0])
            .zip(&ours[0])
            .filter(|((_, a), b)| a != b)
            .map(|((x, a), b)| (*x, *a, *b))
            .collect();
        assert!(
            mismatches.is_empty(),
            "{what}: {} of 65,536 inputs differ from LiteRT, first (x, LiteRT, ours): {:?}",
            mismatches.len(),
            &mismatches[..mismatches.len().min(4)]
        );
    }
}

#[test]
fn litert_s_requirements_are_refused_naming_the_tensor() {
    let reason = |code, input, output| {
        let bytes = model(code, 4, input, output);
        let found = match Model::from_bytes(&bytes) {
            Err(ModelError::BadQuantization { tensor, reason }) => (tensor, reason),
            other => panic!("{input:?} → {output:?}: {other:?}"),
        };
        found
    };
    for code in [TANH, LOGISTIC] {
        for (input, output, tensor, want) in [
            ((1e-3, 0), (1.0 / 65536.0, 0), 1, "scale is not 2^-15"),
            ((1e-3, 0), (3e-5, 0), 1, "scale is not 2^-15"),
            ((1e-3, 0), (1.0 / 32768.0, 5), 1, "zero point is not 0"),
            ((1e-3, 3), (1.0 / 32768.0, 0), 0, "zero point is not 0"),
        ] {
            let (t, r) = reason(code, input, output);
            assert_eq!(t, tensor, "{input:?} → {output:?}");
            assert!(r.starts_with(want), "{input:?} → {output:?}: {r}");
            // LiteRT refuses the same files at allocation.
            let bytes = model(code, 4, input, output);
            let refused = std::panic::catch_unwind(|| litert(&bytes, &[vec![0.0; 4]])).is_err();
            assert!(refused, "LiteRT ran {input:?} → {output:?}");
        }
        // A scale whose multiplier leaves i32: refused here (TFLite's conversion of it is
        // undefined behaviour).
        let (t, r) = reason(code, (3e5, 0), (1.0 / 32768.0, 0));
        assert_eq!(t, 0);
        assert!(
            r.contains("TFLite's int16 TANH and LOGISTIC rescale"),
            "{r}"
        );
    }
}
