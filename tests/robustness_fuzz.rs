//! Inputs the cargo-fuzz targets found, each replayed through the same path as its target
//! (fuzz/fuzz_targets/*.rs) and checked for the specific answer it must now give.
//!
//! The inputs live in fuzz/seeds/<target>/ so that every later fuzz run starts from them too.

use std::path::Path;

use tflite_rs::convert::{convert, ConvertError, ConvertOptions, MlpModel, Quantize};
use tflite_rs::micro::{Interpreter, Model};

fn seed(target: &str, name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target)
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every mode and option combination the CLI offers, exactly as the `model_json` target builds it.
#[path = "../fuzz/shared/convert_options.rs"]
mod convert_options;
use convert_options::all_options;

/// The `model_json` target's input row and calibration rows for a model of this width.
fn target_rows(width: usize) -> (Vec<f32>, Vec<Vec<f32>>) {
    let x = (0..width).map(|i| i as f32 * 0.25 - 0.5).collect();
    let calibration = (0..4)
        .map(|r| {
            (0..width)
                .map(|i| ((r * 7 + i * 3) % 11) as f32 - 5.0)
                .collect()
        })
        .collect();
    (x, calibration)
}

/// Loads converted bytes with our reader and runs them once on `x` (float input) or on
/// zeros (int8 input). Returns the float output, or `None` for int8 output.
fn load_and_run(bytes: &[u8], x: &[f32], what: &str) -> Option<Vec<f32>> {
    let m = Model::from_bytes(bytes).unwrap_or_else(|e| panic!("{what}: reader refuses: {e:?}"));
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).expect("arena_size() suffices");
    if let Ok(input) = it.input_f32_mut(0) {
        input.copy_from_slice(x);
    }
    it.invoke()
        .unwrap_or_else(|e| panic!("{what}: invoke: {e:?}"));
    it.output_f32(0).ok().map(<[f32]>::to_vec)
}

/// Found by a 30 s CI-style run of `model_json` (13,377 executions): a 4-12-10-8-6-3 network
/// whose relu6 layer 1 has one weight of −2.7·10³⁵. With per-tensor int8 weights that layer's
/// `input scale × weight scale` is ~10³¹ while its output scale is 6/255, and float32 cannot
/// store the int32 bias scale closer to the product than 2 % of an output step, the tolerance
/// every TFLite runtime checks at load. The converter used to write the file anyway and our
/// reader (like LiteRT) refused it ("bias scale differs from input scale × weight scale").
/// Now the converter refuses with `BiasScaleMismatch` naming the layer; every other mode
/// still converts to a file that loads and runs.
#[test]
fn per_tensor_int8_with_a_huge_weight_is_refused_by_the_converter() {
    let text = seed("model_json", "crash-392aa5cc-per-tensor-bias-scale.json");
    let model = MlpModel::from_json_str(&text).unwrap();
    assert_eq!(
        MlpModel::from_json_str(&model.to_json_string()).unwrap(),
        model
    );
    assert_eq!(model.layers[1].kernel[9][1], -0.27073e36);
    let (x, calibration) = target_rows(model.input_width());
    let reference = model.try_predict(&x).unwrap();
    assert!(reference.iter().all(|v| v.is_finite()));
    // Without folding, the file takes standardised inputs and gives standardised outputs.
    let (sx, sy) = (
        model.input_scaler.as_ref().unwrap(),
        model.output_scaler.as_ref().unwrap(),
    );
    let x_standardised: Vec<f32> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| ((f64::from(v) - sx.mean[i]) / sx.scale[i]) as f32)
        .collect();

    let mut refused = 0;
    let mut ran = 0;
    for opts in all_options(&calibration) {
        let what = format!("{opts:?}");
        match (convert(&model, &opts), opts.quantize, opts.per_tensor) {
            (
                Err(ConvertError::BiasScaleMismatch {
                    layer,
                    product,
                    bias_scale,
                    output_scale,
                }),
                Quantize::Int8 | Quantize::Int16x8,
                true,
            ) => {
                assert_eq!(layer, 1, "{what}");
                let off = (product - f64::from(bias_scale)).abs() / f64::from(output_scale);
                assert!(off > 0.02, "{what}: {off}");
                assert!(product / f64::from(output_scale) > 1e20, "{what}");
                let msg = convert(&model, &opts).unwrap_err().to_string();
                assert!(
                    msg.starts_with("deployed layer 1: per-tensor weights cannot represent it")
                        && msg.contains("drop --per-tensor"),
                    "{msg}"
                );
                refused += 1;
            }
            // Per-channel 16x8: the huge weight's channel needs a requantization ratio far
            // beyond 2^30 (LiteRT's arithmetic is undefined there), and its layer feeds a
            // TANH, so the output range cannot widen: refused, naming the layer.
            (Err(ConvertError::Int16Requantization { layer, ratio }), Quantize::Int16x8, false) => {
                assert_eq!(layer, 1, "{what}");
                assert!(ratio > 1e20, "{what}: {ratio}");
                let msg = convert(&model, &opts).unwrap_err().to_string();
                assert!(
                    msg.starts_with("deployed layer 1 cannot be lowered to --quantize int16x8")
                        && msg.contains("2^30 or more"),
                    "{msg}"
                );
                refused += 1;
            }
            // float16 cannot hold −2.7e35: the converter's own clear error (not new).
            (
                Err(ConvertError::Unrepresentable {
                    layer: 1,
                    what: "weight",
                    value,
                    ..
                }),
                Quantize::Float16,
                _,
            ) => assert_eq!(value, -0.27073e36, "{what}"),
            (Ok(bytes), _, per_tensor) => {
                assert!(
                    !(opts.quantize.is_calibrated() && per_tensor),
                    "{what}: must be refused"
                );
                let input = if opts.fold_scalers {
                    &x
                } else {
                    &x_standardised
                };
                let y = load_and_run(&bytes, input, &what);
                if let (Some(y), Quantize::None) = (&y, opts.quantize) {
                    // float32: the interpreter agrees with the float reference.
                    let y: Vec<f32> = if opts.fold_scalers {
                        y.clone()
                    } else {
                        y.iter()
                            .enumerate()
                            .map(|(i, &v)| (f64::from(v) * sy.scale[i] + sy.mean[i]) as f32)
                            .collect()
                    };
                    for (a, b) in y.iter().zip(&reference) {
                        assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{what}: {y:?}");
                    }
                }
                if let Some(y) = y {
                    assert!(y.iter().all(|v| v.is_finite()), "{what}: {y:?}");
                }
                ran += 1;
            }
            (other, _, _) => panic!("{what}: unexpected {other:?}"),
        }
    }
    // per-tensor int8: {fold, no fold} × {float, int8 I/O}; 16x8 per tensor and per channel:
    // {fold, no fold}.
    assert_eq!(refused, 8);
    // float32 ×2, int8 weights ×4, per-channel int8 ×4.
    assert_eq!(ran, 10);
}

/// The same limit on a network small enough to follow by hand: x ∈ [−0.01, 0.01] → linear
/// identity → relu6 with weights `[w, 100]`. The output range is [0, 6], so `s_x·s_w/s_y`
/// is about `w · 0.02/6 / 127`: w = 1000 converts and runs; w = 10³⁵ is refused per tensor
/// but converts per channel (two channels: a single-channel "per-channel" tensor is per
/// tensor to the runtimes), since the runtimes check the bias scale only per tensor.
///
/// The negative input of the per-channel file found a second bug: the requantized
/// accumulator saturates at `i32::MIN`, and adding the output zero point (−128) wrapped it
/// to a large positive value, so relu6 of −5·10³² gave 6 instead of 0. The int8 kernels now
/// add zero points saturating (LiteRT's reference kernel wraps here and also answers 6; the
/// real answer, and ours, is 0).
#[test]
fn bias_scale_limit_on_a_two_layer_network() {
    let json = |w: f32| {
        format!(
            r#"{{"format": "tflite-rs/mlp@1", "inputs": ["x"], "outputs": ["y", "z"],
            "layers": [
              {{"type": "dense", "units": 1, "activation": "linear", "kernel": [[1.0]], "bias": [0.0]}},
              {{"type": "dense", "units": 2, "activation": "relu6", "kernel": [[{w:?}, 100.0]], "bias": [0.0, 0.0]}}]}}"#
        )
    };
    let calibration: Vec<Vec<f32>> = (-5..=5).map(|v| vec![v as f32 * 0.002]).collect();
    let opts = |per_tensor| ConvertOptions {
        quantize: Quantize::Int8,
        per_tensor,
        calibration: Some(calibration.clone()),
        ..Default::default()
    };

    let small = MlpModel::from_json_str(&json(1000.0)).unwrap();
    let bytes = convert(&small, &opts(true)).unwrap();
    // 0.004 · 1000 = 4, well inside relu6: the int8 answer (input step 0.02/255, output
    // step 6/255) is within a step or two of it.
    let y = load_and_run(&bytes, &[0.004], "w = 1000").unwrap();
    assert!((y[0] - 4.0).abs() < 0.1, "{y:?}");
    assert!((y[1] - 0.4).abs() < 0.1, "{y:?}");

    let huge = MlpModel::from_json_str(&json(1e35)).unwrap();
    match convert(&huge, &opts(true)) {
        Err(ConvertError::BiasScaleMismatch { layer: 1, .. }) => {}
        other => panic!("per-tensor w = 1e35: {other:?}"),
    }
    let bytes = convert(&huge, &opts(false)).unwrap();
    // Any positive input saturates at 6, anything ≤ 0 gives 0; the ordinary channel is
    // unaffected (0.005 · 100 = 0.5).
    let y = load_and_run(&bytes, &[0.005], "per-channel w = 1e35").unwrap();
    assert!((y[0] - 6.0).abs() < 0.05, "{y:?}");
    assert!((y[1] - 0.5).abs() < 0.05, "{y:?}");
    let y = load_and_run(&bytes, &[-0.005], "per-channel w = 1e35").unwrap();
    assert!(y[0].abs() < 0.05 && y[1].abs() < 0.05, "{y:?}");
}

/// Found by the 30 s CI-style fuzz run of this stop (113,930 executions of `model_json`): a
/// 5-16-2 network whose input scaler has one `scale` of 5.1·10⁻⁸⁹. Converted without folding
/// the scalers, the file takes standardised inputs, so full int8's calibrated range of the
/// input is near 10⁸⁹ and its scale, `(max − min) / 255` as float32, is infinite: the
/// converter used to write that file and our reader refused it ("scale is not a positive finite
/// number"). Now the converter refuses with `Unquantizable` naming the tensor; every other
/// mode either converts to a file that loads and runs or refuses with its own error.
#[test]
fn an_int8_scale_that_is_not_finite_is_refused_by_the_converter() {
    let text = seed("model_json", "crash-2b37b1dd-unfolded-tiny-scaler.json");
    let model = MlpModel::from_json_str(&text).unwrap();
    assert_eq!(
        model.input_scaler.as_ref().unwrap().scale[4],
        5.107114750076118e-89
    );
    let (x, calibration) = target_rows(model.input_width());
    let (mut refused, mut ran) = (0, 0);
    for opts in all_options(&calibration) {
        let what = format!("{opts:?}");
        match convert(&model, &opts) {
            Err(ConvertError::Unquantizable {
                tensor,
                scale,
                range,
                ..
            }) => {
                assert!(opts.quantize.is_calibrated(), "{what}");
                assert!(!opts.fold_scalers, "{what}");
                assert!(!(scale.is_finite() && scale > 0.0), "{what}: {scale}");
                let (lo, hi) = range.expect("an activation's range");
                assert!(
                    hi - lo > 1e38 || !(hi - lo).is_finite(),
                    "{what}: [{lo}, {hi}]"
                );
                let msg = convert(&model, &opts).unwrap_err().to_string();
                assert!(
                    msg.starts_with(&format!("quantization: tensor \"{tensor}\", scale 0 = "))
                        && msg.contains("is not a positive finite float32"),
                    "{msg}"
                );
                refused += 1;
            }
            Err(e) => {
                // Another mode's own refusal (a folded 1/5e-89 weight is infinite).
                assert!(
                    matches!(e, ConvertError::Unrepresentable { .. }),
                    "{what}: {e:?}"
                );
            }
            Ok(bytes) => {
                load_and_run(&bytes, &x, &what);
                ran += 1;
            }
        }
    }
    assert!(refused >= 1 && ran >= 1, "refused {refused}, ran {ran}");
}

/// Found by the 30 s CI-style fuzz run of this stop (137,915 executions of `model_json`): a
/// 3-4-3-3-2 network whose sigmoid layer has a weight of 5.6·10¹⁰. In 16x8 the FC feeding the
/// int16 LOGISTIC was calibrated to a range near 10¹¹, a step over 10⁶, which TFLite's int16
/// LOGISTIC cannot rescale (`scale · 3 · 4096` must stay under 2^31): the converter wrote the
/// file and our reader refused it. An FC feeding an int16 TANH or LOGISTIC now keeps ±16 at
/// most (both saturate past 10.7), so the file converts, loads and answers like the float
/// model; every other mode still converts to a file that loads and runs.
#[test]
fn an_int16_sigmoid_input_is_bounded_where_the_kernels_saturate() {
    let text = seed(
        "model_json",
        "crash-2c05643d-int16-sigmoid-input-scale.json",
    );
    let model = MlpModel::from_json_str(&text).unwrap();
    assert_eq!(model.layers[2].kernel[2][0], 55_555_555_550.0);
    let (x, calibration) = target_rows(model.input_width());
    let reference = model.try_predict(&x).unwrap();
    let mut int16 = 0;
    for opts in all_options(&calibration) {
        let what = format!("{opts:?}");
        let bytes = match convert(&model, &opts) {
            Ok(b) => b,
            // float16 cannot hold 5.6e10: the converter's own clear error.
            Err(ConvertError::Unrepresentable { .. }) if opts.quantize == Quantize::Float16 => {
                continue
            }
            Err(e) => panic!("{what}: {e}"),
        };
        let y = load_and_run(&bytes, &x, &what);
        if opts.quantize == Quantize::Int16x8 {
            let m = Model::from_bytes(&bytes).unwrap();
            let logistic = (0..m.operator_count())
                .map(|i| m.operator(i).unwrap())
                .find(|o| o.name() == "LOGISTIC")
                .expect("an int16 LOGISTIC");
            let s = m
                .tensor(logistic.inputs()[0] as usize)
                .unwrap()
                .quantization()
                .unwrap()
                .scale();
            assert!(s <= 16.0 / 32767.0, "{what}: LOGISTIC input scale {s}");
            if opts.fold_scalers {
                let y = y.expect("float output");
                for (k, (a, b)) in y.iter().zip(&reference).enumerate() {
                    // The output scaler's 1/0.01 magnifies the int8 weights' rounding.
                    assert!(
                        (a - b).abs() <= 0.05 * (1.0 + b.abs()),
                        "{what}: output {k}: {a} vs {b}"
                    );
                }
            }
            int16 += 1;
        }
    }
    assert_eq!(int16, 4);
}

/// Found by a 180 s run of `model_json` in this stop (911,887 executions): a 4-12-10-…
/// network whose per-tensor full-int8 layers have `s_x·s_w / s_y` near 1.5·10⁶. The
/// converter's bias-scale check (in `double`, as TFLite's) passed, LiteRT loaded and ran
/// the file, but our reader refused it: it evaluated TFLite's `|s_x·s_w − s_b| / s_y ≤ 0.02`
/// in float arithmetic, whose rounding at that magnitude is larger than the tolerance. The
/// reader now computes it exactly as `double` does (`micro::double::bias_scale_within`), so
/// every conversion of this model either is refused by the converter with its reason or
/// loads and runs.
#[test]
fn the_bias_scale_check_is_computed_in_double_as_tflite_does() {
    let text = seed(
        "model_json",
        "crash-3c883346-bias-scale-check-in-double.json",
    );
    let model = MlpModel::from_json_str(&text).unwrap();
    let (x, calibration) = target_rows(model.input_width());
    let mut per_tensor_int8 = 0;
    for opts in all_options(&calibration) {
        let what = format!("{opts:?}");
        match convert(&model, &opts) {
            Ok(bytes) => {
                load_and_run(&bytes, &x, &what);
                if opts.quantize == Quantize::Int8 && opts.per_tensor {
                    per_tensor_int8 += 1;
                }
            }
            Err(ConvertError::Unrepresentable { .. }) if opts.quantize == Quantize::Float16 => {}
            Err(ConvertError::BiasScaleMismatch { .. }) if opts.per_tensor => {}
            Err(e) => panic!("{what}: {e}"),
        }
    }
    // {fold, no fold} × {float, int8 I/O}: the files the reader used to refuse.
    assert_eq!(per_tensor_int8, 4);
}
