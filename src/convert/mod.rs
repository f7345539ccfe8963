//! model.json to .tflite: parsing, scaler folding, quantization and the FlatBuffer writer.

mod json;
pub mod model_json;

pub use model_json::{
    Activation, DenseLayer, MlpModel, ModelJsonError, PredictError, Scaler, FORMAT,
};
