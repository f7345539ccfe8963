//! Every `.tflite` in fixtures/ with a stored LiteRT result (`<name>.expected.json`, made by
//! the official runtime with the reference kernels) runs in the micro-interpreter unchanged:
//! float32 outputs within 1e-5 relative, int8, uint8 and int16 outputs exactly.

use std::path::{Path, PathBuf};

use tflite_rs::micro::{ElementType, Interpreter, Model};

fn fixture_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models")
}

/// All `<name>.expected.json` under fixtures/models, recursively, sorted.
fn expected_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.to_string_lossy().ends_with(".expected.json") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&fixture_root(), &mut out);
    out.sort();
    out
}

struct Case {
    model: PathBuf,
    input_dtype: String,
    output_dtype: String,
    inputs: Vec<Vec<f64>>,
    outputs: Vec<Vec<f64>>,
}

fn load_case(path: &Path) -> Case {
    let text = std::fs::read_to_string(path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = |k: &str| -> Vec<Vec<f64>> {
        v[k].as_array()
            .unwrap_or_else(|| panic!("{}: no {k}", path.display()))
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    Case {
        model: path.with_file_name(v["tflite"].as_str().unwrap()),
        input_dtype: v["input_dtype"].as_str().unwrap().to_string(),
        output_dtype: v["output_dtype"].as_str().unwrap().to_string(),
        inputs: rows("inputs"),
        outputs: rows("outputs"),
    }
}

/// Runs one case; returns the number of rows checked.
fn run_case(case: &Case) -> Result<usize, String> {
    let bytes = std::fs::read(&case.model).map_err(|e| format!("{}: {e}", case.model.display()))?;
    let model = Model::from_bytes(&bytes).map_err(|e| format!("load: {e}"))?;
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).map_err(|e| e.to_string())?;
    for (row, (x, want)) in case.inputs.iter().zip(&case.outputs).enumerate() {
        match case.input_dtype.as_str() {
            "float32" => {
                let inp = interp.input_f32_mut(0).map_err(|e| e.to_string())?;
                assert_eq!(inp.len(), x.len(), "input width");
                for (d, s) in inp.iter_mut().zip(x) {
                    *d = *s as f32;
                }
            }
            "int8" => {
                let inp = interp.input_i8_mut(0).map_err(|e| e.to_string())?;
                for (d, s) in inp.iter_mut().zip(x) {
                    *d = *s as i8;
                }
            }
            "int16" => {
                let inp = interp.input_i16_mut(0).map_err(|e| e.to_string())?;
                for (d, s) in inp.iter_mut().zip(x) {
                    *d = *s as i16;
                }
            }
            "uint8" => {
                let inp = interp.input_u8_mut(0).map_err(|e| e.to_string())?;
                for (d, s) in inp.iter_mut().zip(x) {
                    *d = *s as u8;
                }
            }
            other => return Err(format!("input dtype {other}")),
        }
        interp.invoke().map_err(|e| e.to_string())?;
        match case.output_dtype.as_str() {
            "float32" => {
                let got = interp.output_f32(0).map_err(|e| e.to_string())?;
                assert_eq!(got.len(), want.len());
                for (k, (g, w)) in got.iter().zip(want).enumerate() {
                    let (g, w) = (*g as f64, *w);
                    if (g - w).abs() > 1e-5 * w.abs().max(1e-1) {
                        return Err(format!("row {row} output {k}: got {g}, LiteRT {w}"));
                    }
                }
            }
            "int8" => {
                let got = interp.output_i8(0).map_err(|e| e.to_string())?;
                let got: Vec<f64> = got.iter().map(|&v| v as f64).collect();
                if &got != want {
                    return Err(format!("row {row}: got {got:?}, LiteRT {want:?}"));
                }
            }
            "int16" => {
                let got = interp.output_i16(0).map_err(|e| e.to_string())?;
                let got: Vec<f64> = got.iter().map(|&v| v as f64).collect();
                if &got != want {
                    return Err(format!("row {row}: got {got:?}, LiteRT {want:?}"));
                }
            }
            "uint8" => {
                let got = interp.output_u8(0).map_err(|e| e.to_string())?;
                let got: Vec<f64> = got.iter().map(|&v| v as f64).collect();
                if &got != want {
                    return Err(format!("row {row}: got {got:?}, LiteRT {want:?}"));
                }
            }
            other => return Err(format!("output dtype {other}")),
        }
    }
    Ok(case.inputs.len())
}

#[test]
fn every_fixture_matches_litert() {
    let files = expected_files();
    assert!(
        files.len() >= 20,
        "expected the fixture set under fixtures/models, found {} files",
        files.len()
    );
    let mut failures = Vec::new();
    let mut rows = 0;
    for f in &files {
        let case = load_case(f);
        match run_case(&case) {
            Ok(n) => rows += n,
            Err(e) => failures.push(format!("{}: {e}", case.model.display())),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} fixtures differ:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
    eprintln!("{} fixtures match LiteRT ({rows} rows)", files.len());
}

#[test]
fn authors_2019_toco_file_runs() {
    // TF 1.x TOCO: deprecated_builtin_code only, early op versions.
    let case = load_case(&fixture_root().join("reference/authors_2019_v1.expected.json"));
    assert_eq!(run_case(&case), Ok(case.inputs.len()));
    let bytes = std::fs::read(&case.model).unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    assert_eq!(model.operator_count(), 4);
    assert_eq!(model.input(0).unwrap().element_type(), ElementType::F32);
    assert_eq!(model.input(0).unwrap().shape(), &[1, 10]);
}
