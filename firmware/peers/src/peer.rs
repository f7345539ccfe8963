//! The peer this image measures: `infer` maps the six features (metres) to the four drum
//! rotations (radians), float in and float out, as the firmware's `solve` does.

/// Written by build.rs: `BENCH_TARGETS`, `PARAMETER_BYTES`, `PEER`, and the naive network.
#[allow(
    clippy::excessive_precision,
    clippy::approx_constant,
    clippy::let_and_return
)]
pub mod generated {
    #[cfg(feature = "naive")]
    use super::naive::{dense, Act};
    include!(concat!(env!("OUT_DIR"), "/peer.rs"));
}

/// The bare harness: no model, just enough that the call cannot be removed.
#[cfg(not(any(
    feature = "naive",
    feature = "microflow-ours-int8",
    feature = "microflow-official-int8",
    feature = "microflow-official-int8-io",
    feature = "microflow-ours-int8-io-per-tensor"
)))]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    [x[0], x[1], x[2], x[3]]
}

/// The plainest correct forward pass: f32, one multiply-add at a time, TFLite's weight layout.
#[cfg(feature = "naive")]
pub mod naive {
    /// A fused activation (build.rs names the ones the file uses).
    #[derive(Clone, Copy)]
    #[allow(dead_code)]
    pub enum Act {
        /// Identity.
        None,
        /// max(0, x).
        Relu,
        /// min(6, max(0, x)).
        Relu6,
        /// min(1, max(-1, x)).
        ReluN1To1,
    }

    /// One dense layer: `y[u] = act(b[u] + Σ_i w[u][i] x[i])`.
    pub fn dense<const I: usize, const O: usize>(
        w: &[[f32; I]; O],
        b: &[f32; O],
        x: &[f32; I],
        act: Act,
    ) -> [f32; O] {
        let mut y = [0f32; O];
        for u in 0..O {
            let mut acc = b[u];
            for i in 0..I {
                acc += w[u][i] * x[i];
            }
            y[u] = match act {
                Act::None => acc,
                Act::Relu => acc.max(0.0),
                Act::Relu6 => acc.clamp(0.0, 6.0),
                Act::ReluN1To1 => acc.clamp(-1.0, 1.0),
            };
        }
        y
    }
}

/// The naive network generated from the float32 model.
#[cfg(feature = "naive")]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    generated::forward(x)
}

#[cfg(feature = "microflow-ours-int8")]
#[microflow::model("../../fixtures/models/ours/kinematics_int8.tflite")]
struct Net;

#[cfg(feature = "microflow-official-int8")]
#[microflow::model("../../fixtures/models/official/kinematics_int8.tflite")]
struct Net;

#[cfg(feature = "microflow-official-int8-io")]
#[microflow::model("../../fixtures/models/official/kinematics_int8_io.tflite")]
struct Net;

#[cfg(feature = "microflow-ours-int8-io-per-tensor")]
#[microflow::model("models/kinematics_int8_io_per_tensor.tflite")]
struct Net;

/// microflow's generated `predict`: quantizes the input, runs the layers, dequantizes.
#[cfg(any(
    feature = "microflow-ours-int8",
    feature = "microflow-official-int8",
    feature = "microflow-official-int8-io",
    feature = "microflow-ours-int8-io-per-tensor"
))]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    // The fingerprint only ties the image to the file's bytes (see build.rs).
    let _ = generated::MODEL_FINGERPRINT;
    let y = Net::predict(nalgebra::SMatrix::<f32, 1, 6>::from_row_slice(x));
    [y[0], y[1], y[2], y[3]]
}
