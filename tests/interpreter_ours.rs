//! Our converter's files, every mode, run in the micro-interpreter and in the official
//! runtime (LiteRT, reference kernels) on grid points and on points between them; and the
//! converted kinematics network against the analytic inverse kinematics.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use tflite_rs::convert::{self, ConvertOptions, IoType, MlpModel, Quantize};
use tflite_rs::kinematics::{Frame, Position, Robot, PAPER_DRUM_RADIUS};
use tflite_rs::micro::{ElementType, Interpreter, Model};

fn manifest() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    let p = std::env::var_os("TFLITE_RS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "{} not found: run `bash .ci/setup` to install the official TFLite runtime",
        p.display()
    );
    p
}

/// Runs `bytes` in LiteRT (tests/litert/run_tflite.py) on raw input rows.
fn litert(bytes: &[u8], rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.tflite");
    std::fs::write(&path, bytes).unwrap();
    let mut child = Command::new(python())
        .arg(manifest().join("tests/litert/run_tflite.py"))
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let input = serde_json::to_string(rows).unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "LiteRT: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["outputs"]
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

/// Runs `bytes` in the micro-interpreter on raw input rows.
fn micro(bytes: &[u8], rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let model = Model::from_bytes(bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).unwrap();
    let in_ty = model.input(0).unwrap().element_type();
    let out_ty = model.output(0).unwrap().element_type();
    rows.iter()
        .map(|r| {
            match in_ty {
                ElementType::F32 => {
                    for (d, s) in interp.input_f32_mut(0).unwrap().iter_mut().zip(r) {
                        *d = *s as f32;
                    }
                }
                _ => {
                    for (d, s) in interp.input_i8_mut(0).unwrap().iter_mut().zip(r) {
                        *d = *s as i8;
                    }
                }
            }
            interp.invoke().unwrap();
            match out_ty {
                ElementType::F32 => interp
                    .output_f32(0)
                    .unwrap()
                    .iter()
                    .map(|&v| v as f64)
                    .collect(),
                _ => interp
                    .output_i8(0)
                    .unwrap()
                    .iter()
                    .map(|&v| v as f64)
                    .collect(),
            }
        })
        .collect()
}

fn authors() -> MlpModel {
    MlpModel::from_file(&manifest().join("fixtures/models/kinematics_authors.json")).unwrap()
}

/// Grid points and points between them, as (x, y, z, B, D, H) with their analytic θ.
fn targets() -> Vec<([f64; 6], [f64; 4])> {
    let sizes = [1.0, 2.5, 4.0, 5.5, 6.5];
    let fractions = [0.0, 0.13, 0.5, 0.77, 0.99];
    let mut out = Vec::new();
    let mut k = 0usize;
    for &b in &sizes {
        for &d in &sizes {
            for &h in &sizes {
                k += 1;
                let (fx, fy, fz) = (
                    fractions[k % 5],
                    fractions[(k / 5) % 5],
                    fractions[(k / 25) % 5],
                );
                let (x, y, z) = (fx * b, fy * d, fz * h);
                let robot = Robot::point(Frame::new(b, d, h).unwrap(), PAPER_DRUM_RADIUS).unwrap();
                let Ok(theta) = robot.inverse(Position { x, y, z }) else {
                    continue;
                };
                out.push(([x, y, z, b, d, h], theta.0));
            }
        }
    }
    out
}

fn calibration() -> Vec<Vec<f32>> {
    let m = authors();
    let rows = convert::kinematics_grid_rows(&m.inputs)
        .expect("the authors' inputs are the kinematics features");
    rows.into_iter().step_by(37).collect()
}

fn compare(name: &str, ours: &[Vec<f64>], theirs: &[Vec<f64>], exact: bool) {
    assert_eq!(ours.len(), theirs.len());
    for (r, (a, b)) in ours.iter().zip(theirs).enumerate() {
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            let ok = if exact {
                x == y
            } else {
                (x - y).abs() <= 1e-5 * y.abs().max(0.1)
            };
            assert!(ok, "{name} row {r} output {k}: micro {x}, LiteRT {y}");
        }
    }
}

#[test]
fn every_mode_of_our_converter_matches_litert() {
    let model = authors();
    let rows: Vec<Vec<f64>> = targets().iter().map(|(x, _)| x.to_vec()).collect();
    let cal = calibration();
    let modes: Vec<(&str, ConvertOptions, bool)> = vec![
        ("float32", ConvertOptions::new(Quantize::None), false),
        ("float16", ConvertOptions::new(Quantize::Float16), false),
        (
            "int8_weights",
            ConvertOptions::new(Quantize::Int8Weights),
            false,
        ),
        (
            "int8_weights per-tensor",
            ConvertOptions {
                per_tensor: true,
                ..ConvertOptions::new(Quantize::Int8Weights)
            },
            false,
        ),
        (
            "int8",
            ConvertOptions {
                calibration: Some(cal.clone()),
                ..ConvertOptions::new(Quantize::Int8)
            },
            true,
        ),
        (
            "int8 per-tensor",
            ConvertOptions {
                calibration: Some(cal.clone()),
                per_tensor: true,
                ..ConvertOptions::new(Quantize::Int8)
            },
            true,
        ),
        (
            "int8 int8-io",
            ConvertOptions {
                calibration: Some(cal),
                io: IoType::Int8,
                ..ConvertOptions::new(Quantize::Int8)
            },
            true,
        ),
    ];
    for (name, opts, exact) in modes {
        let bytes = convert::convert(&model, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
        let inputs: Vec<Vec<f64>> = if opts.io == IoType::Int8 {
            let m = Model::from_bytes(&bytes).unwrap();
            let q = m.input(0).unwrap().quantization().unwrap();
            rows.iter()
                .map(|r| {
                    r.iter()
                        .map(|&v| {
                            tflite_rs::micro::quant::quantize_i8(
                                v as f32,
                                q.scale(),
                                q.zero_point(),
                            ) as f64
                        })
                        .collect()
                })
                .collect()
        } else {
            rows.clone()
        };
        compare(
            name,
            &micro(&bytes, &inputs),
            &litert(&bytes, &inputs),
            exact,
        );
    }
}

/// |network − analytic| statistics in radians: (mean, worst).
fn ik_errors(bytes: &[u8], points: &[([f64; 6], [f64; 4])]) -> (f64, f64) {
    let rows: Vec<Vec<f64>> = points.iter().map(|(x, _)| x.to_vec()).collect();
    let ours = micro(bytes, &rows);
    let (mut sum, mut worst) = (0.0f64, 0.0f64);
    for ((_, theta), y) in points.iter().zip(&ours) {
        for (a, b) in y.iter().zip(theta) {
            sum += (a - b).abs();
            worst = worst.max((a - b).abs());
        }
    }
    (sum / (4 * points.len()) as f64, worst)
}

#[test]
fn converted_network_tracks_the_analytic_inverse_kinematics() {
    // The drum rotations span about ±740 rad over the authors' grid (cable length / 8 mm),
    // so a few radians is a fraction of a percent. Bounds: the authors' network as measured
    // here (grid: mean 5.7, worst 37 rad; between grid points: see the message) with margin.
    let model = authors();
    let bytes = convert::convert(&model, &ConvertOptions::new(Quantize::None)).unwrap();
    let grid: Vec<([f64; 6], [f64; 4])> =
        tflite_rs::dataset::generate(&tflite_rs::dataset::GridSpec::default())
            .unwrap()
            .iter()
            .step_by(97)
            .map(|s| (s.features(), s.targets()))
            .collect();
    // Between grid points, inside the frame (not the edge strip the grid never samples).
    let between: Vec<([f64; 6], [f64; 4])> = targets()
        .into_iter()
        .filter(|(x, _)| (0..3).all(|i| x[i] <= 0.8 * x[i + 3]))
        .collect();
    for (x, _) in between.iter().take(20) {
        // The interpreter computes the same function as the float reference.
        let y = micro(&bytes, &[x.to_vec()]).remove(0);
        let reference = model.predict(&x.iter().map(|&v| v as f32).collect::<Vec<_>>());
        for (a, b) in y.iter().zip(&reference) {
            assert!(
                (a - *b as f64).abs() <= 1e-4 * (*b as f64).abs().max(1.0),
                "{a} vs reference {b}"
            );
        }
    }
    let (g_mean, g_worst) = ik_errors(&bytes, &grid);
    let (b_mean, b_worst) = ik_errors(&bytes, &between);
    eprintln!(
        "network vs analytic IK: grid ({} points) mean {g_mean:.2} rad, worst {g_worst:.2}; between grid points ({}) mean {b_mean:.2}, worst {b_worst:.2}",
        grid.len(),
        between.len()
    );
    assert!(
        g_mean < 7.0 && g_worst < 45.0,
        "grid: mean {g_mean}, worst {g_worst}"
    );
    assert!(
        b_mean < 12.0 && b_worst < 80.0,
        "between: mean {b_mean}, worst {b_worst}"
    );
    // Quantized modes lose little against the same truth.
    for q in [Quantize::Float16, Quantize::Int8Weights] {
        let bytes = convert::convert(&model, &ConvertOptions::new(q)).unwrap();
        let (mean, worst) = ik_errors(&bytes, &grid);
        eprintln!(
            "  {}: grid mean {mean:.2} rad, worst {worst:.2}",
            q.mode_name()
        );
        assert!(
            mean < g_mean * 1.1 + 0.5 && worst < g_worst * 1.2 + 2.0,
            "{}: {mean} {worst}",
            q.mode_name()
        );
    }
}
