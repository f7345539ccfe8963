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
#[cfg(peer_harness)]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    [x[0], x[1], x[2], x[3]]
}

/// Start-up work before the first request: none, except for tflite-rs's generic interpreter.
#[cfg(not(feature = "tflite-rs-generic"))]
pub fn setup() {}

/// tflite-rs's compiled plan, as the firmware's `compiled` feature embeds it.
#[cfg(feature = "tflite-rs-compiled")]
mod compiled {
    /// The plan build.rs wrote (`Buffers`, `run`, the constant statics).
    #[allow(dead_code, clippy::all)]
    pub mod plan {
        include!(concat!(env!("OUT_DIR"), "/compiled.rs"));
    }

    /// The plan's activations, in `.bss`.
    pub static mut BUFFERS: plan::Buffers = plan::Buffers::new();
}

/// One inference of the compiled plan.
#[cfg(feature = "tflite-rs-compiled")]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    // SAFETY: one thread, no interrupts, and `infer` never re-enters itself: this is the only
    // reference to BUFFERS while it lives.
    let buffers = unsafe { &mut *core::ptr::addr_of_mut!(compiled::BUFFERS) };
    compiled::plan::run(buffers, x)
}

/// tflite-rs's generic interpreter on the embedded file, as the firmware without `compiled`.
#[cfg(feature = "tflite-rs-generic")]
mod generic {
    use core::mem::MaybeUninit;

    use super::generated::{ARENA_SIZE, MODEL_OPERATORS, MODEL_TENSORS, PARAMETER_BYTES};
    use tflite_rs::micro::{Interpreter, Model};

    /// Bytes with the alignment the interpreter wants.
    #[repr(C, align(16))]
    pub struct Aligned<T: ?Sized>(pub T);

    /// The model file build.rs copied.
    pub static MODEL: Aligned<[u8; PARAMETER_BYTES]> =
        Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/model.tflite")));
    pub static mut ARENA: Aligned<[u8; ARENA_SIZE]> = Aligned([0; ARENA_SIZE]);
    pub static mut VIEW: MaybeUninit<Model<'static, MODEL_TENSORS, MODEL_OPERATORS>> =
        MaybeUninit::uninit();
    pub static mut INTERPRETER: Option<
        Interpreter<'static, 'static, MODEL_TENSORS, MODEL_OPERATORS>,
    > = None;
}

/// Validates the embedded file and builds the interpreter (build.rs loaded the same bytes).
#[cfg(feature = "tflite-rs-generic")]
pub fn setup() {
    use core::ptr::addr_of_mut;
    // SAFETY: called once, from `main`, before any `infer`: the only references ever made to
    // VIEW, ARENA and INTERPRETER are these, each made once.
    unsafe {
        let view = (*addr_of_mut!(generic::VIEW)).write(tflite_rs::micro::Model::empty());
        if view.load_unexplained(&generic::MODEL.0).is_err() {
            return;
        }
        let arena: &'static mut [u8] = &mut (*addr_of_mut!(generic::ARENA)).0;
        *addr_of_mut!(generic::INTERPRETER) = tflite_rs::micro::Interpreter::new(view, arena).ok();
    }
}

/// One inference of the interpreter: the six features in, the four outputs out (float I/O;
/// zeros when the set-up failed or the model's I/O is not float).
#[cfg(feature = "tflite-rs-generic")]
#[inline(never)]
pub fn infer(x: &[f32; 6]) -> [f32; 4] {
    // SAFETY: one thread, no interrupts, `infer` never re-enters itself, and `setup` has
    // returned: this is the only reference to INTERPRETER while it lives.
    let Some(it) = (unsafe { &mut *core::ptr::addr_of_mut!(generic::INTERPRETER) }) else {
        return [0.0; 4];
    };
    let mut y = [0f32; 4];
    let ok = match it.input_f32_mut(0) {
        Ok(i) if i.len() == x.len() => {
            i.copy_from_slice(x);
            true
        }
        _ => false,
    } && it.invoke().is_ok()
        && match it.output_f32(0) {
            Ok(o) if o.len() == y.len() => {
                y.copy_from_slice(o);
                true
            }
            _ => false,
        };
    if ok {
        y
    } else {
        [0.0; 4]
    }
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
