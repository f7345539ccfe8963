//! Our files are no larger than the official TFLite converter's for the same network and
//! mode (fixtures/models/official/kinematics_*.tflite, TF 2.21). Prints the ratios that the
//! README's size table quotes: `cargo test --test convert_size -- --nocapture`.

use std::path::Path;

use tflite_rs::convert::{self, ConvertOptions, IoType, MlpModel, Quantize};

#[test]
fn ours_are_no_larger_than_the_official_converters() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = MlpModel::from_file(&root.join("fixtures/models/kinematics_authors.json")).unwrap();
    let grid = convert::kinematics_grid_rows(&model.inputs).unwrap();
    let modes = [
        ("float32", Quantize::None, false, IoType::Float),
        ("int8_weights", Quantize::Int8Weights, false, IoType::Float),
        (
            "int8_weights_per_tensor",
            Quantize::Int8Weights,
            true,
            IoType::Float,
        ),
        ("float16", Quantize::Float16, false, IoType::Float),
        ("int8", Quantize::Int8, false, IoType::Float),
        ("int8_per_tensor", Quantize::Int8, true, IoType::Float),
        ("int8_io", Quantize::Int8, false, IoType::Int8),
        ("int16x8", Quantize::Int16x8, false, IoType::Float),
        ("int16x8_per_tensor", Quantize::Int16x8, true, IoType::Float),
        ("int16x8_io", Quantize::Int16x8, false, IoType::Int16),
    ];
    println!("| mode | official (TF 2.21) | tflite-rs | ratio |");
    println!("|---|---:|---:|---:|");
    for (name, q, per_tensor, io) in modes {
        let mut o = ConvertOptions::new(q);
        o.per_tensor = per_tensor;
        o.io = io;
        if q.is_calibrated() {
            o.calibration = Some(grid.clone());
        }
        let ours = convert::convert(&model, &o).unwrap().len();
        let official = std::fs::metadata(
            root.join(format!("fixtures/models/official/kinematics_{name}.tflite")),
        )
        .unwrap()
        .len() as usize;
        println!(
            "| {name} | {official} | {ours} | {:.3} |",
            ours as f64 / official as f64
        );
        assert!(
            ours <= official,
            "{name}: ours {ours} bytes > official {official}"
        );
    }
}
