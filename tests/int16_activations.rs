//! int16 TANH and LOGISTIC (the 16x8 activations) against LiteRT run live, on one-operator
//! models built here with planus: every one of the 65,536 int16 inputs, for power-of-two
//! input scales (TFLite's special case), random scales over the range a calibrated layer
//! gets, and the extremes of the input rescaling; bit for bit. And the refusals, which
//! LiteRT shares: an output scale other than 2^-15, a zero point other than 0. (int16 RELU
//! and RELU6: tests/activations_litert.rs.)

mod convert_support;

use convert_support::{litert, litert_batch, micro_outputs, op_model, Rng, Spec};
use tflite_rs::micro::{Model, ModelError};
use tflite_rs::schema::{BuiltinOptions, GeluOptions, TensorType};

const LOGISTIC: i32 = 14;
const TANH: i32 = 28;
const EXP: i32 = 47;
const LOG: i32 = 73;
const GELU: i32 = 150;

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

/// Our outputs of `bytes` on `row`, asserted equal to LiteRT's (`litert`) at every input.
fn same_as_litert(what: &str, bytes: &[u8], row: &[f64], litert: &[f64]) -> Vec<f64> {
    let ours = micro_outputs(bytes, &[row.to_vec()])
        .unwrap_or_else(|e| panic!("{what}: {e:?}"))
        .remove(0);
    let mismatches: Vec<(f64, f64, f64)> = row
        .iter()
        .zip(litert)
        .zip(&ours)
        .filter(|((_, a), b)| a != b)
        .map(|((x, a), b)| (*x, *a, *b))
        .collect();
    assert!(
        mismatches.is_empty(),
        "{what}: {} of {} inputs differ from LiteRT, first (x, LiteRT, ours): {:?}",
        mismatches.len(),
        row.len(),
        &mismatches[..mismatches.len().min(4)]
    );
    ours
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
        same_as_litert(&what, bytes, &row, &run.outputs[0]);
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

/// int16 EXP, LOG and GELU (both forms), what TF's 16x8 softplus, mish and gelu become:
/// LiteRT's 513-entry table of the float function over the input's range, interpolated, at
/// every int16 input for scale pairs around what calibration gives (LOG's negative half,
/// where the table holds NaN's conversion, included); bit for bit, and the loader's kernel the
/// table one.
#[test]
fn int16_exp_log_gelu_match_litert_at_every_input() {
    let mut rng = Rng::new(0x1616_0e47);
    let row: Vec<f64> = (i16::MIN..=i16::MAX).map(f64::from).collect();
    let mut cases = Vec::new();
    for (k, code) in [EXP, LOG, GELU, GELU]
        .into_iter()
        .cycle()
        .take(24)
        .enumerate()
    {
        // Inputs over ±0.3 to ±40 (EXP to ±10: its outputs must stay in range).
        let reach = 10f64.powf(rng.uniform(-0.5, if code == EXP { 1.0 } else { 1.6 }));
        let s_in = (reach / 32767.0) as f32;
        let out_reach = match code {
            EXP => reach.exp() * rng.uniform(0.6, 1.5),
            LOG => reach.ln().abs().max(1.0) * rng.uniform(1.0, 12.0),
            _ => reach * rng.uniform(0.7, 1.5),
        };
        let s_out = (out_reach / 32767.0) as f32;
        let approximate = k % 4 == 3;
        let opts = (code == GELU)
            .then(|| BuiltinOptions::GeluOptions(Box::new(GeluOptions { approximate })));
        let bytes = op_model(
            code,
            if code == GELU { 1 } else { 2 },
            opts,
            vec![i16_spec(65536, s_in, 0), i16_spec(65536, s_out, 0)],
            &[0],
            "tests/int16_activations.rs",
        );
        let name = match code {
            EXP => "EXP",
            LOG => "LOG",
            _ if approximate => "GELU (tanh form)",
            _ => "GELU",
        };
        cases.push((format!("int16 {name} {s_in:e} -> {s_out:e}"), bytes));
    }
    let jobs: Vec<_> = cases
        .iter()
        .map(|(_, b)| (b.clone(), vec![row.clone()]))
        .collect();
    for ((what, bytes), run) in cases.iter().zip(litert_batch(&jobs)) {
        let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(
            m.operator(0).unwrap().kernel(),
            "LutI16 (513-entry table)",
            "{what}"
        );
        let ours = same_as_litert(what, bytes, &row, &run.outputs[0]);
        let distinct: std::collections::BTreeSet<i64> = ours.iter().map(|&v| v as i64).collect();
        assert!(distinct.len() > 1000, "{what}: {} outputs", distinct.len());
    }
    // A non-zero zero point is refused, as LiteRT refuses it.
    let bytes = op_model(
        EXP,
        2,
        None,
        vec![i16_spec(4, 1e-3, 3), i16_spec(4, 1e-3, 0)],
        &[0],
        "tests/int16_activations.rs",
    );
    assert!(matches!(
        Model::from_bytes(&bytes),
        Err(ModelError::BadQuantization { tensor: 0, .. })
    ));
}
