//! model.json to .tflite: parsing, scaler folding, quantization and the FlatBuffer writer.
