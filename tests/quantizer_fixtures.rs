//! A second converter: Google's AI Edge Quantizer (fixtures/make_quantizer.py) applied to the
//! official float32 files. Its weight-only recipe keeps int8 weights behind a per-channel
//! DEQUANTIZE, which TF's converter never writes; its dynamic and static recipes give hybrid
//! and full-int8 files. Each runs with the kernels its recipe implies and gives LiteRT's
//! outputs bit for bit (the paper's network; the small MLPs' float TANH/LOGISTIC are checked
//! to TFLite's tolerance by tests/interpreter_fixtures.rs). Per-channel DEQUANTIZE is then
//! taken where the quantizer does not go, by editing its file: zero points per channel
//! (the int8 extremes included), channels along the input dimension, one scale with an
//! extreme zero point, against LiteRT run live; bad scales and zero points are refused with
//! the tensor named.

mod convert_support;

use std::path::PathBuf;

use convert_support::{litert_batch, micro_outputs, read_owned, root, write_owned, Rng};
use tflite_rs::micro::{Model, ModelError};
use tflite_rs::schema;

const DEQUANTIZE: i32 = 6;

fn quantizer_file(name: &str) -> Vec<u8> {
    let path: PathBuf = root().join("fixtures/models/quantizer").join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The kernels chosen for each operator, in order.
fn kernels(bytes: &[u8]) -> Vec<&'static str> {
    let model = Model::from_bytes(bytes).unwrap();
    (0..model.operator_count())
        .map(|i| model.operator(i).unwrap().kernel())
        .collect()
}

/// Targets on the authors' grid and between its points, as the network's six inputs.
fn kinematics_rows() -> Vec<Vec<f64>> {
    let mut rng = Rng::new(0x5eed_2026);
    (0..48)
        .map(|k| {
            let (w, l, h) = (
                rng.uniform(1.0, 6.5),
                rng.uniform(1.0, 6.5),
                rng.uniform(1.0, 6.5),
            );
            let mut p = [
                rng.uniform(0.0, w),
                rng.uniform(0.0, l),
                rng.uniform(0.0, h),
            ];
            if k % 3 == 0 {
                p = p.map(|v: f64| (2.0 * v).round() / 2.0);
            }
            vec![p[0], p[1], p[2], w, l, h]
        })
        .collect()
}

/// Rows as f32, how outputs are compared: serde_json reads a decimal to the nearest f64
/// only within an ulp, which rounding to f32 removes.
fn f32s(rows: &[Vec<f64>]) -> Vec<Vec<f32>> {
    rows.iter()
        .map(|r| r.iter().map(|&v| v as f32).collect())
        .collect()
}

fn expected_rows(name: &str) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let text = String::from_utf8(quantizer_file(&format!("{name}.expected.json"))).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = |k: &str| -> Vec<Vec<f64>> {
        serde_json::from_value(v[k].clone()).unwrap_or_else(|e| panic!("{name} {k}: {e}"))
    };
    (rows("inputs"), rows("outputs"))
}

/// Every file the script wrote is listed in its manifest with its length, and runs.
#[test]
fn the_manifest_lists_every_file() {
    let text = String::from_utf8(quantizer_file("MANIFEST.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let files = v["files"].as_object().unwrap();
    assert_eq!(files.len(), 11, "3 official sources × 3 recipes, ours × 2");
    for (name, meta) in files {
        let bytes = quantizer_file(name);
        assert_eq!(
            bytes.len() as u64,
            meta["bytes"].as_u64().unwrap(),
            "{name}"
        );
        Model::from_bytes(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// Each recipe gets the kernels it implies, and the paper's network gives LiteRT's outputs
/// exactly on the stored rows.
#[test]
fn each_recipe_runs_its_kernels_and_matches_litert_exactly() {
    let per_channel = "DequantizeI8ToF32 (per-channel)";
    for (recipe, want) in [
        ("weight_only_wi8_afp32", per_channel),
        (
            "dynamic_wi8_afp32",
            "FcHybridI8 (per-channel, symmetric inputs)",
        ),
        ("static_wi8_ai8", "FcI8 (per-channel)"),
    ] {
        for model in ["kinematics", "mlp_a", "mlp_b", "ours_kinematics"] {
            let name = format!("{model}_{recipe}");
            if model.starts_with("ours") && recipe.starts_with("static") {
                continue; // no SignatureDef in our files, which its calibration needs
            }
            let bytes = quantizer_file(&format!("{name}.tflite"));
            let k = kernels(&bytes);
            assert!(k.contains(&want), "{name}: {k:?}");
            if recipe.starts_with("weight_only") {
                // One DEQUANTIZE per layer's weights; every layer a float FC.
                let fc = k.iter().filter(|&&n| n == "FcF32").count();
                let dq = k.iter().filter(|&&n| n == per_channel).count();
                assert!(fc >= 2 && dq == fc, "{name}: {k:?}");
            }
        }
        if recipe.starts_with("static") {
            continue; // int8 input: tests/interpreter_fixtures.rs compares it exactly
        }
        for name in [
            format!("kinematics_{recipe}"),
            format!("ours_kinematics_{recipe}"),
        ] {
            let (inputs, outputs) = expected_rows(&name);
            let got = micro_outputs(&quantizer_file(&format!("{name}.tflite")), &inputs).unwrap();
            assert_eq!(f32s(&got), f32s(&outputs), "{name}");
        }
    }
}

/// The weight-only file's DEQUANTIZE inputs: (tensor index, its shape).
fn dequantized_constants(m: &schema::Model) -> Vec<(usize, Vec<i32>)> {
    let codes = m.operator_codes.as_ref().unwrap();
    let sg = &m.subgraphs.as_ref().unwrap()[0];
    sg.operators
        .iter()
        .flatten()
        .filter(|op| {
            let c = &codes[op.opcode_index as usize];
            c.builtin_code == DEQUANTIZE || i32::from(c.deprecated_builtin_code) == DEQUANTIZE
        })
        .map(|op| {
            let t = op.inputs.as_ref().unwrap()[0] as usize;
            let shape = sg.tensors.as_ref().unwrap()[t].shape.clone().unwrap();
            (t, shape)
        })
        .collect()
}

/// The weight-only file with each dequantized constant's quantization replaced by
/// `quant(shape, channel_scales)`.
fn edited(quant: impl Fn(&[i32], &[f32]) -> schema::QuantizationParameters) -> Vec<u8> {
    let mut m = read_owned(&quantizer_file("kinematics_weight_only_wi8_afp32.tflite"));
    let targets = dequantized_constants(&m);
    assert_eq!(targets.len(), 4, "one per layer");
    let tensors = m.subgraphs.as_mut().unwrap()[0].tensors.as_mut().unwrap();
    for (t, shape) in targets {
        let q = tensors[t].quantization.as_mut().unwrap();
        assert_eq!(q.quantized_dimension, 0);
        assert_eq!(q.scale.as_ref().unwrap().len(), shape[0] as usize);
        **q = quant(&shape, q.scale.as_ref().unwrap());
    }
    write_owned(&m)
}

fn params(scale: Vec<f32>, zero_point: Vec<i64>, dimension: i32) -> schema::QuantizationParameters {
    schema::QuantizationParameters {
        min: None,
        max: None,
        scale: Some(scale),
        zero_point: (!zero_point.is_empty()).then_some(zero_point),
        details: None,
        quantized_dimension: dimension,
    }
}

/// Zero points that visit -128, 127 and values between, channel by channel.
fn zero_points(n: usize) -> Vec<i64> {
    (0..n)
        .map(|c| match c % 5 {
            0 => -128,
            1 => 127,
            _ => (c as i64 * 37) % 201 - 100,
        })
        .collect()
}

#[test]
fn per_channel_dequantize_matches_litert_where_the_quantizer_does_not_go() {
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "zero point per channel",
            edited(|shape, s| params(s.to_vec(), zero_points(shape[0] as usize), 0)),
        ),
        (
            "channels along the input dimension",
            edited(|shape, s| {
                let n = shape[1] as usize;
                let scales = (0..n)
                    .map(|j| s[j % s.len()] * (1.0 + j as f32 / 8.0))
                    .collect();
                params(scales, zero_points(n), 1)
            }),
        ),
        (
            "one scale, zero point -128",
            edited(|_, s| params(vec![s[0]], vec![-128], 0)),
        ),
    ];
    let rows = kinematics_rows();
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = cases
        .iter()
        .map(|(_, b)| (b.clone(), rows.clone()))
        .collect();
    let litert = litert_batch(&jobs);
    for ((what, bytes), want) in cases.iter().zip(litert) {
        let got = micro_outputs(bytes, &rows).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(f32s(&got), f32s(&want.outputs), "{what}");
        assert!(
            got.iter().flatten().any(|&v| v != 0.0),
            "{what}: all-zero outputs prove nothing"
        );
    }
}

#[test]
fn bad_dequantize_scales_and_zero_points_are_refused_with_the_tensor_named() {
    let targets: Vec<usize> = dequantized_constants(&read_owned(&quantizer_file(
        "kinematics_weight_only_wi8_afp32.tflite",
    )))
    .iter()
    .map(|&(t, _)| t)
    .collect();
    let zero = "zero point is outside the int8 range";
    let count = "lists a different number of zero points than scales";
    // (what, factor on the middle channel's scale, last channel's zero point or none, reason)
    for (what, scale_fix, zp, reason) in [
        ("zero point 128", 1.0, Some(128), zero),
        ("zero point -129", 1.0, Some(-129), zero),
        ("scale 0", 0.0, Some(0), "scale"),
        ("scale NaN", f32::NAN, Some(0), "scale"),
        ("scale -1", -1.0, Some(0), "scale"),
        // LiteRT refuses these too ("non-null scale but null zero_point").
        ("no zero points", 1.0, None, count),
    ] {
        let bytes = edited(|shape, s| {
            let n = shape[0] as usize;
            let mut scales = s.to_vec();
            scales[n / 2] *= scale_fix;
            let mut zps = vec![0i64; n];
            match zp {
                Some(z) => zps[n - 1] = z,
                None => zps.clear(),
            }
            params(scales, zps, 0)
        });
        let err = Model::from_bytes(&bytes).unwrap_err();
        let ModelError::BadQuantization { tensor, .. } = err else {
            panic!("{what}: {err:?}");
        };
        assert!(targets.contains(&tensor), "{what}: tensor {tensor}");
        let text = err.to_string();
        assert!(
            text.starts_with(&format!("tensor {tensor}: quantization")) && text.contains(reason),
            "{what}: {text}"
        );
    }
}
