//! `tflite-rs convert` and `tflite-rs inspect` end to end: the files they write, the errors
//! they print, and that a failed conversion leaves no output file behind.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = bin().args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn convert_writes_the_same_bytes_as_the_library_in_every_mode() {
    let dir = tempfile::tempdir().unwrap();
    let json = root().join("fixtures/models/kinematics_authors.json");
    for (mode, file) in [
        ("none", "kinematics_float32.tflite"),
        ("int8-weights", "kinematics_int8_weights.tflite"),
        ("float16", "kinematics_float16.tflite"),
        // int8 calibrates on the kinematics grid by default, like the checked-in file.
        ("int8", "kinematics_int8.tflite"),
    ] {
        let out = dir.path().join(file);
        let (ok, _, err) = run(&[
            "convert",
            json.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--quantize",
            mode,
        ]);
        assert!(ok, "{mode}: {err}");
        assert!(err.contains("wrote "), "{err}");
        let want = std::fs::read(root().join("fixtures/models/ours").join(file)).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), want, "{mode}");
    }
}

#[test]
fn bad_model_json_is_an_error_with_the_json_path_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let good =
        std::fs::read_to_string(root().join("fixtures/models/json/linear_2x3.json")).unwrap();
    let cases = [
        // The second kernel row loses a value.
        (
            good.replacen("[1.0319153, -0.121902846]", "[1.0319153]", 1),
            "layers[0].kernel[1]: expected 2 values, found 1",
        ),
        // A weight that overflows float32 (how an infinity arrives in valid JSON).
        (
            good.replacen("0.14582911", "3.4e39", 1),
            "layers[0].kernel[0][0]: 3.4e39 is not a finite float32",
        ),
        // Python's json.dump writes NaN for a NaN weight.
        (
            good.replacen("0.5384809", "NaN", 1),
            "layers[0].kernel[0][1]: NaN is not a finite float32",
        ),
        (
            good.replacen(
                "\"bias\": [0.07546974, 0.004613436]",
                "\"bias\": [0.07546974]",
                1,
            ),
            "layers[0].bias: expected 2 values, found 1",
        ),
        (
            good.replacen("\"inputs\": [\"x0\", \"x1\", \"x2\"],", "", 1),
            "inputs: missing",
        ),
        (
            good.replacen("\"linear\"", "\"mish\"", 1),
            "layers[0].activation: unknown activation \"mish\"",
        ),
        (
            good.replacen("\"dense\"", "\"conv2d\"", 1),
            "layers[0].type: unknown layer type \"conv2d\"",
        ),
        (
            good.replacen("\"bias\"", "\"b\"", 1),
            "layers[0].b: unknown member",
        ),
        (
            good.replacen("\"units\": 2", "\"units\": 2.5", 1),
            "layers[0].units: expected a whole number",
        ),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let input = dir.path().join(format!("bad{k}.json"));
        std::fs::write(&input, text).unwrap();
        let out = dir.path().join(format!("bad{k}.tflite"));
        let (ok, _, err) = run(&[
            "convert",
            input.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(!ok, "case {k} converted");
        assert!(err.contains(want), "case {k}: {err}");
        assert!(
            err.starts_with(&format!("error: {}: ", input.display())),
            "{err}"
        );
        assert!(!out.exists(), "case {k}: output written");
    }
    // Nothing but the inputs in the directory: no temporary files left behind either.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), cases.len());
}

#[test]
fn option_errors_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let json = root().join("fixtures/models/json/linear_2x3.json");
    let out = dir.path().join("x.tflite");
    let j = json.to_str().unwrap();
    let o = out.to_str().unwrap();
    for (args, want) in [
        (
            vec!["--quantize", "float16", "--per-tensor"],
            "--per-tensor: applies to --quantize int8-weights, int8 and int16x8",
        ),
        (
            vec!["--io", "int8"],
            "--io int8: int8 inputs and outputs need --quantize int8",
        ),
        (
            vec!["--io", "int16", "--quantize", "int8"],
            "--io int16: int16 inputs and outputs need --quantize int16x8, not int8",
        ),
        (
            vec!["--io", "int8", "--quantize", "int16x8"],
            "--io int8: int8 inputs and outputs need --quantize int8, not int16x8",
        ),
        (vec!["--quantize", "int8"], "needs --calibration FILE.csv"),
        (
            vec!["--quantize", "int16x8"],
            "--quantize int16x8 needs --calibration FILE.csv",
        ),
        (
            vec!["--quantize", "none", "--calibration", j],
            "only --quantize int8 and int16x8 are calibrated",
        ),
    ] {
        let mut a = vec!["convert", j, "-o", o];
        a.extend(args);
        let (ok, _, err) = run(&a);
        assert!(!ok && err.contains(want), "{err}");
        assert!(!out.exists());
    }
    let csv = dir.path().join("cal.csv");
    std::fs::write(&csv, "x0,x1,x2\n1,2,3\n1,2,oops\n").unwrap();
    let (ok, _, err) = run(&[
        "convert",
        j,
        "-o",
        o,
        "--quantize",
        "int8",
        "--calibration",
        csv.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("cal.csv: line 3, column \"x2\": \"oops\" is not a number"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn no_fold_keeps_the_scalers_in_metadata_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let json = root().join("fixtures/models/json/all_activations.json");
    let out = dir.path().join("nofold.tflite");
    let (ok, _, err) = run(&[
        "convert",
        json.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-fold-scalers",
    ]);
    assert!(ok, "{err}");
    assert!(
        err.contains("standardised inputs") && err.contains("tflite-rs/input_scaler"),
        "{err}"
    );
    let (ok, text, _) = run(&["inspect", out.to_str().unwrap()]);
    assert!(ok);
    assert!(text.contains("tflite-rs/input_scaler (buffer"), "{text}");
    assert!(text.contains("tflite-rs/output_scaler (buffer"), "{text}");
    assert!(
        text.contains("standardised inputs, standardised outputs"),
        "{text}"
    );
}

#[test]
fn inspect_prints_text_and_json_and_rejects_non_tflite() {
    let f = root().join("fixtures/models/ours/kinematics_int8.tflite");
    let (ok, text, _) = run(&["inspect", f.to_str().unwrap()]);
    assert!(ok);
    assert!(
        text.starts_with("TFLite schema version 3, 12592 bytes"),
        "{text}"
    );
    assert!(text.contains("arena (tflite_rs::micro): "), "{text}");
    let (ok, json, _) = run(&["inspect", f.to_str().unwrap(), "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["file_bytes"], 12592);
    assert_eq!(v["operators"][0]["op"], "QUANTIZE");
    let j = root().join("fixtures/models/json/linear_2x3.json");
    let (ok, _, err) = run(&["inspect", j.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("is not \"TFL3\""), "{err}");
}
