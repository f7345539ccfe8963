//! The TensorFlow Lite schema subset, generated from schema/tflite.fbs.
