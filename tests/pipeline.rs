//! The one-command pipeline on a small grid: every artefact is written, the table has every
//! row, and the .tflite files it wrote score like the model.json they came from.

use std::process::Command;

use tflite_rs::dataset;
use tflite_rs::eval::{self, Evaluable};

/// `tflite-rs pipeline` on a small grid (3 epochs, 16-8 hidden, no firmware) into `out`,
/// with `extra` arguments; asserts that it succeeded.
fn pipeline(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let run = Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
        .args([
            "pipeline",
            "--quiet",
            "--no-firmware",
            "--sizes",
            "2:4:1",
            "--epochs",
            "3",
            "--hidden",
            "16,8",
            "--off-grid",
            "300",
        ])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

#[test]
fn pipeline_writes_every_artefact_and_a_consistent_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = pipeline(&out, &[]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    for f in [
        "data.csv",
        "model.json",
        "model_float32.tflite",
        "model_int8_weights.tflite",
        "model_float16.tflite",
        "model_int8.tflite",
        "model_int16x8.tflite",
        "firmware_model.tflite",
        "report.md",
        "plots/model-error-histogram.png",
        "plots/model_int8_weights-off-grid-error-vs-theta.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for row in [
        "analytic IK (exact reference)",
        "NN float (model.json",
        "NN int8 weights",
        "NN float16",
        "NN full int8",
        "NN 16x8",
        "paper: NN weight-quantized (MCU)",
    ] {
        assert!(report.contains(row), "report lacks {row}");
        assert!(
            stdout.contains(row) || row.starts_with("paper"),
            "table lacks {row}"
        );
    }
    assert!(report.contains("skipped (--no-firmware)"));
    // Every mode of the default (tanh) network is written and evaluated, 16x8 included.
    assert!(!report.contains("not evaluated"), "{report}");
    // The firmware's model is the int8-weights file, byte for byte.
    assert_eq!(
        std::fs::read(out.join("firmware_model.tflite")).unwrap(),
        std::fs::read(out.join("model_int8_weights.tflite")).unwrap()
    );
    // The float32 .tflite through our interpreter agrees with the model.json reference.
    let samples = dataset::read_csv(&out.join("data.csv")).unwrap();
    let json = Evaluable::load(&out.join("model.json"))
        .unwrap()
        .predict(&samples)
        .unwrap();
    let tfl = Evaluable::load(&out.join("model_float32.tflite"))
        .unwrap()
        .predict(&samples)
        .unwrap();
    let rj = eval::evaluate(&samples, &json).unwrap();
    let rt = eval::evaluate(&samples, &tfl).unwrap();
    for c in 0..4 {
        assert!(
            (rj.r2[c] - rt.r2[c]).abs() < 1e-4,
            "{:?} vs {:?}",
            rj.r2,
            rt.r2
        );
    }
}

/// The paper's ReLU network: every mode is written and evaluated, and the integer files
/// score like the model.json they came from. (Which of int8 and 16x8 is
/// closer is not a property of so small a network: its int8 weights dominate the error.)
#[test]
fn pipeline_of_a_relu_network_scores_int8_and_16x8_like_its_model_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    pipeline(&out, &["--no-plots", "--preset", "paper"]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("not evaluated"), "{report}");
    let samples = dataset::read_csv(&out.join("data.csv")).unwrap();
    let score = |f: &str| {
        let m = Evaluable::load(&out.join(f)).unwrap();
        eval::evaluate(&samples, &m.predict(&samples).unwrap()).unwrap()
    };
    let (json, int8, int16) = (
        score("model.json"),
        score("model_int8.tflite"),
        score("model_int16x8.tflite"),
    );
    for c in 0..4 {
        for (mode, r) in [("int8", &int8), ("16x8", &int16)] {
            let d = (json.r2[c] - r.r2[c]).abs();
            assert!(
                d < 0.02,
                "θ{c}: {mode} R² {} vs model.json {}",
                r.r2[c],
                json.r2[c]
            );
        }
    }
}

#[test]
fn pipeline_rejects_a_bad_grid() {
    let dir = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
        .args(["pipeline", "--quiet", "--sizes", "4:2:1", "--out"])
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("4:2:1"), "{err}");
}
