//! Evaluation of a model.json or .tflite against kinematics data: the paper's measure (R² per
//! output in standardised units), errors of θ (rad) and of cable length (mm), and the error of
//! the end effector through forward kinematics (mm), plus an off-grid test set made with the
//! analytic kinematics.

pub mod baselines;
pub mod plot;

use std::fmt;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::convert::{MlpModel, ModelJsonError};
use crate::dataset::{Sample, TARGETS};
use crate::kinematics::{DrumRotations, Frame, Position, Robot, PAPER_DRUM_RADIUS};
use crate::micro::{quant, ElementType, Interpreter, Model};

/// Rows per parallel work item.
const CHUNK: usize = 2048;

/// Why a model could not be evaluated.
#[derive(Debug)]
pub enum EvalError {
    /// The model file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A model.json that does not parse or validate.
    ModelJson(ModelJsonError),
    /// A .tflite our interpreter rejects (load or run).
    Tflite {
        /// The file (or `<memory>`).
        path: String,
        /// What the interpreter said.
        reason: String,
    },
    /// The model's inputs or outputs do not match the data set's 6 features and 4 targets.
    Shape {
        /// What was expected and found.
        what: String,
    },
    /// No rows to evaluate.
    NoRows,
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            EvalError::ModelJson(e) => write!(f, "{e}"),
            EvalError::Tflite { path, reason } => write!(f, "{path}: {reason}"),
            EvalError::Shape { what } => write!(f, "model does not fit the data: {what}"),
            EvalError::NoRows => write!(f, "no data rows to evaluate"),
        }
    }
}

impl std::error::Error for EvalError {}

/// A model to evaluate.
#[derive(Debug, Clone)]
pub enum Evaluable {
    /// A model.json, run by its float reference ([`MlpModel::predict`]).
    Json(MlpModel),
    /// A .tflite FlatBuffer, run by our micro-interpreter ([`crate::micro`]).
    Tflite {
        /// The file's bytes.
        bytes: Vec<u8>,
        /// Where it came from, for messages.
        name: String,
    },
}

impl Evaluable {
    /// Loads `path`: a `.tflite` (by extension, or the `TFL3` identifier) or a model.json.
    pub fn load(path: &Path) -> Result<Evaluable, EvalError> {
        let bytes = std::fs::read(path).map_err(|source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let is_tflite = path.extension().is_some_and(|e| e == "tflite")
            || bytes.get(4..8) == Some(b"TFL3".as_slice());
        if is_tflite {
            let e = Evaluable::Tflite {
                bytes,
                name: path.display().to_string(),
            };
            e.check()?;
            Ok(e)
        } else {
            let m = MlpModel::from_file(path).map_err(EvalError::ModelJson)?;
            let e = Evaluable::Json(m);
            e.check()?;
            Ok(e)
        }
    }

    fn check(&self) -> Result<(), EvalError> {
        let (i, o) = match self {
            Evaluable::Json(m) => (m.input_width(), m.output_width()),
            Evaluable::Tflite { bytes, name } => {
                let model = Model::from_bytes(bytes).map_err(|e| EvalError::Tflite {
                    path: name.clone(),
                    reason: e.to_string(),
                })?;
                if model.input_count() != 1 || model.output_count() != 1 {
                    return Err(EvalError::Shape {
                        what: format!(
                            "{} inputs and {} outputs; need one of each",
                            model.input_count(),
                            model.output_count()
                        ),
                    });
                }
                let count =
                    |t: Option<crate::micro::TensorInfo<'_>>| t.map_or(0, |t| t.element_count());
                (count(model.input(0)), count(model.output(0)))
            }
        };
        if i != 6 || o != TARGETS.len() {
            return Err(EvalError::Shape {
                what: format!(
                    "it maps {i} inputs to {o} outputs; the data has 6 features and 4 targets"
                ),
            });
        }
        Ok(())
    }

    /// Predicted drum rotations (radians) for every sample, in order.
    pub fn predict(&self, samples: &[Sample]) -> Result<Vec<[f64; 4]>, EvalError> {
        let parts: Vec<Result<Vec<[f64; 4]>, EvalError>> = samples
            .par_chunks(CHUNK)
            .map(|chunk| match self {
                Evaluable::Json(m) => Ok(chunk
                    .iter()
                    .map(|s| {
                        let f: Vec<f32> = s.features().iter().map(|&v| v as f32).collect();
                        let p = m.predict(&f);
                        [0, 1, 2, 3].map(|c| f64::from(p[c]))
                    })
                    .collect()),
                Evaluable::Tflite { bytes, name } => run_tflite(bytes, name, chunk),
            })
            .collect();
        let mut out = Vec::with_capacity(samples.len());
        for p in parts {
            out.extend(p?);
        }
        Ok(out)
    }
}

fn run_tflite(bytes: &[u8], name: &str, chunk: &[Sample]) -> Result<Vec<[f64; 4]>, EvalError> {
    let err = |reason: String| EvalError::Tflite {
        path: name.to_string(),
        reason,
    };
    let model = Model::from_bytes(bytes).map_err(|e| err(e.to_string()))?;
    let input = model
        .input(0)
        .ok_or_else(|| err("no input tensor".into()))?;
    let output = model
        .output(0)
        .ok_or_else(|| err("no output tensor".into()))?;
    let in_q = input.quantization().map(|q| (q.scale(), q.zero_point()));
    let out_q = output.quantization().map(|q| (q.scale(), q.zero_point()));
    let (in_ty, out_ty) = (input.element_type(), output.element_type());
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).map_err(|e| err(e.to_string()))?;
    let mut out = Vec::with_capacity(chunk.len());
    for s in chunk {
        let f = s.features();
        match (in_ty, in_q) {
            (ElementType::F32, _) => {
                let x = interp.input_f32_mut(0).map_err(|e| err(e.to_string()))?;
                for (d, &v) in x.iter_mut().zip(&f) {
                    *d = v as f32;
                }
            }
            (ElementType::I8, Some((scale, zp))) => {
                let x = interp.input_i8_mut(0).map_err(|e| err(e.to_string()))?;
                for (d, &v) in x.iter_mut().zip(&f) {
                    *d = quant::quantize_i8(v as f32, scale, zp);
                }
            }
            (ElementType::I16, Some((scale, zp))) => {
                let x = interp.input_i16_mut(0).map_err(|e| err(e.to_string()))?;
                for (d, &v) in x.iter_mut().zip(&f) {
                    *d = quant::quantize_i16(v as f32, scale, zp);
                }
            }
            (ElementType::U8, Some((scale, zp))) => {
                let x = interp.input_u8_mut(0).map_err(|e| err(e.to_string()))?;
                for (d, &v) in x.iter_mut().zip(&f) {
                    *d = quant::quantize_u8(v as f32, scale, zp);
                }
            }
            (t, _) => {
                return Err(err(format!(
                    "input type {t} is not supported by eval (FLOAT32, or quantized INT8, UINT8 \
                     or INT16)"
                )))
            }
        }
        interp.invoke().map_err(|e| err(e.to_string()))?;
        let y: [f64; 4] = match (out_ty, out_q) {
            (ElementType::F32, _) => {
                let y = interp.output_f32(0).map_err(|e| err(e.to_string()))?;
                [0, 1, 2, 3].map(|c| f64::from(y[c]))
            }
            (ElementType::I8, Some((scale, zp))) => {
                let y = interp.output_i8(0).map_err(|e| err(e.to_string()))?;
                [0, 1, 2, 3].map(|c| f64::from(quant::dequantize_i8(y[c], scale, zp)))
            }
            (ElementType::I16, Some((scale, zp))) => {
                let y = interp.output_i16(0).map_err(|e| err(e.to_string()))?;
                [0, 1, 2, 3].map(|c| f64::from(quant::dequantize_i16(y[c], scale, zp)))
            }
            (ElementType::U8, Some((scale, zp))) => {
                let y = interp.output_u8(0).map_err(|e| err(e.to_string()))?;
                [0, 1, 2, 3].map(|c| f64::from(quant::dequantize_u8(y[c], scale, zp)))
            }
            (t, _) => {
                return Err(err(format!(
                    "output type {t} is not supported by eval (FLOAT32, or quantized INT8, UINT8 \
                     or INT16)"
                )))
            }
        };
        out.push(y);
    }
    Ok(out)
}

/// `1 − SSE/SST` of `pred` against `truth` (the coefficient of determination). Invariant to
/// an affine rescaling of both, so it is the same in standardised units as in radians; `NaN`
/// for a constant truth.
pub fn r2(truth: &[f64], pred: &[f64]) -> f64 {
    let n = truth.len() as f64;
    let mean = truth.iter().sum::<f64>() / n;
    let sst: f64 = truth.iter().map(|t| (t - mean) * (t - mean)).sum();
    let sse: f64 = truth.iter().zip(pred).map(|(t, p)| (t - p) * (t - p)).sum();
    if sst > 0.0 {
        1.0 - sse / sst
    } else {
        f64::NAN
    }
}

/// The `q`-quantile (0..=1) of sorted values, nearest rank.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Every measure of one model on one data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Rows evaluated.
    pub rows: usize,
    /// R² per output (θ0..θ3), standardised units (the paper's measure).
    pub r2: [f64; 4],
    /// Root mean squared error of each θ, radians.
    pub theta_rmse: [f64; 4],
    /// Largest absolute error of each θ, radians.
    pub theta_max: [f64; 4],
    /// RMSE of each cable length (`r·Δθ`), millimetres.
    pub cable_rmse_mm: [f64; 4],
    /// Largest cable-length error, millimetres.
    pub cable_max_mm: [f64; 4],
    /// End-effector position error through forward kinematics, millimetres: median.
    pub ee_median_mm: f64,
    /// 99th percentile.
    pub ee_p99_mm: f64,
    /// Largest.
    pub ee_max_mm: f64,
    /// Rows where forward kinematics of the predicted rotations had a negative square-root
    /// argument (the four cable lengths do not meet in a point): clamped to 0, i.e. the
    /// end effector placed at the height where the cables would just meet, and counted in.
    pub fk_clamped: usize,
    /// Per-row end-effector errors (mm), in row order (for the plots).
    pub ee_errors_mm: Vec<f64>,
}

impl Report {
    /// Mean of the four R².
    pub fn mean_r2(&self) -> f64 {
        self.r2.iter().sum::<f64>() / 4.0
    }
    /// The worst of the four R².
    pub fn min_r2(&self) -> f64 {
        self.r2.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// Scores `pred` (radians, one row per sample) against the samples' analytic rotations.
pub fn evaluate(samples: &[Sample], pred: &[[f64; 4]]) -> Result<Report, EvalError> {
    if samples.is_empty() {
        return Err(EvalError::NoRows);
    }
    let n = samples.len().min(pred.len());
    let mut r2s = [0.0; 4];
    let mut rmse = [0.0; 4];
    let mut maxe = [0.0f64; 4];
    let mut cable_rmse = [0.0; 4];
    let mut cable_max = [0.0f64; 4];
    for c in 0..4 {
        let truth: Vec<f64> = samples[..n].iter().map(|s| s.targets()[c]).collect();
        let p: Vec<f64> = pred[..n].iter().map(|p| p[c]).collect();
        r2s[c] = r2(&truth, &p);
        let mut sse = 0.0;
        let mut csse = 0.0;
        for (s, (t, q)) in samples.iter().zip(truth.iter().zip(&p)) {
            let e = (q - t).abs();
            sse += e * e;
            maxe[c] = maxe[c].max(e);
            let mm = e * s.drum_radius * 1000.0;
            csse += mm * mm;
            cable_max[c] = cable_max[c].max(mm);
        }
        rmse[c] = (sse / n as f64).sqrt();
        cable_rmse[c] = (csse / n as f64).sqrt();
    }
    let fk: Vec<(f64, bool)> = samples[..n]
        .par_iter()
        .zip(&pred[..n])
        .map(|(s, p)| match Robot::point(s.frame, s.drum_radius) {
            Ok(robot) => {
                let (pos, clamped) = robot.forward_clamped(DrumRotations(*p));
                let d = pos.distance(&s.position) * 1000.0;
                (if d.is_finite() { d } else { f64::INFINITY }, clamped)
            }
            Err(_) => (f64::INFINITY, false),
        })
        .collect();
    let ee: Vec<f64> = fk.iter().map(|f| f.0).collect();
    let mut sorted = ee.clone();
    sorted.sort_by(f64::total_cmp);
    Ok(Report {
        rows: n,
        r2: r2s,
        theta_rmse: rmse,
        theta_max: maxe,
        cable_rmse_mm: cable_rmse,
        cable_max_mm: cable_max,
        ee_median_mm: quantile(&sorted, 0.5),
        ee_p99_mm: quantile(&sorted, 0.99),
        ee_max_mm: sorted.last().copied().unwrap_or(f64::NAN),
        fk_clamped: fk.iter().filter(|f| f.1).count(),
        ee_errors_mm: ee,
    })
}

/// Grid the off-grid set is drawn within: frame sizes from `sizes.0` to `sizes.1` on steps of
/// `sizes.2`, targets on a `step` grid (the authors' grid: 1..6.5 by 0.5, 1 m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffGridSpec {
    /// Smallest frame size, largest frame size, spacing of the grid's sizes (m).
    pub sizes: (f64, f64, f64),
    /// Spacing of the grid's targets (m).
    pub step: f64,
    /// Drum radius (m).
    pub drum_radius: f64,
}

impl Default for OffGridSpec {
    fn default() -> OffGridSpec {
        OffGridSpec {
            sizes: (1.0, 6.5, 0.5),
            step: 1.0,
            drum_radius: PAPER_DRUM_RADIUS,
        }
    }
}

/// `n` targets BETWEEN the grid's points, inside its range: each frame side uniform in the
/// grid's size range, each coordinate uniform in `[0, m]` where `m` is the largest grid
/// coordinate of the grid frame just below (so every target lies inside the hull of grid
/// points around it, never beyond the data), rotations from the analytic inverse kinematics.
/// Deterministic for a seed.
pub fn off_grid(n: usize, seed: u64, spec: &OffGridSpec) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (lo, hi, size_step) = spec.sizes;
    let reach = |side: f64| {
        let grid_side = lo + size_step * ((side - lo) / size_step).floor();
        // Largest k·step strictly below grid_side (numpy arange excludes the end).
        let k = ((grid_side / spec.step) - 1e-9).ceil() - 1.0;
        (k.max(0.0) * spec.step).min(side)
    };
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let f = [0; 3].map(|_| rng.random_range(lo..=hi));
        let p = f.map(|s| {
            let m = reach(s);
            if m > 0.0 {
                rng.random_range(0.0..=m)
            } else {
                0.0
            }
        });
        let Ok(frame) = Frame::new(f[0], f[1], f[2]) else {
            continue;
        };
        let Ok(robot) = Robot::point(frame, spec.drum_radius) else {
            continue;
        };
        let position = Position::new(p[0], p[1], p[2]);
        let Ok(rotations) = robot.inverse(position) else {
            continue;
        };
        out.push(Sample {
            position,
            frame,
            drum_radius: spec.drum_radius,
            rotations,
        });
    }
    out
}

/// A report's figures as a markdown table row: name, R² θ0..θ3, mean R², θ RMSE (rad, mean of
/// the four), cable RMSE (mm, mean), end-effector median / p99 / max (mm), FK clamped rows.
pub fn markdown_row(name: &str, r: &Report) -> String {
    format!(
        "| {name} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.3} | {:.1} | {:.1} | {:.1} | {:.0} | {} |",
        r.r2[0],
        r.r2[1],
        r.r2[2],
        r.r2[3],
        r.mean_r2(),
        r.theta_rmse.iter().sum::<f64>() / 4.0,
        r.cable_rmse_mm.iter().sum::<f64>() / 4.0,
        r.ee_median_mm,
        r.ee_p99_mm,
        r.ee_max_mm,
        r.fk_clamped
    )
}

/// The header of [`markdown_row`]'s table.
pub const MARKDOWN_HEADER: &str = "| model | R² θ0 | R² θ1 | R² θ2 | R² θ3 | mean R² | θ RMSE (rad) | cable RMSE (mm) | EE median (mm) | EE p99 (mm) | EE max (mm) | FK clamped |\n|---|---|---|---|---|---|---|---|---|---|---|---|";

/// A plain-text description of a report (what `tflite-rs eval` prints).
pub fn describe(name: &str, r: &Report) -> String {
    let mut s = format!("{name}: {} rows\n", r.rows);
    s.push_str("          theta0     theta1     theta2     theta3\n");
    let line = |label: &str, v: &[f64; 4], prec: usize| {
        format!(
            "{label:<8}{}\n",
            v.iter()
                .map(|x| format!(" {x:>10.prec$}"))
                .collect::<String>()
        )
    };
    s.push_str(&line("R²", &r.r2, 5));
    s.push_str(&line("RMSE rad", &r.theta_rmse, 4));
    s.push_str(&line("max rad", &r.theta_max, 4));
    s.push_str(&line("RMSE mm", &r.cable_rmse_mm, 2));
    s.push_str(&line("max mm", &r.cable_max_mm, 2));
    s.push_str(&format!(
        "mean R² {:.5}; end effector (FK): median {:.1} mm, p99 {:.1} mm, max {:.1} mm\n",
        r.mean_r2(),
        r.ee_median_mm,
        r.ee_p99_mm,
        r.ee_max_mm
    ));
    s.push_str(&format!(
        "FK: {} of {} rows had a negative square-root argument (cables that do not meet); clamped to 0 and counted in the errors\n",
        r.fk_clamped, r.rows
    ));
    s
}
