//! `tflite-rs import` and `tflite-rs convert MODEL.keras|MODEL.h5` as a user runs them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tflite_rs::convert::MlpModel;
use tflite_rs::micro::{Interpreter, Model};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/keras")
        .join(name)
}

fn cli(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
        .args(args)
        .output()
        .unwrap()
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn import_writes_the_model_json_the_library_imports() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["seq_activations.keras", "authors_keras2.h5"] {
        let out = dir.path().join(format!("{name}.json"));
        let r = cli(&[
            os("import"),
            fixture(name).as_os_str(),
            os("-o"),
            out.as_os_str(),
        ]);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "{name}: {stderr}");
        assert!(stderr.starts_with("imported "), "{stderr}");
        let written = MlpModel::from_file(&out).unwrap();
        assert_eq!(written, tflite_rs::keras::load(&fixture(name)).unwrap());
    }
}

#[test]
fn import_names_columns_on_request_and_checks_the_count() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("authors.json");
    let r = cli(&[
        os("import"),
        fixture("authors_keras2.h5").as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--inputs"),
        os("x,y,z,b,d,h"),
        os("--outputs"),
        os("theta0,theta1,theta2,theta3"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let m = MlpModel::from_file(&out).unwrap();
    assert_eq!(m.inputs, ["x", "y", "z", "b", "d", "h"]);
    assert_eq!(m.outputs, ["theta0", "theta1", "theta2", "theta3"]);

    let r = cli(&[
        os("import"),
        fixture("authors_keras2.h5").as_os_str(),
        os("-o"),
        dir.path().join("bad.json").as_os_str(),
        os("--inputs"),
        os("x,y"),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&r.stderr),
        "error: --inputs gives 2 names but the model has 6 inputs\n"
    );
    assert!(!dir.path().join("bad.json").exists());
}

#[test]
fn import_of_an_unsupported_model_fails_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("conv.json");
    let r = cli(&[
        os("import"),
        fixture("neg_conv2d.h5").as_os_str(),
        os("-o"),
        out.as_os_str(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.starts_with("error: "), "{stderr}");
    assert!(
        stderr.contains("neg_conv2d.h5: layer \"conv\" (Conv2D) is not supported"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn convert_takes_keras_files_directly() {
    let dir = tempfile::tempdir().unwrap();
    let preds: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixture("func_dense.predictions.json")).unwrap(),
    )
    .unwrap();
    for name in ["func_dense.keras", "func_dense.h5"] {
        let out = dir.path().join(format!("{name}.tflite"));
        let r = cli(&[
            os("convert"),
            fixture(name).as_os_str(),
            os("-o"),
            out.as_os_str(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let bytes = std::fs::read(&out).unwrap();
        let m = Model::from_bytes(&bytes).unwrap();
        let mut arena = vec![0u8; m.arena_size()];
        let mut it = Interpreter::new(&m, &mut arena).unwrap();
        let rows = preds["inputs"].as_array().unwrap();
        let want = preds["outputs"].as_array().unwrap();
        for (x, y) in rows.iter().zip(want) {
            let x: Vec<f32> = x
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
                .collect();
            it.input_f32_mut(0).unwrap().copy_from_slice(&x);
            it.invoke().unwrap();
            for (g, w) in it.output_f32(0).unwrap().iter().zip(y.as_array().unwrap()) {
                let w = w.as_f64().unwrap() as f32;
                assert!(
                    (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                    "{name}: {g} vs Keras {w}"
                );
            }
        }
    }
    let r = cli(&[
        os("convert"),
        fixture("neg_lstm.keras").as_os_str(),
        os("-o"),
        dir.path().join("lstm.tflite").as_os_str(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("layer \"lstm\" (LSTM) is not supported"));
    assert!(!dir.path().join("lstm.tflite").exists());
}
