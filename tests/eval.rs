//! Evaluation: R² and quantiles against hand-computed values, reports of predictors whose
//! answers are known, the off-grid set against the analytic kinematics, a .tflite through the
//! interpreter against its model.json, FK clamping, and the CLI.

use std::process::Command;

use tflite_rs::convert::{self, Activation, ConvertOptions, DenseLayer, MlpModel, Quantize};
use tflite_rs::dataset::{self, GridSpec, Sample};
use tflite_rs::eval::{self, Evaluable, OffGridSpec};
use tflite_rs::kinematics::Robot;

fn small_grid() -> Vec<Sample> {
    dataset::generate(&GridSpec {
        sizes: vec![2.0, 3.0],
        radii: vec![0.008],
        step: 1.0,
    })
    .unwrap()
}

#[test]
fn r2_and_quantile_match_hand_computed_values() {
    // mean 2.5, SST = 2.25+0.25+0.25+2.25 = 5, SSE = 1 → 0.8
    assert!((eval::r2(&[1.0, 2.0, 3.0, 4.0], &[1.0, 2.0, 3.0, 5.0]) - 0.8).abs() < 1e-12);
    // Predicting the mean gives 0; R² is unchanged by rescaling both (standardised units).
    assert!(eval::r2(&[1.0, 2.0, 3.0, 4.0], &[2.5; 4]).abs() < 1e-12);
    let t: Vec<f64> = [1.0, 2.0, 3.0, 4.0]
        .iter()
        .map(|v| (v - 2.5) / 1.118)
        .collect();
    let p: Vec<f64> = [1.0, 2.0, 3.0, 5.0]
        .iter()
        .map(|v| (v - 2.5) / 1.118)
        .collect();
    assert!((eval::r2(&t, &p) - 0.8).abs() < 1e-12);
    assert!(eval::r2(&[3.0; 3], &[3.0; 3]).is_nan());
    let v: Vec<f64> = (1..=100).map(f64::from).collect();
    assert_eq!(eval::quantile(&v, 0.5), 50.0);
    assert_eq!(eval::quantile(&v, 0.99), 99.0);
    assert_eq!(eval::quantile(&v, 1.0), 100.0);
    assert_eq!(eval::quantile(&v, 0.0), 1.0);
}

#[test]
fn exact_predictions_score_perfectly_and_an_offset_scores_as_expected() {
    let samples = small_grid();
    let exact: Vec<[f64; 4]> = samples.iter().map(|s| s.targets()).collect();
    let r = eval::evaluate(&samples, &exact).unwrap();
    assert!(r.r2.iter().all(|&v| v == 1.0), "{:?}", r.r2);
    assert!(r.ee_max_mm < 1e-6, "{}", r.ee_max_mm);
    assert_eq!(r.theta_rmse, [0.0; 4]);

    // Every θ 0.5 rad too far: 0.5 rad RMSE and max, 0.5 · 8 mm = 4 mm of cable.
    let off: Vec<[f64; 4]> = exact.iter().map(|t| t.map(|v| v + 0.5)).collect();
    let r = eval::evaluate(&samples, &off).unwrap();
    for c in 0..4 {
        assert!((r.theta_rmse[c] - 0.5).abs() < 1e-9);
        assert!((r.theta_max[c] - 0.5).abs() < 1e-9);
        assert!((r.cable_rmse_mm[c] - 4.0).abs() < 1e-9);
    }
    // Hand-computed end-effector error of the first row, through forward kinematics.
    let s = samples[0];
    let robot = Robot::point(s.frame, s.drum_radius).unwrap();
    let (p, _) = robot.forward_clamped(tflite_rs::kinematics::DrumRotations(off[0]));
    assert!((r.ee_errors_mm[0] - p.distance(&s.position) * 1000.0).abs() < 1e-9);
}

#[test]
fn cables_that_cannot_meet_are_clamped_and_counted() {
    let samples = small_grid();
    // Every cable shortened to a tenth of its home length: no point is that close to all
    // four pulleys, so the square root's argument is negative on every row.
    let pred: Vec<[f64; 4]> = samples
        .iter()
        .map(|s| {
            let robot = Robot::point(s.frame, s.drum_radius).unwrap();
            [-0.9 * robot.home_cable_length() / s.drum_radius; 4]
        })
        .collect();
    let r = eval::evaluate(&samples, &pred).unwrap();
    assert_eq!(r.fk_clamped, samples.len());
    assert!(r.ee_errors_mm.iter().all(|e| e.is_finite()));
}

#[test]
fn off_grid_targets_lie_between_grid_points_with_analytic_rotations() {
    let set = eval::off_grid(2000, 9, &OffGridSpec::default());
    assert_eq!(set.len(), 2000);
    let mut strictly_between = 0;
    for s in &set {
        let f = s.features();
        for side in &f[3..] {
            assert!((1.0..=6.5).contains(side));
        }
        for (c, side) in f[..3].iter().zip(&f[3..]) {
            // Inside the hull of the grid frame just below: coordinate ≤ its largest grid value.
            let grid_side = 1.0 + 0.5 * ((side - 1.0) / 0.5).floor();
            assert!(
                *c >= 0.0 && *c <= (grid_side - 1e-9).ceil() - 1.0 + 1e-12,
                "{c} in {side}"
            );
        }
        if f.iter().all(|v| (v * 2.0).fract() != 0.0) {
            strictly_between += 1;
        }
        let robot = Robot::point(s.frame, s.drum_radius).unwrap();
        assert_eq!(robot.inverse(s.position).unwrap(), s.rotations);
    }
    assert!(strictly_between > 1000, "{strictly_between}");
    assert_eq!(
        set,
        eval::off_grid(2000, 9, &OffGridSpec::default()),
        "deterministic"
    );
}

/// θ = W·x + b with known weights.
fn linear_model() -> MlpModel {
    let kernel: Vec<Vec<f32>> = (0..6)
        .map(|i| (0..4).map(|u| (i as f32 - 2.0) * 10.0 + u as f32).collect())
        .collect();
    MlpModel {
        inputs: dataset::FEATURES.iter().map(|s| s.to_string()).collect(),
        outputs: dataset::TARGETS.iter().map(|s| s.to_string()).collect(),
        layers: vec![DenseLayer {
            units: 4,
            activation: Activation::Linear,
            kernel,
            bias: vec![1.0, -2.0, 3.0, 0.5],
            layer_norm: None,
        }],
        input_scaler: None,
        output_scaler: None,
    }
}

#[test]
fn model_json_and_its_tflite_give_the_known_answers() {
    let samples = small_grid();
    let m = linear_model();
    let hand: Vec<[f64; 4]> = samples
        .iter()
        .map(|s| {
            let f = s.features();
            [0, 1, 2, 3].map(|u| {
                m.layers[0].bias[u] as f64
                    + (0..6)
                        .map(|i| f[i] * m.layers[0].kernel[i][u] as f64)
                        .sum::<f64>()
            })
        })
        .collect();
    let json = Evaluable::Json(m.clone()).predict(&samples).unwrap();
    let bytes = convert::convert(&m, &ConvertOptions::new(Quantize::None)).unwrap();
    let tfl = Evaluable::Tflite {
        bytes,
        name: "linear.tflite".into(),
    }
    .predict(&samples)
    .unwrap();
    for ((h, j), t) in hand.iter().zip(&json).zip(&tfl) {
        for c in 0..4 {
            assert!(
                (h[c] - j[c]).abs() < 1e-3 * h[c].abs().max(1.0),
                "json {j:?} vs {h:?}"
            );
            assert!(
                (h[c] - t[c]).abs() < 1e-3 * h[c].abs().max(1.0),
                "tflite {t:?} vs {h:?}"
            );
        }
    }
    let rj = eval::evaluate(&samples, &json).unwrap();
    let truth: Vec<f64> = samples.iter().map(|s| s.targets()[0]).collect();
    let p0: Vec<f64> = hand.iter().map(|h| h[0]).collect();
    assert!((rj.r2[0] - eval::r2(&truth, &p0)).abs() < 1e-6);
}

/// A quantized file with integer input and output tensors evaluates exactly like its twin
/// with float I/O (the eval's quantize and dequantize are the QUANTIZE and DEQUANTIZE the
/// twin runs): the official converter's full int8 and 16x8 pairs, its uint8-I/O file against
/// the int8-I/O one (the same network; QUANTIZE uint8 ↔ int8 at the ends), and ours in 16x8.
#[test]
fn integer_io_files_evaluate_like_their_float_io_twins() {
    let samples = small_grid();
    let official = |n: &str| {
        let path = format!(
            "{}/fixtures/models/official/{n}.tflite",
            env!("CARGO_MANIFEST_DIR")
        );
        std::fs::read(path).unwrap()
    };
    let predict = |bytes: Vec<u8>, name: &str| {
        Evaluable::Tflite {
            bytes,
            name: name.into(),
        }
        .predict(&samples)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/models/kinematics_authors.json");
    let model = MlpModel::from_file(&path).unwrap();
    let ours = |io: convert::IoType| {
        let mut o = ConvertOptions::new(Quantize::Int16x8);
        o.io = io;
        o.calibration = convert::calibration::kinematics_grid_rows(&model.inputs);
        convert::convert(&model, &o).unwrap()
    };
    for (float_io, int_io, a, b) in [
        (
            "official int8",
            "official int8_io",
            official("kinematics_int8"),
            official("kinematics_int8_io"),
        ),
        (
            "official int16x8",
            "official int16x8_io",
            official("kinematics_int16x8"),
            official("kinematics_int16x8_io"),
        ),
        (
            "official int8_io",
            "official uint8_io",
            official("kinematics_int8_io"),
            official("kinematics_uint8_io"),
        ),
        (
            "ours int16x8",
            "ours int16x8 --io int16",
            ours(convert::IoType::Float),
            ours(convert::IoType::Int16),
        ),
    ] {
        let (pa, pb) = (predict(a, float_io), predict(b, int_io));
        assert_eq!(pa, pb, "{float_io} vs {int_io}");
        let spread = pa.iter().map(|p| p[0]).fold(f64::NAN, f64::max)
            - pa.iter().map(|p| p[0]).fold(f64::NAN, f64::min);
        assert!(
            spread > 0.1,
            "{float_io}: predictions barely vary ({spread})"
        );
    }
}

fn cli() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
}

#[test]
fn cli_eval_reports_and_plots_and_names_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.csv");
    dataset::write_csv(&small_grid(), std::fs::File::create(&data).unwrap()).unwrap();
    let model = dir.path().join("lin.json");
    std::fs::write(&model, linear_model().to_json_string()).unwrap();
    let plots = dir.path().join("plots");
    let out = cli()
        .arg("eval")
        .arg(&model)
        .arg("--data")
        .arg(&data)
        .arg("--plot")
        .arg(&plots)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("R²") && stdout.contains("end effector") && stdout.contains("FK:"),
        "{stdout}"
    );
    for f in [
        "lin-theta-distribution.png",
        "lin-error-vs-theta.png",
        "lin-error-histogram.png",
    ] {
        let b = std::fs::read(plots.join(f)).unwrap();
        assert_eq!(&b[1..4], b"PNG", "{f}");
    }

    let out = cli()
        .arg("eval")
        .arg(dir.path().join("missing.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("missing.json"),
        "{err}"
    );

    let junk = dir.path().join("junk.tflite");
    std::fs::write(&junk, b"not a flatbuffer at all").unwrap();
    let out = cli().arg("eval").arg(&junk).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("junk.tflite"),
        "{err}"
    );

    let mut wrong = linear_model();
    wrong.layers[0].units = 3;
    wrong.outputs.pop();
    for row in &mut wrong.layers[0].kernel {
        row.pop();
    }
    wrong.layers[0].bias.pop();
    let wrong_path = dir.path().join("three.json");
    std::fs::write(&wrong_path, wrong.to_json_string()).unwrap();
    let out = cli().arg("eval").arg(&wrong_path).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("4 outputs") || err.contains("3 outputs"),
        "{err}"
    );
}

#[test]
fn cli_baselines_are_fitted_and_scored() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.csv");
    let grid = dataset::generate(&GridSpec {
        sizes: vec![2.0, 2.5, 3.0, 3.5],
        radii: vec![0.008],
        step: 1.0,
    })
    .unwrap();
    dataset::write_csv(&grid, std::fs::File::create(&data).unwrap()).unwrap();
    let model = dir.path().join("lin.json");
    std::fs::write(&model, linear_model().to_json_string()).unwrap();
    let out = cli()
        .arg("eval")
        .arg(&model)
        .arg("--data")
        .arg(&data)
        .arg("--baselines")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for b in [
        "baseline linear regression",
        "baseline decision tree",
        "baseline gradient boosting",
    ] {
        assert!(stdout.contains(b), "{b} missing: {stdout}");
    }
    let out = cli()
        .arg("eval")
        .arg(&model)
        .arg("--baselines")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--baselines needs --data"),
        "{err}"
    );
}
