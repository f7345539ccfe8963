//! `tflite-rs run`: CSV in, CSV out, checked against the LiteRT outputs stored with the
//! fixtures; bad rows are errors naming the line and leave no output file.

mod convert_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use convert_support::{litert, op_model, Spec};
use tflite_rs::schema::TensorType;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models/official")
}

fn expected(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(root().join(format!("{name}.expected.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn rows(v: &serde_json::Value, key: &str) -> Vec<Vec<f64>> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn csv(header: &str, rows: &[Vec<f64>]) -> String {
    let mut s = format!("{header}\n");
    for r in rows {
        let f: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        s.push_str(&f.join(","));
        s.push('\n');
    }
    s
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
        .arg("run")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

fn parse_output(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap()).collect())
        .collect()
}

#[test]
fn float_model_matches_litert_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let e = expected("kinematics_float32");
    let input = dir.path().join("in.csv");
    std::fs::write(&input, csv("x,y,z,b,d,h", &rows(&e, "inputs"))).unwrap();
    let out = dir.path().join("out.csv");
    let model = root().join("kinematics_float32.tflite");
    let (ok, stdout, stderr) = run(&[
        model.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.is_empty());
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next().unwrap().split(',').count(),
        4,
        "header: {text}"
    );
    let got = parse_output(&text);
    let want = rows(&e, "outputs");
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        for (a, b) in g.iter().zip(w) {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs().max(0.1),
                "{a} vs LiteRT {b}"
            );
        }
    }
}

#[test]
fn int8_model_raw_and_real() {
    let dir = tempfile::tempdir().unwrap();
    let e = expected("kinematics_int8_io");
    let model = root().join("kinematics_int8_io.tflite");
    let bytes = std::fs::read(&model).unwrap();
    let m = tflite_rs::micro::Model::from_bytes(&bytes).unwrap();
    let (qi, qo) = (
        m.input(0).unwrap().quantization().unwrap(),
        m.output(0).unwrap().quantization().unwrap(),
    );
    // --raw: the tensors' own integers, exactly LiteRT's.
    let input = dir.path().join("raw.csv");
    std::fs::write(&input, csv("a,b,c,d,e,f", &rows(&e, "inputs"))).unwrap();
    let (ok, stdout, stderr) = run(&[
        model.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--raw",
    ]);
    assert!(ok, "{stderr}");
    assert_eq!(parse_output(&stdout), rows(&e, "outputs"));
    // Real numbers: the dequantized inputs quantize back to the same integers, and the
    // outputs are LiteRT's integers dequantized with the output tensor's scale and zero point.
    let real_in: Vec<Vec<f64>> = rows(&e, "inputs")
        .iter()
        .map(|r| {
            r.iter()
                .map(|&q| (qi.scale() as f64) * (q - qi.zero_point() as f64))
                .collect()
        })
        .collect();
    let input = dir.path().join("real.csv");
    std::fs::write(&input, csv("a,b,c,d,e,f", &real_in)).unwrap();
    let (ok, stdout, stderr) = run(&[model.to_str().unwrap(), "--input", input.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    let want: Vec<Vec<f64>> = rows(&e, "outputs")
        .iter()
        .map(|r| {
            r.iter()
                .map(|&q| {
                    tflite_rs::micro::quant::dequantize_i8(q as i8, qo.scale(), qo.zero_point())
                        as f64
                })
                .collect()
        })
        .collect();
    let got: Vec<Vec<f64>> = parse_output(&stdout)
        .iter()
        .map(|r| r.iter().map(|&v| v as f32 as f64).collect())
        .collect();
    assert_eq!(got, want);
}

/// uint8 I/O (the official converter's `inference_input_type = tf.uint8`): `--raw` gives
/// LiteRT's integers; on real numbers its outputs are those of the int8-I/O twin (the same
/// network and calibration: the two files differ only in the I/O requantization).
#[test]
fn uint8_model_raw_and_real() {
    let dir = tempfile::tempdir().unwrap();
    let e = expected("kinematics_uint8_io");
    let model = root().join("kinematics_uint8_io.tflite");
    let input = dir.path().join("raw.csv");
    std::fs::write(&input, csv("a,b,c,d,e,f", &rows(&e, "inputs"))).unwrap();
    let (ok, stdout, stderr) = run(&[
        model.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--raw",
    ]);
    assert!(ok, "{stderr}");
    assert_eq!(parse_output(&stdout), rows(&e, "outputs"));
    let input = dir.path().join("real.csv");
    std::fs::write(&input, csv("a,b,c,d,e,f", &rows(&e, "float_inputs"))).unwrap();
    let real = |name: &str| {
        let m = root().join(name);
        let (ok, stdout, stderr) = run(&[m.to_str().unwrap(), "--input", input.to_str().unwrap()]);
        assert!(ok, "{name}: {stderr}");
        parse_output(&stdout)
    };
    let (u8_out, i8_out) = (
        real("kinematics_uint8_io.tflite"),
        real("kinematics_int8_io.tflite"),
    );
    assert_eq!(u8_out.len(), 32);
    assert_eq!(u8_out, i8_out);
    let as_f32 = |rows: &[Vec<f64>]| -> Vec<Vec<f32>> {
        rows.iter()
            .map(|r| r.iter().map(|&v| v as f32).collect())
            .collect()
    };
    assert_eq!(as_f32(&u8_out), as_f32(&rows(&e, "dequantized_outputs")));
}

/// int16 I/O (a 16x8 file whose inputs and outputs stay int16): a one-operator int16 TANH.
/// `--raw` gives LiteRT's integers; real numbers are quantized and dequantized with the
/// tensors' scales, and land within the table kernel's few steps of tanh.
#[test]
fn int16_model_raw_and_real() {
    let dir = tempfile::tempdir().unwrap();
    let spec = |scale: f32| Spec {
        shape: vec![1, 4],
        ty: TensorType::Int16,
        quant: Some((scale, 0)),
        data: None,
    };
    let bytes = op_model(
        28,
        2,
        None,
        vec![spec(1e-3), spec(1.0 / 32768.0)],
        &[0],
        "run_cli",
    );
    let model = dir.path().join("tanh16.tflite");
    std::fs::write(&model, &bytes).unwrap();
    let raw_in = vec![
        vec![500.0, -1200.0, 3000.0, 0.0],
        vec![-32768.0, 32767.0, 1.0, -7.0],
    ];
    let input = dir.path().join("raw.csv");
    std::fs::write(&input, csv("a,b,c,d", &raw_in)).unwrap();
    let (ok, stdout, stderr) = run(&[
        model.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--raw",
    ]);
    assert!(ok, "{stderr}");
    let raw_out = parse_output(&stdout);
    assert_eq!(raw_out, litert(&bytes, &raw_in).outputs);
    // Real numbers: the same integers once quantized, the same outputs once dequantized.
    let real_in: Vec<Vec<f64>> = raw_in
        .iter()
        .map(|r| r.iter().map(|&q| f64::from(1e-3f32 * q as f32)).collect())
        .collect();
    let input = dir.path().join("real.csv");
    std::fs::write(&input, csv("a,b,c,d", &real_in)).unwrap();
    let (ok, stdout, stderr) = run(&[model.to_str().unwrap(), "--input", input.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    for ((got, want), x) in parse_output(&stdout).iter().zip(&raw_out).zip(&real_in) {
        for ((g, w), x) in got.iter().zip(want).zip(x) {
            assert_eq!(*g as f32, (*w / 32768.0) as f32);
            assert!((g - x.tanh()).abs() < 3.0 / 32768.0, "tanh({x}) = {g}");
        }
    }
}

#[test]
fn bad_rows_name_the_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("kinematics_float32.tflite");
    let out = dir.path().join("out.csv");
    let cases = [
        (
            "x,y,z,b,d,h\n1,2,3,4,5,6\n1,2,3,4,5\n",
            "line 3: expected 6 fields, found 5",
        ),
        (
            "x,y,z,b,d,h\n1,2,3,4,5,6\n\n1,2,oops,4,5,6\n",
            "line 4: field 3 \"oops\" is not a number",
        ),
        (
            "x,y\n1,2\n",
            "line 1: header has 2 columns, the model's inputs have 6 elements",
        ),
    ];
    for (text, message) in cases {
        let input = dir.path().join("in.csv");
        std::fs::write(&input, text).unwrap();
        let (ok, _, stderr) = run(&[
            model.to_str().unwrap(),
            "--input",
            input.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
        ]);
        assert!(!ok);
        assert!(stderr.contains(message), "{stderr}");
        assert!(stderr.contains("in.csv"), "{stderr}");
        assert!(!out.exists(), "partial output written");
    }
    let (ok, _, stderr) = run(&["/nonexistent.tflite", "--input", "x.csv"]);
    assert!(!ok && stderr.contains("/nonexistent.tflite"), "{stderr}");
}
