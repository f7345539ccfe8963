//! Build script: tells the kernels whether the target has the Cortex-M4/M7 DSP extension.
//!
//! Arm target features are not visible to `cfg(target_feature)` on stable Rust, so the
//! target name decides: `thumbv7em-*` (Cortex-M4, M7) always has SXTB16/SMLAD.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(tflite_arm_dsp)");
    println!("cargo::rerun-if-changed=build.rs");
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumbv7em") {
        println!("cargo::rustc-cfg=tflite_arm_dsp");
    }
}
