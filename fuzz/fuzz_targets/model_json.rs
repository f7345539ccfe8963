//! Arbitrary bytes as a model.json: `MlpModel::from_json_str`, the serialiser round trip,
//! the float reference, and the converter in every mode.
//!
//! The contract under test: any text gives a model or an error naming where it is wrong,
//! never a panic or a hang; a model that parses serialises to text that parses back to an
//! equal model; every conversion either fails with an error or gives a file that our own
//! reader loads (or refuses only for its fixed capacity) and runs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tflite_rs::convert::{convert, MlpModel};
use tflite_rs::micro::{Interpreter, Model, ModelError};

#[path = "../shared/convert_options.rs"]
mod convert_options;
use convert_options::all_options;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let model = match MlpModel::from_json_str(text) {
        Ok(m) => m,
        Err(e) => {
            // Rendering the error (JSON path, line and column) must be total too.
            let _ = e.to_string();
            return;
        }
    };
    let again = MlpModel::from_json_str(&model.to_json_string()).expect("serialised text parses");
    assert_eq!(again, model, "round trip changed the model");

    let x: Vec<f32> = (0..model.input_width())
        .map(|i| i as f32 * 0.25 - 0.5)
        .collect();
    let y = model.try_predict(&x).expect("input of the model's width");
    assert_eq!(y.len(), model.output_width());
    assert!(model.try_predict(&x[..x.len().saturating_sub(1)]).is_err() || x.is_empty());

    let calibration: Vec<Vec<f32>> = (0..4)
        .map(|r| {
            (0..model.input_width())
                .map(|i| ((r * 7 + i * 3) % 11) as f32 - 5.0)
                .collect()
        })
        .collect();
    for opts in all_options(&calibration) {
        let Ok(bytes) = convert(&model, &opts) else {
            continue;
        };
        let m = match Model::from_bytes(&bytes) {
            Ok(m) => m,
            // The interpreter's fixed capacity may refuse a big, valid network.
            Err(ModelError::TooMany { .. } | ModelError::TensorTooLarge { .. }) => continue,
            Err(e) => panic!("convert({opts:?}) wrote a file the reader refuses: {e:?}"),
        };
        let mut arena = vec![0u8; m.arena_size()];
        let mut it = Interpreter::new(&m, &mut arena).expect("arena_size() suffices");
        if let Ok(input) = it.input_f32_mut(0) {
            input.copy_from_slice(&x);
        }
        it.invoke()
            .unwrap_or_else(|e| panic!("convert({opts:?}) output fails to run: {e:?}"));
    }
});
