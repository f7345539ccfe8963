//! Float overflow against LiteRT run live: inputs near ±FLT_MAX make the FULLY_CONNECTED sums
//! overflow. TFLite's float FC clamps every result to its activation's range, which for NONE
//! and RELU ends at ±FLT_MAX (`CalculateActivationRange`), so an overflow comes out as the
//! largest finite value and the next layer computes on; its hybrid FC clamps only as the
//! activation says (`ApplyActivationToVector`), so ∞ passes there; element-wise ADD, SUB and
//! MUL clamp as the float FC does (tests/elementwise.rs). The outputs must be LiteRT's bit for
//! bit (any NaN for a NaN).
//!
//! QUANTIZE of values whose quotient `x / scale` leaves i32 (full int8 and int16x8 files):
//! TFLite's `static_cast<int32_t>` is undefined there; LiteRT on x86 gets INT_MIN and adds the
//! zero point wrapping, which `quant::quantize_i32` reproduces; compared bit for bit below.
//!
//! Not compared: int8-weights (hybrid) files. Once a hybrid layer's input row holds ±∞ (an
//! earlier layer overflowed), TFLite's row quantization divides by an infinite scale and
//! casts NaN to an integer, which C++ leaves undefined (`INT_MIN` on x86, where LiteRT runs
//! here; 0 on the Cortex-M4's `VCVT`, which is what our kernels do).

mod convert_support;

use convert_support::{litert_batch, micro_outputs, root};

/// Rows of six inputs: one huge value among ordinary ones, all huge, mixed signs.
fn extreme_rows() -> Vec<Vec<f64>> {
    let mut rows = Vec::new();
    for s in [3.0e38, -3.0e38, 1.0e38, -1.0e38, 3.0e37, 1.0e30] {
        for k in 0..6 {
            let mut r = vec![0.5; 6];
            r[k] = s;
            rows.push(r);
        }
        rows.push(vec![s; 6]);
        rows.push((0..6).map(|k| if k % 2 == 0 { s } else { -s }).collect());
    }
    rows
}

#[test]
fn float_overflow_matches_litert() {
    let files = [
        "fixtures/models/ours/kinematics_float32.tflite",
        "fixtures/models/ours/kinematics_float16.tflite",
        "fixtures/models/official/kinematics_float32.tflite",
        "fixtures/models/official/kinematics_float16.tflite",
        "fixtures/models/official/mlp_c_float32.tflite",
        "fixtures/models/official/mlp_b_float32.tflite",
        "fixtures/models/official/mlp_a_float16.tflite",
    ];
    let rows = extreme_rows();
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = files
        .iter()
        .map(|f| (std::fs::read(root().join(f)).unwrap(), rows.clone()))
        .collect();
    let litert = litert_batch(&jobs);
    let mut clamped = 0;
    for ((file, (bytes, rows)), want) in files.iter().zip(&jobs).zip(litert) {
        let got = micro_outputs(bytes, rows).unwrap_or_else(|e| panic!("{file}: {e}"));
        for (r, (g, w)) in got.iter().zip(&want.outputs).enumerate() {
            for (k, (&g, &w)) in g.iter().zip(w).enumerate() {
                let (g, w) = (g as f32, w as f32);
                let same = g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan());
                assert!(
                    same,
                    "{file}: row {r} ({:?}) output {k}: ours {g}, LiteRT {w}",
                    rows[r]
                );
                clamped += usize::from(g.abs() == f32::MAX);
            }
        }
    }
    assert!(
        clamped > 0,
        "no output reached ±FLT_MAX: the overflow went unexercised"
    );
}

#[test]
fn quantize_past_i32_matches_litert() {
    let files = [
        "fixtures/models/ours/kinematics_int8.tflite",
        "fixtures/models/official/kinematics_int8.tflite",
        "fixtures/models/official/kinematics_int8_per_tensor.tflite",
        "fixtures/models/official/mlp_c_int8.tflite",
        "fixtures/models/official/kinematics_int16x8.tflite",
        "fixtures/models/official/kinematics_int16x8_per_tensor.tflite",
    ];
    let mut rows = extreme_rows();
    // Quotients just inside and just outside i32 for the int16 file's input scale.
    for s in [4.0e5, -4.0e5, 4.3e5, -4.3e5, 5.5e7, -5.5e7, 5.4e7, -5.4e7] {
        rows.push(vec![s, 0.5, -s, 1.0, 2.0, 3.0]);
    }
    let jobs: Vec<(Vec<u8>, Vec<Vec<f64>>)> = files
        .iter()
        .map(|f| (std::fs::read(root().join(f)).unwrap(), rows.clone()))
        .collect();
    let litert = litert_batch(&jobs);
    for ((file, (bytes, rows)), want) in files.iter().zip(&jobs).zip(litert) {
        let got = micro_outputs(bytes, rows).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(got.len(), rows.len(), "{file}");
        for (r, (g, w)) in got.iter().zip(&want.outputs).enumerate() {
            for (k, (&g, &w)) in g.iter().zip(w).enumerate() {
                assert_eq!(
                    (g as f32).to_bits(),
                    (w as f32).to_bits(),
                    "{file}: row {r} ({:?}) output {k}: ours {g}, LiteRT {w}",
                    rows[r]
                );
            }
        }
    }
}
