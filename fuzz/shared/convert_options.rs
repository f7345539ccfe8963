//! The converter options the `model_json` fuzz target tries on every model it parses, shared
//! with tests/robustness_fuzz.rs (which replays its findings through the same path) by
//! `#[path]` includes, so the two cannot drift apart.

use tflite_rs::convert::{ConvertOptions, IoType, Quantize};

/// Every mode and option combination the CLI offers.
pub fn all_options(calibration: &[Vec<f32>]) -> Vec<ConvertOptions> {
    let mut all = Vec::new();
    for quantize in [
        Quantize::None,
        Quantize::Int8Weights,
        Quantize::Float16,
        Quantize::Int8,
        Quantize::Int16x8,
    ] {
        for per_tensor in [false, true] {
            for fold_scalers in [true, false] {
                for io in [IoType::Float, IoType::Int8] {
                    let int8 = quantize == Quantize::Int8;
                    let quantized_weights = matches!(
                        quantize,
                        Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8
                    );
                    if (per_tensor && !quantized_weights) || (io == IoType::Int8 && !int8) {
                        continue;
                    }
                    all.push(ConvertOptions {
                        quantize,
                        per_tensor,
                        fold_scalers,
                        io,
                        calibration: quantize.is_calibrated().then(|| calibration.to_vec()),
                    });
                }
            }
        }
    }
    all
}
