//! Every `.tflite` in fixtures/ with a stored LiteRT result (`<name>.expected.json`, made by
//! the official runtime with the reference kernels) runs in the micro-interpreter unchanged:
//! float32 outputs within 1e-5 relative, int8, uint8 and int16 outputs exactly.
//!
//! A file with an operator LiteRT's reference set does not register (ELU) was run with its
//! builtin kernels instead (`"resolver": "BUILTIN_WITHOUT_DEFAULT_DELEGATES"`), whose int8
//! FULLY_CONNECTED and QUANTIZE round differently from the reference ones on a few rows (on 69
//! to 149 of 2,000 random rows of the official mlp_h, mlp_b and kinematics int8 files): there
//! integer outputs may differ by one step, on at most a quarter of the rows. ELU itself is
//! held to LiteRT bit for bit in `tests/activations_litert.rs`.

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
    /// Whether LiteRT ran it with the reference kernels.
    reference: bool,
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
        reference: v["resolver"].as_str().unwrap_or("BUILTIN_REF") == "BUILTIN_REF",
    }
}

/// Runs one case; returns the number of rows checked.
fn run_case(case: &Case) -> Result<usize, String> {
    let bytes = std::fs::read(&case.model).map_err(|e| format!("{}: {e}", case.model.display()))?;
    let model = Model::from_bytes(&bytes).map_err(|e| format!("load: {e}"))?;
    let mut arena = vec![0u8; model.arena_size()];
    // A float output made by DEQUANTIZE: one step is its input's scale.
    let out_index = model.output(0).map(|t| t.index());
    let float_step = (0..model.operator_count())
        .filter_map(|i| model.operator(i))
        .find(|o| Some(o.output()) == out_index && o.name() == "DEQUANTIZE")
        .and_then(|o| model.tensor(o.inputs()[0] as usize))
        .and_then(|t| t.quantization())
        .map_or(0.0, |q| f64::from(q.scale()));
    let mut interp = Interpreter::new(&model, &mut arena).map_err(|e| e.to_string())?;
    // Integer outputs: exact against the reference kernels, one step against the builtin ones.
    let mut off_by_one = 0;
    let compare = |row: usize, got: Vec<f64>, want: &Vec<f64>| -> Result<usize, String> {
        if &got == want {
            return Ok(0);
        }
        let within_one = got.iter().zip(want).all(|(g, w)| (g - w).abs() <= 1.0);
        if case.reference || !within_one {
            return Err(format!("row {row}: got {got:?}, LiteRT {want:?}"));
        }
        Ok(1)
    };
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
                let mut stepped = false;
                for (k, (g, w)) in got.iter().zip(want).enumerate() {
                    let (g, w) = (*g as f64, *w);
                    if (g - w).abs() <= 1e-5 * w.abs().max(1e-1) {
                        continue;
                    }
                    if case.reference || (g - w).abs() > float_step * (1.0 + 1e-5) {
                        return Err(format!("row {row} output {k}: got {g}, LiteRT {w}"));
                    }
                    stepped = true;
                }
                off_by_one += usize::from(stepped);
            }
            "int8" => {
                let got = interp.output_i8(0).map_err(|e| e.to_string())?;
                off_by_one += compare(row, got.iter().map(|&v| v as f64).collect(), want)?;
            }
            "int16" => {
                let got = interp.output_i16(0).map_err(|e| e.to_string())?;
                off_by_one += compare(row, got.iter().map(|&v| v as f64).collect(), want)?;
            }
            "uint8" => {
                let got = interp.output_u8(0).map_err(|e| e.to_string())?;
                off_by_one += compare(row, got.iter().map(|&v| v as f64).collect(), want)?;
            }
            other => return Err(format!("output dtype {other}")),
        }
    }
    if !case.reference {
        eprintln!(
            "{}: {off_by_one} of {} rows one step off LiteRT's builtin kernels",
            case.model.display(),
            case.inputs.len()
        );
    }
    if off_by_one * 4 > case.inputs.len() {
        return Err(format!(
            "{off_by_one} of {} rows one step off LiteRT's builtin kernels",
            case.inputs.len()
        ));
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

/// Another converter's files: onnx2tf (ONNX → TFLite, what PyTorch users take) on Gemm,
/// MatMul + Add, ONNX LayerNormalization, activation (LeakyRelu, Elu, Clip, HardSwish,
/// Softmax) and BatchNormalization MLPs, in six modes each (fixtures/make_onnx2tf.py; its int16
/// LayerNormalization, which LiteRT cannot run, is not among them). Every one is among the
/// files the test above runs; this one makes sure the set is there: all exact against
/// LiteRT's reference kernels but the ELU model's, which LiteRT runs on its builtin ones.
#[test]
fn onnx2tf_files_run_like_litert() {
    let files: Vec<PathBuf> = expected_files()
        .into_iter()
        .filter(|p| p.parent().is_some_and(|d| d.ends_with("onnx2tf")))
        .collect();
    assert!(files.len() >= 29, "onnx2tf fixtures missing: {files:?}");
    for f in &files {
        let case = load_case(f);
        let elu = f.to_string_lossy().contains("onnx_activations");
        assert!(case.reference != elu, "{}", f.display());
        assert_eq!(run_case(&case), Ok(case.inputs.len()), "{}", f.display());
    }
}

/// A fourth converter's files: litert-torch (PyTorch → TFLite through torch.export; Linear +
/// ReLU in the paper's shape, ELU as SELECT, nn.LayerNorm as a MEAN over axes [0, 2], SLICE,
/// SUM and REDUCE_MAX, `torch.chunk`, a MEAN over a sequence's middle axis), in up to five
/// modes (fixtures/make_litert_torch.py).
/// All exact against LiteRT's reference kernels (float32 within the float tolerance above).
#[test]
fn litert_torch_files_run_like_litert() {
    let files: Vec<PathBuf> = expected_files()
        .into_iter()
        .filter(|p| p.parent().is_some_and(|d| d.ends_with("litert_torch")))
        .collect();
    assert!(
        files.len() >= 16,
        "litert-torch fixtures missing: {files:?}"
    );
    for f in &files {
        let case = load_case(f);
        assert!(case.reference, "{}", f.display());
        assert_eq!(run_case(&case), Ok(case.inputs.len()), "{}", f.display());
    }
}

/// litert-torch's static int8 `torch.sigmoid` keeps a calibrated output scale, which LiteRT
/// refuses at AllocateTensors (its int8 LOGISTIC wants exactly 1/256 and −128); so does the
/// loader, naming the tensor.
#[test]
fn a_litert_torch_logistic_off_1_256_is_refused_like_litert() {
    let path = fixture_root().join("litert_torch/torch_chunk_gate_int8.refused.tflite");
    let bytes = std::fs::read(&path).unwrap();
    let err = Model::from_bytes(&bytes)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("scale 1/256 and zero point -128")
            && err.contains("int8 LOGISTIC requires of its output"),
        "{err}"
    );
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
