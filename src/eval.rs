//! Evaluation of a model.json or .tflite against kinematics data.
